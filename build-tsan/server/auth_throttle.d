build-tsan/server/auth_throttle.o: server/auth_throttle.c \
  server/auth_throttle.h

server/auth_throttle.h:
