/* Reading ahead in time (TRex's pipelined reader; docs/daemon.md "Time
 * series"): while a session shows step t, a background job reads and
 * decodes steps t+1 .. t+k (or t-1 .. t-k when stepping backwards) into
 * the volume cache, in the file's reader process, so that the next TIME or
 * ANIMATE frame finds its step decoded and the rate of a series is that of
 * the slower of reading and rendering, not of their sum.
 *
 * k (the depth) is what the memory budget leaves room for: at most
 * PREFETCH_MAX_DEPTH steps, and no more than half the budget that nothing
 * holds now (merely cached volumes are evictable and do not count), so that a prefetch never pushes out what sessions hold (it cannot:
 * held volumes are never evicted) nor makes OPEN of another file fail.
 *
 * A prefetch job never waits for its session: it reads up to k steps ahead
 * of where the session was when it started, then ends; the session starts
 * another one when it moves on (so a job thread is never held by a
 * prefetch).  A step that another loader is decoding is not read twice
 * (vcache_get_or_claim).  The job holds a reference to the dataset
 * (dataset_ref), so the session may close it meanwhile. */
#ifndef SPLATD_PREFETCH_H
#define SPLATD_PREFETCH_H

#include <stdbool.h>
#include <stddef.h>

#include "server/data/dataset.h"

#define PREFETCH_MAX_DEPTH 8

struct server;
typedef struct prefetch prefetch;

/* Figures for STATS (the session's prefetch, over its lifetime). */
typedef struct prefetch_stats {
    size_t steps_read;       /* steps the prefetch decoded itself */
    double read_ms;          /* their read + decode time, summed */
    double last_read_ms;     /* of the last one */
    int depth;               /* k of the last prefetch started */
    bool running;
} prefetch_stats;

/* A session's prefetch state (NULL until the first start). */
prefetch *prefetch_new(void);
/* Cancels the running job, if any (it stops after the step it reads) and
 * frees the state once that job has ended. */
void prefetch_free(prefetch *pf);

/* The session now shows step t of var (selection sel) and moves in
 * direction dir (+1 or -1): makes sure steps t+dir .. t+dir*k are read,
 * starting a job unless one is running (a running one is asked to stop
 * when it reads for another variable or selection).  Steps outside 0..nt-1
 * are not read. */
void prefetch_follow(prefetch *pf, struct server *srv, dataset *ds, int var,
                     const ds_selection *sel, size_t t, int dir);

prefetch_stats prefetch_get_stats(prefetch *pf);

#endif
