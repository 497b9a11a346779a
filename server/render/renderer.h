/* The renderer's pieces a frame is put together from, for the frame entry
 * (server/parallel/render_frame.c; docs/render.md, "The renderer"): the
 * render context's making (classification cache, frame workspaces, the
 * bound on their memory, and the driver's state beside them), a frame's
 * workspace (a slot), and the steps of a SLICE and of a SPLAT frame
 * between which the driver takes its fair turn and runs the splatting on
 * its threads.  Nothing here starts a thread or waits for a turn: the
 * driver does (server/parallel/). */
#ifndef SPLATD_RENDERER_H
#define SPLATD_RENDERER_H

#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "server/data/volume.h"
#include "server/render/frame_threads.h"
#include "server/render/render.h"
#include "server/render/splat.h"
#include "server/render/stats.h"
#include "server/render/view.h"
#include "shared/error.h"

/* One frame's workspace: the per-frame tables and buffers, what the frame
 * holds (its pinned classification, its coarse copy) and the driver's
 * state for it.  Slots are made on demand and kept (render_slot_take). */
typedef struct render_slot render_slot;

/* The frame driver's state, which the renderer holds without looking into
 * it: one per context (context_new(max_threads); the fair gate) and one
 * per workspace, made with the slot and freed with it (workspace_new; the
 * parallel driver and its threads).  The news return NULL when out of
 * memory. */
typedef struct render_driver {
    void *(*context_new)(int max_threads);
    void (*context_free)(void *state);
    void *(*workspace_new)(int max_threads);
    void (*workspace_free)(void *state);
} render_driver;

/* What render_context_new (server/parallel/render_frame.h) makes: a
 * context whose workspaces carry the driver's state.  max_threads:
 * --threads (the workspaces' count follows it). */
render_context *render_context_make(int max_threads, const render_driver *driver);
/* The driver's per-context state (render_driver.context_new). */
void *render_context_driver(render_context *ctx);
/* Frames waiting for a workspace or its memory look at their cancel flags
 * (render_wake_waiters wakes these and the turns' waiters). */
void render_wake_workspace_waiters(render_context *ctx);

/* ---- a frame's steps, in order ---- */

/* 0, or 400/409/413 naming what is wrong with v or p.  header_ok: v may
 * be a header without its voxels (volume_has_voxels; rank 0's SPLAT
 * frames under --mpi, which render the ranks' slabs of it). */
int render_check_params(const volume *v, const render_params *p, bool header_ok, sp_err *err);
/* The per-frame work limit (render_frame_work). */
double render_max_work(const render_context *ctx);
/* Waits until `bytes` of frame workspace (render_frame_bytes) fit beside
 * the frames in flight (any frame that fits goes).  0, RENDER_CANCELLED,
 * or 413 if it never could.  *waited_ms grows by the wait. */
int render_mem_reserve(render_context *ctx, size_t bytes, const atomic_bool *cancel,
                       double *waited_ms, sp_err *err);
void render_mem_release(render_context *ctx, size_t bytes);
/* A workspace, in arrival order; NULL when cancelled or out of memory.
 * frame_bytes: the frame's estimate (a slot of a large frame is not kept). */
render_slot *render_slot_take(render_context *ctx, const atomic_bool *cancel, size_t frame_bytes,
                              double *waited_ms);
/* Lets go of what the frame held (its classification, its coarse copy). */
void render_slot_release(render_context *ctx, render_slot *rs);
void render_slot_give_back(render_context *ctx, render_slot *rs);
/* The driver's state of this workspace (render_driver). */
void *render_slot_driver(render_slot *rs);

/* The work after the final image on the frame's threads (render_post);
 * NULL: none.  post_ran: render_stage_final_image ran it. */
void render_slot_set_post(render_slot *rs, render_post *post);
bool render_slot_post_ran(const render_slot *rs);

/* SLICE: the classification and its cell map (before the turn), then the
 * rays, unit_fn(unit_arg) called every SLICE unit (non-zero: stop, cancelled),
 * and the final image.  t_cls: when the classification was done (st's
 * set-up time counts from it). */
int render_slice_classify(render_context *ctx, render_slot *rs, const volume *v,
                          const render_params *p, const view_xform *vx, sp_err *err);
int render_slice_run(render_slot *rs, const volume *v, const render_params *p,
                     const view_xform *vx, int (*unit_fn)(void *), void *unit_arg,
                     uint8_t *out, render_stats *st, double t_cls, sp_err *err);

/* SPLAT, before the turn: QUALITY's level of detail (*level) and the
 * volume splatted (*lv: v or its coarse copy, held by the slot).  A coarse
 * copy of a sub-volume (volume.h) takes the whole coarse copy's range
 * from sub_range (false: unknown, 500). */
typedef bool (*render_lod_range)(int level, float *min, float *max);
int render_splat_level(render_context *ctx, render_slot *rs, const volume *v,
                       const render_params *p, render_lod_range sub_range, int *level,
                       const volume **lv, sp_err *err);
/* The clip plane on the grid of a level of detail (coarse voxel G at
 * fine k G + (k - 1) / 2): what a SPLAT frame at that level tests. */
void render_clip_at_level(const clip_params *clip, int level, clip_params *out);
/* Then the classification of *lv and its voxel list for the sheet axis
 * (st: classify_ms grows, sheet_axis). */
int render_splat_classify(render_context *ctx, render_slot *rs, const render_params *p,
                          const view_xform *vx, render_stats *st, sp_err *err);
/* Or, for counting what a volume holds (an MPI rank's part of the plan's
 * counts: docs/parallel.md, "Plans from the ranks' counts"): the
 * classification of *lv and a voxel list of it, along the slabs' axis of
 * a sub-volume, else along `axis`; its slice i is the whole's
 * whole_slice[i] (NULL: i).  Held by the slot until render_slot_release. */
int render_splat_list(render_context *ctx, render_slot *rs, const render_params *p,
                      const view_xform *vx, int axis, const splat_list **list,
                      const int **whole_slice, sp_err *err);
/* After the turn: the splat frame (splat.h) the blocks are splatted with,
 * valid until the slot is given back, unit(unit_arg) at every unit; n:
 * the classified grid. */
int render_splat_frame(render_context *ctx, render_slot *rs, const render_params *p,
                       const view_xform *vx, int (*unit)(void *), void *unit_arg,
                       const splat_frame **f, const int **n, sp_err *err);
/* The composited window (premultiplied RGBA, w x h at (x0, y0) of the
 * splat image) is resampled into out on `threads` threads by the stages:
 * render_stage_tables before the splatting (the per-frame tables and
 * footprint stamps; it returns on each thread once all are filled) and
 * render_stage_final_image after it (the final image, then the post work),
 * both called on every one of the threads. */
int render_splat_stages(render_slot *rs, const float *win, int x0, int y0, int w, int h,
                        int threads, const render_params *p, uint8_t *out, sp_err *err);
void render_stage_tables(render_slot *rs, int thread, int nthreads);
void render_stage_final_image(render_slot *rs, int thread, int nthreads,
                              const render_barrier *sync);
/* After the stages ran. */
void render_splat_finish(render_slot *rs);

#endif
