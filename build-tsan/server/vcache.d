build-tsan/server/vcache.o: server/vcache.c server/vcache.h \
  server/volume.h shared/error.h

server/vcache.h:

server/volume.h:

shared/error.h:
