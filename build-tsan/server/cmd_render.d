build-tsan/server/cmd_render.o: server/cmd_render.c proto/frame.h \
  server/args.h shared/error.h server/commands.h server/net.h \
  server/server.h server/auth_throttle.h shared/log.h server/session.h \
  server/dataset.h server/vcache.h server/volume.h server/render.h \
  server/jobs.h server/paths.h shared/image.h shared/timing.h

proto/frame.h:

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

shared/image.h:

shared/timing.h:
