build-tsan/shared/error.o: shared/error.c shared/error.h

shared/error.h:
