build-tsan/server/workers.o: server/workers.c server/workers.h \
  server/render.h server/volume.h shared/error.h shared/log.h \
  shared/timing.h

server/workers.h:

server/render.h:

server/volume.h:

shared/error.h:

shared/log.h:

shared/timing.h:
