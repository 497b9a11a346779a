build-tsan/proto/tokenize.o: proto/tokenize.c proto/tokenize.h

proto/tokenize.h:
