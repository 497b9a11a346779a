build-tsan/server/render.o: server/render.c server/render.h \
  server/volume.h shared/error.h server/classify.h server/colormap.h \
  server/fair_gate.h server/footprint.h server/lod.h server/parallel.h \
  server/splat.h server/vec4.h server/workers.h server/resample.h \
  server/shade.h server/view.h server/slice_ref.h server/vcache.h \
  shared/timing.h

server/render.h:

server/volume.h:

shared/error.h:

server/classify.h:

server/colormap.h:

server/fair_gate.h:

server/footprint.h:

server/lod.h:

server/parallel.h:

server/splat.h:

server/vec4.h:

server/workers.h:

server/resample.h:

server/shade.h:

server/view.h:

server/slice_ref.h:

server/vcache.h:

shared/timing.h:
