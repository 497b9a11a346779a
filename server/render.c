/* The renderer: parameters, the classification cache, per-frame tables and
 * the dispatch to the splatter (per block, server/splat.c) or the SLICE
 * reference (server/slice_ref.c), then the final image (server/resample.c).
 * See docs/design.md, "The renderer". */
#include "server/render.h"

#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

#include "server/classify.h"
#include "server/colormap.h"
#include "server/footprint.h"
#include "server/lod.h"
#include "server/parallel.h"
#include "server/resample.h"
#include "server/shade.h"
#include "server/slice_ref.h"
#include "server/splat.h"
#include "server/view.h"
#include "shared/timing.h"

/* Splat-image density under magnification: pixels per voxel (smallest
 * spacing) at QUALITY 1.  Quality is bounded by the data: a finer splat
 * image than this only draws bigger footprints of the same kernel. */
#define SPLAT_PIXELS_PER_VOXEL 1.0
#define SPLAT_MAX_PIXELS (2048 * 2048) /* the splat image's cap (memory) */
#define ERT_ALPHA 0.98f                /* early ray termination (splatting) */
#define SLICE_STOP_ALPHA 0.999f        /* the reference goes further */
#define SLICE_STEP 0.5                 /* reference step in units, at QUALITY 1 */
#define CLS_CACHE_ENTRIES 4 /* a few volumes, or one at several levels of detail */
#define MAX_BLOCKS (RENDER_MAX_WORKERS * 64)

/* ---- classification cache -------------------------------------------------
 * Level 1, per (volume, spacing): every voxel's colour index and normal
 * code.  Level 2, per opacity setting (alpha band or ISO): the per-unit
 * opacity of every index, ISO codes, and lazily per sheet axis the lists of
 * non-transparent voxels (and the SLICE cell map).  The colour band and the
 * lights are applied per frame through 4096- and 16k-entry tables, so
 * changing them rebuilds nothing. */
typedef struct cls_entry {
    int used;
    uint64_t last_use;
    uint64_t vol_id;
    int n[3];
    double spacing[3];
    cls_range range;
    uint16_t *tf, *nrm;
    /* level 2 */
    int have_opacity;
    int nalpha;
    tf_alpha_point alpha[TF_MAX_POINTS];
    bool iso_on;
    double iso_value, iso_width, iso_opacity;
    float unit_alpha[CLS_LUT_SIZE]; /* opacity per unit length, by opacity index */
    double log_clear[CLS_LUT_SIZE]; /* log(1 - unit_alpha): the per-frame correction's input */
    uint8_t keep[CLS_LUT_SIZE];     /* opacity index is not transparent */
    uint16_t *acode;                /* ISO: per-voxel opacity index; NULL: = tf */
    splat_list list[3];
    int list_ready[3];
    uint8_t *cells;                 /* SLICE empty-cell map, lazily */
} cls_entry;

/* A coarse copy of a volume for low QUALITY (lod.h). */
typedef struct lod_entry {
    uint64_t src_id;
    volume *v;
} lod_entry;

struct render_context {
    pthread_mutex_t lock;
    int max_threads;
    uint64_t clock;
    cls_entry cache[CLS_CACHE_ENTRIES];
    lod_entry lod[LOD_MAX_LEVEL + 1]; /* [level], for the last volume asked */
    /* per-frame tables */
    float rgb[CLS_LUT_SIZE][4];     /* (r, g, b, 0) */
    float alpha[CLS_LUT_SIZE];
    float alpha_half[CLS_LUT_SIZE]; /* for half the sample distance */
    shade_table *shade;
    footprint fp;
    /* splatting */
    render_block *blocks;
    render_block **order;
    int nblocks_alloc;
    splat_scratch scratch;
    float *accum;
    size_t accum_cap;
    /* SLICE and the final image */
    float *slice_img;
    size_t slice_cap;
    resample_buffers resample;
    par_state *par;                 /* the parallel splatter (P > 1), its pool */
    /* P > 1: what the frame's threads fill besides splatting (the stages) */
    struct {
        const cls_entry *e;
        const render_params *p;
        double sample_units;
        int shading;
        atomic_int next_chunk[2];   /* stage_tables: tables and profiles, stamps */
        atomic_int done_chunk[2];   /* ... and how many of them are complete */
    } job;
    pool_barrier stage_sync;        /* within a stage */
};

static void opacity_free(cls_entry *e)
{
    for (int a = 0; a < 3; a++) {
        splat_list_free(&e->list[a]);
        e->list_ready[a] = 0;
    }
    free(e->acode);
    free(e->cells);
    e->acode = NULL;
    e->cells = NULL;
    e->have_opacity = 0;
}

static void entry_free(cls_entry *e)
{
    opacity_free(e);
    free(e->tf);
    free(e->nrm);
    memset(e, 0, sizeof *e);
}

static int same_opacity(const cls_entry *e, const render_params *p)
{
    if (!e->have_opacity || e->iso_on != p->iso_on)
        return 0;
    if (p->iso_on)
        return e->iso_value == p->iso_value && e->iso_width == p->iso_width &&
               e->iso_opacity == p->iso_opacity;
    return e->nalpha == p->nalpha &&
           memcmp(e->alpha, p->alpha, sizeof p->alpha[0] * (size_t)p->nalpha) == 0;
}

static int build_voxel_codes(cls_entry *e, const volume *v, const double spacing[3], sp_err *err)
{
    size_t n = (size_t)v->nx * v->ny * v->nz;
    e->tf = malloc(n * sizeof *e->tf);
    e->nrm = malloc(n * sizeof *e->nrm);
    if (!e->tf || !e->nrm)
        return sp_fail(err, SP_TOO_LARGE, "not enough memory to classify the volume");
    cls_range_init(&e->range, v->min, v->max);
    for (size_t i = 0; i < n; i++)
        e->tf[i] = v->valid[i] && isfinite(v->value[i]) ? cls_index(&e->range, v->value[i])
                                                        : CLS_EMPTY;
    shade_normals(v, spacing, e->nrm);
    return 0;
}

static int build_opacity(cls_entry *e, const volume *v, const render_params *p, double unit,
                         sp_err *err)
{
    opacity_free(e);
    if (p->iso_on) {
        /* Levoy 1988: the opacity depends on the gradient magnitude, so it is
         * a per-voxel code rather than a function of the value. */
        size_t n = (size_t)v->nx * v->ny * v->nz;
        e->acode = malloc(n * sizeof *e->acode);
        if (!e->acode)
            return sp_fail(err, SP_TOO_LARGE, "not enough memory to classify the volume");
        double av = p->iso_opacity;
        size_t i = 0;
        for (int z = 0; z < v->nz; z++)
            for (int y = 0; y < v->ny; y++)
                for (int x = 0; x < v->nx; x++, i++) {
                    e->acode[i] = 0;
                    if (!v->valid[i] || !isfinite(v->value[i]) || !(av > 0))
                        continue;
                    double g[3];
                    shade_gradient_at(v, e->spacing, x, y, z, g);
                    double gmag = sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]) * unit;
                    double a = cls_iso_opacity(v->value[i], gmag, p->iso_value, p->iso_width, av);
                    e->acode[i] = (uint16_t)lrint(a / av * CLS_ISO_LEVELS);
                }
        cls_iso_table(av, e->unit_alpha);
    } else {
        cls_alpha_table(p->alpha, p->nalpha, &e->range, e->unit_alpha);
    }
    for (int k = 0; k < CLS_LUT_SIZE; k++)
        e->keep[k] = e->unit_alpha[k] > 0;
    cls_log_clear_table(e->unit_alpha, CLS_LUT_SIZE, e->log_clear);
    e->nalpha = p->nalpha;
    memcpy(e->alpha, p->alpha, sizeof e->alpha);
    e->iso_on = p->iso_on;
    e->iso_value = p->iso_value;
    e->iso_width = p->iso_width;
    e->iso_opacity = p->iso_opacity;
    e->have_opacity = 1;
    return 0;
}

/* The classification of v under p, built or rebuilt as needed. */
static int classification(render_context *ctx, const volume *v, const render_params *p,
                          double unit, cls_entry **out, sp_err *err)
{
    cls_entry *e = NULL, *lru = &ctx->cache[0];
    for (int k = 0; k < CLS_CACHE_ENTRIES; k++) {
        cls_entry *c = &ctx->cache[k];
        if (c->used && c->vol_id == v->id && c->n[0] == v->nx && c->n[1] == v->ny &&
            c->n[2] == v->nz && memcmp(c->spacing, p->spacing, sizeof c->spacing) == 0) {
            e = c;
            break;
        }
        if (!c->used || (lru->used && c->last_use < lru->last_use))
            lru = c;
    }
    if (!e) {
        e = lru;
        entry_free(e);
        e->vol_id = v->id;
        e->n[0] = v->nx;
        e->n[1] = v->ny;
        e->n[2] = v->nz;
        memcpy(e->spacing, p->spacing, sizeof e->spacing);
        int rc = build_voxel_codes(e, v, p->spacing, err);
        if (rc) {
            entry_free(e);
            return rc;
        }
        e->used = 1;
    }
    e->last_use = ++ctx->clock;
    if (!same_opacity(e, p)) {
        int rc = build_opacity(e, v, p, unit, err);
        if (rc) {
            entry_free(e);
            return rc;
        }
    }
    *out = e;
    return 0;
}

static int entry_list(cls_entry *e, int axis, sp_err *err)
{
    if (e->list_ready[axis])
        return 0;
    int rc = splat_list_build(&e->list[axis], axis, e->n, e->tf, e->nrm, e->acode, e->keep, err);
    if (rc)
        return rc;
    e->list_ready[axis] = 1;
    return 0;
}

static int entry_cells(cls_entry *e, sp_err *err)
{
    if (e->cells)
        return 0;
    size_t n = 1;
    for (int a = 0; a < 3; a++)
        n *= (size_t)(e->n[a] > 1 ? e->n[a] - 1 : 1);
    e->cells = malloc(n);
    if (!e->cells)
        return sp_fail(err, SP_TOO_LARGE, "not enough memory for the reference renderer");
    slice_cells(e->n, e->tf, e->acode, e->keep, e->cells);
    return 0;
}

/* ---- context ----------------------------------------------------------------- */

render_context *render_context_new(int max_threads)
{
    render_context *ctx = calloc(1, sizeof *ctx);
    if (!ctx)
        return NULL;
    ctx->shade = malloc(sizeof *ctx->shade);
    if (!ctx->shade || pthread_mutex_init(&ctx->lock, NULL) != 0) {
        free(ctx->shade);
        free(ctx);
        return NULL;
    }
    if (pool_barrier_init(&ctx->stage_sync) != 0) {
        pthread_mutex_destroy(&ctx->lock);
        free(ctx->shade);
        free(ctx);
        return NULL;
    }
    shade_table_init(ctx->shade);
    footprint_init(&ctx->fp);
    ctx->max_threads = max_threads < 1 ? 1 : max_threads;
    ctx->par = par_new(ctx->max_threads);
    if (!ctx->par) {
        render_context_free(ctx);
        return NULL;
    }
    return ctx;
}

void render_context_free(render_context *ctx)
{
    if (!ctx)
        return;
    for (int k = 0; k < CLS_CACHE_ENTRIES; k++)
        entry_free(&ctx->cache[k]);
    for (int k = 0; k <= LOD_MAX_LEVEL; k++)
        volume_free(ctx->lod[k].v);
    for (int k = 0; k < ctx->nblocks_alloc; k++)
        render_block_free(&ctx->blocks[k]);
    free(ctx->blocks);
    free(ctx->order);
    splat_scratch_free(&ctx->scratch);
    footprint_free(&ctx->fp);
    free(ctx->shade);
    free(ctx->accum);
    free(ctx->slice_img);
    resample_free(&ctx->resample);
    par_free(ctx->par);
    pool_barrier_destroy(&ctx->stage_sync);
    pthread_mutex_destroy(&ctx->lock);
    free(ctx);
}

/* ---- defaults ------------------------------------------------------------------ */

void render_params_default(render_params *p, const volume *v)
{
    memset(p, 0, sizeof *p);
    p->width = p->height = 512;
    p->zoom = 1;
    for (int a = 0; a < 3; a++)
        p->spacing[a] = v && v->spacing[a] > 0 ? v->spacing[a] : 1.0;
    float lo = v ? v->min : 0.0f, hi = v ? v->max : 1.0f;
    if (!(hi > lo))
        hi = lo + 1.0f;
    p->ncolor = colormap_preset("gray", lo, hi, p->color, TF_MAX_POINTS);
    /* A ramp: transparent at the minimum, 0.4 per unit of length at the
     * maximum.  Typical volumes show their structure through a fog of low
     * values that stays faint. */
    p->nalpha = 2;
    p->alpha[0] = (tf_alpha_point){lo, 0.0f};
    p->alpha[1] = (tf_alpha_point){hi, 0.4f};
    p->iso_on = false;
    p->iso_value = 0.5 * ((double)lo + (double)hi);
    p->iso_width = 1.0;
    p->iso_opacity = 0.8;
    p->shade_on = true;
    p->ka = 0.3;
    p->kd = 0.6;
    p->ks = 0.3;
    p->shininess = 20;
    /* Two lights on opposite sides of the viewing axis: a key light from the
     * upper left and a weaker fill light from the lower right, both in front. */
    const double key[3] = {-0.5, 0.5, 1.0}, fill[3] = {0.5, -0.5, 1.0};
    double len = sqrt(1.5);
    for (int a = 0; a < 3; a++) {
        p->light[0].dir[a] = key[a] / len;
        p->light[1].dir[a] = fill[a] / len;
    }
    p->light[0].intensity = 0.8;
    p->light[1].intensity = 0.4;
    p->clip_on = false;
    p->clip_n[2] = 1;
    p->quality = 1;
    p->kernel = KERNEL_GAUSS;
    p->renderer = RENDERER_SPLAT;
    p->workers = 1;
    p->blocks_per_worker = 1;
}

static int check_params(const volume *v, const render_params *p, sp_err *err)
{
    if (!v || !v->value || !v->valid || v->nx < 1 || v->ny < 1 || v->nz < 1)
        return sp_fail(err, SP_CONFLICT, "no volume to render");
    if (p->width < 1 || p->height < 1 || p->width > 4096 || p->height > 4096)
        return sp_fail(err, SP_TOO_LARGE, "image size %dx%d outside 1..4096", p->width, p->height);
    if (!(p->zoom > 0) || !isfinite(p->zoom) || !isfinite(p->pan_x) || !isfinite(p->pan_y) ||
        !isfinite(p->azimuth) || !isfinite(p->elevation) || !isfinite(p->roll))
        return sp_fail(err, SP_BAD_REQUEST, "bad view parameters");
    for (int a = 0; a < 3; a++)
        if (!(p->spacing[a] > 0) || !isfinite(p->spacing[a]))
            return sp_fail(err, SP_BAD_REQUEST, "spacing must be positive");
    if (!(p->quality >= 0.25 && p->quality <= 4))
        return sp_fail(err, SP_BAD_REQUEST, "quality must be in 0.25..4");
    if (p->ncolor < 1 || p->ncolor > TF_MAX_POINTS || p->nalpha < 1 || p->nalpha > TF_MAX_POINTS)
        return sp_fail(err, SP_BAD_REQUEST, "colour and alpha bands need 1..%d points",
                       TF_MAX_POINTS);
    if (p->kernel != KERNEL_GAUSS && p->kernel != KERNEL_BOX && p->kernel != KERNEL_TENT)
        return sp_fail(err, SP_BAD_REQUEST, "unknown kernel");
    if (p->renderer != RENDERER_SPLAT && p->renderer != RENDERER_SLICE)
        return sp_fail(err, SP_BAD_REQUEST, "unknown renderer");
    if (p->iso_on && !(p->iso_width > 0))
        return sp_fail(err, SP_BAD_REQUEST, "ISO width must be positive");
    return 0;
}

static int grow_floats(float **p, size_t *cap, size_t need)
{
    if (need <= *cap)
        return 0;
    float *q = malloc(need * sizeof *q);
    if (!q)
        return -1;
    free(*p);
    *p = q;
    *cap = need;
    return 0;
}

/* ---- per-frame tables ---------------------------------------------------------- */

/* Entries [i0, i1) of the colour, opacity and (after shade_prepare)
 * shading tables, as one index range over the three (TABLE_ENTRIES). */
#define TABLE_ENTRIES(shading) (2 * CLS_LUT_SIZE + ((shading) ? SHADE_CODES : 0))

static void tables_range(render_context *ctx, const cls_entry *e, const render_params *p,
                         double sample_units, int i0, int i1)
{
    for (int part = 0, base = 0; part < 3 && i0 < i1; part++) {
        int n = part < 2 ? CLS_LUT_SIZE : SHADE_CODES;
        int a = i0 - base, b = i1 - base;
        a = a < 0 ? 0 : a;
        b = b > n ? n : b;
        if (a < b) {
            if (part == 0) {
                cls_color_table_range(p->color, p->ncolor, &e->range, ctx->rgb, a, b);
            } else if (part == 1) {
                cls_correct_table_log(e->log_clear + a, b - a, sample_units, ctx->alpha + a);
                /* 1 - (1 - a')^(1/2): the same opacity over half the distance */
                for (int i = a; i < b; i++)
                    ctx->alpha_half[i] = 1.0f - sqrtf(1.0f - ctx->alpha[i]);
            } else {
                shade_fill(ctx->shade, a, b);
            }
        }
        base += n;
    }
}

static void frame_tables(render_context *ctx, const cls_entry *e, const render_params *p,
                         const view_xform *vx, double sample_units, int want_shading)
{
    int shading = want_shading && p->shade_on;
    if (shading)
        shade_prepare(ctx->shade, p, vx);
    tables_range(ctx, e, p, sample_units, 0, TABLE_ENTRIES(shading));
}

/* P > 1, the stages on the frame's threads (parallel.h): the tables and
 * footprint stamps, then the final image.  The work is cut into chunks that
 * the threads take in turn from shared counters (a slower core does less):
 * the tables and both footprint profiles, then, once all are filled, the
 * stamps.  Threads wait for chunks to be *done*, not for each other: a
 * thread that wakes late (~0.1 ms on this VM) finds the work done and
 * holds nobody up. */
#define TABLE_CHUNK 512
#define STAMP_CHUNK 4

/* Spins until *done reaches n (chunks other threads are finishing). */
static void wait_chunks(atomic_int *done, int n)
{
    for (unsigned k = 0; atomic_load_explicit(done, memory_order_acquire) < n; k++)
        if (k % 64 == 63)
            sched_yield();
}

static void stage_tables(void *arg, int t, int T)
{
    render_context *ctx = arg;
    const int ntab = TABLE_ENTRIES(ctx->job.shading), nprof = 2 * FP_PROFILE_ENTRIES;
    const int nchunk = (ntab + nprof + TABLE_CHUNK - 1) / TABLE_CHUNK;
    const int nstamp = (FP_STAMPS + STAMP_CHUNK - 1) / STAMP_CHUNK;
    for (;;) {
        int a = TABLE_CHUNK * atomic_fetch_add_explicit(&ctx->job.next_chunk[0], 1,
                                                        memory_order_relaxed);
        if (a >= ntab + nprof)
            break;
        int b = a + TABLE_CHUNK;
        if (a < ntab)
            tables_range(ctx, ctx->job.e, ctx->job.p, ctx->job.sample_units, a,
                         b < ntab ? b : ntab);
        if (b > ntab)
            footprint_fill_profile(&ctx->fp, a > ntab ? a - ntab : 0,
                                   b - ntab < nprof ? b - ntab : nprof);
        atomic_fetch_add_explicit(&ctx->job.done_chunk[0], 1, memory_order_release);
    }
    wait_chunks(&ctx->job.done_chunk[0], nchunk); /* the stamps read both profiles */
    for (;;) {
        int a = STAMP_CHUNK * atomic_fetch_add_explicit(&ctx->job.next_chunk[1], 1,
                                                        memory_order_relaxed);
        if (a >= FP_STAMPS)
            break;
        footprint_fill(&ctx->fp, a, a + STAMP_CHUNK < FP_STAMPS ? a + STAMP_CHUNK : FP_STAMPS);
        atomic_fetch_add_explicit(&ctx->job.done_chunk[1], 1, memory_order_release);
    }
    wait_chunks(&ctx->job.done_chunk[1], nstamp); /* everything a block reads */
    (void)t;
    (void)T;
}

static void stage_final_image(void *arg, int t, int T)
{
    render_context *ctx = arg;
    resample_run(&ctx->resample, t, T, &ctx->stage_sync);
}

/* ---- SPLAT ----------------------------------------------------------------------- */


/* The coarse copy of v at a level of detail (built once, kept for the last
 * volume). */
static int lod_volume(render_context *ctx, const volume *v, int level, const volume **out,
                      sp_err *err)
{
    lod_entry *l = &ctx->lod[level];
    if (!l->v || l->src_id != v->id) {
        volume_free(l->v);
        l->v = lod_downsample(v, level);
        l->src_id = v->id;
        if (!l->v)
            return sp_fail(err, SP_TOO_LARGE, "not enough memory for a coarse copy of the volume");
    }
    *out = l->v;
    return 0;
}

/* Splats v, or its coarse copy at QUALITY's level of detail.  The camera
 * vx is always that of the full volume; coarse voxel G sits at fine grid
 * position k G + (k - 1) / 2, k = 2^level. */
static int render_splat(render_context *ctx, const volume *v, const render_params *p,
                        const view_xform *vx, uint8_t *out, render_stats *st, double t_start,
                        sp_err *err)
{
    int level = lod_level(p->quality, v), rc;
    const double lk = (double)(1 << level), shift = 0.5 * (lk - 1);
    const volume *lv = v;
    render_params lp = *p; /* the parameters as seen on the level's grid */
    if (level > 0) {
        if ((rc = lod_volume(ctx, v, level, &lv, err)))
            return rc;
        for (int a = 0; a < 3; a++)
            lp.spacing[a] = p->spacing[a] * lk;
        /* n.p >= d with p = k G + shift  <=>  (k n).G >= d - shift (n.1) */
        lp.clip_d = p->clip_d - shift * (p->clip_n[0] + p->clip_n[1] + p->clip_n[2]);
        for (int a = 0; a < 3; a++)
            lp.clip_n[a] = p->clip_n[a] * lk;
    }
    cls_entry *e;
    double t_cls = now_ms();
    if ((rc = classification(ctx, lv, &lp, vx->unit, &e, err)))
        return rc;
    if (st)
        st->classify_ms += now_ms() - t_cls;
    double slice_dist;
    int axis = view_major_axis(vx, &slice_dist);
    const double sample_units = lk * slice_dist / vx->unit;
    /* P > 1: the tables are filled on the pool (stage_tables) */
    const int parallel = p->workers > 1;
    if (!parallel)
        frame_tables(ctx, e, p, vx, sample_units, 1);
    else if (p->shade_on)
        shade_prepare(ctx->shade, p, vx);
    if ((rc = entry_list(e, axis, err)))
        return rc;

    /* The splat image: at the output's resolution, but no finer than
     * SPLAT_PIXELS_PER_VOXEL per voxel (magnification), times QUALITY. */
    double s_out = vx->scale;
    double s_data = SPLAT_PIXELS_PER_VOXEL / vx->unit;
    double r = p->quality * (s_out < s_data ? s_out : s_data) / s_out;
    double area = (double)p->width * p->height * r * r;
    if (area > SPLAT_MAX_PIXELS)
        r *= sqrt(SPLAT_MAX_PIXELS / area);
    int bw = (int)ceil(p->width * r - 1e-9), bh = (int)ceil(p->height * r - 1e-9);
    if (bw < 1)
        bw = 1;
    if (bh < 1)
        bh = 1;

    splat_frame f;
    memset(&f, 0, sizeof f);
    f.list = &e->list[axis];
    f.axis = axis;
    f.ax_row = e->list[axis].ax_row;
    f.ax_col = e->list[axis].ax_col;
    f.buf_w = bw;
    f.buf_h = bh;
    double g0[3] = {shift, shift, shift}, X0, Y0;
    view_project(vx, g0, &X0, &Y0, &f.depth_org);
    f.org[0] = X0 * r;
    f.org[1] = Y0 * r;
    for (int a = 0; a < 3; a++) {
        double dX, dY, dd;
        view_axis_step(vx, a, &dX, &dY, &dd);
        f.step[a][0] = lk * dX * r;
        f.step[a][1] = lk * dY * r;
        f.depth_step[a] = lk * dd;
    }
    /* Front to back: the nearest slice first; depth grows toward the eye. */
    f.reverse = f.depth_step[axis] > 0;
    const double m[2][2] = {{f.step[f.ax_col][0], f.step[f.ax_row][0]},
                            {f.step[f.ax_col][1], f.step[f.ax_row][1]}};
    if ((rc = parallel ? footprint_setup(&ctx->fp, p->kernel, m, err)
                       : footprint_build(&ctx->fp, p->kernel, m, err)))
        return rc;
    f.fp = &ctx->fp;
    f.rgb = (const float(*)[4])ctx->rgb;
    f.alpha = ctx->alpha;
    f.alpha_end = ctx->alpha_half;
    f.end_lo = 0;
    f.end_hi = e->n[axis] - 1;
    f.lit = p->shade_on ? (const float(*)[2])ctx->shade->lit : NULL;
    /* A band whose every point is gray interpolates to a gray table, entry
     * by entry the same operations on equal numbers (cls_color_table). */
    f.gray = 1;
    for (int k = 0; k < p->ncolor; k++)
        f.gray &= p->color[k].r == p->color[k].g && p->color[k].g == p->color[k].b;
    f.clip_on = lp.clip_on;
    memcpy(f.clip_n, lp.clip_n, sizeof f.clip_n);
    f.clip_d = lp.clip_d;
    /* The domain [0, n-1] of the full volume, in the level's grid. */
    const int nfull[3] = {v->nx, v->ny, v->nz};
    for (int a = 0; a < 3; a++) {
        f.dom_lo[a] = (0 - shift) / lk;
        f.dom_hi[a] = (nfull[a] - 1 - shift) / lk;
    }
    f.ert_alpha = ERT_ALPHA;

    /* P > 1: the parallel splatter (server/parallel.c) splats and
     * composites the blocks on the worker pool and hands back the window. */
    if (parallel) {
        double t_par = now_ms();
        par_window pw;
        if ((rc = par_begin(ctx->par, &f, e->n, p, &pw, err)) ||
            (rc = resample_prepare(&ctx->resample, pw.px, pw.x0, pw.y0, pw.w, pw.h, r, p->width,
                                   p->height, p->background, out, pw.threads, err)))
            return rc;
        ctx->job.e = e;
        ctx->job.p = p;
        ctx->job.sample_units = sample_units;
        ctx->job.shading = p->shade_on;
        atomic_store_explicit(&ctx->job.next_chunk[0], 0, memory_order_relaxed);
        atomic_store_explicit(&ctx->job.next_chunk[1], 0, memory_order_relaxed);
        atomic_store_explicit(&ctx->job.done_chunk[0], 0, memory_order_relaxed);
        atomic_store_explicit(&ctx->job.done_chunk[1], 0, memory_order_relaxed);
        const par_stages stages = {stage_tables, stage_final_image, ctx};
        if ((rc = par_run(ctx->par, &stages, st, err)))
            return rc;
        footprint_finish(&ctx->fp);
        if (st)
            st->setup_ms += t_par - t_start;
        return 0;
    }

    /* Blocks: P x R of them (here P = 1), splatted one after the other,
     * front to back: each is composited under the
     * frame as soon as it is done, and the frame's opacity so far closes
     * pixels for the blocks behind (early termination across blocks).  The
     * parallel renderer hands the same blocks to workers instead. */
    int want = splat_block_count(e->n, p->workers, p->blocks_per_worker, MAX_BLOCKS);
    if (want > ctx->nblocks_alloc) {
        render_block *nbl = realloc(ctx->blocks, (size_t)want * sizeof *nbl);
        if (!nbl)
            return sp_fail(err, SP_INTERNAL, "out of memory for blocks");
        memset(nbl + ctx->nblocks_alloc, 0, (size_t)(want - ctx->nblocks_alloc) * sizeof *nbl);
        ctx->blocks = nbl;
        render_block **no = realloc(ctx->order, (size_t)want * sizeof *no);
        if (!no)
            return sp_fail(err, SP_INTERNAL, "out of memory for blocks");
        ctx->order = no;
        ctx->nblocks_alloc = want;
    }
    int nb = splat_layout_blocks(e->n, want, ctx->blocks);
    int ux0 = bw, uy0 = bh, ux1 = 0, uy1 = 0;
    for (int k = 0; k < nb; k++) {
        render_block *b = &ctx->blocks[k];
        splat_block_bounds(&f, b);
        ctx->order[k] = b;
        if (b->x1 > b->x0 && b->y1 > b->y0) {
            ux0 = b->x0 < ux0 ? b->x0 : ux0;
            uy0 = b->y0 < uy0 ? b->y0 : uy0;
            ux1 = b->x1 > ux1 ? b->x1 : ux1;
            uy1 = b->y1 > uy1 ? b->y1 : uy1;
        }
    }
    splat_sort_blocks(ctx->order, nb);
    int uw = ux1 > ux0 ? ux1 - ux0 : 0, uh = uy1 > uy0 ? uy1 - uy0 : 0;
    if (grow_floats(&ctx->accum, &ctx->accum_cap, (size_t)(uw ? uw : 1) * (uh ? uh : 1) * 4))
        return sp_fail(err, SP_INTERNAL, "out of memory for the frame");
    if (nb > 1) {
        memset(ctx->accum, 0, (size_t)uw * uh * 4 * sizeof(float));
        f.occlusion = ctx->accum;
        f.occ_x0 = ux0;
        f.occ_y0 = uy0;
        f.occ_w = uw;
        f.occ_h = uh;
    }
    double t_setup = now_ms(), composite_ms = 0;
    uint64_t splats = 0;
    for (int k = 0; k < nb; k++) {
        render_block *b = ctx->order[k];
        if (p->cancel && atomic_load(p->cancel))
            return sp_fail(err, RENDER_CANCELLED, "render cancelled");
        if ((rc = splat_block(&f, b, &ctx->scratch, err)))
            return rc;
        splats += b->splats;
        if (nb > 1) {
            double tc = now_ms();
            splat_composite_blocks(&ctx->order[k], 1, ctx->accum, ux0, uy0, uw, uh);
            composite_ms += now_ms() - tc;
        }
    }
    double t_splat = now_ms() - composite_ms;
    /* One block: its sub-image is the frame. */
    const float *frame = nb == 1 ? ctx->blocks[0].img : ctx->accum;
    double t_comp = now_ms();
    if ((rc = resample_to_output(&ctx->resample, frame, ux0, uy0, uw, uh, r, p->width, p->height,
                                 p->background, out, err)))
        return rc;
    double t_end = now_ms();
    if (st) {
        st->setup_ms = t_setup - t_start;
        st->splat_ms = t_splat - t_setup;
        st->local_composite_ms = composite_ms;
        st->final_composite_ms = t_end - t_comp;
        st->splats = splats;
        st->workers = 1;
        st->blocks = nb;
        st->worker_splats[0] = splats;
    }
    return 0;
}

/* ---- SLICE ----------------------------------------------------------------------- */

static void slice_setup(render_context *ctx, cls_entry *e, const render_params *p,
                        const view_xform *vx, int shading, slice_input *in)
{
    double step_units = SLICE_STEP / p->quality;
    frame_tables(ctx, e, p, vx, step_units, shading);
    memset(in, 0, sizeof *in);
    in->vx = vx;
    memcpy(in->n, e->n, sizeof in->n);
    in->tf = e->tf;
    in->nrm = e->nrm;
    in->acode = e->acode;
    in->cell_empty = e->cells;
    in->rgb = (const float(*)[4])ctx->rgb;
    in->alpha = ctx->alpha;
    in->lit = shading && p->shade_on ? (const float(*)[2])ctx->shade->lit : NULL;
    in->step = step_units * vx->unit;
    in->clip_on = p->clip_on;
    memcpy(in->clip_n, p->clip_n, sizeof in->clip_n);
    in->clip_d = p->clip_d;
    in->stop_alpha = SLICE_STOP_ALPHA;
}

static int render_slice(render_context *ctx, cls_entry *e, const render_params *p,
                        const view_xform *vx, uint8_t *out, render_stats *st, double t_start,
                        sp_err *err)
{
    int rc = entry_cells(e, err);
    if (rc)
        return rc;
    slice_input in;
    slice_setup(ctx, e, p, vx, 1, &in);
    size_t n = (size_t)p->width * p->height * 4;
    if (grow_floats(&ctx->slice_img, &ctx->slice_cap, n))
        return sp_fail(err, SP_INTERNAL, "out of memory for the frame");
    double t_setup = now_ms();
    slice_render(&in, ctx->slice_img);
    double t_render = now_ms();
    if ((rc = resample_to_output(&ctx->resample, ctx->slice_img, 0, 0, p->width, p->height, 1.0,
                                 p->width, p->height, p->background, out, err)))
        return rc;
    if (st) {
        st->setup_ms = t_setup - t_start;
        st->splat_ms = t_render - t_setup;
        st->final_composite_ms = now_ms() - t_render;
        st->workers = 1;
        st->blocks = 1;
    }
    return 0;
}

/* ---- public calls -------------------------------------------------------------- */

int render_frame(render_context *ctx, const volume *v, const render_params *p, uint8_t *out,
                 render_stats *st, sp_err *err)
{
    int rc = check_params(v, p, err);
    if (rc)
        return rc;
    if (!ctx || !out)
        return sp_fail(err, SP_INTERNAL, "render: no context or output");
    render_stats local;
    memset(&local, 0, sizeof local);
    pthread_mutex_lock(&ctx->lock);
    double t0 = now_ms();
    if (p->renderer == RENDERER_SPLAT && p->workers > 1)
        par_prewake(ctx->par);
    view_xform vx;
    view_setup(&vx, p, v->nx, v->ny, v->nz);
    if (p->renderer == RENDERER_SLICE) {
        cls_entry *e;
        rc = classification(ctx, v, p, vx.unit, &e, err);
        double t1 = now_ms();
        local.classify_ms = t1 - t0;
        if (!rc)
            rc = render_slice(ctx, e, p, &vx, out, &local, t1, err);
    } else {
        rc = render_splat(ctx, v, p, &vx, out, &local, t0, err);
        local.setup_ms -= local.classify_ms;
    }
    local.total_ms = now_ms() - t0;
    pthread_mutex_unlock(&ctx->lock);
    if (st)
        *st = local;
    return rc;
}

/* Trilinear interpolation of the valid values around grid point g. */
static float probe_value(const volume *v, const double g[3])
{
    const int n[3] = {v->nx, v->ny, v->nz};
    int i[3];
    double f[3];
    for (int a = 0; a < 3; a++) {
        double fl = floor(g[a]);
        int k = (int)fl;
        k = k < 0 ? 0 : k > n[a] - 1 ? n[a] - 1 : k;
        i[a] = k;
        f[a] = g[a] - k;
        f[a] = f[a] < 0 ? 0 : f[a] > 1 ? 1 : f[a];
    }
    double sum = 0, wsum = 0;
    for (int q = 0; q < 8; q++) {
        int c[3];
        double w = 1;
        for (int a = 0; a < 3; a++) {
            int up = (q >> a) & 1;
            c[a] = i[a] + up;
            if (c[a] > n[a] - 1)
                c[a] = n[a] - 1;
            w *= up ? f[a] : 1 - f[a];
        }
        size_t idx = (size_t)c[0] + (size_t)n[0] * ((size_t)c[1] + (size_t)n[1] * c[2]);
        if (w > 0 && v->valid[idx]) {
            sum += w * v->value[idx];
            wsum += w;
        }
    }
    if (wsum > 0)
        return (float)(sum / wsum);
    /* No valid corner with weight: the nearest valid corner. */
    for (int q = 0; q < 8; q++) {
        int c[3];
        for (int a = 0; a < 3; a++) {
            c[a] = i[a] + ((q >> a) & 1);
            if (c[a] > n[a] - 1)
                c[a] = n[a] - 1;
        }
        size_t idx = (size_t)c[0] + (size_t)n[0] * ((size_t)c[1] + (size_t)n[1] * c[2]);
        if (v->valid[idx])
            return v->value[idx];
    }
    return NAN;
}

int render_probe(render_context *ctx, const volume *v, const render_params *p, int px, int py,
                 probe_result *out, sp_err *err)
{
    int rc = check_params(v, p, err);
    if (rc)
        return rc;
    if (px < 0 || py < 0 || px >= p->width || py >= p->height)
        return sp_fail(err, SP_BAD_REQUEST, "pixel %d %d outside the %dx%d image", px, py,
                       p->width, p->height);
    pthread_mutex_lock(&ctx->lock);
    view_xform vx;
    view_setup(&vx, p, v->nx, v->ny, v->nz);
    cls_entry *e;
    rc = classification(ctx, v, p, vx.unit, &e, err);
    if (!rc)
        rc = entry_cells(e, err);
    int found = 0;
    double g[3] = {0, 0, 0};
    if (!rc) {
        slice_input in;
        slice_setup(ctx, e, p, &vx, 0, &in);
        found = slice_probe(&in, px + 0.5, py + 0.5, 0.5, g);
    }
    pthread_mutex_unlock(&ctx->lock);
    if (rc)
        return rc;
    if (!found)
        return sp_fail(err, SP_NOT_FOUND, "the ray through %d %d never reaches opacity 0.5", px, py);
    out->x = g[0];
    out->y = g[1];
    out->z = g[2];
    out->value = probe_value(v, g);
    return 0;
}
