build-tsan/server/cmd_view.o: server/cmd_view.c proto/frame.h \
  server/args.h shared/error.h server/colormap.h server/render.h \
  server/volume.h server/commands.h server/net.h server/server.h \
  server/auth_throttle.h shared/log.h server/session.h server/dataset.h \
  server/vcache.h

proto/frame.h:

server/args.h:

shared/error.h:

server/colormap.h:

server/render.h:

server/volume.h:

server/commands.h:

server/net.h:

server/server.h:

server/auth_throttle.h:

shared/log.h:

server/session.h:

server/dataset.h:

server/vcache.h:
