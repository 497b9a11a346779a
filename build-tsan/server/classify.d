build-tsan/server/classify.o: server/classify.c server/classify.h \
  server/render.h server/volume.h shared/error.h

server/classify.h:

server/render.h:

server/volume.h:

shared/error.h:
