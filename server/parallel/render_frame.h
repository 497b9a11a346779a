/* The frame entry (docs/design.md, "One frame", step 4; docs/parallel.md,
 * "The frame entry"): the long-lived render context and render_frame,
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
#include "server/render/stats.h"
#include "shared/error.h"

/* The renderer (its classification cache and frame workspaces), the fair
 * gate, and the parallel driver's state in every workspace. */
typedef struct render_context render_context;
struct vcache;

/* max_threads: the pool size cap (--threads); also how many frames compute
 * at once (fair_gate.h).  Frames from several threads run concurrently,
 * each in a workspace of its own, sharing the classification cache. */
render_context *render_context_new(int max_threads);
void render_context_free(render_context *ctx);
/* Counts the classification arrays and coarse copies in budget's memory
 * budget (vcache_charge), and sets the per-frame work limit (<= 0: keep).
 * Without it a context uses a private unbounded budget. */
void render_context_set_budget(render_context *ctx, struct vcache *budget, double max_work);

/* Bounds the workspaces (render_frame_bytes) of all frames in flight:
 * a frame waits until its own fits beside the others (--frame-mb). */
void render_context_set_frame_mb(render_context *ctx, size_t mb);

/* Occlusion culling and early ray termination of the splatter (splat.h,
 * splat_block), on by default.  Off, no pixel is ever closed and every
 * voxel is splatted: the reference the culled images are measured
 * against (tests, benchmarks; no protocol command sets it). */
void render_context_set_culling(render_context *ctx, bool on);

/* Drops the unused classification entries of volume vol_id, which its
 * holder has freed (an MPI rank's replaced slabs: mpi_data.h); the cache
 * would otherwise keep a few such entries until newer ones push them out. */
void render_context_forget_volume(render_context *ctx, uint64_t vol_id);
/* Frames being rendered now, waiting for turns included (STATS). */
int render_frames_running(render_context *ctx);
/* A frame was cancelled: frames waiting for a turn, a workspace or its
 * memory look at their cancel flags now. */
void render_wake_waiters(render_context *ctx);

/* Frame workspaces that exist now (in use or kept idle). */
int render_workspaces(render_context *ctx);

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

/* The data value where pixel (px, py)'s ray first passes 0.5 accumulated
 * opacity, with its grid coordinates.  404 if it never does; 400 if the
 * pixel is outside the image. */
int render_probe(render_context *ctx, const volume *v, const render_params *p, int px, int py,
                 probe_result *out, sp_err *err);

#endif
