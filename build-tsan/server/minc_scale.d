build-tsan/server/minc_scale.o: server/minc_scale.c server/minc_scale.h \
  server/cf_decode.h shared/error.h server/dataset.h server/vcache.h \
  server/volume.h

server/minc_scale.h:

server/cf_decode.h:

shared/error.h:

server/dataset.h:

server/vcache.h:

server/volume.h:
