build-tsan/server/args.o: server/args.c server/args.h shared/error.h \
  proto/tokenize.h

server/args.h:

shared/error.h:

proto/tokenize.h:
