build-tsan/server/shade.o: server/shade.c server/shade.h server/render.h \
  server/volume.h shared/error.h server/view.h

server/shade.h:

server/render.h:

server/volume.h:

shared/error.h:

server/view.h:
