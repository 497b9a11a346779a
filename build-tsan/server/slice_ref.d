build-tsan/server/slice_ref.o: server/slice_ref.c server/slice_ref.h \
  server/view.h server/render.h server/volume.h shared/error.h \
  server/classify.h

server/slice_ref.h:

server/view.h:

server/render.h:

server/volume.h:

shared/error.h:

server/classify.h:
