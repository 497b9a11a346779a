build-tsan/server/cmd_session.o: server/cmd_session.c server/commands.h \
  server/net.h server/server.h server/auth_throttle.h shared/log.h \
  server/session.h server/dataset.h server/vcache.h server/volume.h \
  shared/error.h server/render.h shared/timing.h

server/commands.h:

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

shared/timing.h:
