build-tsan/server/cmd_data.o: server/cmd_data.c server/args.h \
  shared/error.h server/commands.h server/net.h server/server.h \
  server/auth_throttle.h shared/log.h server/session.h server/dataset.h \
  server/vcache.h server/volume.h server/render.h server/jobs.h \
  server/paths.h shared/timing.h

server/args.h:

shared/error.h:

server/commands.h:

server/net.h:

server/server.h:

server/auth_throttle.h:

shared/log.h:

server/session.h:

server/dataset.h:

server/vcache.h:

server/volume.h:

server/render.h:

server/jobs.h:

server/paths.h:

shared/timing.h:
