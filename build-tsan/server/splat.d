build-tsan/server/splat.o: server/splat.c server/splat.h \
  server/classify.h server/render.h server/volume.h shared/error.h \
  server/footprint.h server/vec4.h shared/timing.h

server/splat.h:

server/classify.h:

server/render.h:

server/volume.h:

shared/error.h:

server/footprint.h:

server/vec4.h:

shared/timing.h:
