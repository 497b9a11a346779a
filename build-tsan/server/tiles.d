build-tsan/server/tiles.o: server/tiles.c server/tiles.h server/splat.h \
  server/classify.h server/render.h server/volume.h shared/error.h \
  server/footprint.h server/vec4.h

server/tiles.h:

server/splat.h:

server/classify.h:

server/render.h:

server/volume.h:

shared/error.h:

server/footprint.h:

server/vec4.h:
