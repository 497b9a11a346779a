build-tsan/server/view.o: server/view.c server/view.h server/render.h \
  server/volume.h shared/error.h

server/view.h:

server/render.h:

server/volume.h:

shared/error.h:
