/* Fair turns for concurrent frames (docs/daemon.md, "Fair, preemptible frames").
 *
 * Every frame runs on its own job thread, so one client's large frame
 * cannot hold a thread that another client's small frame needs.  The gate
 * lets frames compute on at most `cap` threads at once (cap = --threads; a
 * frame weighs the threads it runs on, min(WORKERS, cap), so two-thread
 * frames on two cores go one at a time, as they did when frames were
 * serialised, and do not spin against each other) and hands the turns out
 * in arrival order: a frame takes a turn before it
 * starts and, at a unit boundary of its work (a sheet or block of the
 * splatter, a run of SLICE pixels) once it has held the turn for a quantum,
 * gives it up to whoever waits first and queues again behind the others.
 * A small frame therefore waits about a quantum (plus a unit) for each
 * frame ahead of it, whatever their size: the units are the grain of the
 * interleaving, as the T3D splatter's blocks were the grain of its load
 * balance.  A waiting frame whose client left (cancel) leaves the queue
 * when fair_gate_wake_all is called (render_wake_waiters, on every
 * cancellation). */
#ifndef SPLATD_FAIR_GATE_H
#define SPLATD_FAIR_GATE_H

#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdint.h>

/* A frame holds a turn at least this long before it gives it up at a unit
 * boundary (an OS scheduler's time slice): frames that take turns do not
 * spend their time switching, and a frame shorter than this is never
 * interrupted. */
#define FAIR_GATE_QUANTUM_MS 2.0

typedef struct fair_gate_waiter {
    struct fair_gate_waiter *next;
    pthread_cond_t wake;
    bool admitted;            /* a turn was handed to it */
    int weight;
} fair_gate_waiter;

typedef struct fair_gate {
    pthread_mutex_t lock;
    int cap;                  /* threads computing at once */
    int running;              /* of which taken (the weights of the turns held) */
    int waiting;
    fair_gate_waiter *head, *tail; /* arrival order */
} fair_gate;

int fair_gate_init(fair_gate *g, int cap);
void fair_gate_destroy(fair_gate *g);

/* Waits for a turn (FIFO).  Returns false without a turn when *cancel is
 * set meanwhile (checked at least every GATE_POLL_MS); cancel may be NULL.
 * *waited_ms (may be NULL) grows by the time spent waiting; *turn_start_ms
 * (may be NULL) is set to when the turn began. */
bool fair_gate_enter(fair_gate *g, int weight, const atomic_bool *cancel, double *waited_ms,
                     double *turn_start_ms);
void fair_gate_leave(fair_gate *g, int weight);

/* At a unit boundary: if the turn began FAIR_GATE_QUANTUM_MS ago or more
 * (*turn_start_ms; NULL: always) and another frame waits, hands the turn to
 * it and queues again.  Returns false (and holds no turn) when cancelled. */
bool fair_gate_yield(fair_gate *g, int weight, const atomic_bool *cancel, double *waited_ms,
                     double *turn_start_ms);

/* Wakes every waiter to look at its cancel flag (a client left). */
void fair_gate_wake_all(fair_gate *g);

/* Frames waiting for a turn now. */
int fair_gate_waiting(fair_gate *g);

#endif
