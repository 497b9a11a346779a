/* What the renderer's work on a frame's threads needs from whoever runs
 * those threads (the frame driver and its pool, server/parallel/render_frame.c
 * and workers.h; docs/render.md, "The renderer"): the type of a task
 * called once on each thread, and a barrier the threads meet at.  The
 * renderer defines them and the driver supplies them, so the render wing
 * includes nothing of the parallel wing. */
#ifndef SPLATD_FRAME_THREADS_H
#define SPLATD_FRAME_THREADS_H

/* Called once on each of nthreads threads, thread = 0..nthreads-1 (the
 * same type as the pool's worker_task, workers.h). */
typedef void (*render_task)(void *arg, int thread, int nthreads);

/* wait(barrier, n) returns when all n threads have called it (for this
 * round); the barrier is reusable. */
typedef struct render_barrier {
    void (*wait)(void *barrier, int nthreads);
    void *barrier;
} render_barrier;

static inline void render_barrier_wait(const render_barrier *b, int nthreads)
{
    b->wait(b->barrier, nthreads);
}

#endif
