build-tsan/server/time_axis.o: server/time_axis.c server/time_axis.h \
  shared/error.h server/cf_decode.h

server/time_axis.h:

shared/error.h:

server/cf_decode.h:
