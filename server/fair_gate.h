/* Fair turns for concurrent frames (docs/design.md, "Fairness").
 *
 * Every frame runs on its own job thread, so one client's large frame
 * cannot hold a thread that another client's small frame needs.  The gate
 * lets at most `cap` frames compute at once (cap = the render threads) and
 * hands the turns out in arrival order: a frame takes a turn before it
 * starts and, at every unit boundary of its work (a sheet or block of the
 * splatter, a run of SLICE pixels), gives its turn up and queues again
 * behind whoever is waiting.  A small frame therefore waits at most about
 * one unit of each frame ahead of it, whatever their size: the units are
 * the grain of the interleaving, as the T3D splatter's blocks were the
 * grain of its load balance.  A waiting frame whose client left
 * (cancel) stops waiting at once. */
#ifndef SPLATD_FAIR_GATE_H
#define SPLATD_FAIR_GATE_H

#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdint.h>

#define FAIR_GATE_MAX_ABANDONED 256

typedef struct fair_gate {
    pthread_mutex_t lock;
    pthread_cond_t turn;
    int cap;                  /* frames computing at once */
    int running;
    int waiting;
    uint64_t next_ticket;     /* the ticket the next arrival gets */
    uint64_t admit;           /* the lowest ticket not yet admitted */
    /* tickets of waiters that left (cancelled): admission skips them */
    uint64_t abandoned[FAIR_GATE_MAX_ABANDONED];
    int nabandoned;
} fair_gate;

int fair_gate_init(fair_gate *g, int cap);
void fair_gate_destroy(fair_gate *g);

/* Waits for a turn (FIFO).  Returns false without a turn when *cancel is
 * set meanwhile (checked at least every few ms); cancel may be NULL.
 * *waited_ms (may be NULL) is increased by the time spent waiting. */
bool fair_gate_enter(fair_gate *g, const atomic_bool *cancel, double *waited_ms);
void fair_gate_leave(fair_gate *g);

/* At a unit boundary: if another frame waits, gives the turn up and queues
 * again behind it.  Returns false (and holds no turn) when cancelled while
 * waiting. */
bool fair_gate_yield(fair_gate *g, const atomic_bool *cancel, double *waited_ms);

/* Frames waiting for a turn now. */
int fair_gate_waiting(fair_gate *g);

#endif
