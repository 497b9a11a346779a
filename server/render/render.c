/* The renderer: parameters, the classification cache, frame workspaces,
 * per-frame tables and the steps of a frame for the splatter (per block,
 * server/render/splat.c) or the SLICE reference (server/render/slice_ref.c),
 * then the final image (server/render/resample.c); the frame entry
 * (server/parallel/render_frame.c) puts them together.  See docs/render.md, "The
 * renderer". */
#include "server/render/renderer.h"

#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "server/render/classify.h"
#include "server/render/clip_face.h"
#include "server/render/colormap.h"
#include "server/render/footprint.h"
#include "server/render/lod.h"
#include "server/render/resample.h"
#include "server/render/shade.h"
#include "server/render/slice_ref.h"
#include "server/render/splat.h"
#include "server/data/vcache.h"
#include "server/render/view.h"
#include "shared/growbuf.h"
#include "shared/timing.h"

/* Splat-image density under magnification: pixels per voxel (smallest
 * spacing) at QUALITY 1.  Quality is bounded by the data: a finer splat
 * image than this only draws bigger footprints of the same kernel. */
#define SPLAT_PIXELS_PER_VOXEL 1.0
#define SPLAT_MAX_PIXELS (2048 * 2048) /* the splat image's cap (memory) */
/* Early ray termination and occlusion culling (splatting): a pixel this
 * opaque is closed (Levoy 1990; splat.h, splat_block).  0.98 leaves at most
 * 2% of the colour behind it (< 5/255).  VolPack's opaque threshold
 * (VP_MAX_RAY_OPACITY, Lacroute & Levoy 1994; its default 1 culls
 * nothing) is set to the same 0.98 where tests/bench compare the two. */
#define ERT_ALPHA 0.98f
#define NO_ERT_ALPHA 2.0f              /* culling off: nothing ever closes */
#define SLICE_STOP_ALPHA 0.999f        /* the reference goes further */
#define SLICE_STEP 0.5                 /* reference step in units, at QUALITY 1 */
#define CLS_CACHE_ENTRIES 4 /* unused entries kept: a few volumes, or one at several levels of detail */

/* ---- classification cache -------------------------------------------------
 * Level 1, per (volume, spacing): every voxel's colour index and normal
 * code.  Level 2, per opacity setting (alpha band or ISO): the per-unit
 * opacity of every index, ISO codes, and lazily per sheet axis the lists of
 * non-transparent voxels (and the SLICE cell map).  The colour band and the
 * lights are applied per frame through 4096- and 16k-entry tables, so
 * changing them rebuilds nothing. */
/* Level 1's arrays, shared by the entries of one (volume, spacing) that
 * differ in opacity (two clients with different alpha bands on one
 * volume).  refs and ready under the context's lock. */
typedef struct cls_codes {
    int refs;
    int ready;                      /* 0 building, 1 built, -1 failed */
    uint16_t *tf, *nrm;
    size_t charged;                 /* bytes accounted in the memory budget */
} cls_codes;

/* An entry is used by every frame that pinned it (pins, under the
 * context's lock) and is changed only while unpinned, or by its builder
 * while `state` says so; its lazily built parts (lists, cells) are built
 * under its own `lazy` lock. */
enum { CLS_BUILDING = 0, CLS_READY = 1, CLS_FAILED = -1 };
typedef struct cls_entry {
    int pins;
    int state;
    uint64_t last_use;
    cls_codes *codes;
    pthread_mutex_t lazy;
    size_t charged;                 /* bytes of acode, lists, cells in the budget */
    cls_key key;                    /* what it is computed from (classify.h), compared whole */
    /* A sub-volume's entry (volume.h: an MPI rank's slabs): its lists exist
     * for the slabs' axis only; slice_local maps the whole's slices to its
     * own (-1: not held). */
    bool sub;
    int sub_axis;
    int *slice_local;
    cls_range range;
    uint16_t *tf, *nrm;
    /* level 2 */
    int have_opacity;
    float unit_alpha[CLS_LUT_SIZE]; /* opacity per unit length, by opacity index */
    double log_clear[CLS_LUT_SIZE]; /* log(1 - unit_alpha): the per-frame correction's input */
    uint8_t keep[CLS_LUT_SIZE];     /* opacity index is not transparent */
    uint16_t *acode;                /* ISO: per-voxel opacity index; NULL: = tf */
    splat_list list[3];
    atomic_int list_ready[3];
    uint8_t *cells;                 /* SLICE empty-cell map, lazily */
    atomic_int cells_ready;
} cls_entry;

/* A frame waiting for a workspace (slot_take). */
typedef struct slot_waiter {
    struct slot_waiter *next;
    pthread_cond_t wake;
    struct render_slot *rs;         /* handed to it */
    bool make;                      /* or: it may make one */
} slot_waiter;

/* One frame's workspace: the per-frame tables and buffers.  A frame takes
 * a slot for its duration, so frames of different clients run at once
 * (the driver's fair gate interleaves them); slots are made on demand and
 * kept. */
struct render_slot {
    struct render_slot *next_free;
    size_t frame_bytes;             /* the workspace estimate of its last frame */
    /* per-frame tables */
    float rgb[CLS_LUT_SIZE][4];     /* (r, g, b, 0) */
    float alpha[CLS_LUT_SIZE];
    float alpha_half[CLS_LUT_SIZE]; /* for half the sample distance */
    shade_table *shade;
    footprint fp;
    /* SLICE and the final image */
    float *slice_img;
    size_t slice_cap;
    resample_buffers resample;
    void *driver;                   /* the frame driver's state (render_driver) */
    /* what the frame holds, let go by render_slot_release */
    cls_entry *e;                   /* pinned classification, or NULL */
    volume *lod;                    /* a held coarse copy, or NULL */
    /* a SPLAT frame between its steps */
    struct {
        int level;
        double lk, shift;           /* 2^level; coarse voxel G at fine k G + shift */
        const volume *lv;           /* v or its coarse copy */
        double spacing[3];          /* the spacing and the clip plane on the level's grid */
        clip_params clip;
        int nfull[3];               /* the whole volume's grid */
        int axis;                   /* the sheet axis */
        double slice_dist;
        double sample_units;        /* the sheets' distance, in units */
        double r;                   /* splat pixels per output pixel */
        bool sheared;               /* the splat image is the sheared one (shear_frame) */
        double warp[2][3];          /* then: screen splat pixels (x, y, 1) -> its pixels */
        splat_frame f;
    } splat;
    /* what the frame's threads fill besides splatting (the stages) */
    struct {
        const cls_entry *e;
        const tf_params *tf;        /* the colour band */
        double sample_units;
        int shading;
        atomic_int next_chunk[2];   /* stage_tables: tables and profiles, stamps */
        atomic_int done_chunk[2];   /* ... and how many of them are complete */
        render_post *post;          /* run after the final image (render_frame_post) */
        bool post_ran;
    } job;
};

struct render_context {
    pthread_mutex_t lock;           /* the classification cache and the free slots */
    pthread_cond_t built;           /* an entry or its codes finished building */
    int max_threads;
    uint64_t clock;
    vcache *budget;                 /* the memory budget; coarse copies live there */
    cls_entry **cls;                /* the classification cache */
    int ncls;
    size_t cls_cap;
    render_slot *free_slots;
    int nfree_slots;
    int nslots;                     /* made and not freed (in use or free) */
    double last_slot_take_ms;       /* when a frame last took a slot */
    slot_waiter *slot_head, *slot_tail; /* frames waiting for one, in arrival order */
    int own_budget;                 /* budget is a private unbounded one */
    /* frame workspaces: what frames in flight may hold at once */
    pthread_cond_t mem_freed;
    size_t frame_mem_cap, frame_mem_used;
    render_driver driver;
    void *driver_state;             /* the driver's per-context state */
    double max_work;               /* pixels x samples a frame may cost */
    atomic_bool no_cull;            /* render_context_set_culling(ctx, false) */
    atomic_bool no_shear;           /* render_context_set_shear(ctx, false) */
};

/* Accounts bytes of classification in the memory budget (vcache.h; when
 * they do not fit, the budget's reclaim drops unused entries first).
 * *acct grows by what was charged. */
static void cls_drop_unused(render_context *ctx, int keep);

static int cls_charge(render_context *ctx, size_t bytes, size_t *acct, sp_err *err)
{
    if (!ctx->budget || bytes == 0)
        return 0;
    int rc = vcache_charge(ctx->budget, bytes, err); /* drops unused entries first if needed */
    if (rc)
        return rc;
    *acct += bytes;
    return 0;
}

static void cls_uncharge(render_context *ctx, size_t *acct)
{
    if (ctx->budget && *acct)
        vcache_uncharge(ctx->budget, *acct);
    *acct = 0;
}

static void opacity_free(render_context *ctx, cls_entry *e)
{
    for (int a = 0; a < 3; a++) {
        splat_list_free(&e->list[a]);
        atomic_store(&e->list_ready[a], 0);
    }
    free(e->acode);
    free(e->cells);
    e->acode = NULL;
    e->cells = NULL;
    atomic_store(&e->cells_ready, 0);
    e->have_opacity = 0;
    cls_uncharge(ctx, &e->charged);
}

/* Lock held. */
static void codes_unref(render_context *ctx, cls_codes *c)
{
    if (!c || --c->refs > 0)
        return;
    free(c->tf);
    free(c->nrm);
    cls_uncharge(ctx, &c->charged);
    free(c);
}

/* Lock held; e is unpinned and out of the cache. */
static void entry_free(render_context *ctx, cls_entry *e)
{
    opacity_free(ctx, e);
    codes_unref(ctx, e->codes);
    pthread_mutex_destroy(&e->lazy);
    free(e->slice_local);
    free(e);
}

static void cls_remove(render_context *ctx, int k)
{
    cls_entry *e = ctx->cls[k];
    ctx->cls[k] = ctx->cls[--ctx->ncls];
    entry_free(ctx, e);
}

/* Lock held.  Drops unpinned entries, least recently used first, until at
 * most `keep` of them are left. */
static void cls_drop_unused(render_context *ctx, int keep)
{
    for (;;) {
        int unused = 0, lru = -1;
        for (int k = 0; k < ctx->ncls; k++) {
            cls_entry *c = ctx->cls[k];
            if (c->pins || c->state == CLS_BUILDING)
                continue;
            unused++;
            if (lru < 0 || c->last_use < ctx->cls[lru]->last_use)
                lru = k;
        }
        if (unused <= keep || lru < 0)
            return;
        cls_remove(ctx, lru);
    }
}

static int build_voxel_codes(render_context *ctx, cls_codes *c, const volume *v,
                             const double spacing[3], const cls_range *range, sp_err *err)
{
    size_t n = (size_t)v->nx * v->ny * v->nz;
    int rc = cls_charge(ctx, n * (sizeof *c->tf + sizeof *c->nrm), &c->charged, err);
    if (rc)
        return rc;
    c->tf = malloc(n * sizeof *c->tf);
    c->nrm = malloc(n * sizeof *c->nrm);
    if (!c->tf || !c->nrm)
        return sp_fail(err, SP_TOO_LARGE, "not enough memory to classify the volume");
    for (size_t i = 0; i < n; i++)
        c->tf[i] = v->valid[i] && isfinite(v->value[i]) ? cls_index(range, v->value[i])
                                                        : CLS_EMPTY;
    shade_normals(v, spacing, c->nrm);
    return 0;
}

/* Level 2 from the entry's key (its opacity setting). */
static int build_opacity(render_context *ctx, cls_entry *e, const volume *v, double unit,
                         sp_err *err)
{
    const struct cls_opacity_key *o = &e->key.opacity;
    if (o->iso_on) {
        /* Levoy 1988: the opacity depends on the gradient magnitude, so it is
         * a per-voxel code rather than a function of the value. */
        size_t n = (size_t)v->nx * v->ny * v->nz;
        int rc = cls_charge(ctx, n * sizeof *e->acode, &e->charged, err);
        if (rc)
            return rc;
        e->acode = malloc(n * sizeof *e->acode);
        if (!e->acode)
            return sp_fail(err, SP_TOO_LARGE, "not enough memory to classify the volume");
        double av = o->iso_opacity;
        size_t i = 0;
        for (int z = 0; z < v->nz; z++)
            for (int y = 0; y < v->ny; y++)
                for (int x = 0; x < v->nx; x++, i++) {
                    e->acode[i] = 0;
                    if (!v->valid[i] || !isfinite(v->value[i]) || !(av > 0))
                        continue;
                    double g[3];
                    shade_gradient_at(v, e->key.grid.spacing, x, y, z, g);
                    double gmag = sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]) * unit;
                    double a = cls_iso_opacity(v->value[i], gmag, o->iso_value, o->iso_width, av);
                    e->acode[i] = (uint16_t)lrint(a / av * CLS_ISO_LEVELS);
                }
        cls_iso_table(av, e->unit_alpha);
    } else {
        cls_alpha_table(o->alpha, o->nalpha, &e->range, e->unit_alpha);
    }
    cls_keep_table(e->unit_alpha, e->keep);
    cls_log_clear_table(e->unit_alpha, CLS_LUT_SIZE, e->log_clear);
    e->have_opacity = 1;
    return 0;
}

/* The whole's slices to a sub-volume's own (-1: not held), NULL when out
 * of memory. */
static int *slice_map(const volume *v)
{
    const int a = v->sub_axis, n = v->full[a], m = a == 0 ? v->nx : a == 1 ? v->ny : v->nz;
    int *map = malloc((size_t)n * sizeof *map);
    if (!map)
        return NULL;
    for (int s = 0; s < n; s++)
        map[s] = -1;
    for (int i = 0; i < m; i++)
        map[v->sub_slices[i]] = i;
    return map;
}

/* Lock held: waits until e is no longer being built by another frame. */
static void wait_built(render_context *ctx, const cls_entry *e)
{
    while (e->state == CLS_BUILDING)
        pthread_cond_wait(&ctx->built, &ctx->lock);
}

/* The classification of v at this spacing under the transfer function's
 * opacity, pinned for the caller (cls_unpin when the frame is done), built
 * or rebuilt as needed.  Frames of different clients share entries; an
 * entry another frame uses is never changed under it (a different opacity
 * gets an entry of its own that shares the level-1 codes).  The heavy
 * builds run outside the lock. */
static int classification(render_context *ctx, const volume *v, const double spacing[3],
                          const tf_params *tf, double unit, cls_entry **out, sp_err *err)
{
    cls_key key;
    cls_key_make(&key, v->id, (const int[3]){v->nx, v->ny, v->nz}, spacing, tf);
    pthread_mutex_lock(&ctx->lock);
    cls_entry *e = NULL, *reuse = NULL;
    cls_codes *share = NULL;
    for (;;) {
        e = reuse = NULL;
        share = NULL;
        for (int k = 0; k < ctx->ncls; k++) {
            cls_entry *c = ctx->cls[k];
            if (c->state == CLS_FAILED || memcmp(&c->key.grid, &key.grid, sizeof key.grid) != 0)
                continue;
            if (c->codes->ready >= 0)
                share = c->codes;
            if (memcmp(&c->key.opacity, &key.opacity, sizeof key.opacity) == 0) {
                e = c;
                break;
            }
            if (!c->pins && c->state == CLS_READY)
                reuse = c;
        }
        if (!e)
            break;
        e->pins++;
        wait_built(ctx, e);
        if (e->state == CLS_READY) {
            e->last_use = ++ctx->clock;
            pthread_mutex_unlock(&ctx->lock);
            *out = e;
            return 0;
        }
        e->pins--; /* its build failed: try again (it is dropped below) */
        for (int k = 0; k < ctx->ncls; k++)
            if (ctx->cls[k] == e && !e->pins) {
                cls_remove(ctx, k);
                break;
            }
    }
    int rc = 0;
    cls_codes *codes = NULL;
    int build_codes = 0;
    if (reuse) {
        /* An unused entry of the same volume: rebuild level 2 in place. */
        e = reuse;
        e->state = CLS_BUILDING;
        e->pins = 1;
        memcpy(&e->key, &key, sizeof key); /* the same grid, another opacity */
        pthread_mutex_unlock(&ctx->lock);
        opacity_free(ctx, e);
        codes = e->codes;
    } else {
        e = calloc(1, sizeof *e);
        int grown = growbuf_reserve(&ctx->cls, &ctx->cls_cap, (size_t)ctx->ncls + 1, 8) == 0;
        if (!e || !grown || pthread_mutex_init(&e->lazy, NULL) != 0) {
            free(e);
            pthread_mutex_unlock(&ctx->lock);
            return sp_fail(err, SP_INTERNAL, "out of memory for the classification");
        }
        if (share) {
            codes = share;
        } else {
            codes = calloc(1, sizeof *codes);
            build_codes = 1;
        }
        if (!codes) {
            pthread_mutex_destroy(&e->lazy);
            free(e);
            pthread_mutex_unlock(&ctx->lock);
            return sp_fail(err, SP_INTERNAL, "out of memory for the classification");
        }
        codes->refs++;
        e->codes = codes;
        memcpy(&e->key, &key, sizeof key);
        e->sub = v->sub;
        e->sub_axis = v->sub_axis;
        if (v->sub && !(e->slice_local = slice_map(v))) {
            codes_unref(ctx, codes);
            pthread_mutex_destroy(&e->lazy);
            free(e);
            pthread_mutex_unlock(&ctx->lock);
            return sp_fail(err, SP_INTERNAL, "out of memory for the classification");
        }
        cls_range_init(&e->range, v->min, v->max);
        e->state = CLS_BUILDING;
        e->pins = 1;
        ctx->cls[ctx->ncls++] = e;
        cls_drop_unused(ctx, CLS_CACHE_ENTRIES);
        pthread_mutex_unlock(&ctx->lock);
    }
    if (build_codes)
        rc = build_voxel_codes(ctx, codes, v, key.grid.spacing, &e->range, err);
    pthread_mutex_lock(&ctx->lock);
    if (build_codes) {
        codes->ready = rc ? -1 : 1;
        pthread_cond_broadcast(&ctx->built);
    }
    /* Shared codes another frame is still building: wait for them. */
    while (!rc && codes->ready == 0)
        pthread_cond_wait(&ctx->built, &ctx->lock);
    if (!rc && codes->ready < 0)
        rc = sp_fail(err, SP_TOO_LARGE, "not enough memory to classify the volume");
    pthread_mutex_unlock(&ctx->lock);
    e->tf = codes->tf;
    e->nrm = codes->nrm;
    if (!rc)
        rc = build_opacity(ctx, e, v, unit, err);
    pthread_mutex_lock(&ctx->lock);
    e->state = rc ? CLS_FAILED : CLS_READY;
    e->last_use = ++ctx->clock;
    if (rc) {
        e->pins--;
        for (int k = 0; k < ctx->ncls; k++)
            if (ctx->cls[k] == e && !e->pins) {
                cls_remove(ctx, k);
                break;
            }
    }
    pthread_cond_broadcast(&ctx->built);
    pthread_mutex_unlock(&ctx->lock);
    if (rc)
        return rc;
    *out = e;
    return 0;
}

static void cls_unpin(render_context *ctx, cls_entry *e)
{
    pthread_mutex_lock(&ctx->lock);
    e->pins--;
    cls_drop_unused(ctx, CLS_CACHE_ENTRIES);
    pthread_mutex_unlock(&ctx->lock);
}

static size_t list_bytes(const splat_list *l)
{
    return l->count * sizeof *l->vox +
           ((size_t)l->nslice * l->nrow * l->nchunk + 1) * sizeof *l->chunk_start;
}

/* The voxel list for sheets along axis, built by the first frame that
 * needs it (the entry is pinned: nobody frees it meanwhile). */
static int entry_list(render_context *ctx, cls_entry *e, int axis, sp_err *err)
{
    if (atomic_load_explicit(&e->list_ready[axis], memory_order_acquire))
        return 0;
    if (e->sub && axis != e->sub_axis)
        return sp_fail(err, SP_INTERNAL, "a slab across axis %d has no sheets along axis %d",
                       e->sub_axis, axis);
    pthread_mutex_lock(&e->lazy);
    int rc = 0;
    if (!atomic_load_explicit(&e->list_ready[axis], memory_order_relaxed)) {
        rc = splat_list_build(&e->list[axis], axis, e->key.grid.n, e->tf, e->nrm, e->acode,
                              e->keep, err);
        if (!rc && e->sub)
            e->list[axis].slice_local = e->slice_local; /* slices named in the whole's grid */
        if (!rc && (rc = cls_charge(ctx, list_bytes(&e->list[axis]), &e->charged, err)))
            splat_list_free(&e->list[axis]);
        if (!rc)
            atomic_store_explicit(&e->list_ready[axis], 1, memory_order_release);
    }
    pthread_mutex_unlock(&e->lazy);
    return rc;
}

static int entry_cells(render_context *ctx, cls_entry *e, sp_err *err)
{
    if (atomic_load_explicit(&e->cells_ready, memory_order_acquire))
        return 0;
    pthread_mutex_lock(&e->lazy);
    int rc = 0;
    if (!atomic_load_explicit(&e->cells_ready, memory_order_relaxed)) {
        size_t n = 1;
        for (int a = 0; a < 3; a++)
            n *= (size_t)(e->key.grid.n[a] > 1 ? e->key.grid.n[a] - 1 : 1);
        if (!(rc = cls_charge(ctx, n, &e->charged, err))) {
            e->cells = malloc(n);
            if (!e->cells)
                rc = sp_fail(err, SP_TOO_LARGE, "not enough memory for the reference renderer");
            else {
                slice_cells(e->key.grid.n, e->tf, e->acode, e->keep, e->cells);
                atomic_store_explicit(&e->cells_ready, 1, memory_order_release);
            }
        }
    }
    pthread_mutex_unlock(&e->lazy);
    return rc;
}

/* ---- context and slots ------------------------------------------------------ */

static void slot_free(render_context *ctx, render_slot *rs)
{
    if (!rs)
        return;
    footprint_free(&rs->fp);
    free(rs->shade);
    free(rs->slice_img);
    resample_free(&rs->resample);
    if (rs->driver)
        ctx->driver.workspace_free(rs->driver);
    free(rs);
}

static render_slot *slot_new(render_context *ctx)
{
    render_slot *rs = calloc(1, sizeof *rs);
    if (!rs)
        return NULL;
    rs->shade = malloc(sizeof *rs->shade);
    if (!rs->shade) {
        free(rs);
        return NULL;
    }
    shade_table_init(rs->shade);
    footprint_init(&rs->fp);
    rs->driver = ctx->driver.workspace_new(ctx->max_threads);
    if (!rs->driver) {
        slot_free(ctx, rs);
        return NULL;
    }
    return rs;
}

/* How many workspaces exist at once.  Up to SLOT_BASE (2 x --threads + 2)
 * a frame gets one at once.  Beyond that it waits for one to be given back,
 * as long as workspaces keep coming back (under load, frames end every few
 * ms and the frames in flight recycle a few workspaces, as one workspace
 * served every frame before frames ran at once); only when none has been
 * taken for SLOT_PATIENCE_MS, i.e. every workspace is held by a long frame,
 * is one more made, so a long frame cannot make a short one wait for it to
 * end.  The frame-workspace budget (--frame-mb) bounds the total. */
#define SLOT_PATIENCE_MS 20.0

/* Waiters for a slot or workspace memory are woken by what they wait for
 * and by every cancellation (render_wake_waiters); this is a safety net. */
#define WAKE_POLL_MS 1000.0

static void timed_wait(pthread_cond_t *cv, pthread_mutex_t *m, double ms)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    long ns = ts.tv_nsec + (long)(ms * 1e6);
    ts.tv_sec += ns / 1000000000L;
    ts.tv_nsec = ns % 1000000000L;
    pthread_cond_timedwait(cv, m, &ts);
}

static int slot_base(const render_context *ctx)
{
    return 2 * ctx->max_threads + 2;
}

/* Lock held: takes w out of the slot queue. */
static void slot_unqueue(render_context *ctx, slot_waiter *w)
{
    slot_waiter **p = &ctx->slot_head, *prev = NULL;
    while (*p && *p != w) {
        prev = *p;
        p = &(*p)->next;
    }
    if (!*p)
        return;
    *p = w->next;
    if (ctx->slot_tail == w)
        ctx->slot_tail = prev;
}

/* Workspaces are handed out in arrival order: a waiter queues and the slot
 * given back goes straight to the first in the queue (nobody arriving later
 * takes it first). */
static render_slot *slot_take(render_context *ctx, const atomic_bool *cancel, double *waited_ms)
{
    double t0 = now_ms();
    pthread_mutex_lock(&ctx->lock);
    render_slot *rs = NULL;
    bool make = false;
    if (!ctx->slot_head && (rs = ctx->free_slots)) {
        ctx->free_slots = rs->next_free;
        ctx->nfree_slots--;
    } else if (!ctx->slot_head && ctx->nslots < slot_base(ctx)) {
        make = true;
        ctx->nslots++;
    } else {
        slot_waiter w = {.next = NULL, .rs = NULL, .make = false};
        pthread_cond_init(&w.wake, NULL);
        if (ctx->slot_tail)
            ctx->slot_tail->next = &w;
        else
            ctx->slot_head = &w;
        ctx->slot_tail = &w;
        for (;;) {
            if (w.rs || w.make)
                break;
            if (cancel && atomic_load_explicit(cancel, memory_order_relaxed)) {
                slot_unqueue(ctx, &w);
                break;
            }
            double now = now_ms();
            if (ctx->slot_head == &w && now - ctx->last_slot_take_ms > SLOT_PATIENCE_MS) {
                /* None has come back for a while: every one is held by a long
                 * frame, so one more is made. */
                slot_unqueue(ctx, &w);
                w.make = true;
                ctx->nslots++;
                break;
            }
            /* Woken when a slot is handed to it, on a cancellation, or when
             * the patience has run out (the head only). */
            double left = ctx->slot_head == &w ? SLOT_PATIENCE_MS - (now - ctx->last_slot_take_ms)
                                               : WAKE_POLL_MS;
            timed_wait(&w.wake, &ctx->lock, left > 1 ? left : 1);
        }
        pthread_cond_destroy(&w.wake);
        rs = w.rs;
        make = w.make;
    }
    if (rs || make)
        ctx->last_slot_take_ms = now_ms();
    /* The next waiter now measures its patience from this take. */
    if (ctx->slot_head)
        pthread_cond_signal(&ctx->slot_head->wake);
    pthread_mutex_unlock(&ctx->lock);
    if (make && !(rs = slot_new(ctx))) {
        pthread_mutex_lock(&ctx->lock);
        ctx->nslots--;
        pthread_mutex_unlock(&ctx->lock);
    }
    if (waited_ms)
        *waited_ms += now_ms() - t0;
    return rs;
}

/* A slot that served a frame of over SLOT_KEEP_BYTES (larger than about
 * 800 x 800 on the screen's grid; a 256^3 volume's sheared frame at
 * 512 x 512 needs up to 34 MB, at its diagonal views) is not kept (its
 * buffers are sized for that frame and would stay resident; the next
 * frame pays their allocation and page faults again, about twice the
 * frame's time there), nor are more than SLOT_BASE idle slots: idle slots
 * hold at most SLOT_BASE x SLOT_KEEP_BYTES. */
#define SLOT_KEEP_BYTES (40u << 20)

static void slot_give_back(render_context *ctx, render_slot *rs)
{
    pthread_mutex_lock(&ctx->lock);
    bool keep = rs->frame_bytes <= SLOT_KEEP_BYTES;
    slot_waiter *w = ctx->slot_head;
    if (w) {
        /* Straight to the first waiter: the slot itself, or (a slot sized
         * for a large frame is not kept) the right to make a new one. */
        ctx->slot_head = w->next;
        if (!ctx->slot_head)
            ctx->slot_tail = NULL;
        if (keep)
            w->rs = rs;
        else
            w->make = true; /* nslots stays: one freed, one to be made */
        pthread_cond_signal(&w->wake);
    } else if (keep && ctx->nfree_slots < slot_base(ctx)) {
        rs->next_free = ctx->free_slots;
        ctx->free_slots = rs;
        ctx->nfree_slots++;
    } else {
        keep = false;
        ctx->nslots--;
    }
    pthread_mutex_unlock(&ctx->lock);
    if (!keep)
        slot_free(ctx, rs);
}

/* Waits until `bytes` of frame workspace fit beside the frames in flight
 * (any frame that fits goes: a small frame does not wait behind a large
 * one that does not).  0, RENDER_CANCELLED, or 413 if it never could. */
int render_mem_reserve(render_context *ctx, size_t bytes, const atomic_bool *cancel,
                       double *waited_ms, sp_err *err)
{
    if (bytes > ctx->frame_mem_cap)
        return sp_fail(err, SP_TOO_LARGE,
                       "frame needs about %.0f MB of workspace, more than --frame-mb %.0f",
                       (double)bytes / 1048576.0, (double)ctx->frame_mem_cap / 1048576.0);
    double t0 = now_ms();
    int rc = 0;
    pthread_mutex_lock(&ctx->lock);
    while (ctx->frame_mem_used + bytes > ctx->frame_mem_cap) {
        if (cancel && atomic_load_explicit(cancel, memory_order_relaxed)) {
            rc = sp_fail(err, RENDER_CANCELLED, "render cancelled");
            break;
        }
        timed_wait(&ctx->mem_freed, &ctx->lock, WAKE_POLL_MS);
    }
    if (!rc)
        ctx->frame_mem_used += bytes;
    pthread_mutex_unlock(&ctx->lock);
    if (waited_ms)
        *waited_ms += now_ms() - t0;
    return rc;
}

void render_mem_release(render_context *ctx, size_t bytes)
{
    pthread_mutex_lock(&ctx->lock);
    ctx->frame_mem_used -= bytes;
    pthread_cond_broadcast(&ctx->mem_freed);
    pthread_mutex_unlock(&ctx->lock);
}

render_context *render_context_make(int max_threads, const render_driver *driver)
{
    render_context *ctx = calloc(1, sizeof *ctx);
    if (!ctx)
        return NULL;
    ctx->driver = *driver;
    ctx->max_threads = max_threads < 1 ? 1 : max_threads;
    if (!(ctx->driver_state = driver->context_new(ctx->max_threads))) {
        free(ctx);
        return NULL;
    }
    ctx->max_work = RENDER_DEFAULT_MAX_WORK;
    if (pthread_mutex_init(&ctx->lock, NULL) != 0) {
        driver->context_free(ctx->driver_state);
        free(ctx);
        return NULL;
    }
    ctx->frame_mem_cap = (size_t)RENDER_DEFAULT_FRAME_MB << 20;
    if (pthread_cond_init(&ctx->built, NULL) != 0) {
        pthread_mutex_destroy(&ctx->lock);
        driver->context_free(ctx->driver_state);
        free(ctx);
        return NULL;
    }
    if (pthread_cond_init(&ctx->mem_freed, NULL) != 0) {
        pthread_cond_destroy(&ctx->built);
        pthread_mutex_destroy(&ctx->lock);
        driver->context_free(ctx->driver_state);
        free(ctx);
        return NULL;
    }
    /* Until render_context_set_budget: a private, unbounded one (tests,
     * benchmarks). */
    ctx->budget = vcache_new((size_t)-1);
    ctx->own_budget = 1;
    render_slot *rs = slot_new(ctx);
    if (!ctx->budget || !rs) {
        slot_free(ctx, rs);
        render_context_free(ctx);
        return NULL;
    }
    ctx->nslots = 1;
    slot_give_back(ctx, rs);
    return ctx;
}

/* The budget's reclaim: unused classification entries go. */
static void reclaim_unused(void *arg)
{
    render_context *ctx = arg;
    pthread_mutex_lock(&ctx->lock);
    cls_drop_unused(ctx, 0);
    pthread_mutex_unlock(&ctx->lock);
}

void render_context_set_culling(render_context *ctx, bool on)
{
    atomic_store(&ctx->no_cull, !on);
}

void render_context_set_shear(render_context *ctx, bool on)
{
    atomic_store(&ctx->no_shear, !on);
}

void render_context_set_frame_mb(render_context *ctx, size_t mb)
{
    ctx->frame_mem_cap = mb << 20;
}

void render_context_set_budget(render_context *ctx, vcache *budget, double max_work)
{
    if (ctx->own_budget)
        vcache_free(ctx->budget);
    ctx->budget = budget;
    vcache_set_reclaim(budget, reclaim_unused, ctx);
    ctx->own_budget = 0;
    if (max_work > 0)
        ctx->max_work = max_work;
}

void render_context_free(render_context *ctx)
{
    if (!ctx)
        return;
    pthread_mutex_lock(&ctx->lock);
    while (ctx->ncls > 0)
        cls_remove(ctx, ctx->ncls - 1);
    pthread_mutex_unlock(&ctx->lock);
    free(ctx->cls);
    while (ctx->free_slots) {
        render_slot *rs = ctx->free_slots;
        ctx->free_slots = rs->next_free;
        slot_free(ctx, rs);
    }
    if (ctx->own_budget)
        vcache_free(ctx->budget);
    pthread_cond_destroy(&ctx->mem_freed);
    pthread_cond_destroy(&ctx->built);
    pthread_mutex_destroy(&ctx->lock);
    ctx->driver.context_free(ctx->driver_state);
    free(ctx);
}

void *render_context_driver(render_context *ctx)
{
    return ctx->driver_state;
}

/* ---- defaults ------------------------------------------------------------------ */

void render_params_default(render_params *p, const volume *v)
{
    memset(p, 0, sizeof *p);
    p->view.width = p->view.height = 512;
    p->view.zoom = 1;
    for (int a = 0; a < 3; a++)
        p->view.spacing[a] = v && v->spacing[a] > 0 ? v->spacing[a] : 1.0;
    float lo = v ? v->min : 0.0f, hi = v ? v->max : 1.0f;
    if (!(hi > lo))
        hi = lo + 1.0f;
    p->tf.ncolor = colormap_preset("gray", lo, hi, p->tf.color, TF_MAX_POINTS);
    /* A ramp: transparent at the minimum, 0.4 per unit of length at the
     * maximum.  Typical volumes show their structure through a fog of low
     * values that stays faint. */
    p->tf.nalpha = 2;
    p->tf.alpha[0] = (tf_alpha_point){lo, 0.0f};
    p->tf.alpha[1] = (tf_alpha_point){hi, 0.4f};
    p->tf.iso_on = false;
    p->tf.iso_value = 0.5 * ((double)lo + (double)hi);
    p->tf.iso_width = 1.0;
    p->tf.iso_opacity = 0.8;
    p->shade.on = true;
    p->shade.ka = 0.3;
    p->shade.kd = 0.6;
    p->shade.ks = 0.3;
    p->shade.shininess = 20;
    /* Two lights on opposite sides of the viewing axis: a key light from the
     * upper left and a weaker fill light from the lower right, both in front. */
    const double key[3] = {-0.5, 0.5, 1.0}, fill[3] = {0.5, -0.5, 1.0};
    double len = sqrt(1.5);
    for (int a = 0; a < 3; a++) {
        p->shade.light[0].dir[a] = key[a] / len;
        p->shade.light[1].dir[a] = fill[a] / len;
    }
    p->shade.light[0].intensity = 0.8;
    p->shade.light[1].intensity = 0.4;
    p->clip.on = false;
    p->clip.ramp_on = false;
    p->clip.n[2] = 1;
    p->method.quality = 1;
    p->method.kernel = KERNEL_GAUSS;
    p->method.renderer = RENDERER_SPLAT;
    p->decomp.workers = 1;
    p->decomp.blocks_per_worker = 1;
}

bool render_needs_voxels(const render_params *p)
{
    return p->method.renderer != RENDERER_SPLAT || (p->clip.on && p->clip.ramp_on);
}

int render_check_params(const volume *v, const render_params *p, bool header_ok, sp_err *err)
{
    const view_params *vw = &p->view;
    const method_params *m = &p->method;
    if (!v || v->nx < 1 || v->ny < 1 || v->nz < 1)
        return sp_fail(err, SP_CONFLICT, "no volume to render");
    /* A header only (header_ok: the frame entry renders the MPI ranks'
     * slabs of it, render_frame.c); nothing else reads voxels it lacks. */
    if (!volume_has_voxels(v) && !header_ok)
        return sp_fail(err, SP_CONFLICT, "the volume's voxels are not in this process");
    if (vw->width < 1 || vw->height < 1 || vw->width > 4096 || vw->height > 4096)
        return sp_fail(err, SP_TOO_LARGE, "image size %dx%d outside 1..4096", vw->width,
                       vw->height);
    if (!(vw->zoom > 0) || !isfinite(vw->zoom) || !isfinite(vw->pan_x) || !isfinite(vw->pan_y) ||
        !isfinite(vw->azimuth) || !isfinite(vw->elevation) || !isfinite(vw->roll))
        return sp_fail(err, SP_BAD_REQUEST, "bad view parameters");
    for (int a = 0; a < 3; a++)
        if (!(vw->spacing[a] > 0) || !isfinite(vw->spacing[a]))
            return sp_fail(err, SP_BAD_REQUEST, "spacing must be positive");
    if (!(m->quality >= 0.25 && m->quality <= 4))
        return sp_fail(err, SP_BAD_REQUEST, "quality must be in 0.25..4");
    if (p->tf.ncolor < 1 || p->tf.ncolor > TF_MAX_POINTS || p->tf.nalpha < 1 ||
        p->tf.nalpha > TF_MAX_POINTS)
        return sp_fail(err, SP_BAD_REQUEST, "colour and alpha bands need 1..%d points",
                       TF_MAX_POINTS);
    if (m->kernel != KERNEL_GAUSS && m->kernel != KERNEL_BOX && m->kernel != KERNEL_TENT)
        return sp_fail(err, SP_BAD_REQUEST, "unknown kernel");
    if (m->renderer != RENDERER_SPLAT && m->renderer != RENDERER_SLICE)
        return sp_fail(err, SP_BAD_REQUEST, "unknown renderer");
    if (p->tf.iso_on && !(p->tf.iso_width > 0))
        return sp_fail(err, SP_BAD_REQUEST, "ISO width must be positive");
    return 0;
}

/* ---- per-frame tables ---------------------------------------------------------- */

/* Entries [i0, i1) of the colour, opacity and (after shade_prepare)
 * shading tables, as one index range over the three (TABLE_ENTRIES). */
#define TABLE_ENTRIES(shading) (2 * CLS_LUT_SIZE + ((shading) ? SHADE_CODES : 0))

static void tables_range(render_slot *rs, const cls_entry *e, const tf_params *tf,
                         double sample_units, int i0, int i1)
{
    for (int part = 0, base = 0; part < 3 && i0 < i1; part++) {
        int n = part < 2 ? CLS_LUT_SIZE : SHADE_CODES;
        int a = i0 - base, b = i1 - base;
        a = a < 0 ? 0 : a;
        b = b > n ? n : b;
        if (a < b) {
            if (part == 0) {
                cls_color_table_range(tf->color, tf->ncolor, &e->range, rs->rgb, a, b);
            } else if (part == 1) {
                cls_correct_table_log(e->log_clear + a, b - a, sample_units, rs->alpha + a);
                /* 1 - (1 - a')^(1/2): the same opacity over half the distance */
                for (int i = a; i < b; i++)
                    rs->alpha_half[i] = 1.0f - sqrtf(1.0f - rs->alpha[i]);
            } else {
                shade_fill(rs->shade, a, b);
            }
        }
        base += n;
    }
}

static void frame_tables(render_slot *rs, const cls_entry *e, const render_params *p,
                         const view_xform *vx, double sample_units, int want_shading)
{
    int shading = want_shading && p->shade.on;
    if (shading)
        shade_prepare(rs->shade, &p->shade, vx);
    tables_range(rs, e, &p->tf, sample_units, 0, TABLE_ENTRIES(shading));
}

/* The stages on the frame's threads (renderer.h, render_splat_stages): the tables and
 * footprint stamps, then the final image.  The work is cut into chunks that
 * the threads take in turn from shared counters (a slower core does less):
 * the tables and both footprint profiles, then, once all are filled, the
 * stamps.  Threads wait for chunks to be *done*, not for each other: a
 * thread that wakes late (~0.1 ms measured) finds the work done and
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

void render_stage_tables(render_slot *rs, int t, int T)
{
    const int ntab = TABLE_ENTRIES(rs->job.shading), nprof = 2 * FP_PROFILE_ENTRIES;
    const int nchunk = (ntab + nprof + TABLE_CHUNK - 1) / TABLE_CHUNK;
    const int nstamp = (FP_STAMPS + STAMP_CHUNK - 1) / STAMP_CHUNK;
    for (;;) {
        int a = TABLE_CHUNK * atomic_fetch_add_explicit(&rs->job.next_chunk[0], 1,
                                                        memory_order_relaxed);
        if (a >= ntab + nprof)
            break;
        int b = a + TABLE_CHUNK;
        if (a < ntab)
            tables_range(rs, rs->job.e, rs->job.tf, rs->job.sample_units, a,
                         b < ntab ? b : ntab);
        if (b > ntab)
            footprint_fill_profile(&rs->fp, a > ntab ? a - ntab : 0,
                                   b - ntab < nprof ? b - ntab : nprof);
        atomic_fetch_add_explicit(&rs->job.done_chunk[0], 1, memory_order_release);
    }
    wait_chunks(&rs->job.done_chunk[0], nchunk); /* the stamps read both profiles */
    for (;;) {
        int a = STAMP_CHUNK * atomic_fetch_add_explicit(&rs->job.next_chunk[1], 1,
                                                        memory_order_relaxed);
        if (a >= FP_STAMPS)
            break;
        footprint_fill(&rs->fp, a, a + STAMP_CHUNK < FP_STAMPS ? a + STAMP_CHUNK : FP_STAMPS);
        atomic_fetch_add_explicit(&rs->job.done_chunk[1], 1, memory_order_release);
    }
    wait_chunks(&rs->job.done_chunk[1], nstamp); /* everything a block reads */
    (void)t;
    (void)T;
}

void render_stage_final_image(render_slot *rs, int t, int T, const render_barrier *sync)
{
    resample_run(&rs->resample, t, T, sync);
    render_post *post = rs->job.post;
    if (!post)
        return;
    /* the image is complete once every thread is past this */
    render_barrier_wait(sync, T);
    double t0 = now_ms();
    post->fn(post->arg, t, T);
    if (t == 0) {
        post->ms = now_ms() - t0;
        rs->job.post_ran = true;
    }
}

/* ---- what a frame holds ---------------------------------------------------------- */

void render_slot_release(render_context *ctx, render_slot *rs)
{
    if (rs->e)
        cls_unpin(ctx, rs->e);
    rs->e = NULL;
    vcache_release(ctx->budget, rs->lod);
    rs->lod = NULL;
}

void *render_slot_driver(render_slot *rs)
{
    return rs->driver;
}

void render_slot_set_post(render_slot *rs, render_post *post)
{
    rs->job.post = post;
    rs->job.post_ran = false;
}

bool render_slot_post_ran(const render_slot *rs)
{
    return rs->job.post_ran;
}

/* ---- SPLAT ----------------------------------------------------------------------- */

/* The coarse copy of v at a level of detail: shared by every frame through
 * the volume cache (so it counts in the memory budget), held by the slot. */
static int lod_volume(render_context *ctx, render_slot *rs, const volume *v, int level,
                      render_lod_range sub_range, const volume **out, sp_err *err)
{
    char key[64];
    snprintf(key, sizeof key, "lod|%llu|%d", (unsigned long long)v->id, level);
    vcache *vc = ctx->budget;
    volume *l = vcache_get(vc, key);
    if (!l) {
        int rc = vcache_admit(vc, v->bytes >> (3 * level), err);
        if (rc)
            return rc;
        l = lod_downsample(v, level);
        if (!l)
            return sp_fail(err, SP_TOO_LARGE, "not enough memory for a coarse copy of the volume");
        /* A rank's slab: the whole coarse copy's range, as rank 0 has it
         * (its classification's colour and opacity scale). */
        if (l->sub && !(sub_range && sub_range(level, &l->min, &l->max))) {
            volume_free(l);
            return sp_fail(err, SP_INTERNAL, "no range of the coarse copy from rank 0");
        }
        if ((rc = vcache_put(vc, key, &l, err)))
            return rc;
    }
    rs->lod = l;
    *out = l;
    return 0;
}

void render_clip_at_level(const clip_params *clip, int level, clip_params *out)
{
    const double lk = (double)(1 << level), shift = 0.5 * (lk - 1);
    *out = *clip;
    /* n.p >= d with p = k G + shift  <=>  (k n).G >= d - shift (n.1) */
    out->d = clip->d - shift * (clip->n[0] + clip->n[1] + clip->n[2]);
    for (int a = 0; a < 3; a++)
        out->n[a] = clip->n[a] * lk;
}

/* Splats v, or its coarse copy at QUALITY's level of detail.  The camera
 * vx is always that of the full volume; coarse voxel G sits at fine grid
 * position k G + (k - 1) / 2, k = 2^level. */
int render_splat_level(render_context *ctx, render_slot *rs, const volume *v,
                       const render_params *p, render_lod_range sub_range, int *level_out,
                       const volume **lv_out, sp_err *err)
{
    int level = lod_level(p->method.quality, v), rc;
    const double lk = (double)(1 << level), shift = 0.5 * (lk - 1);
    const volume *lv = v;
    /* the spacing and the clip plane as seen on the level's grid */
    double spacing[3] = {p->view.spacing[0], p->view.spacing[1], p->view.spacing[2]};
    clip_params clip;
    render_clip_at_level(&p->clip, level, &clip);
    if (level > 0) {
        if ((rc = lod_volume(ctx, rs, v, level, sub_range, &lv, err)))
            return rc;
        for (int a = 0; a < 3; a++)
            spacing[a] = p->view.spacing[a] * lk;
    }
    rs->splat.level = level;
    rs->splat.lk = lk;
    rs->splat.shift = shift;
    rs->splat.lv = lv;
    memcpy(rs->splat.spacing, spacing, sizeof spacing);
    rs->splat.clip = clip;
    /* In the whole volume's grid (a sub-volume is a slab of it: volume.h),
     * as every slice the frame names. */
    rs->splat.nfull[0] = v->sub ? v->full[0] : v->nx;
    rs->splat.nfull[1] = v->sub ? v->full[1] : v->ny;
    rs->splat.nfull[2] = v->sub ? v->full[2] : v->nz;
    *level_out = level;
    *lv_out = lv;
    return 0;
}

int render_splat_classify(render_context *ctx, render_slot *rs, const render_params *p,
                          const view_xform *vx, render_stats *st, sp_err *err)
{
    cls_entry *e;
    double t_cls = now_ms();
    int rc = classification(ctx, rs->splat.lv, rs->splat.spacing, &p->tf, vx->unit, &e, err);
    if (rc)
        return rc;
    rs->e = e;
    int axis = view_major_axis(vx, &rs->splat.slice_dist);
    rs->splat.axis = axis;
    if ((rc = entry_list(ctx, e, axis, err)))
        return rc;
    if (st) {
        st->classify_ms += now_ms() - t_cls;
        st->sheet_axis = axis;
    }
    return 0;
}

int render_splat_list(render_context *ctx, render_slot *rs, const render_params *p,
                      const view_xform *vx, int axis, const splat_list **list,
                      const int **whole_slice, sp_err *err)
{
    const volume *lv = rs->splat.lv;
    cls_entry *e;
    int rc = classification(ctx, lv, rs->splat.spacing, &p->tf, vx->unit, &e, err);
    if (rc)
        return rc;
    rs->e = e;
    /* a slab's sheets run along its own axis only (entry_list) */
    if (lv->sub)
        axis = lv->sub_axis;
    if ((rc = entry_list(ctx, e, axis, err)))
        return rc;
    *list = &e->list[axis];
    *whole_slice = lv->sub ? lv->sub_slices : NULL;
    return 0;
}

/* The shear-warp factorisation of a frame (Lacroute & Levoy 1994, section
 * 3; docs/render.md, "The sheared splat image").  Under an orthographic
 * view the screen position of lattice point (c, r, s) of the sheets is
 * P = O + c C + r R + s S.  With A = [C R] and the shear t = A^-1 S this
 * is P = O + A (c + s t_c, r + s t_r): the sheets splatted into an image
 * whose pixels are the lattice's columns and rows (q_c, q_r pixels per
 * step), each sheet translated by s t, then one affine warp A of that
 * image to the screen.  In the sheared image a voxel row is a pixel row
 * and every voxel of a sheet has the same sub-pixel offset, which the
 * splatter's aligned path (splat.c) exploits.
 *
 * Returns false (the frame splats on the screen's grid as before) when
 * the sheared image would exceed the splat image's cap, shows nothing on
 * screen, or the sheet lattice is degenerate on screen; which frames are
 * asked is frame_sheared's rule.  f's steps are the screen's on entry
 * (splat pixels at scale r); on success f's origin, steps and size are
 * the sheared image's, and warp maps the screen splat image's pixel coordinates to it. */
static bool shear_frame(splat_frame *f, const int nlev[3], double warp[2][3])
{
    const int a = f->axis, ac = f->ax_col, ar = f->ax_row;
    const double A[2][2] = {{f->step[ac][0], f->step[ar][0]}, {f->step[ac][1], f->step[ar][1]}};
    const double det = A[0][0] * A[1][1] - A[0][1] * A[1][0];
    if (!(fabs(det) > 1e-12))
        return false;
    const double Ai[2][2] = {{A[1][1] / det, -A[0][1] / det}, {-A[1][0] / det, A[0][0] / det}};
    /* pixels per lattice step: one, or the step's length on screen when a
     * coarse axis (anisotropic spacing) spans several pixels, so that the
     * sheared image is nowhere coarser than the screen's splat image */
    const double lc = hypot(A[0][0], A[1][0]), lr = hypot(A[0][1], A[1][1]);
    const double q[2] = {lc > 1.5 ? floor(lc + 0.5) : 1.0, lr > 1.5 ? floor(lr + 0.5) : 1.0};
    double t[2];
    for (int k = 0; k < 2; k++)
        t[k] = q[k] * (Ai[k][0] * f->step[a][0] + Ai[k][1] * f->step[a][1]);
    const int ns = nlev[a] - 1, nc = nlev[ac] - 1, nr = nlev[ar] - 1;
    /* the lattice's extent in the sheared image, from 0 */
    const double ext[2] = {q[0] * nc + fabs(t[0]) * ns, q[1] * nr + fabs(t[1]) * ns};
    const double margin = 8 * (q[0] > q[1] ? q[0] : q[1]) + 4; /* a stamp's reach and more */
    double w = ceil(ext[0] + 2 * margin), h = ceil(ext[1] + 2 * margin);
    double o[2] = {margin - fmin(0, t[0] * ns), margin - fmin(0, t[1] * ns)};
    /* splat pixels P -> lattice A^-1 (P - O) -> sheared pixels o + q lattice */
    for (int k = 0; k < 2; k++) {
        warp[k][0] = q[k] * Ai[k][0];
        warp[k][1] = q[k] * Ai[k][1];
        warp[k][2] = o[k] - q[k] * (Ai[k][0] * f->org[0] + Ai[k][1] * f->org[1]);
    }
    /* Only what the screen shows (a ZOOMed-in volume reaches past it): the
     * box of the screen's splat image, two pixels more each side, through
     * the warp, and a margin for the stamps that reach into it. */
    double lo[2] = {INFINITY, INFINITY}, hi[2] = {-INFINITY, -INFINITY};
    for (int c = 0; c < 4; c++) {
        const double P[2] = {(c & 1) ? f->buf_w + 2.0 : -2.0, (c & 2) ? f->buf_h + 2.0 : -2.0};
        for (int k = 0; k < 2; k++) {
            double Q = warp[k][0] * P[0] + warp[k][1] * P[1] + warp[k][2];
            lo[k] = fmin(lo[k], Q);
            hi[k] = fmax(hi[k], Q);
        }
    }
    const double cut0[2] = {fmax(0, floor(lo[0] - margin)), fmax(0, floor(lo[1] - margin))};
    const double cut1[2] = {fmin(w, ceil(hi[0] + margin)), fmin(h, ceil(hi[1] + margin))};
    if (!(cut1[0] > cut0[0] && cut1[1] > cut0[1]))
        return false; /* nothing on screen (or NaN): the screen's grid, which skips it all */
    for (int k = 0; k < 2; k++) {
        o[k] -= cut0[k];
        warp[k][2] -= cut0[k];
    }
    w = cut1[0] - cut0[0];
    h = cut1[1] - cut0[1];
    if (w * h > SPLAT_MAX_PIXELS)
        return false;
    f->org[0] = o[0];
    f->org[1] = o[1];
    f->step[ac][0] = q[0];
    f->step[ac][1] = 0;
    f->step[ar][0] = 0;
    f->step[ar][1] = q[1];
    f->step[a][0] = t[0];
    f->step[a][1] = t[1];
    f->buf_w = (int)w;
    f->buf_h = (int)h;
    f->sheared = 1;
    f->aligned = q[0] == 1 && q[1] == 1;
    return true;
}

/* The screen's grid of a SPLAT frame at scale r (splat pixels per output
 * pixel): the splat-image position and view depth of the level's grid
 * point 0 (fine grid point `shift`) and of one level step (lk fine steps)
 * along each axis. */
static void screen_geometry(const view_xform *vx, double lk, double shift, double r,
                            splat_frame *f)
{
    double g0[3] = {shift, shift, shift}, X0, Y0;
    view_project(vx, g0, &X0, &Y0, &f->depth_org);
    f->org[0] = X0 * r;
    f->org[1] = Y0 * r;
    for (int a = 0; a < 3; a++) {
        double dX, dY, dd;
        view_axis_step(vx, a, &dX, &dY, &dd);
        f->step[a][0] = lk * dX * r;
        f->step[a][1] = lk * dY * r;
        f->depth_step[a] = lk * dd;
    }
}

/* Whether a SPLAT frame of camera vx at this level and QUALITY splats into
 * the sheared image: the output at least as fine as the data (the splat
 * image at a pixel per voxel) at QUALITY 1 / 2^level, and shear_frame
 * takes it (f: the frame on the screen's grid, made the sheared one). */
static bool frame_sheared(const view_xform *vx, double quality, int level, const int nfull[3],
                          splat_frame *f, double warp[2][3])
{
    if (!(vx->scale >= SPLAT_PIXELS_PER_VOXEL / vx->unit) ||
        fabs(quality * (double)(1 << level) - 1) >= 1e-9)
        return false;
    int nlev[3];
    for (int k = 0; k < 3; k++)
        nlev[k] = (nfull[k] + (1 << level) - 1) / (1 << level);
    return shear_frame(f, nlev, warp);
}

/* The pixels of the sheared image a SPLAT frame of camera vx at this level
 * and QUALITY splats into (frame_sheared's rule and size), 0 when it
 * splats on the screen's grid; r: the screen's splat pixels per output
 * pixel, bw x bh its splat image. */
static double sheared_area(const view_xform *vx, const int nfull[3], int level, double quality,
                           double r, int bw, int bh)
{
    const double lk = (double)(1 << level), shift = 0.5 * (lk - 1);
    splat_frame f;
    memset(&f, 0, sizeof f);
    double slice_dist;
    f.axis = view_major_axis(vx, &slice_dist);
    splat_list_axes(f.axis, &f.ax_row, &f.ax_col);
    f.buf_w = bw;
    f.buf_h = bh;
    screen_geometry(vx, lk, shift, r, &f);
    double warp[2][3];
    return frame_sheared(vx, quality, level, nfull, &f, warp) ? (double)f.buf_w * f.buf_h : 0;
}

int render_splat_frame(render_context *ctx, render_slot *rs, const render_params *p,
                       const view_xform *vx, int (*unit)(void *), void *unit_arg,
                       const splat_frame **f_out, const int **n, sp_err *err)
{
    const cls_entry *e = rs->e;
    const int axis = rs->splat.axis, level = rs->splat.level;
    const double lk = rs->splat.lk, shift = rs->splat.shift;
    const clip_params clip = rs->splat.clip;
    int rc;
    rs->splat.sample_units = lk * rs->splat.slice_dist / vx->unit;
    /* the tables are filled on the frame's threads (render_stage_tables) */
    if (p->shade.on)
        shade_prepare(rs->shade, &p->shade, vx);

    /* The splat image: at the output's resolution, but no finer than
     * SPLAT_PIXELS_PER_VOXEL per voxel (magnification), times QUALITY. */
    double s_out = vx->scale;
    double s_data = SPLAT_PIXELS_PER_VOXEL / vx->unit;
    double r = p->method.quality * (s_out < s_data ? s_out : s_data) / s_out;
    double area = (double)p->view.width * p->view.height * r * r;
    if (area > SPLAT_MAX_PIXELS)
        r *= sqrt(SPLAT_MAX_PIXELS / area);
    int bw = (int)ceil(p->view.width * r - 1e-9), bh = (int)ceil(p->view.height * r - 1e-9);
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
    screen_geometry(vx, lk, shift, r, &f);
    /* Front to back: the nearest slice first; depth grows toward the eye. */
    f.reverse = f.depth_step[axis] > 0;
    const int *nfull = rs->splat.nfull;
    rs->splat.sheared = !atomic_load_explicit(&ctx->no_shear, memory_order_relaxed) &&
                        frame_sheared(vx, p->method.quality, level, nfull, &f, rs->splat.warp);
    const double m[2][2] = {{f.step[f.ax_col][0], f.step[f.ax_row][0]},
                            {f.step[f.ax_col][1], f.step[f.ax_row][1]}};
    if ((rc = footprint_setup(&rs->fp, p->method.kernel, m, err)))
        return rc;
    f.fp = &rs->fp;
    f.rgb = (const float(*)[4])rs->rgb;
    f.alpha = rs->alpha;
    f.alpha_end = rs->alpha_half;
    /* In the whole volume's grid at the level (a sub-volume is a slab of
     * it: volume.h), as every slice the frame names. */
    f.end_lo = 0;
    f.end_hi = (nfull[axis] + (1 << level) - 1) / (1 << level) - 1;
    f.lit = p->shade.on ? (const float(*)[2])rs->shade->lit : NULL;
    /* A band whose every point is gray interpolates to a gray table, entry
     * by entry the same operations on equal numbers (cls_color_table). */
    f.gray = 1;
    for (int k = 0; k < p->tf.ncolor; k++)
        f.gray &= p->tf.color[k].r == p->tf.color[k].g && p->tf.color[k].g == p->tf.color[k].b;
    f.clip_on = clip.on;
    memcpy(f.clip_n, clip.n, sizeof f.clip_n);
    f.clip_d = clip.d;
    /* The domain [0, n-1] of the full volume, in the level's grid. */
    for (int a = 0; a < 3; a++) {
        f.dom_lo[a] = (0 - shift) / lk;
        f.dom_hi[a] = (nfull[a] - 1 - shift) / lk;
    }
    f.ert_alpha = atomic_load_explicit(&ctx->no_cull, memory_order_relaxed) ? NO_ERT_ALPHA
                                                                                 : ERT_ALPHA;
    f.unit = unit;
    f.unit_arg = unit_arg;
    rs->splat.r = r;
    rs->splat.f = f;
    *f_out = &rs->splat.f;
    *n = e->key.grid.n;
    return 0;
}

int render_splat_stages(render_slot *rs, const float *win, int x0, int y0, int w, int h,
                        int threads, const render_params *p, uint8_t *out, sp_err *err)
{
    int rc = rs->splat.sheared
                 ? resample_prepare_warp(&rs->resample, win, x0, y0, w, h, rs->splat.warp,
                                         rs->splat.r, p->view.width, p->view.height,
                                         p->method.background, out, threads, err)
                 : resample_prepare(&rs->resample, win, x0, y0, w, h, rs->splat.r, p->view.width,
                                    p->view.height, p->method.background, out, threads, err);
    if (rc)
        return rc;
    rs->job.e = rs->e;
    rs->job.tf = &p->tf;
    rs->job.sample_units = rs->splat.sample_units;
    rs->job.shading = p->shade.on;
    atomic_store_explicit(&rs->job.next_chunk[0], 0, memory_order_relaxed);
    atomic_store_explicit(&rs->job.next_chunk[1], 0, memory_order_relaxed);
    atomic_store_explicit(&rs->job.done_chunk[0], 0, memory_order_relaxed);
    atomic_store_explicit(&rs->job.done_chunk[1], 0, memory_order_relaxed);
    return 0;
}

void render_splat_finish(render_slot *rs)
{
    footprint_finish(&rs->fp);
}

/* ---- SLICE ----------------------------------------------------------------------- */

static void slice_setup(render_slot *rs, cls_entry *e, const render_params *p,
                        const view_xform *vx, int shading, slice_input *in)
{
    double step_units = SLICE_STEP / p->method.quality;
    frame_tables(rs, e, p, vx, step_units, shading);
    memset(in, 0, sizeof *in);
    in->vx = vx;
    memcpy(in->n, e->key.grid.n, sizeof in->n);
    in->tf = e->tf;
    in->nrm = e->nrm;
    in->acode = e->acode;
    in->cell_empty = e->cells;
    in->rgb = (const float(*)[4])rs->rgb;
    in->alpha = rs->alpha;
    in->lit = shading && p->shade.on ? (const float(*)[2])rs->shade->lit : NULL;
    in->step = step_units * vx->unit;
    in->clip_on = p->clip.on;
    memcpy(in->clip_n, p->clip.n, sizeof in->clip_n);
    in->clip_d = p->clip.d;
    in->stop_alpha = SLICE_STOP_ALPHA;
}

/* A SLICE unit: this many ray samples (~5 ms on one core), so that a
 * frame gives up its turn and sees a cancellation this often. */
#define SLICE_UNIT_SAMPLES (256 * 1024)

/* Samples along the longest ray through the volume's bounding box: the
 * box's diagonal over the step (both in world units). */
static double slice_samples_per_ray(const view_xform *vx, const int n[3], const render_params *p)
{
    double d2 = 0;
    for (int a = 0; a < 3; a++) {
        double len = (n[a] > 1 ? n[a] - 1 : 1) * p->view.spacing[a];
        d2 += len * len;
    }
    double step = SLICE_STEP / p->method.quality * vx->unit;
    return sqrt(d2) / (step > 0 ? step : 1) + 1;
}

int render_slice_classify(render_context *ctx, render_slot *rs, const volume *v,
                          const render_params *p, const view_xform *vx, sp_err *err)
{
    cls_entry *e;
    int rc = classification(ctx, v, p->view.spacing, &p->tf, vx->unit, &e, err);
    if (rc)
        return rc;
    rs->e = e;
    return entry_cells(ctx, e, err);
}

int render_slice_run(render_slot *rs, const volume *v, const render_params *p,
                     const view_xform *vx, int (*unit_fn)(void *), void *unit_arg,
                     uint8_t *out, render_stats *st, double t_cls, sp_err *err)
{
    int rc;
    slice_input in;
    slice_setup(rs, rs->e, p, vx, 1, &in);
    size_t npx = (size_t)p->view.width * p->view.height;
    if (growbuf_fit(&rs->slice_img, &rs->slice_cap, npx * 4))
        return sp_fail(err, SP_TOO_LARGE, "out of memory for a %dx%d frame", p->view.width,
                       p->view.height);
    double t_setup = now_ms();
    const int n[3] = {v->nx, v->ny, v->nz};
    double per_ray = slice_samples_per_ray(vx, n, p);
    size_t unit = (size_t)(SLICE_UNIT_SAMPLES / per_ray);
    unit = unit < 16 ? 16 : unit;
    for (size_t i = 0; i < npx; i += unit) {
        if (unit_fn(unit_arg))
            return sp_fail(err, RENDER_CANCELLED, "render cancelled");
        slice_render_pixels(&in, rs->slice_img, i, i + unit < npx ? i + unit : npx);
    }
    double t_render = now_ms();
    if ((rc = resample_to_output(&rs->resample, rs->slice_img, 0, 0, p->view.width,
                                 p->view.height, 1.0, p->view.width, p->view.height,
                                 p->method.background, out, err)))
        return rc;
    if (st) {
        st->setup_ms = t_setup - t_cls;
        st->splat_ms = t_render - t_setup;
        st->final_composite_ms = now_ms() - t_render;
        st->workers = 1;
        st->blocks = 1;
    }
    return 0;
}

/* ---- public calls -------------------------------------------------------------- */

double render_frame_work(const volume *v, const render_params *p)
{
    view_xform vx;
    int n[3];
    volume_full_dims(v, n); /* an MPI rank's sub-volume: the whole's camera and cost */
    view_setup(&vx, &p->view, n[0], n[1], n[2]);
    if (p->method.renderer == RENDERER_SLICE)
        return (double)p->view.width * p->view.height * slice_samples_per_ray(&vx, n, p);
    /* The splatter composites every sheet over (at most) the splat image,
     * which is no finer than the data nor than the output, times QUALITY
     * (render_splat's r). */
    double slice_dist;
    int axis = view_major_axis(&vx, &slice_dist);
    double s_out = vx.scale, s_data = SPLAT_PIXELS_PER_VOXEL / vx.unit;
    double r = p->method.quality * (s_out < s_data ? s_out : s_data) / s_out;
    double area = (double)p->view.width * p->view.height * r * r;
    if (area > SPLAT_MAX_PIXELS)
        area = SPLAT_MAX_PIXELS;
    int level = lod_level(p->method.quality, v);
    return area * (double)(n[axis] >> level) + (double)p->view.width * p->view.height;
}

size_t render_frame_bytes(const volume *v, const render_params *p)
{
    double px = (double)p->view.width * p->view.height;
    /* the caller's output buffers: RGBA, the converted pixels, the payload */
    double bytes = px * 12;
    if (p->method.renderer == RENDERER_SLICE)
        return (size_t)(bytes + px * 4 * sizeof(float)); /* the float image */
    view_xform vx;
    int n[3];
    volume_full_dims(v, n);
    view_setup(&vx, &p->view, n[0], n[1], n[2]);
    double s_out = vx.scale, s_data = SPLAT_PIXELS_PER_VOXEL / vx.unit;
    double r = p->method.quality * (s_out < s_data ? s_out : s_data) / s_out;
    double area = px * r * r;
    if (area > SPLAT_MAX_PIXELS)
        area = SPLAT_MAX_PIXELS;
    /* the sheared image (shear_frame), when this frame takes it */
    int level = lod_level(p->method.quality, v);
    int bw = (int)ceil(p->view.width * r - 1e-9), bh = (int)ceil(p->view.height * r - 1e-9);
    double sheared = sheared_area(&vx, n, level, p->method.quality, r, bw < 1 ? 1 : bw,
                                  bh < 1 ? 1 : bh);
    area = fmax(area, sheared);
    /* RGBA floats, each at most about the splat image: the frame window,
     * the shared sheets' sums, a block's sub-image, its two partial sheets
     * (splat.h) and the sheet buffer; the resampler's rows; a sheared
     * frame's warped screen window (at most the output) */
    const int images = 6;
    return (size_t)(bytes + area * 4 * sizeof(float) * images + px * sizeof(float) +
                    (sheared > 0 ? px * 4 * sizeof(float) : 0));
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
    int rc = render_check_params(v, p, false, err);
    if (rc)
        return rc;
    if (px < 0 || py < 0 || px >= p->view.width || py >= p->view.height)
        return sp_fail(err, SP_BAD_REQUEST, "pixel %d %d outside the %dx%d image", px, py,
                       p->view.width, p->view.height);
    render_slot *rs = slot_take(ctx, p->cancel, NULL);
    if (!rs)
        return sp_fail(err, SP_TOO_LARGE, "out of memory for a probe");
    view_xform vx;
    view_setup(&vx, &p->view, v->nx, v->ny, v->nz);
    cls_entry *e;
    rc = classification(ctx, v, p->view.spacing, &p->tf, vx.unit, &e, err);
    if (!rc && (rc = entry_cells(ctx, e, err)))
        cls_unpin(ctx, e);
    int found = 0;
    double g[3] = {0, 0, 0};
    float face;
    bool front = false;
    if (!rc && clip_face_hit(&vx, v, &p->clip, px + 0.5, py + 0.5, g, &face, &front) && front) {
        /* The opaque cut face is the first thing on the ray. */
        cls_unpin(ctx, e);
        slot_give_back(ctx, rs);
        out->x = g[0];
        out->y = g[1];
        out->z = g[2];
        out->value = face;
        return 0;
    }
    if (!rc) {
        /* One ray: no turn is needed (less work than a unit). */
        slice_input in;
        slice_setup(rs, e, p, &vx, 0, &in);
        found = slice_probe(&in, px + 0.5, py + 0.5, 0.5, g);
        cls_unpin(ctx, e);
        /* Not opaque enough in front of a face behind the samples: the face. */
        if (!found && clip_face_hit(&vx, v, &p->clip, px + 0.5, py + 0.5, g, &face, &front)) {
            slot_give_back(ctx, rs);
            out->x = g[0];
            out->y = g[1];
            out->z = g[2];
            out->value = face;
            return 0;
        }
    }
    slot_give_back(ctx, rs);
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

void render_context_forget_volume(render_context *ctx, uint64_t vol_id)
{
    pthread_mutex_lock(&ctx->lock);
    for (int k = ctx->ncls - 1; k >= 0; k--) {
        cls_entry *c = ctx->cls[k];
        if (c->key.grid.vol_id == vol_id && !c->pins && c->state != CLS_BUILDING)
            cls_remove(ctx, k);
    }
    pthread_mutex_unlock(&ctx->lock);
}

void render_wake_workspace_waiters(render_context *ctx)
{
    pthread_mutex_lock(&ctx->lock);
    for (slot_waiter *w = ctx->slot_head; w; w = w->next)
        pthread_cond_signal(&w->wake);
    pthread_cond_broadcast(&ctx->mem_freed);
    pthread_mutex_unlock(&ctx->lock);
}

int render_workspaces(render_context *ctx)
{
    pthread_mutex_lock(&ctx->lock);
    int n = ctx->nslots;
    pthread_mutex_unlock(&ctx->lock);
    return n;
}

double render_max_work(const render_context *ctx)
{
    return ctx->max_work;
}

render_slot *render_slot_take(render_context *ctx, const atomic_bool *cancel, size_t frame_bytes,
                              double *waited_ms)
{
    render_slot *rs = slot_take(ctx, cancel, waited_ms);
    if (rs)
        rs->frame_bytes = frame_bytes;
    return rs;
}

void render_slot_give_back(render_context *ctx, render_slot *rs)
{
    slot_give_back(ctx, rs);
}
