/* The frame entry (docs/design.md, "One frame", step 4; docs/parallel.md,
 * "The frame entry"): the render context's making and render_frame,
 * which puts a frame together from the renderer's pieces
 * (server/render/renderer.h) and the parallel wing's: a fair turn
 * (fair_gate.h), SLICE on the job thread or the splatting on the frame's
 * threads through the parallel driver (parallel.h), across the MPI
 * processes when there are several (mpi_frame.h), then the final image.
 * The daemon, the MPI ranks, the tests and the benchmarks render through
 * it. */
#ifndef SPLATD_RENDER_FRAME_H
#define SPLATD_RENDER_FRAME_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "server/data/volume.h"
#include "server/render/render.h"
#include "server/render/renderer.h"
#include "server/render/stats.h"
#include "shared/error.h"

/* A render context (render.h) whose frames take fair turns and splat on
 * the parallel driver's threads.  max_threads: the pool size cap
 * (--threads); also how many frames compute at once (fair_gate.h).
 * Frames from several threads run concurrently, each in a workspace of its
 * own, sharing the classification cache.  Freed by render_context_free. */
render_context *render_context_new(int max_threads);

/* Frames being rendered now, waiting for turns included (STATS). */
int render_frames_running(render_context *ctx);
/* A frame was cancelled: frames waiting for a turn, a workspace or its
 * memory look at their cancel flags now. */
void render_wake_waiters(render_context *ctx);

/* Renders v into out (width*height*4 bytes, rows top first: r g b a, with
 * the background already composited into r g b and a = accumulated
 * opacity).  Thread-safe: frames on different threads run at once and
 * take turns at unit boundaries (fair_gate.h).  Errors: 400 bad params,
 * 413 too large (image, work limit, memory budget), 500, RENDER_CANCELLED. */
int render_frame(render_context *ctx, const volume *v, const render_params *p,
                 uint8_t *out, render_stats *st, sp_err *err);

/* render_frame, then post (may be NULL; render.h) on the frame's threads. */
int render_frame_post(render_context *ctx, const volume *v, const render_params *p,
                      uint8_t *out, render_post *post, render_stats *st, sp_err *err);

/* An MPI rank's part of the counts a plan is made from (docs/parallel.md,
 * "Plans from the ranks' counts"): the voxels of v (the whole, or a
 * sub-volume) at QUALITY's level `level` of detail, classified under p's
 * transfer function, whose z (in the level's grid) lies in [own_lo,
 * own_hi), added to vp (with the clip at the level, clip_n . p >= clip_d
 * when clip_on).  sub_range: the whole coarse copy's range (renderer.h).
 * Errors: 500 (another level than p gives here), the classification's. */
struct voxel_parts;
int render_count_part(render_context *ctx, const volume *v, const render_params *p,
                      render_lod_range sub_range, int level, int own_lo, int own_hi, int clip_on,
                      const double clip_n[3], double clip_d, struct voxel_parts *vp, sp_err *err);

#endif
