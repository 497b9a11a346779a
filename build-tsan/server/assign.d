build-tsan/server/assign.o: server/assign.c server/assign.h \
  server/splat.h server/classify.h server/render.h server/volume.h \
  shared/error.h server/footprint.h server/vec4.h

server/assign.h:

server/splat.h:

server/classify.h:

server/render.h:

server/volume.h:

shared/error.h:

server/footprint.h:

server/vec4.h:
