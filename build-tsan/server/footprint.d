build-tsan/server/footprint.o: server/footprint.c server/footprint.h \
  server/render.h server/volume.h shared/error.h

server/footprint.h:

server/render.h:

server/volume.h:

shared/error.h:
