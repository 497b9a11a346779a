/* The renderer's pieces a frame is put together from, for the frame
 * driver (server/parallel/render_frame.c; docs/render.md, "The renderer"): the
 * long-lived renderer (classification cache, frame workspaces, the bound
 * on their memory), a frame's workspace (a slot), and the steps of a SLICE
 * and of a SPLAT frame between which the driver takes its fair turn, runs
 * the splatting on its threads and composites.  Nothing here starts a
 * thread or waits for a turn: the driver does (server/parallel/). */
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

typedef struct renderer renderer;
/* One frame's workspace: the per-frame tables and buffers, what the frame
 * holds (its pinned classification, its coarse copy) and the driver's
 * state for it.  Slots are made on demand and kept (renderer_slot_take). */
typedef struct render_slot render_slot;
struct vcache;

/* The driver's part of every workspace (the parallel driver's state and
 * its threads), made with the slot and freed with it: the renderer only
 * holds it (render_slot_driver). */
typedef struct render_driver {
    void *(*workspace_new)(int max_threads); /* NULL: out of memory */
    void (*workspace_free)(void *state);
} render_driver;

/* max_threads: --threads (the workspaces' count follows it).  Without
 * renderer_set_budget a renderer uses a private unbounded budget. */
renderer *renderer_new(int max_threads, const render_driver *driver);
void renderer_free(renderer *r);
void renderer_set_budget(renderer *r, struct vcache *budget, double max_work);
void renderer_set_frame_mb(renderer *r, size_t mb);
void renderer_set_culling(renderer *r, bool on);
void renderer_forget_volume(renderer *r, uint64_t vol_id);
int renderer_workspaces(renderer *r);
/* Frames waiting for a workspace or its memory look at their cancel flags. */
void renderer_wake_waiters(renderer *r);
int renderer_probe(renderer *r, const volume *v, const render_params *p, int px, int py,
                   probe_result *out, sp_err *err);

/* ---- a frame's steps, in order ---- */

/* 0, or 400/409/413 naming what is wrong with v or p. */
int render_check_params(const volume *v, const render_params *p, sp_err *err);
/* The per-frame work limit (render_frame_work). */
double renderer_max_work(const renderer *r);
/* Waits until `bytes` of frame workspace (render_frame_bytes) fit beside
 * the frames in flight (any frame that fits goes).  0, RENDER_CANCELLED,
 * or 413 if it never could.  *waited_ms grows by the wait. */
int renderer_mem_reserve(renderer *r, size_t bytes, const atomic_bool *cancel, double *waited_ms,
                         sp_err *err);
void renderer_mem_release(renderer *r, size_t bytes);
/* A workspace, in arrival order; NULL when cancelled or out of memory.
 * frame_bytes: the frame's estimate (a slot of a large frame is not kept). */
render_slot *renderer_slot_take(renderer *r, const atomic_bool *cancel, size_t frame_bytes,
                                double *waited_ms);
/* Lets go of what the frame held (its classification, its coarse copy). */
void render_slot_release(renderer *r, render_slot *rs);
void renderer_slot_give_back(renderer *r, render_slot *rs);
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
int render_slice_classify(renderer *r, render_slot *rs, const volume *v, const render_params *p,
                          const view_xform *vx, sp_err *err);
int render_slice_run(render_slot *rs, const volume *v, const render_params *p,
                     const view_xform *vx, int (*unit_fn)(void *), void *unit_arg,
                     uint8_t *out, render_stats *st, double t_cls, sp_err *err);

/* SPLAT, before the turn: QUALITY's level of detail (*level) and the
 * volume splatted (*lv: v or its coarse copy, held by the slot).  A coarse
 * copy of a sub-volume (volume.h) takes the whole coarse copy's range
 * from sub_range (false: unknown, 500). */
typedef bool (*render_lod_range)(int level, float *min, float *max);
int render_splat_level(renderer *r, render_slot *rs, const volume *v, const render_params *p,
                       render_lod_range sub_range, int *level, const volume **lv, sp_err *err);
/* Then the classification of *lv and its voxel list for the sheet axis
 * (st: classify_ms grows, sheet_axis). */
int render_splat_classify(renderer *r, render_slot *rs, const render_params *p,
                          const view_xform *vx, render_stats *st, sp_err *err);
/* After the turn: the splat frame (splat.h) the blocks are splatted with,
 * valid until the slot is given back, unit(unit_arg) at every unit; n:
 * the classified grid. */
int render_splat_frame(renderer *r, render_slot *rs, const render_params *p,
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
