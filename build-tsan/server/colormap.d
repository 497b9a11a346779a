build-tsan/server/colormap.o: server/colormap.c server/colormap.h \
  server/render.h server/volume.h shared/error.h

server/colormap.h:

server/render.h:

server/volume.h:

shared/error.h:
