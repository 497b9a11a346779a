/* Each MPI rank reads only its blocks: see mpi_data.h. */
#include "server/parallel/mpi_data.h"

#include <math.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

#include "server/data/dataset.h"
#include "server/data/series.h"
#include "server/parallel/transport.h"
#include "server/render/lod.h"
#include "shared/log.h"

/* The variable's name and step from the first piece read (logs). */
static void ds_copy_var(volume *v, const volume *p)
{
    memcpy(v->var, p->var, sizeof v->var);
    v->t = p->t;
}

/* ---- the plan on the wire ------------------------------------------------------ */

#define PLAN_MAGIC 0x706c616eu /* "plan" */

typedef struct plan_head {
    uint32_t magic;
    int32_t mode, axis, ax_row, nworkers, nblocks, level;
    float lod_min, lod_max;
} plan_head;

typedef struct plan_block {
    int32_t lo[3], hi[3], row0, row1, worker, pad;
    uint64_t count;
} plan_block;

int mpi_data_plan_pack(const block_plan *plan, int level, float lod_min, float lod_max,
                       unsigned char **buf, size_t *len, sp_err *err)
{
    const int nb = plan->nblocks;
    size_t n = sizeof(plan_head) + (size_t)nb * sizeof(plan_block);
    unsigned char *b = malloc(n);
    if (!b)
        return sp_fail(err, SP_INTERNAL, "out of memory for the frame's plan");
    plan_head h = {PLAN_MAGIC, plan->mode, plan->axis, plan->ax_row, plan->nworkers, nb, level,
                   lod_min, lod_max};
    memcpy(b, &h, sizeof h);
    for (int k = 0; k < nb; k++) {
        plan_block pb;
        memset(&pb, 0, sizeof pb);
        for (int a = 0; a < 3; a++) {
            pb.lo[a] = plan->lo[k][a];
            pb.hi[a] = plan->hi[k][a];
        }
        pb.row0 = plan->row0[k];
        pb.row1 = plan->row1[k];
        pb.worker = plan->worker[k];
        pb.count = plan->count[k];
        memcpy(b + sizeof h + (size_t)k * sizeof pb, &pb, sizeof pb);
    }
    *buf = b;
    *len = n;
    return 0;
}

int mpi_data_plan_unpack(const unsigned char *buf, size_t len, block_plan *plan, int *level,
                         float *lod_min, float *lod_max, sp_err *err)
{
    plan_head h;
    if (len < sizeof h)
        return sp_fail(err, SP_BAD_REQUEST, "short plan message (%zu bytes)", len);
    memcpy(&h, buf, sizeof h);
    if (h.magic != PLAN_MAGIC || h.nblocks < 0 || h.nblocks > ASSIGN_MAX_BLOCKS ||
        h.nworkers < 1 || h.axis < 0 || h.axis > 2 || h.ax_row < 0 || h.ax_row > 2 ||
        len != sizeof h + (size_t)h.nblocks * sizeof(plan_block))
        return sp_fail(err, SP_BAD_REQUEST, "malformed plan message");
    int rc = assign_plan_reserve(plan, h.nblocks > 0 ? h.nblocks : 1, h.nworkers, err);
    if (rc)
        return rc;
    plan->mode = h.mode;
    plan->axis = h.axis;
    plan->ax_row = h.ax_row;
    plan->nworkers = h.nworkers;
    plan->nblocks = h.nblocks;
    for (int k = 0; k < h.nblocks; k++) {
        plan_block pb;
        memcpy(&pb, buf + sizeof h + (size_t)k * sizeof pb, sizeof pb);
        if (pb.worker < 0 || pb.worker >= h.nworkers)
            return sp_fail(err, SP_BAD_REQUEST, "malformed plan message");
        for (int a = 0; a < 3; a++) {
            plan->lo[k][a] = pb.lo[a];
            plan->hi[k][a] = pb.hi[a];
        }
        plan->row0[k] = pb.row0;
        plan->row1[k] = pb.row1;
        plan->worker[k] = pb.worker;
        plan->count[k] = pb.count;
        plan->load[pb.worker] += pb.count;
    }
    *level = h.level;
    *lod_min = h.lod_min;
    *lod_max = h.lod_max;
    return 0;
}

/* ---- what a rank needs ---------------------------------------------------------- */

int mpi_data_need(const block_plan *plan, int level, int n, int rank, int nranks, int first_rank,
                  int (*runs)[2])
{
    const int a = plan->axis, k = 1 << level;
    int nr = 0;
    /* Blocks are in plan order along the axis (assign.h), so the runs come
     * sorted; those that meet or touch are merged. */
    for (int b = 0; b < plan->nblocks; b++) {
        /* blocks without voxels are dropped for the frame (parallel.c) */
        if (transport_worker_rank(plan->worker[b], nranks, first_rank) != rank ||
            plan->count[b] == 0)
            continue;
        /* One slice of the level's grid each side: a gradient's central
         * difference (shade.c) reads the neighbours along the axis; the
         * footprints are per sheet.  In fine slices, multiples of k: the
         * coarse copy of the slabs is then the whole coarse copy's
         * (lod.h). */
        long l = (long)k * (plan->lo[b][a] - 1), h = (long)k * (plan->hi[b][a] + 1);
        int lo = l < 0 ? 0 : (int)l, hi = h > n ? n : (int)h;
        if (nr > 0 && lo <= runs[nr - 1][1]) {
            if (hi > runs[nr - 1][1])
                runs[nr - 1][1] = hi;
            continue;
        }
        runs[nr][0] = lo;
        runs[nr][1] = hi;
        nr++;
    }
    return nr;
}

/* ---- a rank's volume ------------------------------------------------------------ */

typedef struct slab {
    volume *v;
    int nruns;
    int (*runs)[2];         /* the whole's slices [lo, hi) it holds, in order */
} slab;

struct mpi_rank_volume {
    volume hdr;             /* rank 0's header: dimensions, spacing, range (no voxels) */
    int rank;
    dataset *ds;            /* open when the rank reads its slabs */
    int var;
    size_t t;
    ds_selection sel;
    volume *whole;          /* received from rank 0 instead */
    slab slabs[3];          /* per sheet axis used so far */
    volume *empty;          /* a rank without blocks: one missing slice, never read */
    slab home;              /* its home z slab with ghosts (mpi_data_home_volume) */
    uint64_t home_bytes;    /* read for it */
    uint64_t read_bytes;
    int last_slices, last_runs;
    int (*need)[2];         /* scratch: the runs a frame needs */
    int need_cap;
};

/* Files a rank keeps open beyond the volumes it holds, so that the next
 * time step or variable of the same file (an animation) neither starts a
 * reader nor reads the metadata again.  Held by reference (dataset_ref): a
 * volume's holder closes its own. */
#define FILES_KEPT 2

/* The rank's data state, one per process as a rank is one: the ids of the
 * sub-volumes it makes (their classifications are cached by id beside
 * those of whole volumes received from rank 0, whose ids are rank 0's and
 * never have the top bit set), who is told of a freed one, and the files
 * kept open.  All but the id counter are used by the rank's one serving
 * thread only (mpi_frame_serve). */
static struct {
    atomic_uint_fast64_t next_sub_id;
    void (*on_free)(void *arg, uint64_t id);
    void *on_free_arg;
    struct {
        dataset *ds;
        uint64_t last_use;
    } kept[FILES_KEPT];
    uint64_t clock;
} rank_data = {.next_sub_id = 1};

void mpi_data_on_free(void (*fn)(void *arg, uint64_t id), void *arg)
{
    rank_data.on_free = fn;
    rank_data.on_free_arg = arg;
}

static void sub_free(volume *v)
{
    if (v && rank_data.on_free)
        rank_data.on_free(rank_data.on_free_arg, v->id);
    volume_free(v);
}

static uint64_t sub_id(void)
{
    return (UINT64_C(1) << 63) | (uint64_t)atomic_fetch_add(&rank_data.next_sub_id, 1);
}

static dataset *kept_find(const char *cache_id)
{
    for (int i = 0; i < FILES_KEPT; i++)
        if (rank_data.kept[i].ds && strcmp(rank_data.kept[i].ds->cache_id, cache_id) == 0) {
            rank_data.kept[i].last_use = ++rank_data.clock;
            dataset_ref(rank_data.kept[i].ds);
            return rank_data.kept[i].ds;
        }
    return NULL;
}

static void kept_add(dataset *ds)
{
    int lru = 0;
    for (int i = 1; i < FILES_KEPT; i++)
        if (rank_data.kept[i].last_use < rank_data.kept[lru].last_use)
            lru = i;
    if (rank_data.kept[lru].ds)
        dataset_close(rank_data.kept[lru].ds);
    dataset_ref(ds);
    rank_data.kept[lru].ds = ds;
    rank_data.kept[lru].last_use = ++rank_data.clock;
}

void mpi_data_close_files(void)
{
    for (int i = 0; i < FILES_KEPT; i++) {
        dataset_close(rank_data.kept[i].ds);
        rank_data.kept[i].ds = NULL;
    }
}

static bool under_root(const char *path, const char *root)
{
    size_t n = strlen(root);
    return n > 0 && strncmp(path, root, n) == 0 && (path[n] == '/' || root[n - 1] == '/');
}

/* Opens the origin's file as rank 0 did: 0, or why not (logged by the
 * caller). */
static int open_origin(mpi_rank_volume *rv, const volume_origin *o, const char *data_root,
                       sp_err *err)
{
    if (!o || !o->ok)
        return sp_fail(err, SP_NOT_FOUND, "the volume was not read from a file");
    if (!data_root || !under_root(o->abspath, data_root))
        return sp_fail(err, SP_FORBIDDEN, "%s is not under this rank's --data-root %s", o->abspath,
                       data_root ? data_root : "(none)");
    if (!(rv->ds = kept_find(o->cache_id))) {
        int rc = o->raw ? dataset_open_raw(o->abspath, o->relpath, o->raw_n[0], o->raw_n[1],
                                           o->raw_n[2], o->raw_type, &rv->ds, err)
                        : dataset_open_netcdf(o->abspath, o->relpath, &rv->ds, err);
        if (rc)
            return rc;
        if (strcmp(rv->ds->cache_id, o->cache_id) == 0)
            kept_add(rv->ds);
    }
    if (strcmp(rv->ds->cache_id, o->cache_id) != 0)
        return sp_fail(err, SP_CONFLICT, "%s is not the file rank 0 read (size or time differ)",
                       o->relpath);
    rv->var = dataset_find_var(rv->ds, o->var);
    if (rv->var < 0)
        return sp_fail(err, SP_NOT_FOUND, "%s has no variable %s here", o->relpath, o->var);
    if (!dataset_can_slab(rv->ds, rv->var))
        return sp_fail(err, SP_BAD_REQUEST, "%s is read whole (a MINC image)", o->var);
    /* dataset_load_slab applies the file's orientation and then the
     * selection's: the selection is what rank 0 applied on top of it. */
    bool file_flip[3];
    dataset_axis_flips(rv->ds, rv->var, file_flip);
    memset(&rv->sel, 0, sizeof rv->sel);
    for (int a = 0; a < 3; a++)
        rv->sel.flip[a] = o->flip[a] != file_flip[a];
    memcpy(rv->sel.extra, o->extra, sizeof rv->sel.extra);
    rv->sel.stride = o->stride;
    rv->t = (size_t)o->t;
    return 0;
}

mpi_rank_volume *mpi_data_open(const volume *hdr, const volume_origin *origin, const char *data_root,
                               int rank)
{
    mpi_rank_volume *rv = calloc(1, sizeof *rv);
    if (!rv)
        return NULL;
    rv->hdr = *hdr;
    rv->hdr.value = NULL;
    rv->hdr.valid = NULL;
    rv->hdr.key = NULL;
    rv->hdr.origin = NULL;
    rv->rank = rank;
    sp_err err = {0};
    if (open_origin(rv, origin, data_root, &err)) {
        log_msg(LOG_INFO, "MPI rank %d: volume %s at time %zu: %s; rank 0 sends it whole", rank,
                hdr->var, hdr->t, err.text);
        if (rv->ds)
            dataset_close(rv->ds);
        rv->ds = NULL;
    }
    return rv;
}

bool mpi_data_can_read(const mpi_rank_volume *rv)
{
    return rv->ds != NULL;
}

/* A sub-volume's place in the whole (its runs of the whole's slices), and
 * the whole's header figures.  -1 when out of memory. */
static int place(const mpi_rank_volume *rv, volume *v, int axis, const int (*runs)[2], int nruns)
{
    const int m = axis == 0 ? v->nx : axis == 1 ? v->ny : v->nz;
    v->sub_slices = malloc((size_t)m * sizeof *v->sub_slices);
    if (!v->sub_slices)
        return -1;
    for (int r = 0, i = 0; r < nruns; r++)
        for (int sl = runs[r][0]; sl < runs[r][1] && i < m; sl++)
            v->sub_slices[i++] = sl;
    v->id = sub_id();
    v->sub = true;
    v->sub_axis = axis;
    v->full[0] = rv->hdr.nx;
    v->full[1] = rv->hdr.ny;
    v->full[2] = rv->hdr.nz;
    v->min = rv->hdr.min;
    v->max = rv->hdr.max;
    memcpy(v->spacing, rv->hdr.spacing, sizeof v->spacing);
    v->stride = rv->hdr.stride;
    return 0;
}

/* Copies slab piece p (its slices along axis a) into v from v's slice
 * `at` on. */
static void copy_piece(volume *v, const volume *p, int a, int at)
{
    const size_t nx = (size_t)v->nx, ny = (size_t)v->ny, nz = (size_t)v->nz;
    const size_t len = a == 0 ? (size_t)p->nx : a == 1 ? (size_t)p->ny : (size_t)p->nz;
    size_t runs, run, dst_step, src_step, dst0;
    if (a == 2) {
        runs = 1, run = nx * ny * len, dst_step = src_step = 0, dst0 = (size_t)at * nx * ny;
    } else if (a == 1) {
        runs = nz, run = nx * len, dst_step = nx * ny, src_step = nx * len, dst0 = (size_t)at * nx;
    } else {
        runs = nz * ny, run = len, dst_step = nx, src_step = len, dst0 = (size_t)at;
    }
    for (size_t r = 0; r < runs; r++) {
        memcpy(v->value + dst0 + r * dst_step, p->value + r * src_step, run * sizeof *v->value);
        memcpy(v->valid + dst0 + r * dst_step, p->valid + r * src_step, run);
    }
}

/* Reads the runs of slices along axis a into one sub-volume. */
static int read_runs(mpi_rank_volume *rv, int a, const int (*runs)[2], int nruns, volume **out,
                     size_t *bytes, sp_err *err)
{
    *out = NULL;
    *bytes = 0;
    int m = 0;
    for (int r = 0; r < nruns; r++)
        m += runs[r][1] - runs[r][0];
    volume *v = NULL;
    int rc = 0;
    for (int r = 0, at = 0; r < nruns && !rc; r++) {
        volume *p;
        size_t b;
        if ((rc = dataset_load_slab(rv->ds, rv->var, rv->t, &rv->sel, a, runs[r][0], runs[r][1], &p,
                                    &b, err)))
            break;
        *bytes += b;
        if (nruns == 1) {
            v = p; /* one run: the piece is the sub-volume */
            break;
        }
        if (!v) {
            int n[3] = {p->nx, p->ny, p->nz};
            n[a] = m;
            if (!(v = volume_alloc(n[0], n[1], n[2]))) {
                volume_free(p);
                rc = sp_fail(err, SP_INTERNAL, "out of memory for this rank's slabs");
                break;
            }
            ds_copy_var(v, p);
        }
        copy_piece(v, p, a, at);
        at += runs[r][1] - runs[r][0];
        volume_free(p);
    }
    if (!rc && v && place(rv, v, a, runs, nruns))
        rc = sp_fail(err, SP_INTERNAL, "out of memory for this rank's slabs");
    if (rc) {
        volume_free(v);
        return rc;
    }
    *out = v;
    return 0;
}

void mpi_data_set_whole(mpi_rank_volume *rv, volume *whole)
{
    volume_free(rv->whole);
    rv->whole = whole;
    if (whole)
        rv->read_bytes = 0; /* nothing of it read here */
}

/* The runs held cover the runs needed; at a level of detail they also
 * start (and end) on the level's blocks (lod.h). */
static bool covers(const slab *s, const int (*need)[2], int nneed, int k, int n)
{
    if (!s->v)
        return false;
    for (int r = 0; r < s->nruns; r++)
        if (k > 1 && (s->runs[r][0] % k || (s->runs[r][1] % k && s->runs[r][1] != n)))
            return false;
    for (int i = 0, r = 0; i < nneed; i++) {
        while (r < s->nruns && s->runs[r][1] < need[i][1])
            r++;
        if (r == s->nruns || s->runs[r][0] > need[i][0])
            return false;
    }
    return true;
}

int mpi_data_frame_volume(mpi_rank_volume *rv, const block_plan *plan, int level, int rank,
                          int nranks, int first_rank, const volume **out, sp_err *err)
{
    *out = NULL;
    if (rv->whole) {
        *out = rv->whole;
        return 0;
    }
    if (!rv->ds)
        return sp_fail(err, SP_INTERNAL, "MPI rank %d holds neither the volume nor its file", rank);
    const int a = plan->axis, k = 1 << level;
    const int n[3] = {rv->hdr.nx, rv->hdr.ny, rv->hdr.nz};
    if (plan->nblocks > rv->need_cap) {
        int(*q)[2] = realloc(rv->need, (size_t)plan->nblocks * sizeof *q);
        if (!q)
            return sp_fail(err, SP_INTERNAL, "out of memory");
        rv->need = q;
        rv->need_cap = plan->nblocks;
    }
    int nneed = mpi_data_need(plan, level, n[a], rank, nranks, first_rank, rv->need);
    slab *s = &rv->slabs[a];
    if (nneed == 0) {
        /* No blocks here: any slab of the axis, or one missing slice. */
        if (s->v) {
            *out = s->v;
            return 0;
        }
        if (!rv->empty || rv->empty->sub_axis != a) {
            sub_free(rv->empty);
            int m[3] = {n[0], n[1], n[2]};
            m[a] = 1;
            const int first[1][2] = {{0, 1}};
            rv->empty = volume_alloc(m[0], m[1], m[2]);
            if (!rv->empty || place(rv, rv->empty, a, first, 1)) {
                volume_free(rv->empty);
                rv->empty = NULL;
                return sp_fail(err, SP_INTERNAL, "out of memory");
            }
        }
        *out = rv->empty;
        return 0;
    }
    if (covers(s, (const int(*)[2])rv->need, nneed, k, n[a])) {
        *out = s->v;
        return 0;
    }
    int(*runs)[2] = malloc((size_t)nneed * sizeof *runs);
    if (!runs)
        return sp_fail(err, SP_INTERNAL, "out of memory");
    memcpy(runs, rv->need, (size_t)nneed * sizeof *runs);
    volume *v;
    size_t bytes;
    int rc = read_runs(rv, a, (const int(*)[2])runs, nneed, &v, &bytes, err);
    if (rc) {
        free(runs);
        return rc;
    }
    sub_free(s->v);
    free(s->runs);
    s->v = v;
    s->runs = runs;
    s->nruns = nneed;
    /* Slabs of the other axes stay while all together hold no more than
     * the whole would. */
    size_t held = 0, whole = (size_t)n[0] * n[1] * n[2] * (sizeof(float) + 1);
    for (int b = 0; b < 3; b++)
        held += rv->slabs[b].v ? rv->slabs[b].v->bytes : 0;
    for (int b = 0; b < 3 && held > whole; b++)
        if (b != a && rv->slabs[b].v) {
            held -= rv->slabs[b].v->bytes;
            sub_free(rv->slabs[b].v);
            free(rv->slabs[b].runs);
            rv->slabs[b] = (slab){NULL, 0, NULL};
        }
    rv->read_bytes += bytes;
    rv->last_runs = nneed;
    rv->last_slices = a == 0 ? v->nx : a == 1 ? v->ny : v->nz;
    log_msg(LOG_DEBUG, "MPI rank %d: %s: %d slices of axis %d in %d runs read (%zu bytes)", rank,
            v->var, rv->last_slices, a, nneed, bytes);
    *out = v;
    return 0;
}

void mpi_data_home_range(int nz, int rank, int nranks, int first, int *lo, int *hi)
{
    if (rank < first || first >= nranks) {
        *lo = *hi = 0; /* rank 0 only serving: it holds none */
        return;
    }
    /* cut at multiples of 2^LOD_MAX_LEVEL: a coarse slice is then one
     * rank's (lod.h) */
    const long k = 1 << LOD_MAX_LEVEL, r = rank - first, n = nranks - first;
    long l = (long)nz * r / n / k * k, h = (long)nz * (r + 1) / n / k * k;
    *lo = r == 0 ? 0 : (int)l;
    *hi = r == n - 1 ? nz : (int)h;
    if (*hi < *lo)
        *hi = *lo;
}

int mpi_data_home_volume(mpi_rank_volume *rv, int nranks, int first, const volume **out, int *lo,
                         int *hi, sp_err *err)
{
    const int nz = rv->hdr.nz;
    mpi_data_home_range(nz, rv->rank, nranks, first, lo, hi);
    *out = NULL;
    if (rv->whole) {
        *out = rv->whole;
        return 0;
    }
    if (*hi <= *lo)
        return 0; /* nothing of its own */
    if (rv->home.v) {
        *out = rv->home.v;
        return 0;
    }
    if (!rv->ds)
        return sp_fail(err, SP_INTERNAL, "MPI rank %d holds neither the volume nor its file",
                       rv->rank);
    /* one coarse slice of the coarsest level each side: the gradients of
     * every level's copy (mpi_data_need's ghosts) */
    const int g = 1 << LOD_MAX_LEVEL;
    int(*runs)[2] = malloc(sizeof *runs);
    if (!runs)
        return sp_fail(err, SP_INTERNAL, "out of memory");
    runs[0][0] = *lo - g < 0 ? 0 : *lo - g;
    runs[0][1] = *hi + g > nz ? nz : *hi + g;
    volume *v;
    size_t bytes;
    int rc = read_runs(rv, 2, (const int(*)[2])runs, 1, &v, &bytes, err);
    if (rc) {
        free(runs);
        return rc;
    }
    rv->home = (slab){v, 1, runs};
    rv->home_bytes = bytes;
    log_msg(LOG_DEBUG, "MPI rank %d: %s: home slices [%d, %d) read (%zu bytes)", rv->rank, v->var,
            runs[0][0], runs[0][1], bytes);
    *out = v;
    return 0;
}

/* The whole's slice a home slab (or the whole) starts at. */
static int first_slice(const volume *h)
{
    return h->sub ? h->sub_slices[0] : 0;
}

/* The voxel indices [*i0, *i1) of home slab h's owned slices [lo, hi)
 * (whole-grid z; the ghosts are the neighbours'). */
static void owned_voxels(const volume *h, int lo, int hi, size_t *i0, size_t *i1)
{
    const int z0 = first_slice(h);
    const size_t sheet = (size_t)h->nx * (size_t)h->ny;
    *i0 = (size_t)(lo - z0) * sheet;
    *i1 = (size_t)(hi - z0) * sheet;
}

int mpi_data_home_stats(mpi_rank_volume *rv, int nranks, int first, double *min, double *max,
                        uint64_t *nvalid, uint64_t *nmissing, sp_err *err)
{
    const volume *h;
    int lo, hi;
    int rc = mpi_data_home_volume(rv, nranks, first, &h, &lo, &hi, err);
    *min = INFINITY;
    *max = -INFINITY;
    *nvalid = *nmissing = 0;
    if (rc || !h)
        return rc;
    size_t i0, i1;
    owned_voxels(h, lo, hi, &i0, &i1);
    for (size_t i = i0; i < i1; i++) {
        if (!h->valid[i])
            continue;
        const double x = h->value[i];
        *min = x < *min ? x : *min;
        *max = x > *max ? x : *max;
        (*nvalid)++;
    }
    *nmissing = (i1 - i0) - *nvalid;
    return 0;
}

int mpi_data_home_histogram(mpi_rank_volume *rv, int nranks, int first, double lo, double hi,
                            long bins, uint64_t *count, sp_err *err)
{
    const volume *h;
    int zlo, zhi;
    int rc = mpi_data_home_volume(rv, nranks, first, &h, &zlo, &zhi, err);
    if (rc || !h)
        return rc;
    size_t i0, i1;
    owned_voxels(h, zlo, zhi, &i0, &i1);
    const double width = (hi - lo) / (double)bins;
    for (size_t i = i0; i < i1; i++)
        if (h->valid[i])
            count[series_bin((double)h->value[i], lo, width, bins)]++;
    return 0;
}

void mpi_data_boundary_slices(int nz, int rank, int nranks, int first, int *z0, int *z1)
{
    int lo, hi;
    mpi_data_home_range(nz, rank, nranks, first, &lo, &hi);
    *z0 = lo < 1 ? 1 : lo;
    *z1 = hi > nz - 1 ? nz - 1 : hi;
    if (*z1 <= *z0)
        *z0 = *z1 = 0;
}

int mpi_data_home_boundary(mpi_rank_volume *rv, int nranks, int first, const double spacing[3],
                           boundary_slice *out, sp_err *err)
{
    const volume *h;
    int lo, hi, z0, z1;
    int rc = mpi_data_home_volume(rv, nranks, first, &h, &lo, &hi, err);
    mpi_data_boundary_slices(rv->hdr.nz, rv->rank, nranks, first, &z0, &z1);
    if (rc || !h || z1 <= z0)
        return rc;
    const int base = first_slice(h);
    boundary_measure_slices(h, spacing, rv->hdr.min, rv->hdr.max, z0 - base, z1 - base, out);
    return 0;
}

void mpi_data_set_range(mpi_rank_volume *rv, float min, float max)
{
    rv->hdr.min = min;
    rv->hdr.max = max;
    if (rv->home.v) {
        rv->home.v->min = min;
        rv->home.v->max = max;
    }
    for (int a = 0; a < 3; a++)
        if (rv->slabs[a].v) {
            rv->slabs[a].v->min = min;
            rv->slabs[a].v->max = max;
        }
}

void mpi_data_home_bytes(const mpi_rank_volume *rv, uint64_t *read, uint64_t *resident)
{
    *read = rv->home_bytes;
    *resident = rv->home.v ? rv->home.v->bytes : 0;
}

void mpi_data_bytes(const mpi_rank_volume *rv, uint64_t *read, uint64_t *resident, int *slices,
                    int *runs)
{
    uint64_t held = rv->whole ? rv->whole->bytes : 0;
    for (int a = 0; a < 3; a++)
        held += rv->slabs[a].v ? rv->slabs[a].v->bytes : 0;
    *read = rv->read_bytes;
    *resident = held;
    *slices = rv->last_slices;
    *runs = rv->last_runs;
}

void mpi_data_free(mpi_rank_volume *rv)
{
    if (!rv)
        return;
    for (int a = 0; a < 3; a++) {
        sub_free(rv->slabs[a].v);
        free(rv->slabs[a].runs);
    }
    free(rv->need);
    sub_free(rv->empty);
    sub_free(rv->home.v);
    free(rv->home.runs);
    volume_free(rv->whole);
    if (rv->ds)
        dataset_close(rv->ds);
    free(rv);
}
