/* The parallel splatter (docs/design.md, "One frame", steps 4-5;
 * docs/parallel.md, "The parallel splatter"): P logical workers, P x R blocks assigned to
 * them (assign.h), tiles of the frame interleaved among them (tiles.h), all
 * worker-to-worker traffic through a transport (transport.h), on a
 * persistent pool of min(P, max_threads) threads (workers.h).
 *
 * The one frame driver: P = 1 runs through it too, on the calling thread.
 * Per frame: a short serial setup (the plan, block bounds, visibility
 * order, tiles, who receives which pieces), then every thread takes the
 * next block front to back and splats it (splat.h, splat_block: culled
 * against its own closed pixels; at P = 1 also against the blocks in front
 * of it, all on the one thread); after each block it cuts the sub-image
 * along tile lines, puts each piece into its owner's inbox, and composites
 * whatever prefix of its own tiles' pieces has arrived.  A barrier, the
 * rest of the compositing, and the frame window is complete.  Compositing
 * follows the visibility order, never the arrival order, and at P > 1 no
 * block sees another's opacity, so the image is a function of (P, R,
 * assignment) only: it repeats bit for bit, whatever the thread count or
 * timing. */
#ifndef SPLATD_PARALLEL_H
#define SPLATD_PARALLEL_H

#include <pthread.h>
#include <stdatomic.h>

#include "server/render/params.h"
#include "server/render/splat.h"
#include "server/render/stats.h"
#include "server/parallel/workers.h"

typedef struct par_state par_state;

par_state *par_new(int max_threads);
void par_free(par_state *ps);

/* The composited frame: premultiplied RGBA, w x h pixels at (x0, y0) of
 * the splat image; complete when par_run returns, valid until the next
 * frame.  threads: the threads the frame runs on (the stages' nthreads). */
typedef struct par_window {
    const float *px;
    int x0, y0, w, h;
    int threads;
} par_window;

/* Work the renderer runs on the frame's threads besides splatting, so that
 * nothing of a frame is serial but a short set-up (docs/design.md, "One frame",
 * step 4): `before` fills the per-frame tables the blocks read (the splat
 * frame's footprint stamps, colour, opacity and shading tables) and
 * `after` turns the complete window into the output image.  Each is called
 * as fn(arg, thread, nthreads) on every thread; NULL: nothing.  `before`
 * must return on each thread only when everything it fills is complete
 * (no barrier follows it: the threads start splatting as they return, so
 * one that woke late holds up no other).  `after` starts once all threads
 * are past a barrier, and is skipped when the frame was cancelled or
 * failed. */
typedef struct par_stages {
    worker_task before, after;
    void *arg;
} par_stages;

/* A frame in two calls.  par_begin: the serial set-up for frame f (the
 * list f->list over an n-voxel grid) with dp->workers x dp->blocks_per_worker
 * blocks assigned by dp->assign: the plan, the blocks' screen boxes (from
 * f->fp's size, which must be set; its weights and f's tables need not be
 * filled yet), their visibility order, the tiles, the window (win, its
 * pixels not yet written).  par_run: the stages and the splatting on the
 * pool; fills the Table 1 fields of st (setup_ms: both calls' own set-up
 * plus `before`; splat, compositing, communication, per-worker counts;
 * final_composite_ms includes `after`).  Both return 0, 500, and par_run
 * RENDER_CANCELLED when *cancel (NULL: never) was set.  f and cancel must
 * stay valid until par_run returns. */
int par_begin(par_state *ps, const splat_frame *f, const int n[3], const decomp_params *dp,
              const atomic_bool *cancel, par_window *win, sp_err *err);
int par_run(par_state *ps, const par_stages *stages, render_stats *st, sp_err *err);

/* The next frames run across the MPI processes (mpi_frame.h) or not: on
 * every process, with the same inputs, between par_begin's callers' order
 * and mpi_frame_end.  Process r runs the workers w with w % N == r; only
 * rank 0 runs `after`.  Table 1 in st then counts every rank's workers
 * (splats, culled, imbalances, communication bytes summed over the
 * processes); the times are this process's threads'. */
void par_set_mpi(par_state *ps, int on);

/* SCREEN's memory of the last frame's bands (assign.h, screen_memory),
 * the render context's, shared by its frames under *lock: ps's next
 * SCREEN frames cut with its factors and learn into it.  NULL: none. */
struct screen_memory;
void par_set_screen_memory(par_state *ps, struct screen_memory *m, pthread_mutex_t *lock);

/* Called when a frame starts, before its serial set-up: the pool threads
 * start spinning for it (worker_pool_prewake). */
void par_prewake(par_state *ps);

#endif
