build-tsan/server/lod.o: server/lod.c server/lod.h server/volume.h

server/lod.h:

server/volume.h:
