build-tsan/server/parallel.o: server/parallel.c server/parallel.h \
  server/render.h server/volume.h shared/error.h server/splat.h \
  server/classify.h server/footprint.h server/vec4.h server/workers.h \
  server/assign.h server/shade.h server/view.h server/tiles.h \
  server/transport.h shared/timing.h

server/parallel.h:

server/render.h:

server/volume.h:

shared/error.h:

server/splat.h:

server/classify.h:

server/footprint.h:

server/vec4.h:

server/workers.h:

server/assign.h:

server/shade.h:

server/view.h:

server/tiles.h:

server/transport.h:

shared/timing.h:
