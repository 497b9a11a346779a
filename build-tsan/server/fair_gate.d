build-tsan/server/fair_gate.o: server/fair_gate.c server/fair_gate.h \
  shared/timing.h

server/fair_gate.h:

shared/timing.h:
