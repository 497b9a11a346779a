build-tsan/server/nc_attr_text.o: server/nc_attr_text.c \
  server/nc_attr_text.h server/dataset.h server/vcache.h server/volume.h \
  shared/error.h server/cf_decode.h

server/nc_attr_text.h:

server/dataset.h:

server/vcache.h:

server/volume.h:

shared/error.h:

server/cf_decode.h:
