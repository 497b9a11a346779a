build-tsan/server/nc_classic_size.o: server/nc_classic_size.c \
  server/nc_classic_size.h server/cf_decode.h shared/error.h

server/nc_classic_size.h:

server/cf_decode.h:

shared/error.h:
