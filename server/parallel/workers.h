/* The render worker pool: persistent threads that run one task per frame
 * (docs/design.md, "One frame", step 4).  The pool lives in the render context;
 * threads are created on first need, up to the context's max_threads
 * (--threads), and then kept, so a frame never creates a thread.  The
 * calling thread is worker thread 0, so a frame on n threads wakes n - 1.
 *
 * Idle threads and barrier waiters spin for a few tens of microseconds
 * before they block on a condition variable: frames that follow each other
 * closely (dragging, benchmarks) pay no wake-up latency, and an idle server
 * burns no CPU. */
#ifndef SPLATD_WORKERS_H
#define SPLATD_WORKERS_H

#include <pthread.h>
#include <stdatomic.h>

#include "server/render/frame_threads.h"

typedef struct worker_pool worker_pool;

/* A frame's task: called once on each of the n threads, thread = 0..n-1. */
typedef void (*worker_task)(void *arg, int thread, int nthreads);

worker_pool *worker_pool_new(int max_threads);
void worker_pool_free(worker_pool *p);

/* Makes sure n threads can run (creating pool threads as needed) and
 * returns how many can: min(n, max_threads), less if the system refused a
 * thread (>= 1 always: the caller). */
int worker_pool_reserve(worker_pool *p, int n);

/* Wakes sleeping pool threads to spin (SPIN_MS) for the next
 * worker_pool_run: a frame calls it when it starts its serial set-up, so
 * that the threads' wake-up (measured ~0.09 ms, against
 * 0.013 ms from a spin) overlaps that set-up instead of the frame. */
void worker_pool_prewake(worker_pool *p);

/* Runs task(arg, i, n) on n threads at once (n from worker_pool_reserve),
 * i = 0 on the calling thread, and returns when every one has returned.
 * Not reentrant: one frame at a time per pool (the render context's lock
 * serialises frames). */
void worker_pool_run(worker_pool *p, int n, worker_task task, void *arg);

/* Rendering must not delay latency-critical threads (the event loop must
 * answer PING within 5 ms while frames render): render threads run at a
 * lower priority, nice +RENDER_THREAD_NICE.  On Linux nice is per thread
 * (and, with autogroups, weighs only against the daemon's own threads).
 * Pool threads call it when they start, worker_pool_run for the calling
 * thread the first time; the daemon's job threads should call it too.
 * Returns 0, or -1 where the system has no per-thread priority. */
#define RENDER_THREAD_NICE 5
int render_thread_lower_priority(void);

/* A reusable barrier for a varying number of threads: spin, then block. */
typedef struct pool_barrier {
    atomic_int arrived;
    atomic_uint generation;
    pthread_mutex_t lock;
    pthread_cond_t wake;
} pool_barrier;

int pool_barrier_init(pool_barrier *b);
void pool_barrier_destroy(pool_barrier *b);
/* Returns when all n threads have called it (for this generation). */
void pool_barrier_wait(pool_barrier *b, int n);
/* b as the barrier the renderer's work on a frame's threads meets at
 * (frame_threads.h). */
render_barrier pool_barrier_for_render(pool_barrier *b);

#endif
