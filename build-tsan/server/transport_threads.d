build-tsan/server/transport_threads.o: server/transport_threads.c \
  server/transport.h shared/error.h server/workers.h shared/timing.h

server/transport.h:

shared/error.h:

server/workers.h:

shared/timing.h:
