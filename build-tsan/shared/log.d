build-tsan/shared/log.o: shared/log.c shared/log.h

shared/log.h:
