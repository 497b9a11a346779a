build-tsan/server/session.o: server/session.c server/session.h \
  server/dataset.h server/vcache.h server/volume.h shared/error.h \
  server/render.h proto/frame.h server/colormap.h server/server.h \
  server/auth_throttle.h shared/log.h

server/session.h:

server/dataset.h:

server/vcache.h:

server/volume.h:

shared/error.h:

server/render.h:

proto/frame.h:

server/colormap.h:

server/server.h:

server/auth_throttle.h:

shared/log.h:
