build-tsan/server/paths.o: server/paths.c server/paths.h shared/error.h

server/paths.h:

shared/error.h:
