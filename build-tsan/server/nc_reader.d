build-tsan/server/nc_reader.o: server/nc_reader.c server/nc_reader.h \
  server/dataset.h server/vcache.h server/volume.h shared/error.h \
  server/dataset_internal.h shared/timing.h

server/nc_reader.h:

server/dataset.h:

server/vcache.h:

server/volume.h:

shared/error.h:

server/dataset_internal.h:

shared/timing.h:
