build-tsan/server/raw_brick.o: server/raw_brick.c server/raw_brick.h \
  server/cf_decode.h shared/error.h server/dataset_internal.h \
  server/dataset.h server/vcache.h server/volume.h

server/raw_brick.h:

server/cf_decode.h:

shared/error.h:

server/dataset_internal.h:

server/dataset.h:

server/vcache.h:

server/volume.h:
