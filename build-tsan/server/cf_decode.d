build-tsan/server/cf_decode.o: server/cf_decode.c server/cf_decode.h \
  shared/error.h

server/cf_decode.h:

shared/error.h:
