#include "server/parallel/parallel.h"

#include <stdalign.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

#include "server/parallel/assign.h"
#include "server/parallel/mpi_frame.h"
#include "server/render/classify.h"
#include "server/render/shade.h"
#include "server/parallel/tiles.h"
#include "server/parallel/transport.h"
#include "server/parallel/workers.h"
#include "shared/growbuf.h"
#include "shared/timing.h"

/* Counts (and the plan made from them) for a few voxel lists: one per
 * sheet axis of the volume on screen, so that turning it costs nothing. */
#define PAR_COUNT_ENTRIES 3

/* A rank's Table 1 row under MPI: splat ms, final compositing ms,
 * communication ms, splats, communication bytes, and its data: bytes read
 * for the volume, bytes held, the slices and runs of its last read. */
#define RANK_FIGS 11

typedef struct count_entry {
    int used;
    uint64_t last_use;
    /* key: the list's identity and the clip plane.  A list rebuilt at the
     * same addresses with the same count almost surely holds the same
     * voxels; if not, only the balance suffers, never the image. */
    const splat_list *list;
    const void *vox, *chunk;
    size_t count;
    int n[3];
    int clip_on;
    double clip_n[3], clip_d;
    voxel_counts vc;
    int plan_ok, plan_mode, plan_workers, plan_blocks, plan_axis;
    block_plan plan;
} count_entry;

/* Per logical worker; written only by the thread that runs it. */
typedef struct worker_stats {
    alignas(64) double splat_ms, comp_early_ms, comp_late_ms;
    uint64_t splats, culled;
} worker_stats;

typedef struct thread_state {
    alignas(64) splat_scratch scratch;
    float *img;               /* the sub-image of the block it splats (lent to it) */
    size_t img_cap;
    float *part[2];           /* and its partial sheets (render_block) */
    size_t part_cap[2];
    int *span;                /* row spans of the block just splatted */
    size_t span_cap;
    float *occ;               /* P = 1: the blocks' opacity so far, over the frame's window */
    size_t occ_cap;           /* floats */
    double splat_ms;          /* its blocks' splatting time this frame */
    int stopped;              /* 1 cancelled, 2 failed */
    sp_err err;
    double before_ms, after_ms; /* its share of the stages */
    /* Its own copy of the frame's read-only tables (see replicate_tables) */
    splat_frame f;
    footprint fp;
    float *tables;            /* rgb, alpha, alpha_end, lit */
    size_t tables_cap;        /* floats */
    float *fp_w;
    size_t fp_w_cap;          /* floats */
    uint8_t *fp_span;
    size_t fp_span_cap;
} thread_state;

struct par_state {
    int max_threads;
    worker_pool *pool;
    transport *tp;            /* the frame's: tp_threads, or the MPI frames' (mpi_frame.h) */
    transport *tp_threads;
    /* Across MPI processes (par_set_mpi): this process runs the logical
     * workers w with transport_worker_rank(w, nproc, first) == proc, and
     * its threads share those. */
    int mpi, nproc, proc, first;
    int rank_rows;            /* the last MPI frame's Table 1 rows, RANK_FIGS a rank */
    double rank_row[RANK_FIGS * RENDER_MAX_RANKS];
    int local[RENDER_MAX_WORKERS]; /* the workers this process runs, in order */
    int nlocal;
    int (*local_rects)[4];    /* their tiles' rectangles, for the gather */
    int nlocal_rects;
    size_t cap_local_rects;
    int *lvis;                /* ranks k of vis of this process's workers' blocks, front first */
    size_t cap_lvis;
    int nwork;                /* blocks the threads take: nvis, or those of lvis */
    transport_frame_desc desc;
    count_entry counts[PAR_COUNT_ENTRIES];
    uint64_t clock;

    /* the frame being rendered */
    splat_frame f;
    const par_stages *stages;
    pool_barrier stage_sync;  /* before the `after` stage */
    int begun;                /* par_begin succeeded, par_run not yet called */
    double t_begin;           /* when par_begin started (Table 1 set-up) */
    par_window win;
    const atomic_bool *cancel;  /* the frame's cancel flag (render_params.cancel); NULL: never */
    const block_plan *plan;
    int nworkers, nthreads;
    render_block *blocks;
    size_t blocks_cap;        /* of blocks, and of order and vis */
    int *order;               /* all the plan's blocks, front first */
    int *vis;                 /* the ones with voxels on screen, front first (rank k) */
    int nvis;
    atomic_int next_rank;     /* the next block (rank k of vis) a thread takes */
    int occ_on;               /* P = 1 with blocks behind blocks: the occlusion map */
    double *band_hist;        /* SCREEN: work per image row (assign_screen_bands) */
    size_t band_hist_cap;
    int *band_cut;            /* and the bands' first rows */
    size_t band_cut_cap;
    double *band_w;           /* the memory's factor per row (screen_memory_weights) */
    size_t band_w_cap;
    int band_learn;           /* this frame's bands are learnt from (par_run) */
    int band_y0, band_y1;     /* the rows band_hist and band_w cover */
    screen_key band_key;
    screen_memory *band_mem;  /* the context's (par_set_screen_memory), under band_lock */
    pthread_mutex_t *band_lock;
    float *frame;
    size_t frame_cap;
    float *acc;               /* shared slices' partial sheets summed, per tile (frame's window) */
    size_t acc_cap;
    tile_grid tg;
    int *tile_n;              /* pieces each tile receives */
    int *tile_seq0;           /* its first seq number at its owner */
    int *tile_cursor;         /* pieces composited so far (owner's thread) */
    int *owner_tiles;         /* tiles grouped by owner */
    int (*owner_rects)[4];    /* their rectangles, same order */
    int owner_start[RENDER_MAX_WORKERS + 1];
    int *piece_start;         /* by rank k: pieces [piece_start[k], piece_start[k+1]) */
    int *piece_tile, *piece_seq;
    int *piece_img;           /* which image of its block: 0 body, 1 + i part[i] */
    int *seq_sheet;           /* by seq_base[owner] + seq: the shared slice, -1 a body */
    int seq_base[RENDER_MAX_WORKERS + 1];
    /* capacities of the arrays above, in elements */
    size_t cap_tile_n, cap_tile_seq0, cap_tile_cursor, cap_owner_tiles, cap_owner_rects;
    size_t cap_piece_start, cap_piece_tile, cap_piece_seq, cap_piece_img, cap_seq_sheet;
    size_t inbox_bytes[RENDER_MAX_WORKERS];
    int npieces[RENDER_MAX_WORKERS];
    atomic_int stop;          /* a thread stopped: the others stop too */
    worker_stats ws[RENDER_MAX_WORKERS];
    thread_state th[RENDER_MAX_WORKERS];
};

par_state *par_new(int max_threads)
{
    par_state *ps = aligned_alloc(64, (sizeof(par_state) + 63) / 64 * 64);
    if (!ps)
        return NULL;
    memset(ps, 0, sizeof *ps);
    ps->max_threads = max_threads < 1 ? 1 : max_threads > RENDER_MAX_WORKERS ? RENDER_MAX_WORKERS
                                                                             : max_threads;
    ps->pool = worker_pool_new(ps->max_threads);
    ps->tp = ps->tp_threads = transport_threads_new(RENDER_MAX_WORKERS, ps->max_threads);
    atomic_init(&ps->stop, 0);
    if (pool_barrier_init(&ps->stage_sync) != 0) {
        worker_pool_free(ps->pool);
        transport_free(ps->tp);
        free(ps);
        return NULL;
    }
    if (!ps->pool || !ps->tp) {
        par_free(ps);
        return NULL;
    }
    return ps;
}

void par_free(par_state *ps)
{
    if (!ps)
        return;
    worker_pool_free(ps->pool);
    transport_free(ps->tp_threads);
    pool_barrier_destroy(&ps->stage_sync);
    free(ps->local_rects);
    free(ps->lvis);
    for (int k = 0; k < PAR_COUNT_ENTRIES; k++) {
        voxel_counts_free(&ps->counts[k].vc);
        assign_plan_free(&ps->counts[k].plan);
    }
    for (size_t b = 0; b < ps->blocks_cap; b++)
        render_block_free(&ps->blocks[b]);
    free(ps->blocks);
    free(ps->order);
    free(ps->vis);
    free(ps->frame);
    free(ps->acc);
    free(ps->band_hist);
    free(ps->band_cut);
    free(ps->band_w);
    free(ps->piece_img);
    free(ps->seq_sheet);
    free(ps->tile_n);
    free(ps->tile_seq0);
    free(ps->tile_cursor);
    free(ps->owner_tiles);
    free(ps->owner_rects);
    free(ps->piece_start);
    free(ps->piece_tile);
    free(ps->piece_seq);
    for (int t = 0; t < RENDER_MAX_WORKERS; t++) {
        splat_scratch_free(&ps->th[t].scratch);
        free(ps->th[t].img);
        free(ps->th[t].part[0]);
        free(ps->th[t].part[1]);
        free(ps->th[t].span);
        free(ps->th[t].occ);
        free(ps->th[t].tables);
        free(ps->th[t].fp_w);
        free(ps->th[t].fp_span);
    }
    free(ps);
}

/* Room for n elements in the per-frame array *pp of capacity *cap: at
 * least 1 (never a NULL array, even for an empty frame), doubling
 * (growbuf.h), so that sizes that vary from frame to frame settle. */
#define grow(pp, cap, n) (growbuf_reserve((pp), (cap), (size_t)((n) > 1 ? (n) : 1), 16))

/* ---- the counts and the plan --------------------------------------------- */

static int same_key(const count_entry *c, const splat_frame *f, const int n[3])
{
    const splat_list *l = f->list;
    if (!c->used || c->list != l || c->vox != (const void *)l->vox ||
        c->chunk != (const void *)l->chunk_start || c->count != l->count || c->n[0] != n[0] ||
        c->n[1] != n[1] || c->n[2] != n[2] || c->clip_on != (f->clip_on != 0))
        return 0;
    return !f->clip_on || (memcmp(c->clip_n, f->clip_n, sizeof c->clip_n) == 0 &&
                           c->clip_d == f->clip_d);
}

static int plan_for(par_state *ps, const splat_frame *f, const int n[3], int mode, int nworkers,
                    int nblocks, const block_plan **out, const voxel_counts **vc, sp_err *err)
{
    count_entry *e = NULL, *lru = &ps->counts[0];
    for (int k = 0; k < PAR_COUNT_ENTRIES; k++) {
        count_entry *c = &ps->counts[k];
        if (same_key(c, f, n)) {
            e = c;
            break;
        }
        if (!c->used || (lru->used && c->last_use < lru->last_use))
            lru = c;
    }
    if (!e) {
        e = lru;
        e->used = 0;
        e->plan_ok = 0;
        /* Across MPI processes, from every rank's part (mpi_frame.h): the
         * same counts, which the ranks holding slabs could not make alone. */
        int rc = ps->mpi ? mpi_frame_counts(f, n, &e->vc, err)
                         : voxel_counts_build(&e->vc, f->list, n, f->clip_on, f->clip_n,
                                              f->clip_d, err);
        if (rc)
            return rc;
        e->list = f->list;
        e->vox = f->list->vox;
        e->chunk = f->list->chunk_start;
        e->count = f->list->count;
        memcpy(e->n, n, sizeof e->n);
        e->clip_on = f->clip_on != 0;
        memcpy(e->clip_n, f->clip_n, sizeof e->clip_n);
        e->clip_d = f->clip_d;
        e->used = 1;
    }
    e->last_use = ++ps->clock;
    if (!e->plan_ok || e->plan_mode != mode || e->plan_workers != nworkers ||
        e->plan_blocks != nblocks || e->plan_axis != f->axis) {
        e->plan_ok = 0;
        /* slabs across the sheet axis, the list's (assign.h) */
        int rc = assign_plan(&e->plan, &e->vc, mode, nworkers, nblocks, err);
        if (rc)
            return rc;
        e->plan_ok = 1;
        e->plan_mode = mode;
        e->plan_workers = nworkers;
        e->plan_blocks = nblocks;
        e->plan_axis = f->axis;
    }
    *out = &e->plan;
    *vc = &e->vc;
    return 0;
}

/* ---- the tables each thread reads ------------------------------------------- */

/* The tables a block reads per voxel (colour, opacity, shading, footprint
 * stamps, ~230 KB) are written anew every frame, by several threads when
 * `before` fills them.  Read in place, every cache line another core wrote
 * is fetched from that core at the first random access: measured
 * (docs/measurements.md), neghip's P=2 splat took 1.32 ms shared and 1.17 ms with a
 * private copy per thread (1.64x and 1.88x of one thread's 2.20 ms).  So
 * each thread copies them once per frame, in sequential order that the
 * prefetcher streams, into memory only it uses, as each T3D processor had
 * its own copy in its local memory. */
#define TABLE_FLOATS ((size_t)CLS_LUT_SIZE * 4 + 2 * CLS_LUT_SIZE + (size_t)SHADE_CODES * 2)

static size_t fp_w_floats(const footprint *fp)
{
    return (size_t)FP_STAMPS * 3 * (size_t)fp->stride;
}

static size_t fp_span_bytes(const footprint *fp)
{
    return (size_t)FP_STAMPS * FP_SPAN_BYTES(fp->kh);
}

/* Room for the copies on threads 0..T-1 (in par_begin: no allocation while
 * the frame runs). */
static int reserve_tables(par_state *ps, int T, sp_err *err)
{
    const footprint *fp = ps->f.fp;
    for (int t = 0; t < T; t++) {
        thread_state *ts = &ps->th[t];
        size_t nw = fp_w_floats(fp), ns = fp_span_bytes(fp);
        if (growbuf_fit(&ts->tables, &ts->tables_cap, TABLE_FLOATS) ||
            growbuf_fit(&ts->fp_w, &ts->fp_w_cap, nw) ||
            growbuf_fit(&ts->fp_span, &ts->fp_span_cap, ns))
            return sp_fail(err, SP_INTERNAL, "out of memory for the workers' tables");
    }
    return 0;
}

/* ts->f: the frame with its tables in ts's own copies. */
static void replicate_tables(const par_state *ps, thread_state *ts)
{
    const splat_frame *f = &ps->f;
    ts->f = *f;
    float *rgb = ts->tables, *alpha = rgb + (size_t)CLS_LUT_SIZE * 4;
    float *alpha_end = alpha + CLS_LUT_SIZE, *lit = alpha_end + CLS_LUT_SIZE;
    memcpy(rgb, f->rgb, (size_t)CLS_LUT_SIZE * 4 * sizeof *rgb);
    memcpy(alpha, f->alpha, CLS_LUT_SIZE * sizeof *alpha);
    memcpy(alpha_end, f->alpha_end, CLS_LUT_SIZE * sizeof *alpha_end);
    ts->f.rgb = (const float(*)[4])rgb;
    ts->f.alpha = alpha;
    ts->f.alpha_end = alpha_end;
    if (f->lit) {
        memcpy(lit, f->lit, (size_t)SHADE_CODES * 2 * sizeof *lit);
        ts->f.lit = (const float(*)[2])lit;
    }
    ts->fp = *f->fp;
    memcpy(ts->fp_w, f->fp->w, fp_w_floats(f->fp) * sizeof *ts->fp_w);
    memcpy(ts->fp_span, f->fp->span, fp_span_bytes(f->fp));
    ts->fp.w = ts->fp_w;
    ts->fp.span = ts->fp_span;
    ts->f.fp = &ts->fp;
}

/* ---- the workers' side ------------------------------------------------------ */

static int cancelled(const par_state *ps)
{
    return ps->cancel && atomic_load_explicit(ps->cancel, memory_order_relaxed);
}

/* Cuts the sub-images of the block of rank k along tile lines and puts
 * each piece, trimmed to its non-transparent pixels, into its owner's
 * inbox. */
static int send_pieces(par_state *ps, thread_state *ts, int k, int from)
{
    const render_block *b = &ps->blocks[ps->vis[k]];
    const int iw = b->x1 - b->x0, ih = b->y1 - b->y0;
    if (growbuf_fit(&ts->span, &ts->span_cap, (size_t)2 * ih))
        return -1;
    const int blk[4] = {b->x0, b->y0, b->x1, b->y1};
    int cur = -1;
    const float *img = NULL;
    for (int i = ps->piece_start[k]; i < ps->piece_start[k + 1]; i++) {
        if (ps->piece_img[i] != cur) { /* pieces come image by image */
            cur = ps->piece_img[i];
            img = cur == 0 ? b->img : b->part[cur - 1];
            tile_row_spans(img, iw, ih, ts->span);
        }
        int t = ps->piece_tile[i], owner = tile_owner(&ps->tg, t);
        int tr[4], box[4];
        tile_rect(&ps->tg, t, tr);
        transport_piece hdr = {k, 0, 0, 0, 0, {0, 0, 0}};
        if (!tile_piece_box(ts->span, blk, tr, box)) {
            transport_put(ps->tp, from, owner, ps->piece_seq[i], 0, &hdr, NULL, 0);
            continue;
        }
        hdr.x0 = box[0];
        hdr.y0 = box[1];
        hdr.w = box[2] - box[0];
        hdr.h = box[3] - box[1];
        size_t off = transport_reserve(ps->tp, owner, transport_piece_bytes(hdr.w, hdr.h));
        const float *src = img + ((size_t)(box[1] - b->y0) * iw + (size_t)(box[0] - b->x0)) * 4;
        transport_put(ps->tp, from, owner, ps->piece_seq[i], off, &hdr, src, (size_t)iw * 4);
    }
    return 0;
}

/* Composites, for the workers on thread `me`, every tile's pieces that
 * have arrived in an unbroken run from its next one (visibility order).
 * The pieces of a shared slice's partial sheets come one after another:
 * they are added up in acc, and the sum is composited after the last. */
static void drain(par_state *ps, int me, float *frame, int late)
{
    const tile_grid *g = &ps->tg;
    for (int i = me; i < ps->nlocal; i += ps->nthreads) {
        const int w = ps->local[i];
        double t0 = now_ms();
        for (int j = ps->owner_start[w]; j < ps->owner_start[w + 1]; j++) {
            int t = ps->owner_tiles[j];
            while (ps->tile_cursor[t] < ps->tile_n[t]) {
                const transport_piece *pc =
                    transport_poll(ps->tp, w, ps->tile_seq0[t] + ps->tile_cursor[t]);
                if (!pc)
                    break;
                const int *sheet = ps->seq_sheet + ps->seq_base[w] + ps->tile_seq0[t];
                const int c = ps->tile_cursor[t];
                if (pc->w > 0 && pc->h > 0) {
                    const float *px = (const float *)(const void *)(pc + 1);
                    if (sheet[c] < 0)
                        tile_composite(frame, g->x0, g->y0, g->w, pc->x0, pc->y0, pc->w, pc->h,
                                       px);
                    else
                        tile_add(ps->acc, g->x0, g->y0, g->w, pc->x0, pc->y0, pc->w, pc->h, px);
                }
                if (sheet[c] >= 0 && (c + 1 == ps->tile_n[t] || sheet[c + 1] != sheet[c]))
                    tile_flush_sheet(frame, ps->acc, g->x0, g->y0, g->w, ps->owner_rects[j]);
                ps->tile_cursor[t]++;
            }
        }
        double dt = now_ms() - t0;
        if (late)
            ps->ws[w].comp_late_ms += dt;
        else
            ps->ws[w].comp_early_ms += dt;
    }
}

/* The occlusion map (thread_state.occ) holds 0 over the boxes of the
 * visible blocks: the ones init_closed reads. */
static void occ_clear(const par_state *ps, thread_state *ts)
{
    const par_window *win = &ps->win;
    int x0 = win->x0 + win->w, y0 = win->y0 + win->h, x1 = win->x0, y1 = win->y0;
    for (int k = 0; k < ps->nvis; k++) {
        const render_block *b = &ps->blocks[ps->vis[k]];
        x0 = b->x0 < x0 ? b->x0 : x0;
        y0 = b->y0 < y0 ? b->y0 : y0;
        x1 = b->x1 > x1 ? b->x1 : x1;
        y1 = b->y1 > y1 ? b->y1 : y1;
    }
    for (int y = y0; y < y1; y++)
        memset(ts->occ + (size_t)(y - win->y0) * win->w + (x0 - win->x0), 0,
               (size_t)(x1 - x0) * sizeof *ts->occ);
}

/* Block b (just splatted) under the occlusion map: its body's opacity
 * composited front to back.  Its shared slices' partial sheets are
 * left out: their sums are composited by the tiles' owners, and leaving
 * a layer out only lowers the opacity, so the map never closes a pixel
 * the frame does not (A = a1 + (1 - a1) a2 >= a2). */
static void occ_add(const par_state *ps, thread_state *ts, const render_block *b)
{
    const par_window *win = &ps->win;
    const int iw = b->x1 - b->x0;
    for (int y = b->y0; y < b->y1; y++) {
        const float *s = b->img + (size_t)(y - b->y0) * iw * 4 + 3;
        float *o = ts->occ + (size_t)(y - win->y0) * win->w + (b->x0 - win->x0);
        for (int x = 0; x < iw; x++, s += 4, o++)
            if (*s > 0)
                *o += (1.0f - *o) * *s;
    }
}

/* The end of a frame's task across MPI processes: the barrier, the
 * gather and the frame-wide MPI calls are one per process (transport_mpi.h),
 * so the process's threads meet first and one of them makes each. */
static void mpi_task_end(par_state *ps, int me, int nthreads, float *frame)
{
    pool_barrier_wait(&ps->stage_sync, nthreads);
    if (me == 0)
        transport_barrier(ps->tp, 0);
    pool_barrier_wait(&ps->stage_sync, nthreads);
    drain(ps, me, frame, 1);
    pool_barrier_wait(&ps->stage_sync, nthreads);
    if (me == 0)
        transport_gather(ps->tp, 0, (const int(*)[4])ps->local_rects, ps->nlocal_rects);
    /* Only rank 0 has the whole window: only it makes the output image. */
    const par_stages *stages = ps->stages;
    if (ps->proc == 0 && stages && stages->after) {
        pool_barrier_wait(&ps->stage_sync, nthreads);
        if (!atomic_load_explicit(&ps->stop, memory_order_relaxed) && !mpi_frame_lost(NULL)) {
            double t0 = now_ms();
            stages->after(stages->arg, me, nthreads);
            ps->th[me].after_ms = now_ms() - t0;
        }
    }
}

static void par_task(void *arg, int me, int nthreads)
{
    par_state *ps = arg;
    thread_state *ts = &ps->th[me];
    const tile_grid *g = &ps->tg;
    float *frame = transport_frame(ps->tp, me);
    const par_stages *stages = ps->stages;
    if (stages && stages->before) {
        double t0 = now_ms();
        stages->before(stages->arg, me, nthreads);
        ts->before_ms = now_ms() - t0;
        /* `before` returns when the tables are complete (parallel.h) */
    }
    const splat_frame *f = &ps->f;
    if (nthreads > 1) {
        replicate_tables(ps, ts);
        f = &ts->f;
    }
    for (int i = me; i < ps->nlocal; i += nthreads)
        for (int j = ps->owner_start[ps->local[i]]; j < ps->owner_start[ps->local[i] + 1]; j++) {
            tile_clear(frame, g->x0, g->y0, g->w, ps->owner_rects[j]);
            tile_clear(ps->acc, g->x0, g->y0, g->w, ps->owner_rects[j]);
        }
    /* Work sharing: each thread takes the next block front to back, so a
     * core that is slower or busy with other work splats fewer blocks (two
     * cores of one virtual machine have been measured 1.6x apart; and a frame's job thread
     * waits for turns at unit boundaries while the others go on).  The
     * image does not depend on who splats a block; the plan's worker of a
     * block is whose work it counts as (splat counts, Table 1), and the rank
     * that would read it under MPI.
     *
     * P = 1 (one thread): each block is culled against the opacity of the
     * blocks in front of it (ts->occ; splat.h, splat_block), as a single
     * block culls against its own sheets.  P > 1: blocks do not see each
     * other's opacity, which would chain each worker's blocks to one
     * another (a block could start only once its worker's block in front
     * was done) and take the work sharing away: measured, the eight
     * clients of tests/e2e/test_parallel_server.py got their first frames
     * after up to 684-953 ms with such chains against 445-567 ms without. */
    splat_frame fw = *f;
    if (ps->occ_on)
        occ_clear(ps, ts);
    for (;;) {
        if (atomic_load_explicit(&ps->stop, memory_order_relaxed))
            break;
        if (cancelled(ps)) {
            ts->stopped = 1;
            atomic_store_explicit(&ps->stop, 1, memory_order_relaxed);
            break;
        }
        int taken = atomic_fetch_add_explicit(&ps->next_rank, 1, memory_order_relaxed);
        if (taken >= ps->nwork)
            break;
        {
            /* across MPI processes: this process's workers' blocks only */
            const int k = ps->mpi ? ps->lvis[taken] : taken;
            render_block *b = &ps->blocks[ps->vis[k]];
            fw.occlusion = ps->occ_on && k > 0 ? ts->occ : NULL;
            fw.occ_x0 = ps->win.x0;
            fw.occ_y0 = ps->win.y0;
            fw.occ_w = ps->win.w;
            fw.occ_h = ps->win.h;
            /* The block's sub-image is needed only until its pieces are put: it
             * lives in the thread's own buffer, which stays in that core's
             * cache, whichever blocks the thread takes. */
            b->img = ts->img;
            b->img_cap = ts->img_cap;
            for (int i = 0; i < 2; i++) {
                b->part[i] = ts->part[i];
                b->part_cap[i] = ts->part_cap[i];
            }
            int failed = splat_block(&fw, b, &ts->scratch, &ts->err) != 0;
            ts->img = b->img;
            ts->img_cap = b->img_cap;
            for (int i = 0; i < 2; i++) {
                ts->part[i] = b->part[i];
                ts->part_cap[i] = b->part_cap[i];
            }
            if (!failed && ps->occ_on && k + 1 < ps->nvis)
                occ_add(ps, ts, b);
            failed = failed || send_pieces(ps, ts, k, me) != 0;
            b->img = NULL;
            b->img_cap = 0;
            for (int i = 0; i < 2; i++) {
                b->part[i] = NULL;
                b->part_cap[i] = 0;
            }
            if (failed) {
                if (!ts->err.code)
                    sp_fail(&ts->err, SP_INTERNAL, "out of memory cutting a block into pieces");
                ts->stopped = 2;
                atomic_store_explicit(&ps->stop, 1, memory_order_relaxed);
                break;
            }
            ts->splat_ms += b->splat_ms;
            drain(ps, me, frame, 0);
        }
    }
    if (ps->mpi) {
        mpi_task_end(ps, me, nthreads, frame);
        return;
    }
    /* Every piece has been put once every rank is past the barrier (or
     * someone stopped: then the frame is dropped and a tile simply stops
     * at its first missing piece). */
    transport_barrier(ps->tp, me);
    drain(ps, me, frame, 1);
    for (int w = me; w < ps->nworkers; w += nthreads)
        transport_gather(ps->tp, me, (const int(*)[4])ps->owner_rects + ps->owner_start[w],
                         ps->owner_start[w + 1] - ps->owner_start[w]);
    if (stages && stages->after) {
        /* Every tile is in the frame once all are past this barrier.  The
         * stop flag was last written before the transport barrier, so all
         * threads agree on it here and skip `after` together. */
        pool_barrier_wait(&ps->stage_sync, nthreads);
        if (!atomic_load_explicit(&ps->stop, memory_order_relaxed)) {
            double t0 = now_ms();
            stages->after(stages->arg, me, nthreads);
            ts->after_ms = now_ms() - t0;
        }
    }
}

/* ---- the frame ----------------------------------------------------------------- */

static double max_of(const double *v, int n)
{
    double m = 0;
    for (int i = 0; i < n; i++)
        if (v[i] > m)
            m = v[i];
    return m;
}

static double imbalance(const double *v, int n)
{
    double sum = 0;
    for (int i = 0; i < n; i++)
        sum += v[i];
    double mean = n > 0 ? sum / n : 0;
    return mean > 0 ? 100.0 * (max_of(v, n) / mean - 1.0) : 0.0;
}

/* The images block b hands on, front to back (img[]: 0 its body, 1 + i
 * its part[i]), with the slice of each partial sheet (sheet[]; -1 the
 * body).  A block of shared slices only has no body. */
/* Block b's voxel range as the plan cut it (a slab, or a SCREEN band's
 * whole volume), its counts cleared for the frame. */
static void block_from_plan(render_block *blk, const block_plan *plan, int b)
{
    memcpy(blk->lo, plan->lo[b], sizeof blk->lo);
    memcpy(blk->hi, plan->hi[b], sizeof blk->hi);
    blk->row0 = plan->row0[b];
    blk->row1 = plan->row1[b];
    blk->splats = blk->culled = blk->culled_tested = 0;
}

static int block_outputs(const par_state *ps, const render_block *b, int img[3], int sheet[3])
{
    const int a = ps->f.axis;
    int sh[2], n = 0;
    splat_block_shared(b, a, ps->f.ax_row, sh);
    const int whole = b->hi[a] - b->lo[a] - sh[0] - sh[1];
    const int front = ps->f.reverse ? 1 : 0, back = 1 - front; /* part[1]: the last slice */
    if (sh[front]) {
        img[n] = 1 + front;
        sheet[n++] = front ? b->hi[a] - 1 : b->lo[a];
    }
    if (whole > 0) {
        img[n] = 0;
        sheet[n++] = -1;
    }
    if (sh[back]) {
        img[n] = 1 + back;
        sheet[n++] = back ? b->hi[a] - 1 : b->lo[a];
    }
    return n;
}

static int setup_tiles(par_state *ps, int ux0, int uy0, int uw, int uh, sp_err *err)
{
    const int P = ps->nworkers;
    tile_grid *g = &ps->tg;
    tile_grid_init(g, ux0, uy0, uw, uh, P);
    int nt = tile_count(g);
    if (grow(&ps->tile_n, &ps->cap_tile_n, nt) ||
        grow(&ps->tile_seq0, &ps->cap_tile_seq0, nt) ||
        grow(&ps->tile_cursor, &ps->cap_tile_cursor, nt) ||
        grow(&ps->owner_tiles, &ps->cap_owner_tiles, nt) ||
        grow(&ps->owner_rects, &ps->cap_owner_rects, nt))
        return sp_fail(err, SP_INTERNAL, "out of memory for tiles");
    memset(ps->tile_n, 0, (size_t)nt * sizeof(int));
    memset(ps->tile_cursor, 0, (size_t)nt * sizeof(int));

    /* Pieces per tile: one per image of each visible block whose box meets
     * the tile. */
    int total = 0;
    for (int k = 0; k < ps->nvis; k++) {
        const render_block *b = &ps->blocks[ps->vis[k]];
        int tr[4], im[3], sl[3];
        int no = block_outputs(ps, b, im, sl);
        tile_range(g, (const int[4]){b->x0, b->y0, b->x1, b->y1}, tr);
        for (int ty = tr[1]; ty < tr[3]; ty++)
            for (int tx = tr[0]; tx < tr[2]; tx++)
                ps->tile_n[ty * g->ntx + tx] += no;
        total += no * (tr[2] - tr[0]) * (tr[3] - tr[1]);
    }
    /* Tiles by owner, and each owner's seq numbers tile by tile. */
    memset(ps->owner_start, 0, sizeof ps->owner_start);
    for (int t = 0; t < nt; t++)
        ps->owner_start[tile_owner(g, t) + 1]++;
    for (int w = 0; w < P; w++)
        ps->owner_start[w + 1] += ps->owner_start[w];
    int fill[RENDER_MAX_WORKERS];
    for (int w = 0; w < P; w++) {
        fill[w] = ps->owner_start[w];
        ps->npieces[w] = 0;
        ps->inbox_bytes[w] = 0;
    }
    for (int t = 0; t < nt; t++) {
        int w = tile_owner(g, t);
        ps->owner_tiles[fill[w]] = t;
        tile_rect(g, t, ps->owner_rects[fill[w]]);
        fill[w]++;
        ps->tile_seq0[t] = ps->npieces[w];
        ps->npieces[w] += ps->tile_n[t];
    }
    /* Every piece's tile and seq, by block rank; inbox bounds from the
     * untrimmed pieces (trimming only shrinks them). */
    if (grow(&ps->piece_tile, &ps->cap_piece_tile, total) ||
        grow(&ps->piece_seq, &ps->cap_piece_seq, total) ||
        grow(&ps->piece_img, &ps->cap_piece_img, total) ||
        grow(&ps->seq_sheet, &ps->cap_seq_sheet, total) ||
        grow(&ps->piece_start, &ps->cap_piece_start, ps->nvis + 1))
        return sp_fail(err, SP_INTERNAL, "out of memory for tiles");
    ps->seq_base[0] = 0;
    for (int w = 0; w < P; w++)
        ps->seq_base[w + 1] = ps->seq_base[w] + ps->npieces[w];
    int i = 0;
    for (int k = 0; k < ps->nvis; k++) {
        const render_block *b = &ps->blocks[ps->vis[k]];
        int tr[4], im[3], sl[3];
        int no = block_outputs(ps, b, im, sl);
        tile_range(g, (const int[4]){b->x0, b->y0, b->x1, b->y1}, tr);
        ps->piece_start[k] = i;
        for (int o = 0; o < no; o++)
        for (int ty = tr[1]; ty < tr[3]; ty++)
            for (int tx = tr[0]; tx < tr[2]; tx++, i++) {
                int t = ty * g->ntx + tx, w = tile_owner(g, t);
                ps->piece_tile[i] = t;
                ps->piece_img[i] = im[o];
                ps->piece_seq[i] = ps->tile_seq0[t] + ps->tile_cursor[t]++;
                ps->seq_sheet[ps->seq_base[w] + ps->piece_seq[i]] = sl[o];
                int r[4];
                tile_rect(g, t, r);
                int pw = (b->x1 < r[2] ? b->x1 : r[2]) - (b->x0 > r[0] ? b->x0 : r[0]);
                int ph = (b->y1 < r[3] ? b->y1 : r[3]) - (b->y0 > r[1] ? b->y0 : r[1]);
                ps->inbox_bytes[w] += transport_piece_bytes(pw, ph);
            }
    }
    ps->piece_start[ps->nvis] = i;
    memset(ps->tile_cursor, 0, (size_t)nt * sizeof(int));
    return 0;
}

int par_begin(par_state *ps, const splat_frame *f, const int n[3], const decomp_params *dp,
              const atomic_bool *cancel, par_window *win, sp_err *err)
{
    double t0 = now_ms();
    ps->begun = 0;
    const int P = dp->workers < 1 ? 1 : dp->workers > RENDER_MAX_WORKERS ? RENDER_MAX_WORKERS
                                                                        : dp->workers;
    const int R = dp->blocks_per_worker < 1 ? 1 : dp->blocks_per_worker;
    long want = (long)P * R;
    if (want > ASSIGN_MAX_BLOCKS)
        want = ASSIGN_MAX_BLOCKS;
    const int mode = dp->assign == ASSIGN_INTERLEAVED ? ASSIGN_INTERLEAVED
                     : dp->assign == ASSIGN_SCREEN    ? ASSIGN_SCREEN
                                                      : ASSIGN_BALANCED;
    const block_plan *plan = NULL;
    const voxel_counts *vc = NULL;
    int rc;
    /* A band needs the whole volume; an MPI rank may hold only its slabs
     * (the daemon refuses WORKERS ... SCREEN there: cmd_workers). */
    if (ps->mpi && mode == ASSIGN_SCREEN)
        return sp_fail(err, SP_BAD_REQUEST, "SCREEN is not available under --mpi");
    /* Across MPI processes rank 0 plans (from the whole volume's counts)
     * and sends the plan; the others, which may hold only their slabs,
     * take it (mpi_frame.h). */
    if (ps->mpi && (mpi_frame_rank() > 0 || mpi_frame_ahead())) {
        if ((rc = mpi_frame_plan(&plan, err)))
            return rc;
    } else {
        if ((rc = plan_for(ps, f, n, mode, P, (int)want, &plan, &vc, err)))
            return rc;
        if (ps->mpi && (rc = mpi_frame_plan(&plan, err)))
            return rc;
    }
    ps->cancel = cancel;
    ps->plan = plan;
    ps->nworkers = P;
    ps->f = *f;
    ps->f.occlusion = NULL; /* set per block at P = 1 (par_task) */

    /* Blocks: this view's screen boxes and visibility order. */
    const int nb = plan->nblocks;
    /* blocks_cap counts order and vis too, so it grows last, once they
     * have; the blocks keep their buffers from frame to frame
     * (render_block), and new ones start empty. */
    size_t had = ps->blocks_cap, co = had, cv = had;
    if (growbuf_fit(&ps->order, &co, (size_t)nb) || growbuf_fit(&ps->vis, &cv, (size_t)nb) ||
        growbuf_fit(&ps->blocks, &ps->blocks_cap, (size_t)nb))
        return sp_fail(err, SP_INTERNAL, "out of memory for blocks");
    if (ps->blocks_cap > had)
        memset(ps->blocks + had, 0, (ps->blocks_cap - had) * sizeof *ps->blocks);
    assign_visibility_order(plan, f->depth_step, ps->order);
    int ux0 = f->buf_w, uy0 = f->buf_h, ux1 = 0, uy1 = 0;
    ps->nvis = 0;
    ps->band_learn = 0;
    if (mode == ASSIGN_SCREEN && nb > 0 && plan->count[0] > 0) {
        /* Bands of the whole-volume block's rows (docs/parallel.md, "Bands
         * of image rows"): disjoint, so in any order; each is splatted
         * with the whole block's positions (render_block.pos_x0). */
        render_block whole;
        memset(&whole, 0, sizeof whole);
        memcpy(whole.lo, plan->lo[0], sizeof whole.lo);
        memcpy(whole.hi, plan->hi[0], sizeof whole.hi);
        splat_block_bounds(&ps->f, &whole);
        const int H = whole.y1 - whole.y0;
        if (whole.x1 > whole.x0 && H > 0) {
            if (growbuf_fit(&ps->band_hist, &ps->band_hist_cap, (size_t)H + 1) ||
                growbuf_fit(&ps->band_w, &ps->band_w_cap, (size_t)H) ||
                growbuf_fit(&ps->band_cut, &ps->band_cut_cap, (size_t)nb + 1))
                return sp_fail(err, SP_INTERNAL, "out of memory for bands");
            /* The estimate re-weighted by what the context's last bands
             * of the same list, P x R and buffer measured (assign.h). */
            ps->band_key = (screen_key){f->list, f->list->vox, f->list->count, f->axis, P, nb,
                                        f->buf_w, f->buf_h};
            ps->band_y0 = whole.y0;
            ps->band_y1 = whole.y1;
            if (ps->band_mem) {
                /* every row's factor: the memory's, else 1 */
                pthread_mutex_lock(ps->band_lock);
                screen_memory_weights(ps->band_mem, &ps->band_key, whole.y0, whole.y1,
                                      ps->band_w);
                pthread_mutex_unlock(ps->band_lock);
                ps->band_learn = nb > 1;
            }
            /* column 0 of row 0 of slice 0 is the origin of the frame */
            assign_screen_bands(vc, f->org, (const double(*)[2])f->step, whole.y0, whole.y1, nb,
                                ps->band_mem ? ps->band_w : NULL, ps->band_hist, ps->band_cut);
            ux0 = whole.x0;
            ux1 = whole.x1;
            uy0 = whole.y0;
            uy1 = whole.y1;
        }
        for (int b = 0; b < nb && whole.x1 > whole.x0 && H > 0; b++) {
            render_block *blk = &ps->blocks[b];
            block_from_plan(blk, plan, b);
            blk->x0 = whole.x0;
            blk->x1 = whole.x1;
            blk->y0 = ps->band_cut[b];
            blk->y1 = ps->band_cut[b + 1];
            blk->pos_x0 = whole.x0;
            blk->pos_y0 = whole.y0;
            blk->band = 1;
            blk->depth = whole.depth;
            if (blk->y1 > blk->y0)
                ps->vis[ps->nvis++] = b;
        }
    }
    for (int i = 0; i < nb && mode != ASSIGN_SCREEN; i++) {
        int b = ps->order[i];
        render_block *blk = &ps->blocks[b];
        block_from_plan(blk, plan, b);
        if (plan->count[b] == 0)
            continue; /* nothing to splat: no block, no pieces */
        splat_block_bounds(&ps->f, blk);
        if (!(blk->x1 > blk->x0 && blk->y1 > blk->y0))
            continue;
        ps->vis[ps->nvis++] = b;
        ux0 = blk->x0 < ux0 ? blk->x0 : ux0;
        uy0 = blk->y0 < uy0 ? blk->y0 : uy0;
        ux1 = blk->x1 > ux1 ? blk->x1 : ux1;
        uy1 = blk->y1 > uy1 ? blk->y1 : uy1;
    }
    int uw = ux1 > ux0 ? ux1 - ux0 : 0, uh = uy1 > uy0 ? uy1 - uy0 : 0;
    if (!uw || !uh)
        ux0 = uy0 = uw = uh = 0;
    size_t need = (size_t)(uw ? uw : 1) * (uh ? uh : 1) * 4;
    if (growbuf_fit(&ps->frame, &ps->frame_cap, need) || growbuf_fit(&ps->acc, &ps->acc_cap, need))
        return sp_fail(err, SP_INTERNAL, "out of memory for the frame");
    memset(ps->frame, 0, 4 * sizeof *ps->frame); /* the 1-pixel window of an empty frame */
    if ((rc = setup_tiles(ps, ux0, uy0, uw, uh, err)))
        return rc;
    /* P = 1: one thread splats the blocks in visibility order (par_task) */
    ps->occ_on = P == 1 && ps->nvis > 1 && f->ert_alpha <= 1.0f && mode != ASSIGN_SCREEN;

    /* Threads: worker w's tiles are composited on thread w mod T; blocks go
     * to whichever thread is free (par_task). */
    ps->tp = ps->mpi ? mpi_frame_transport() : ps->tp_threads;
    ps->nproc = ps->mpi ? mpi_frame_nranks() : 1;
    ps->proc = ps->mpi ? mpi_frame_rank() : 0;
    ps->first = ps->mpi ? mpi_frame_first_rank() : 0;
    ps->nlocal = 0;
    for (int w = 0; w < P; w++)
        if (transport_worker_rank(w, ps->nproc, ps->first) == ps->proc)
            ps->local[ps->nlocal++] = w;
    ps->nlocal_rects = 0;
    ps->nwork = ps->nvis;
    if (ps->mpi) {
        if (grow(&ps->lvis, &ps->cap_lvis, ps->nvis))
            return sp_fail(err, SP_INTERNAL, "out of memory for blocks");
        ps->nwork = 0;
        for (int k = 0; k < ps->nvis; k++)
            if (transport_worker_rank(plan->worker[ps->vis[k]], ps->nproc, ps->first) == ps->proc)
                ps->lvis[ps->nwork++] = k;
        int nr = 0;
        for (int i = 0; i < ps->nlocal; i++)
            nr += ps->owner_start[ps->local[i] + 1] - ps->owner_start[ps->local[i]];
        if (grow(&ps->local_rects, &ps->cap_local_rects, nr))
            return sp_fail(err, SP_INTERNAL, "out of memory for tiles");
        for (int i = 0; i < ps->nlocal; i++)
            for (int j = ps->owner_start[ps->local[i]]; j < ps->owner_start[ps->local[i] + 1]; j++)
                memcpy(ps->local_rects[ps->nlocal_rects++], ps->owner_rects[j], sizeof(int[4]));
    }
    /* A process without workers (P < N) still takes part in the frame's
     * collective calls, on one thread; rank 0 only serving resamples the
     * output image on all of its threads (the same bytes on any number). */
    int want_threads = ps->nlocal < ps->max_threads ? ps->nlocal : ps->max_threads;
    if (ps->mpi && ps->first && ps->proc == 0)
        want_threads = ps->max_threads;
    const int T = worker_pool_reserve(ps->pool, want_threads < 1 ? 1 : want_threads);
    ps->nthreads = T;
    if (T > 1 && (rc = reserve_tables(ps, T, err)))
        return rc;
    ps->occ_on = ps->occ_on && T == 1;
    for (int t = 0; t < T && ps->occ_on; t++) {
        thread_state *ts = &ps->th[t];
        size_t npx = (size_t)uw * uh;
        if (growbuf_fit(&ts->occ, &ts->occ_cap, npx))
            return sp_fail(err, SP_INTERNAL, "out of memory for the occlusion maps");
    }
    for (int t = 0; t < T; t++) {
        thread_state *ts = &ps->th[t];
        ts->splat_ms = 0;
        ts->stopped = 0;
        ts->err.code = 0;
        ts->err.text[0] = '\0';
        ts->before_ms = ts->after_ms = 0;
    }
    for (int w = 0; w < P; w++)
        memset(&ps->ws[w], 0, sizeof ps->ws[w]);
    atomic_store_explicit(&ps->stop, 0, memory_order_relaxed);
    atomic_store_explicit(&ps->next_rank, 0, memory_order_relaxed);
    transport_frame_desc d = {P, ps->mpi ? ps->nproc : T, ps->inbox_bytes, ps->npieces, ps->frame,
                              ux0, uy0, uw, uh, ps->first};
    ps->desc = d;
    /* Across processes the transport's frame starts with par_run, after
     * every rank has agreed to render it (mpi_frame_agree). */
    if (!ps->mpi && (rc = transport_begin_frame(ps->tp, &d, err)))
        return rc;
    ps->win = (par_window){ps->frame, ux0, uy0, uw, uh, T};
    *win = ps->win;
    ps->t_begin = t0;
    ps->begun = 1;
    return 0;
}

/* SCREEN's measure of a band's work: its splats plus this much per voxel
 * culled by its own stamp's test (a whole run culled at once costs about
 * nothing).  Counts, not the band's splat_ms: on two threads the times
 * steered the cuts worse than no memory at all (walnut-op, bench_cull:
 * splat time imbalance 15.7% against 5.8%; another client's turn inside
 * a band, fair_gate.h, inflates its time too), the counts better (3.0-3.4%
 * for a cost of 0.5-1; 0.3-1 alike on one thread); docs/measurements.md,
 * "SCREEN's cuts". */
#define SCREEN_CULL_COST 0.5

/* SCREEN: what each band did, into the context's memory for its next
 * frames' cuts (assign.h, screen_memory_learn). */
static void band_learn(par_state *ps)
{
    const int nb = ps->plan->nblocks;
    double work[ASSIGN_MAX_BLOCKS];
    for (int b = 0; b < nb; b++) {
        const render_block *blk = &ps->blocks[b];
        work[b] = blk->y1 > blk->y0
                      ? (double)blk->splats + SCREEN_CULL_COST * (double)blk->culled_tested
                      : 0;
    }
    pthread_mutex_lock(ps->band_lock);
    if (screen_memory_learn(ps->band_mem, &ps->band_key, ps->band_y0, ps->band_y1, ps->band_hist,
                            ps->band_w, ps->band_cut, nb, work))
        screen_memory_free(ps->band_mem); /* no memory: estimates alone */
    pthread_mutex_unlock(ps->band_lock);
}

int par_run(par_state *ps, const par_stages *stages, render_stats *st, sp_err *err)
{
    if (!ps->begun)
        return sp_fail(err, SP_INTERNAL, "parallel frame run without its set-up");
    ps->begun = 0;
    const block_plan *plan = ps->plan;
    const int P = ps->nworkers, T = ps->nthreads, nb = plan->nblocks;
    ps->stages = stages;
    double t_run = now_ms();
    if (ps->mpi) {
        if (!mpi_frame_agree(true)) {
            if (mpi_frame_lost(err))
                return err->code;
            return sp_fail(err, SP_BUSY, "an MPI rank could not render its part of the frame");
        }
        int rc = transport_begin_frame(ps->tp, &ps->desc, err);
        if (rc)
            return rc;
    }
    worker_pool_run(ps->pool, T, par_task, ps);
    ps->stages = NULL;
    transport_stats tps = {0, 0, 0};
    if (ps->mpi) {
        /* Each worker ran on one process: summed over the processes, its
         * figures are the frame's (collective, whatever the frame's fate). */
        for (int k = 0; k < ps->nvis; k++) {
            const render_block *b = &ps->blocks[ps->vis[k]];
            const int w = plan->worker[ps->vis[k]];
            if (transport_worker_rank(w, ps->nproc, ps->first) != ps->proc)
                continue; /* splatted elsewhere */
            worker_stats *s = &ps->ws[w];
            s->splat_ms += b->splat_ms;
            s->splats += b->splats;
            s->culled += b->culled;
        }
        /* This process's own Table 1 row, in its slot (summed: every rank
         * gets every row; docs/parallel.md, "Transport over MPI"). */
        const int R = ps->nproc, me = ps->proc;
        double sum[RENDER_MAX_WORKERS * 5 + 1 + RANK_FIGS * RENDER_MAX_RANKS];
        double *row = sum + 5 * P + 1;
        memset(row, 0, (size_t)RANK_FIGS * R * sizeof *row);
        transport_get_stats(ps->tp, 0, &tps);
        double own_splat = 0, own_final = 0, own_splats = 0;
        for (int t = 0; t < T; t++)
            own_splat = ps->th[t].splat_ms > own_splat ? ps->th[t].splat_ms : own_splat;
        double late[RENDER_MAX_WORKERS] = {0};
        for (int i = 0; i < ps->nlocal; i++) { /* local worker i: thread i % T (par_task) */
            late[i % T] += ps->ws[ps->local[i]].comp_late_ms;
            own_splats += (double)ps->ws[ps->local[i]].splats;
        }
        for (int t = 0; t < T; t++)
            own_final = late[t] > own_final ? late[t] : own_final;
        uint64_t read, held;
        int slices, runs;
        mpi_frame_rank_bytes(&read, &held, &slices, &runs);
        double *mine = row + RANK_FIGS * me;
        mine[0] = own_splat;
        mine[1] = own_final;
        mine[2] = tps.ms;
        mine[3] = own_splats;
        mine[4] = (double)tps.bytes;
        mine[5] = (double)read;
        mine[6] = (double)held;
        mine[7] = slices;
        mine[8] = runs;
        uint64_t home;
        double count_ms;
        mpi_frame_rank_home(&home, &count_ms);
        mine[9] = (double)home;
        mine[10] = count_ms;
        for (int w = 0; w < P; w++) {
            const worker_stats *s = &ps->ws[w];
            sum[5 * w] = s->splat_ms;
            sum[5 * w + 1] = s->comp_early_ms;
            sum[5 * w + 2] = s->comp_late_ms;
            sum[5 * w + 3] = (double)s->splats;
            sum[5 * w + 4] = (double)s->culled;
        }
        sum[5 * P] = (double)tps.bytes;
        /* A rank lost anywhere in the frame: its pieces or tiles are
         * missing, so the frame is answered 503 with the reason. */
        if (!mpi_frame_sum(sum, 5 * P + 1 + RANK_FIGS * R) && mpi_frame_lost(err))
            return err->code;
        ps->rank_rows = R;
        memcpy(ps->rank_row, row, (size_t)RANK_FIGS * R * sizeof *row);
        for (int w = 0; w < P; w++) {
            worker_stats *s = &ps->ws[w];
            s->splat_ms = sum[5 * w];
            s->comp_early_ms = sum[5 * w + 1];
            s->comp_late_ms = sum[5 * w + 2];
            s->splats = (uint64_t)sum[5 * w + 3];
            s->culled = (uint64_t)sum[5 * w + 4];
        }
        tps.bytes = (uint64_t)sum[5 * P];
    }

    for (int t = 0; t < T; t++) {
        if (ps->th[t].stopped == 2) {
            *err = ps->th[t].err;
            return ps->th[t].err.code ? ps->th[t].err.code : SP_INTERNAL;
        }
    }
    for (int t = 0; t < T; t++)
        if (ps->th[t].stopped == 1)
            return sp_fail(err, RENDER_CANCELLED, "render cancelled");

    if (ps->band_learn)
        band_learn(ps);
    /* each block's work to its worker in the plan */
    for (int k = 0; k < ps->nvis && !ps->mpi; k++) {
        const render_block *b = &ps->blocks[ps->vis[k]];
        worker_stats *s = &ps->ws[plan->worker[ps->vis[k]]];
        s->splat_ms += b->splat_ms;
        s->splats += b->splats;
        s->culled += b->culled;
    }
    if (st) {
        double wsplat[RENDER_MAX_WORKERS], wcomp[RENDER_MAX_WORKERS];
        double tsplat[RENDER_MAX_WORKERS], tearly[RENDER_MAX_WORKERS], tlate[RENDER_MAX_WORKERS],
            tcomm[RENDER_MAX_WORKERS];
        uint64_t splats = 0, culled = 0, bytes = 0;
        for (int t = 0; t < T; t++) {
            tsplat[t] = ps->th[t].splat_ms;
            tearly[t] = tlate[t] = 0;
        }
        for (int w = 0; w < P; w++) {
            const worker_stats *s = &ps->ws[w];
            wsplat[w] = s->splat_ms;
            wcomp[w] = s->comp_early_ms + s->comp_late_ms;
            st->worker_splats[w] = s->splats;
            splats += s->splats;
            culled += s->culled;
        }
        for (int i = 0; i < ps->nlocal; i++) { /* this process's threads' time (drain) */
            tearly[i % T] += ps->ws[ps->local[i]].comp_early_ms;
            tlate[i % T] += ps->ws[ps->local[i]].comp_late_ms;
        }
        double before = 0, after = 0;
        for (int t = 0; t < T; t++) {
            transport_stats ts = tps;
            if (!ps->mpi)
                transport_get_stats(ps->tp, t, &ts);
            tcomm[t] = ps->mpi && t > 0 ? 0 : ts.ms;
            bytes += ps->mpi && t > 0 ? 0 : ts.bytes;
            before = ps->th[t].before_ms > before ? ps->th[t].before_ms : before;
            after = ps->th[t].after_ms > after ? ps->th[t].after_ms : after;
        }
        /* set-up: par_begin's own, the renderer's serial steps between the
         * calls, and the tables built on the pool */
        st->setup_ms = t_run - ps->t_begin + before;
        st->splat_ms = max_of(tsplat, T);
        /* Rank 0 only serving splats nothing: the slowest rank's instead */
        for (int r = 0; ps->mpi && ps->first && r < ps->rank_rows; r++)
            if (ps->rank_row[RANK_FIGS * r] > st->splat_ms)
                st->splat_ms = ps->rank_row[RANK_FIGS * r];
        st->splat_imbalance_pct = imbalance(wsplat, P);
        st->splat_count_imbalance_pct = assign_imbalance_pct(st->worker_splats, P);
        st->local_composite_ms = max_of(tearly, T);
        st->final_composite_ms = max_of(tlate, T) + after;
        st->final_imbalance_pct = imbalance(wcomp, P);
        st->communication_ms = max_of(tcomm, T);
        st->communication_bytes = bytes;
        st->splats = splats;
        st->culled = culled;
        st->workers = P;
        st->threads = T;
        st->blocks = nb;
        st->ranks = ps->mpi ? ps->rank_rows : 0;
        st->rank_first = ps->mpi ? ps->first : 0;
        for (int r = 0; r < st->ranks; r++) {
            const double *row = ps->rank_row + RANK_FIGS * r;
            st->rank_splat_ms[r] = row[0];
            st->rank_final_ms[r] = row[1];
            st->rank_comm_ms[r] = row[2];
            st->rank_splats[r] = (uint64_t)row[3];
            st->rank_comm_bytes[r] = (uint64_t)row[4];
            st->rank_read_bytes[r] = (uint64_t)row[5];
            st->rank_volume_bytes[r] = (uint64_t)row[6];
            st->rank_slices[r] = (int)row[7];
            st->rank_slab_runs[r] = (int)row[8];
            st->rank_home_bytes[r] = (uint64_t)row[9];
            st->rank_count_ms[r] = row[10];
        }
    }
    return 0;
}

void par_set_screen_memory(par_state *ps, struct screen_memory *m, pthread_mutex_t *lock)
{
    ps->band_mem = m && lock ? m : NULL;
    ps->band_lock = lock;
}

void par_set_mpi(par_state *ps, int on)
{
    ps->mpi = on && mpi_frame_on();
}

void par_prewake(par_state *ps)
{
    worker_pool_prewake(ps->pool);
}
