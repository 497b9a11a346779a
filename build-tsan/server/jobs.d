build-tsan/server/jobs.o: server/jobs.c server/jobs.h server/workers.h \
  shared/log.h shared/timing.h

server/jobs.h:

server/workers.h:

shared/log.h:

shared/timing.h:
