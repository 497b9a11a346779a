/* The frame entry: a frame put together from the renderer's pieces
 * (server/render/renderer.h) and the parallel wing's, the fair turns
 * (fair_gate.c), the parallel driver (parallel.c) and the MPI frame order
 * (mpi_frame.c).  See docs/parallel.md, "The frame entry". */
#include "server/parallel/render_frame.h"

#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

#include "server/parallel/assign.h"
#include "server/parallel/fair_gate.h"
#include "server/parallel/mpi_frame.h"
#include "server/parallel/parallel.h"
#include "server/parallel/workers.h"
#include "server/render/clip_face.h"
#include "server/render/renderer.h"
#include "server/render/view.h"
#include "shared/timing.h"

/* ---- the driver's part of a context and of a workspace -------------------------- */

/* Made with each render context (render_driver). */
typedef struct frame_context {
    fair_gate gate;           /* turns among the frames in flight */
    atomic_int frames_running; /* frames inside render_frame (STATS) */
    /* SCREEN: the last bands' measured work, for the next frames' cuts,
     * whichever workspace they run in (parallel.h) */
    pthread_mutex_t screen_lock;
    screen_memory screen;
} frame_context;

static void *context_new(int max_threads)
{
    frame_context *fc = calloc(1, sizeof *fc);
    if (!fc)
        return NULL;
    if (pthread_mutex_init(&fc->screen_lock, NULL) != 0) {
        free(fc);
        return NULL;
    }
    if (fair_gate_init(&fc->gate, max_threads) != 0) {
        pthread_mutex_destroy(&fc->screen_lock);
        free(fc);
        return NULL;
    }
    return fc;
}

static void context_free(void *state)
{
    frame_context *fc = state;
    if (!fc)
        return;
    fair_gate_destroy(&fc->gate);
    screen_memory_free(&fc->screen);
    pthread_mutex_destroy(&fc->screen_lock);
    free(fc);
}

static frame_context *frame_context_of(render_context *ctx)
{
    return render_context_driver(ctx);
}

/* Made with each of the renderer's workspaces (render_driver): the
 * parallel driver and its pool, and the barrier the renderer's stages
 * meet at on the frame's threads. */
typedef struct frame_workspace {
    par_state *par;
    pool_barrier stage_sync;
    render_barrier sync;      /* stage_sync, as the renderer waits on it */
    render_slot *rs;          /* the frame's slot, for the stages */
} frame_workspace;

static void workspace_free(void *state)
{
    frame_workspace *ws = state;
    if (!ws)
        return;
    par_free(ws->par);
    pool_barrier_destroy(&ws->stage_sync);
    free(ws);
}

static void *workspace_new(int max_threads)
{
    frame_workspace *ws = calloc(1, sizeof *ws);
    if (!ws)
        return NULL;
    if (pool_barrier_init(&ws->stage_sync) != 0) {
        free(ws);
        return NULL;
    }
    ws->sync = pool_barrier_for_render(&ws->stage_sync);
    if (!(ws->par = par_new(max_threads))) {
        workspace_free(ws);
        return NULL;
    }
    return ws;
}

/* The renderer's stages (renderer.h) as the parallel driver's (parallel.h). */
static void stage_before(void *arg, int t, int T)
{
    frame_workspace *ws = arg;
    render_stage_tables(ws->rs, t, T);
}

static void stage_after(void *arg, int t, int T)
{
    frame_workspace *ws = arg;
    render_stage_final_image(ws->rs, t, T, &ws->sync);
}

/* ---- a frame's turns ------------------------------------------------------------ */

/* A frame's turns at the gate (fair_gate.h), given back by render_frame;
 * what else it holds (its classification, its coarse copy) is in its
 * workspace (render_slot_release). */
typedef struct frame_turn {
    render_context *ctx;
    frame_context *fc;        /* its gate */
    const atomic_bool *cancel;
    pthread_t owner;          /* the job thread: only it takes and gives turns */
    int have_turn;
    int weight;               /* threads it computes on (fair_gate.h) */
    double queue_ms;          /* time spent waiting for turns */
    double first_wait_ms;     /* of which for the first turn */
    double turn_start_ms;     /* when the turn held began (the quantum) */
    int mpi;                  /* runs across the MPI processes (mpi_frame.h) */
} frame_turn;

static int frame_cancelled(const frame_turn *ft)
{
    return ft->cancel && atomic_load_explicit(ft->cancel, memory_order_relaxed);
}

/* Takes the frame's first turn: after classification (which other frames
 * may share) and before the splatting or resampling. */
static int frame_take_turn(frame_turn *ft, sp_err *err)
{
    if (!fair_gate_enter(&ft->fc->gate, ft->weight, ft->cancel, &ft->queue_ms,
                         &ft->turn_start_ms))
        return sp_fail(err, RENDER_CANCELLED, "render cancelled");
    ft->have_turn = 1;
    ft->first_wait_ms = ft->queue_ms;
    return 0;
}

/* A unit boundary (splat_frame.unit): stop if the client left; on the job
 * thread, let a waiting frame have a turn. */
static int frame_unit(void *arg)
{
    frame_turn *ft = arg;
    if (frame_cancelled(ft))
        return 1;
    /* A frame across MPI processes holds the MPI frame lock throughout:
     * the fair-turn quantum applies between the frames of one process
     * only, never midway through a frame the other ranks take part in. */
    if (ft->mpi || !ft->have_turn || !pthread_equal(pthread_self(), ft->owner))
        return 0;
    if (!fair_gate_yield(&ft->fc->gate, ft->weight, ft->cancel, &ft->queue_ms,
                         &ft->turn_start_ms)) {
        ft->have_turn = 0;
        return 1;
    }
    return 0;
}

static void frame_release(frame_turn *ft)
{
    if (ft->have_turn)
        fair_gate_leave(&ft->fc->gate, ft->weight);
    ft->have_turn = 0;
}

/* ---- SPLAT and SLICE ------------------------------------------------------------ */

/* Splats v, or its coarse copy at QUALITY's level of detail (renderer.h),
 * on the frame's threads, across the MPI processes when ft->mpi. */
static int frame_splat(render_slot *rs, frame_turn *ft, const volume *v, const render_params *p,
                       const view_xform *vx, uint8_t *out, render_stats *st, double t_start,
                       sp_err *err)
{
    render_context *r = ft->ctx;
    frame_workspace *ws = render_slot_driver(rs);
    int level, rc;
    const volume *lv;
    if ((rc = render_splat_level(r, rs, v, p, mpi_frame_lod_range, &level, &lv, err)))
        return rc;
    /* Rank 0 sends the coarse copy's range with the frame's plan (a rank
     * holding a slab cannot compute it). */
    if (ft->mpi && mpi_frame_rank() == 0)
        mpi_frame_note_lod(level, lv->min, lv->max);
    if ((rc = render_splat_classify(r, rs, p, vx, st, err)))
        return rc;
    if ((rc = frame_take_turn(ft, err)))
        return rc;
    /* The pool threads start spinning for this frame now that it computes
     * (not while it waited for its turn), overlapping their wake-up with
     * the set-up below. */
    if (p->decomp.workers > 1)
        par_prewake(ws->par);
    par_set_mpi(ws->par, ft->mpi);
    par_set_screen_memory(ws->par, &ft->fc->screen, &ft->fc->screen_lock);
    const splat_frame *f;
    const int *n;
    if ((rc = render_splat_frame(r, rs, p, vx, frame_unit, ft, &f, &n, err)))
        return rc;
    if (st)
        st->sheared = f->sheared;

    /* One frame driver for every P (server/parallel/parallel.c): the
     * blocks of the plan (assign.h), splatted front to back on the frame's
     * threads, P = 1 on this thread alone, and composited in visibility
     * order into the window, which the `after` stage resamples. */
    double t_par = now_ms();
    par_window pw;
    if ((rc = par_begin(ws->par, f, n, &p->decomp, p->cancel, &pw, err)) ||
        (rc = render_splat_stages(rs, pw.px, pw.x0, pw.y0, pw.w, pw.h, pw.threads, p, out,
                                  err)))
        return rc;
    ws->rs = rs;
    const par_stages stages = {stage_before, stage_after, ws};
    if ((rc = par_run(ws->par, &stages, st, err)))
        return rc;
    render_splat_finish(rs);
    if (st)
        st->setup_ms += t_par - t_start;
    return 0;
}

/* The SLICE reference, on the job thread. */
static int frame_slice(render_slot *rs, frame_turn *ft, const volume *v, const render_params *p,
                       const view_xform *vx, uint8_t *out, render_stats *st, double t_start,
                       sp_err *err)
{
    int rc = render_slice_classify(ft->ctx, rs, v, p, vx, err);
    if (rc)
        return rc;
    double t_cls = now_ms();
    if (st)
        st->classify_ms = t_cls - t_start;
    if ((rc = frame_take_turn(ft, err)))
        return rc;
    return render_slice_run(rs, v, p, vx, frame_unit, ft, out, st, t_cls, err);
}

/* ---- public calls -------------------------------------------------------------- */

render_context *render_context_new(int max_threads)
{
    static const render_driver driver = {context_new, context_free, workspace_new,
                                         workspace_free};
    return render_context_make(max_threads, &driver);
}

int render_frames_running(render_context *ctx)
{
    return atomic_load(&frame_context_of(ctx)->frames_running);
}

void render_wake_waiters(render_context *ctx)
{
    render_wake_workspace_waiters(ctx);
    fair_gate_wake_all(&frame_context_of(ctx)->gate);
}

int render_frame(render_context *ctx, const volume *v, const render_params *p, uint8_t *out,
                 render_stats *st, sp_err *err)
{
    return render_frame_post(ctx, v, p, out, NULL, st, err);
}

int render_frame_post(render_context *ctx, const volume *v, const render_params *p,
                      uint8_t *out, render_post *post, render_stats *st, sp_err *err)
{
    /* Rank 0 under --mpi may hold a volume's header only: its SPLAT
     * frames render the ranks' slabs (mpi_frame_prepare); the clip's cut
     * face, drawn on the finished frame from the whole, needs the voxels. */
    const bool header_ok = !render_needs_voxels(p) && mpi_frame_on() && mpi_frame_rank() == 0;
    int rc = render_check_params(v, p, header_ok, err);
    if (rc)
        return rc;
    if (!ctx || !out)
        return sp_fail(err, SP_INTERNAL, "render: no context or output");
    double work = render_frame_work(v, p);
    double max_work = render_max_work(ctx);
    if (work > max_work)
        return sp_fail(err, SP_TOO_LARGE,
                       "frame would cost %.3g pixel samples, over the limit of %.3g "
                       "(--max-frame-work); lower SIZE or QUALITY",
                       work, max_work);
    /* Frames in flight hold their workspaces at once, waiting for turns
     * included: their sum is bounded (--frame-mb). */
    size_t mem = render_frame_bytes(v, p);
    double mem_wait_ms = 0;
    if ((rc = render_mem_reserve(ctx, mem, p->cancel, &mem_wait_ms, err)))
        return rc;
    render_slot *rs = render_slot_take(ctx, p->cancel, mem, &mem_wait_ms);
    if (!rs) {
        render_mem_release(ctx, mem);
        if (p->cancel && atomic_load(p->cancel))
            return sp_fail(err, RENDER_CANCELLED, "render cancelled");
        return sp_fail(err, SP_TOO_LARGE, "out of memory for a frame");
    }
    frame_context *fc = frame_context_of(ctx);
    atomic_fetch_add(&fc->frames_running, 1);
    render_stats local;
    memset(&local, 0, sizeof local);
    local.sheet_axis = -1;
    frame_turn ft = {.ctx = ctx, .fc = fc, .cancel = p->cancel, .owner = pthread_self(),
                     .weight = p->method.renderer == RENDERER_SPLAT ? p->decomp.workers : 1};
    double t0 = now_ms();
    /* SPLAT frames run on every MPI process: rank 0 sends the order, the
     * others are here because they received it (mpi_frame_serve). */
    const volume *whole = v; /* the frame's volume, as the caller gave it */
    if (p->method.renderer == RENDERER_SPLAT && mpi_frame_on()) {
        ft.mpi = 1;
        if (mpi_frame_rank() == 0)
            rc = mpi_frame_order(v, p, err);
        /* a header only: rank 0 renders its slabs, as the other ranks do */
        if (!rc && mpi_frame_rank() == 0 && !volume_has_voxels(v))
            rc = mpi_frame_prepare(ctx, v, p, &v, err);
    }
    view_xform vx;
    int nfull[3];
    volume_full_dims(v, nfull); /* the camera is the whole volume's */
    view_setup(&vx, &p->view, nfull[0], nfull[1], nfull[2]);
    /* The clip face is drawn on the finished frame (clip_face.h), so then
     * the frame is encoded after it, not in the parallel stage. */
    render_slot_set_post(rs, p->clip.on && p->clip.ramp_on ? NULL : post);
    if (post)
        post->ms = 0;
    if (rc) {
        /* the order did not go out: nothing was rendered */
    } else if (p->method.renderer == RENDERER_SLICE) {
        rc = frame_slice(rs, &ft, v, p, &vx, out, &local, t0, err);
    } else {
        rc = frame_splat(rs, &ft, v, p, &vx, out, &local, t0, err);
        local.setup_ms -= local.classify_ms;
    }
    /* CLIP ... RAMP: the grey cut face (on the image rank 0 sends; another
     * rank's output is not used, and it may hold only a slab) */
    if (!rc && !(ft.mpi && mpi_frame_rank() != 0))
        clip_face_apply(&vx, whole, &p->clip, p->method.background, out);
    /* SLICE, or a clip face drawn on the finished frame: the post work
     * runs here, on the job thread, still holding
     * the frame's turn. */
    if (rc == 0 && post && !render_slot_post_ran(rs)) {
        double tp = now_ms();
        post->fn(post->arg, 0, 1);
        post->ms = now_ms() - tp;
    } else if (post && render_slot_post_ran(rs)) {
        /* par_run counted the `after` stage, the post work included */
        local.final_composite_ms -= post->ms;
        if (local.final_composite_ms < 0)
            local.final_composite_ms = 0;
    }
    render_slot_set_post(rs, NULL);
    if (ft.mpi)
        mpi_frame_end();
    frame_release(&ft);
    render_slot_release(ctx, rs);
    render_slot_give_back(ctx, rs);
    render_mem_release(ctx, mem);
    atomic_fetch_sub(&fc->frames_running, 1);
    /* The work only: turns waited for are queue time (the first turn is
     * taken at the end of the set-up, the others during the splatting). */
    local.queue_ms = ft.queue_ms + mem_wait_ms;
    local.total_ms = now_ms() - t0 - ft.queue_ms - (post ? post->ms : 0);
    local.setup_ms -= ft.first_wait_ms;
    local.splat_ms -= ft.queue_ms - ft.first_wait_ms;
    if (local.splat_ms < 0)
        local.splat_ms = 0;
    if (st)
        *st = local;
    return rc;
}

int render_count_part(render_context *ctx, const volume *v, const render_params *p,
                      render_lod_range sub_range, int level, int own_lo, int own_hi, int clip_on,
                      const double clip_n[3], double clip_d, voxel_parts *vp, sp_err *err)
{
    double waited = 0;
    render_slot *rs = render_slot_take(ctx, NULL, 0, &waited);
    if (!rs)
        return sp_fail(err, SP_INTERNAL, "out of memory for counting");
    view_xform vx;
    int nfull[3];
    volume_full_dims(v, nfull);
    view_setup(&vx, &p->view, nfull[0], nfull[1], nfull[2]);
    int lvl, rc;
    const volume *lv;
    const splat_list *list;
    const int *whole_slice;
    if (!(rc = render_splat_level(ctx, rs, v, p, sub_range, &lvl, &lv, err))) {
        if (lvl != level) {
            rc = sp_fail(err, SP_INTERNAL, "level of detail %d here, %d on rank 0", lvl, level);
        } else if (!p->tf.iso_on && v->sub) {
            /* An alpha band keeps a voxel by its value alone: counted from
             * the values, with no classification made (its codes, normals
             * and list would take a quarter of the rank's memory and most
             * of the time; a home slab's are for the counts only). */
            cls_range r;
            float alpha[CLS_LUT_SIZE];
            uint8_t keep[CLS_LUT_SIZE];
            cls_range_init(&r, lv->min, lv->max);
            cls_alpha_table(p->tf.alpha, p->tf.nalpha, &r, alpha);
            cls_keep_table(alpha, keep);
            voxel_parts_add_values(vp, lv, &r, keep, own_lo, own_hi, clip_on, clip_n, clip_d);
        } else if (!(rc = render_splat_list(ctx, rs, p, &vx, vp->axis, &list, &whole_slice,
                                            err))) {
            /* ISO (the gradients), or a whole volume a rank was sent (its
             * frames classify it anyway): from the classification's list,
             * of the frame's axis for a whole */
            voxel_parts_add_list(vp, list, whole_slice, 2, own_lo, own_hi, clip_on, clip_n,
                                 clip_d);
        }
    }
    render_slot_release(ctx, rs);
    render_slot_give_back(ctx, rs);
    return rc;
}
