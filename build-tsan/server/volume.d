build-tsan/server/volume.o: server/volume.c server/volume.h

server/volume.h:
