build-tsan/server/dataset.o: server/dataset.c server/dataset.h \
  server/vcache.h server/volume.h shared/error.h server/cf_decode.h \
  server/dataset_internal.h server/minc_scale.h server/nc_attr_text.h \
  server/nc_classic_size.h server/nc_lock.h server/nc_reader.h \
  server/time_axis.h shared/log.h

server/dataset.h:

server/vcache.h:

server/volume.h:

shared/error.h:

server/cf_decode.h:

server/dataset_internal.h:

server/minc_scale.h:

server/nc_attr_text.h:

server/nc_classic_size.h:

server/nc_lock.h:

server/nc_reader.h:

server/time_axis.h:

shared/log.h:
