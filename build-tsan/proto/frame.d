build-tsan/proto/frame.o: proto/frame.c proto/frame.h

proto/frame.h:
