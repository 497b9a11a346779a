build-tsan/server/net.o: server/net.c server/net.h server/server.h \
  server/auth_throttle.h shared/log.h server/session.h server/dataset.h \
  server/vcache.h server/volume.h shared/error.h server/render.h \
  proto/tokenize.h server/commands.h server/jobs.h shared/timing.h

server/net.h:

server/server.h:

server/auth_throttle.h:

shared/log.h:

server/session.h:

server/dataset.h:

server/vcache.h:

server/volume.h:

shared/error.h:

server/render.h:

proto/tokenize.h:

server/commands.h:

server/jobs.h:

shared/timing.h:
