build-tsan/server/resample.o: server/resample.c server/resample.h \
  server/workers.h shared/error.h server/vec4.h

server/resample.h:

server/workers.h:

shared/error.h:

server/vec4.h:
