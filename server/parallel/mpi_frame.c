/* Frames across MPI processes: see mpi_frame.h. */
#include "server/parallel/mpi_frame.h"

#include <stdlib.h>
#include <string.h>

#include "proto/vocab.h"
#include "server/parallel/mpi_data.h"
#include "server/parallel/mpi_watch.h"
#include "server/parallel/render_frame.h"
#include "server/parallel/transport_mpi.h"

#ifdef SPLATD_HAVE_MPI

#include <math.h>
#include <mpi.h>
#include <pthread.h>
#include <time.h>

#include "server/render/classify.h"
#include "server/render/lod.h"
#include "server/render/renderer.h"
#include "server/render/view.h"
#include "shared/log.h"
#include "shared/timing.h"

/* Volumes the ranks > 0 keep, by key (the volume's id on rank 0, which is
 * unique per decoded volume).  Rank 0 mirrors the same table (the same LRU
 * over the same sequence of orders), so it knows which volumes are new to
 * them, and keeps in it its own slabs of the volumes it holds the header
 * of.  Of a volume a rank holds its home slab and slabs (mpi_data.h) or,
 * when it cannot read the file, the whole.  Time steps read ahead
 * (prefetch.h) are introduced too, each with its home slabs, so the table
 * keeps a few beyond the volumes in view. */
#define VOL_KEEP 6
#define TAG_ORDER 7001
#define TAG_PLAN 7002
#define TAG_WHOLE 7003
#define TAG_COUNT 7004
#define COUNT_MAGIC 0x636f756eu /* "coun" */
#define COUNT_CHUNK ((size_t)1 << 20) /* entries per MPI_Ireduce of the counts */
#define CHUNK_BYTES ((size_t)1 << 30) /* MPI counts are int */

enum { ORDER_QUIT = 0, ORDER_FRAME = 1, ORDER_STATS = 2, ORDER_HIST = 3, ORDER_BOUNDARY = 4 };

/* HISTOGRAM's bins, summed from the home slabs (mpi_frame_histogram). */
typedef struct hist_request {
    double lo, hi;
    int64_t bins;
} hist_request;

typedef struct order {
    int32_t cmd;
    int32_t new_volume; /* the ranks do not hold it: its header and origin follow */
    uint64_t key;
} order;

/* Rank 0 asks every rank for its part of the counts a plan is made from
 * (docs/parallel.md, "Plans from the ranks' counts"): for the frame's
 * list, at its level of detail, on the level's grid n, rows along axis,
 * with its clip; and the whole coarse copy's range (a rank's coarse copy
 * of its home slab takes it, as its render slabs' do). */
typedef struct count_request {
    uint32_t magic;
    int32_t level, axis, clip_on;
    int32_t need_range;     /* the ranks first sum the coarse copy's range (mpi_frame_prepare) */
    int32_t n[3];
    float lod_min, lod_max;
    double clip_n[3], clip_d;
} count_request;

typedef struct held {
    uint64_t key, last_use;
    mpi_rank_volume *rv; /* its slabs; on rank 0 for a header-only volume only */
} held;

/* Plans made ahead kept on rank 0: frames alternating between sheet axes
 * or two clients' volumes need no new counts each time. */
#define AHEAD_KEEP 4

/* What rank 0's plan made ahead of its frame was made from (a header-only
 * volume: mpi_frame_prepare), compared whole. */
typedef struct ahead_key {
    cls_key cls;              /* the volume, the level's grid and spacing, the opacity */
    double unit;
    int32_t level, axis, mode, nworkers, nblocks, clip_on;
    double clip_n[3], clip_d; /* at the level */
} ahead_key;

/* A plan made ahead, its counts, and the whole coarse copy's range at its
 * level (the volume's min and max at level 0). */
typedef struct ahead_plan {
    int ok;
    uint64_t last_use;
    ahead_key key;
    voxel_counts vc;
    block_plan plan;
    float lod_min, lod_max;
} ahead_plan;

static struct {
    int rank, nranks;
    int first;              /* 1: rank 0 only serves (--mpi-rank0 serve), else 0 */
    transport *tp;
    pthread_mutex_t lock;   /* rank 0: one MPI frame at a time, all its MPI calls */
    int pending;            /* the current frame has not voted yet */
    held vols[VOL_KEEP];
    uint64_t clock;
    const char *data_root;  /* ranks > 0: where they open files */
    /* the frame's plan: sent by rank 0 (plan_sent), received by the others */
    int plan_sent, plan_ok;
    block_plan plan;
    int level;
    float lod_min, lod_max;
    /* what this rank read and holds of the frame's volume (Table 1 rows) */
    const mpi_rank_volume *cur;
    uint64_t read0, resident0; /* rank 0: the whole */
    int n0[3];
    int slices0, runs0;        /* rank 0: the slices (in runs) its own workers' blocks need */
    double count_ms;           /* this frame's counting of this rank's part (0: none) */
    count_request creq;        /* the request being answered (rank 0: being made) */
    /* Rank 0, a header-only volume (docs/parallel.md, "Rank 0 holds only
     * its slabs"): this frame's plan was made before it (ahead: ahead_cur,
     * one of the plans kept) */
    int ahead;
    held *frame_held;          /* the frame's volume's slot (mpi_frame_order) */
    const ahead_plan *ahead_cur;
    ahead_plan ahead_keep[AHEAD_KEEP];
    uint64_t ahead_clock;
} g = {.rank = 0, .nranks = 1, .lock = PTHREAD_MUTEX_INITIALIZER};

int mpi_frame_start(int rank, int nranks, double timeout_s, bool rank0_serves, sp_err *err)
{
    g.rank = rank;
    g.nranks = nranks;
    if (rank0_serves && nranks < 2)
        return sp_fail(err, SP_BUSY,
                       "--mpi-rank0 serve needs at least 2 ranks (mpirun -np 2 or more): with "
                       "%d nobody would render", nranks);
    g.first = rank0_serves ? 1 : 0;
    if (nranks < 2)
        return 0;
    if (nranks > RENDER_MAX_RANKS)
        return sp_fail(err, SP_BUSY, "--mpi: %d ranks; Table 1 is kept for at most %d",
                       nranks, RENDER_MAX_RANKS);
    if (mpi_watch_start(timeout_s, err))
        return err->code;
    g.tp = transport_mpi_new(RENDER_MAX_WORKERS, err);
    return g.tp ? 0 : (err->code ? err->code : SP_BUSY);
}

bool mpi_frame_on(void)
{
    return g.nranks > 1 && g.tp;
}

int mpi_frame_rank(void)
{
    return g.rank;
}

int mpi_frame_nranks(void)
{
    return g.nranks;
}

int mpi_frame_first_rank(void)
{
    return g.first;
}

transport *mpi_frame_transport(void)
{
    return g.tp;
}

/* The slot for key: a hit (*hit = 1) or the least recently used one. */
static held *held_slot(uint64_t key, int *hit)
{
    held *lru = &g.vols[0];
    for (int i = 0; i < VOL_KEEP; i++) {
        if (g.vols[i].last_use && g.vols[i].key == key) {
            *hit = 1;
            g.vols[i].last_use = ++g.clock;
            return &g.vols[i];
        }
        if (g.vols[i].last_use < lru->last_use)
            lru = &g.vols[i];
    }
    *hit = 0;
    return lru;
}

/* Rank 0's bytes to every rank; false when a rank was lost meanwhile. */
static bool bcast_bytes(void *buf, size_t n)
{
    unsigned char *p = buf;
    while (n) {
        size_t k = n < CHUNK_BYTES ? n : CHUNK_BYTES;
        MPI_Request rq;
        MPI_Ibcast(p, (int)k, MPI_BYTE, 0, MPI_COMM_WORLD, &rq);
        if (!mpi_watch_wait(&rq, "the frame's order"))
            return false;
        p += k;
        n -= k;
    }
    return true;
}

/* Rank 0: the order to every other rank. */
static bool send_order(const order *o)
{
    for (int r = 1; r < g.nranks; r++) {
        MPI_Request rq;
        MPI_Isend(o, (int)sizeof *o, MPI_BYTE, r, TAG_ORDER, MPI_COMM_WORLD, &rq);
        if (!mpi_watch_wait(&rq, "the frame's order"))
            return false;
    }
    return true;
}

static size_t voxels(const volume *v)
{
    return (size_t)v->nx * (size_t)v->ny * (size_t)v->nz;
}

/* Rank 0's bytes to rank `to` (the whole volume, for a rank that cannot
 * read the file); false when a rank was lost meanwhile (mpi_watch.h: rank
 * 0 never blocks on another rank). */
static bool send_bytes(const void *buf, size_t n, int to)
{
    const unsigned char *p = buf;
    while (n) {
        size_t k = n < CHUNK_BYTES ? n : CHUNK_BYTES;
        MPI_Request rq;
        MPI_Isend(p, (int)k, MPI_BYTE, to, TAG_WHOLE, MPI_COMM_WORLD, &rq);
        if (!mpi_watch_wait(&rq, "the volume's voxels"))
            return false;
        p += k;
        n -= k;
    }
    return true;
}

/* Ranks > 0: rank 0's bytes of send_bytes (a lost rank 0 ends this process:
 * mpi_watch.h). */
static void recv_bytes(void *buf, size_t n)
{
    unsigned char *p = buf;
    while (n) {
        size_t k = n < CHUNK_BYTES ? n : CHUNK_BYTES;
        MPI_Recv(p, (int)k, MPI_BYTE, 0, TAG_WHOLE, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
        p += k;
        n -= k;
    }
}

/* Whether every rank can read its slabs itself: each rank's answer to
 * reads[] on rank 0 (MPI_Gather's, bounded). */
static bool gather_reads(int mine, int *reads)
{
    MPI_Request rq;
    MPI_Igather(&mine, 1, MPI_INT, reads, 1, MPI_INT, 0, MPI_COMM_WORLD, &rq);
    return mpi_watch_wait(&rq, "the ranks' answers on the volume");
}

/* A volume new to the ranks: its header and origin to all; each says
 * whether it reads its slabs itself; the whole goes to those that cannot,
 * when rank 0 has it (send_whole, told to all).  A header-only volume
 * (volume_has_voxels false: the ranks hold the voxels, "Rank 0 holds only
 * its slabs") has none to send: *unread is then the first rank that
 * cannot read it (0: all can), and rank 0 opens the file for its own
 * slabs too (h->rv; *unread 0 when it cannot either, *self_unread set).
 * false when a rank was lost. */
static bool introduce_volume(const volume *v, held *h, int *unread, bool *self_unread)
{
    volume hdr = *v;
    hdr.value = NULL;
    hdr.valid = NULL;
    hdr.key = NULL;
    hdr.origin = NULL;
    hdr.sub_slices = NULL;
    *unread = 0;
    *self_unread = false;
    int32_t has_origin = v->origin && v->origin->ok;
    if (!bcast_bytes(&hdr, sizeof hdr) || !bcast_bytes(&has_origin, sizeof has_origin) ||
        (has_origin && !bcast_bytes(v->origin, sizeof *v->origin)))
        return false;
    int reads[RENDER_MAX_RANKS] = {0};
    if (!gather_reads(1, reads))
        return false;
    int32_t send_whole = volume_has_voxels(v);
    if (!bcast_bytes(&send_whole, sizeof send_whole))
        return false;
    mpi_data_free(h->rv);
    h->rv = NULL;
    if (!send_whole) {
        for (int r = 1; r < g.nranks && !*unread; r++)
            if (!reads[r])
                *unread = r;
        h->rv = mpi_data_open(v, v->origin, g.data_root, 0);
        *self_unread = !h->rv || !mpi_data_can_read(h->rv);
        /* all hold it, or none does (and all introduce it again next
         * time: the tables stay mirrors) */
        int32_t all = !*unread && !*self_unread;
        if (!bcast_bytes(&all, sizeof all))
            return false;
        if (!all) {
            mpi_data_free(h->rv);
            h->rv = NULL;
            h->last_use = 0;
        }
        return true;
    }
    for (int r = 1; r < g.nranks; r++)
        if (!reads[r] && (!send_bytes(v->value, voxels(v) * sizeof *v->value, r) ||
                          !send_bytes(v->valid, voxels(v) * sizeof *v->valid, r)))
            return false;
    return true;
}

/* The rank 0 held slot for v (its LRU mirror of the ranks' table: the
 * same sequence of orders), freeing what a reused slot held. */
static held *rank0_slot(const volume *v, int *hit)
{
    held *h = held_slot(v->id, hit);
    if (!*hit) {
        mpi_data_free(h->rv);
        h->rv = NULL;
        h->key = v->id;
        h->last_use = ++g.clock;
    }
    return h;
}

/* Rank 0, the MPI lock held: the order `cmd` on volume v to every rank,
 * v introduced to them when they do not hold it (or always: `fresh`), its
 * slot in *h (h->rv NULL when the ranks could not take it up:
 * introduce_volume).  false when a rank is, or was meanwhile, lost. */
static bool order_volume(int cmd, const volume *v, bool fresh, held **h)
{
    if (mpi_watch_lost(NULL))
        return false;
    int hit, unread;
    bool self_unread;
    *h = rank0_slot(v, &hit);
    hit = hit && !fresh;
    order o = {cmd, !hit, v->id};
    return send_order(&o) && (hit || introduce_volume(v, *h, &unread, &self_unread));
}

int mpi_frame_order(const volume *v, const render_params *p, sp_err *err)
{
    pthread_mutex_lock(&g.lock);
    if (mpi_watch_lost(err))
        return err->code;
    int hit, unread = 0;
    bool self_unread = false;
    held *h = rank0_slot(v, &hit);
    order o = {ORDER_FRAME, !hit, v->id};
    bool ok = send_order(&o);
    render_params pc = *p;
    pc.cancel = NULL;
    ok = ok && bcast_bytes(&pc, sizeof pc);
    if (ok && !hit)
        ok = introduce_volume(v, h, &unread, &self_unread);
    if (!ok) {
        mpi_watch_lost(err);
        return err->code;
    }
    g.pending = 1;
    g.plan_sent = 0;
    g.ahead = 0;
    g.count_ms = 0;
    g.level = 0;
    g.lod_min = v->min;
    g.lod_max = v->max;
    g.cur = h->rv;
    g.frame_held = h;
    /* rank 0 holds the whole, read once from the file (or made) */
    g.read0 = v->origin && v->origin->ok ? voxels(v) * v->origin->elem_bytes : 0;
    g.resident0 = v->bytes;
    g.n0[0] = v->nx;
    g.n0[1] = v->ny;
    g.n0[2] = v->nz;
    if (!volume_has_voxels(v) && !h->rv) {
        /* introduce_volume let it go, as a rank (or rank 0) cannot read
         * it: the frame fails everywhere (mpi_frame_end: no plan, a no
         * vote) */
        return sp_fail(err, SP_INTERNAL,
                       "MPI rank %d cannot read %s now (its log says why); the ranks hold "
                       "this volume's voxels, so no rank can render it",
                       self_unread ? 0 : unread, v->origin ? v->origin->relpath : v->var);
    }
    return 0;
}

void mpi_frame_note_lod(int level, float min, float max)
{
    g.level = level;
    g.lod_min = min;
    g.lod_max = max;
}

bool mpi_frame_lod_range(int level, float *min, float *max)
{
    if (level != g.level || (g.rank == 0 ? !g.ahead : !g.plan_ok))
        return false;
    *min = g.lod_min;
    *max = g.lod_max;
    return true;
}

/* Rank 0: the frame's plan to every rank (an empty message: none, the
 * frame failed before its plan). */
static void send_plan(const block_plan *plan)
{
    unsigned char *buf = NULL;
    size_t len = 0;
    sp_err err = {0};
    if (plan && mpi_data_plan_pack(plan, g.level, g.lod_min, g.lod_max, &buf, &len, &err))
        len = 0; /* out of memory: the ranks drop the frame, as rank 0 then does */
    g.slices0 = g.runs0 = 0;
    int(*runs)[2] = plan ? malloc((size_t)(plan->nblocks > 0 ? plan->nblocks : 1) * sizeof *runs)
                         : NULL;
    if (runs) {
        g.runs0 = mpi_data_need(plan, g.level, g.n0[plan->axis], 0, g.nranks, g.first, runs);
        for (int r = 0; r < g.runs0; r++)
            g.slices0 += runs[r][1] - runs[r][0];
        free(runs);
    }
    for (int r = 1; r < g.nranks && !mpi_watch_lost(NULL); r++) {
        /* a lost rank fails the frame at its agreement (mpi_frame_agree) */
        MPI_Request rq;
        MPI_Isend(buf, (int)len, MPI_BYTE, r, TAG_PLAN, MPI_COMM_WORLD, &rq);
        if (!mpi_watch_wait(&rq, "the frame's plan"))
            break;
    }
    free(buf);
    g.plan_sent = 1;
}

int mpi_frame_plan(const block_plan **plan, sp_err *err)
{
    if (g.rank == 0) {
        if (g.ahead)
            *plan = &g.ahead_cur->plan; /* made before the frame: mpi_frame_prepare */
        send_plan(*plan);
        return 0;
    }
    if (!g.plan_ok)
        return sp_fail(err, SP_INTERNAL, "no plan from rank 0 for this frame");
    *plan = &g.plan;
    return 0;
}

/* The owned z slices [lo, hi) of the fine grid (mpi_data_home_range) on
 * the grid of a level: coarse slice G is owned with fine slice 2^level G
 * (the cuts are multiples of 2^LOD_MAX_LEVEL, the last one nz). */
static void own_at_level(int lo, int hi, int level, int *l, int *h)
{
    const int k = 1 << level;
    *l = (lo + k - 1) / k;
    *h = (hi + k - 1) / k;
}

/* The counts summed on rank 0 (MPI_Reduce), in chunks: n entries, the
 * last of them the number of ranks that failed.  A rank > 0 without its
 * part (data NULL: no memory for it) sends zeros and its failure from a
 * small buffer.  false when a rank was lost. */
static bool reduce_counts(uint32_t *data, size_t n)
{
    static uint32_t none[4096]; /* ranks > 0: their one serving thread only */
    const size_t none_n = sizeof none / sizeof *none;
    for (size_t off = 0; off < n;) {
        size_t k = n - off < COUNT_CHUNK ? n - off : COUNT_CHUNK;
        MPI_Request rq;
        if (g.rank == 0) {
            MPI_Ireduce(MPI_IN_PLACE, data + off, (int)k, MPI_UINT32_T, MPI_SUM, 0,
                        MPI_COMM_WORLD, &rq);
        } else if (data) {
            MPI_Ireduce(data + off, NULL, (int)k, MPI_UINT32_T, MPI_SUM, 0, MPI_COMM_WORLD, &rq);
        } else {
            k = k < none_n ? k : none_n;
            memset(none, 0, sizeof none);
            if (off + k == n)
                none[k - 1] = 1; /* the failure, in the last entry */
            MPI_Ireduce(none, NULL, (int)k, MPI_UINT32_T, MPI_SUM, 0, MPI_COMM_WORLD, &rq);
        }
        if (!mpi_watch_wait(&rq, "the ranks' counts"))
            return false;
        off += k;
    }
    return true;
}

/* The whole coarse copy's range at a level, from every rank's coarse copy
 * of its home slab (with its ghosts, which are other ranks' slices: the
 * union is the whole; lod.h), into g.creq's.  *failed: this rank could
 * not make its copy.  false when a rank was lost. */
static bool reduce_range(const volume *home, int level, bool *failed)
{
    double mm[2] = {INFINITY, INFINITY}; /* min, -max */
    *failed = false;
    if (home) {
        volume *c = lod_downsample(home, level);
        if (!c)
            *failed = true;
        else if (c->nvalid) {
            mm[0] = c->min;
            mm[1] = -c->max;
        }
        volume_free(c);
    }
    MPI_Request rq;
    MPI_Iallreduce(MPI_IN_PLACE, mm, 2, MPI_DOUBLE, MPI_MIN, MPI_COMM_WORLD, &rq);
    if (!mpi_watch_wait(&rq, "the coarse copy's range"))
        return false;
    g.creq.lod_min = isfinite(mm[0]) ? (float)mm[0] : 0.0f;
    g.creq.lod_max = isfinite(mm[1]) ? (float)-mm[1] : 0.0f;
    return true;
}

/* Ranks > 0: the whole coarse copy's range, for the coarse copy of the
 * home slab (the request's). */
static bool count_range(int level, float *min, float *max)
{
    if (level != g.creq.level)
        return false;
    *min = g.creq.lod_min;
    *max = g.creq.lod_max;
    return true;
}

/* This rank's part of the counts of *rq (g.creq, its copy, set) into vp,
 * from its home slab of rv: the coarse copy's range summed over the ranks
 * first when the request says so (every rank takes part in that sum,
 * whatever went wrong before: rc, which is returned; *rq's range set),
 * then the voxels of the slices it owns.  *lost: a rank was lost in the
 * sum. */
static int home_part(render_context *ctx, const render_params *p, mpi_rank_volume *rv, int rc,
                     count_request *rq, voxel_parts *vp, bool *lost, sp_err *err)
{
    const volume *home = NULL;
    int lo = 0, hi = 0, l, h;
    *lost = false;
    if (!rc && !rv)
        rc = sp_fail(err, SP_INTERNAL, "the volume is not held here");
    if (!rc)
        rc = mpi_data_home_volume(rv, g.nranks, g.first, &home, &lo, &hi, err);
    if (rq->need_range) {
        bool failed;
        if (!reduce_range(rc ? NULL : home, rq->level, &failed)) {
            *lost = true;
            return rc;
        }
        if (failed && !rc)
            rc = sp_fail(err, SP_INTERNAL, "out of memory for a coarse copy");
        rq->lod_min = g.creq.lod_min;
        rq->lod_max = g.creq.lod_max;
    }
    own_at_level(lo, hi, rq->level, &l, &h);
    if (!rc && home)
        rc = render_count_part(ctx, home, p, count_range, rq->level, l, h, rq->clip_on, rq->clip_n,
                               rq->clip_d, vp, err);
    return rc;
}

/* Rank 0's own part of the counts (count_parts): from its list of the
 * whole, or from its home slab (a header-only volume). */
typedef struct own_part {
    const splat_list *list;      /* the whole's list at the frame's level, or NULL */
    render_context *ctx;         /* else: the home slab's classification */
    const render_params *p;
    mpi_rank_volume *rv;
} own_part;

/* Rank 0: sends the request to every rank, sums the coarse copy's range
 * first when the request says so (rq's, updated), adds its own part and
 * sums every rank's into vc (mpi_frame.h, mpi_frame_counts). */
static int count_parts(count_request *rq, const own_part *own, voxel_counts *vc, sp_err *err)
{
    double t0 = now_ms();
    voxel_parts vp;
    int rc = voxel_parts_init(&vp, rq->n, rq->axis, err);
    if (rc)
        return rc;
    for (int r = 1; r < g.nranks; r++) {
        MPI_Request q;
        MPI_Isend(rq, (int)sizeof *rq, MPI_BYTE, r, TAG_COUNT, MPI_COMM_WORLD, &q);
        if (!mpi_watch_wait(&q, "the request for counts")) {
            voxel_parts_free(&vp);
            mpi_watch_lost(err);
            return err->code;
        }
    }
    g.creq = *rq;
    sp_err mine = {0};
    int own_rc = 0;
    bool lost = false;
    if (own->list) {
        /* the whole's list (rank 0 holds it; no range to sum) */
        int lo, hi, l, h;
        mpi_data_home_range(g.n0[2], 0, g.nranks, g.first, &lo, &hi);
        own_at_level(lo, hi, rq->level, &l, &h);
        voxel_parts_add_list(&vp, own->list, NULL, 2, l, h, rq->clip_on, rq->clip_n, rq->clip_d);
    } else {
        own_rc = home_part(own->ctx, own->p, own->rv, 0, rq, &vp, &lost, &mine);
    }
    g.count_ms = now_ms() - t0;
    const size_t entries = vp.ncells + vp.nrows + 1;
    if (own_rc) {
        log_msg(LOG_INFO, "MPI rank 0: counting its part: %d %s", own_rc, mine.text);
        memset(vp.data, 0, entries * sizeof *vp.data);
        vp.data[entries - 1] = 1;
    }
    if (lost || !reduce_counts(vp.data, entries)) {
        voxel_parts_free(&vp);
        mpi_watch_lost(err);
        return err->code;
    }
    uint32_t failed = vp.data[entries - 1];
    rc = failed ? sp_fail(err, SP_INTERNAL,
                          "%u MPI rank(s) could not count their part of the volume (their logs "
                          "say why)", (unsigned)failed)
                : voxel_counts_from_parts(vc, &vp, err);
    voxel_parts_free(&vp);
    return rc;
}

int mpi_frame_counts(const splat_frame *f, const int n[3], voxel_counts *vc, sp_err *err)
{
    if (f->list->slice_local)
        return sp_fail(err, SP_INTERNAL, "rank 0 counts from the whole volume's list");
    count_request rq = {.magic = COUNT_MAGIC, .level = g.level, .axis = f->axis,
                        .clip_on = f->clip_on != 0, .n = {n[0], n[1], n[2]},
                        .lod_min = g.lod_min, .lod_max = g.lod_max,
                        .clip_n = {f->clip_n[0], f->clip_n[1], f->clip_n[2]}, .clip_d = f->clip_d};
    const own_part own = {.list = f->list};
    return count_parts(&rq, &own, vc, err);
}

int mpi_frame_prepare(render_context *ctx, const volume *v, const render_params *p,
                      const volume **slab, sp_err *err)
{
    *slab = NULL;
    held *h = g.frame_held; /* mpi_frame_order's, for v */
    if (!h || h->key != v->id || !h->rv)
        return sp_fail(err, SP_INTERNAL, "rank 0 holds no slabs of this volume");
    const int level = lod_level(p->method.quality, v), k = 1 << level;
    const int n[3] = {(v->nx + k - 1) / k, (v->ny + k - 1) / k, (v->nz + k - 1) / k};
    view_xform vx;
    view_setup(&vx, &p->view, v->nx, v->ny, v->nz);
    double dist;
    const int axis = view_major_axis(&vx, &dist);
    clip_params clip;
    render_clip_at_level(&p->clip, level, &clip);
    /* as par_begin cuts */
    const decomp_params *dp = &p->decomp;
    const int P = dp->workers < 1 ? 1 : dp->workers > RENDER_MAX_WORKERS ? RENDER_MAX_WORKERS
                                                                        : dp->workers;
    const int R = dp->blocks_per_worker < 1 ? 1 : dp->blocks_per_worker;
    const long want = (long)P * R > ASSIGN_MAX_BLOCKS ? ASSIGN_MAX_BLOCKS : (long)P * R;
    if (dp->assign == ASSIGN_SCREEN)
        return sp_fail(err, SP_BAD_REQUEST, "SCREEN is not available under --mpi");
    const int mode = dp->assign == ASSIGN_INTERLEAVED ? ASSIGN_INTERLEAVED : ASSIGN_BALANCED;
    ahead_key key;
    memset(&key, 0, sizeof key);
    double spacing[3];
    for (int a = 0; a < 3; a++)
        spacing[a] = p->view.spacing[a] * k;
    cls_key_make(&key.cls, v->id, n, spacing, &p->tf);
    key.unit = vx.unit;
    key.level = level;
    key.axis = axis;
    key.mode = mode;
    key.nworkers = P;
    key.nblocks = (int)want;
    key.clip_on = clip.on;
    if (clip.on) {
        memcpy(key.clip_n, clip.n, sizeof key.clip_n);
        key.clip_d = clip.d;
    }
    /* a plan kept for this key, else the least recently used slot; a kept
     * plan of the same volume and level knows the coarse copy's range */
    ahead_plan *e = NULL, *lru = &g.ahead_keep[0];
    const ahead_plan *ranged = NULL;
    for (int i = 0; i < AHEAD_KEEP; i++) {
        ahead_plan *a = &g.ahead_keep[i];
        if (a->ok && memcmp(&a->key, &key, sizeof key) == 0)
            e = a;
        if (a->ok && a->key.cls.grid.vol_id == key.cls.grid.vol_id && a->key.level == level)
            ranged = a;
        if (!a->ok || (lru->ok && a->last_use < lru->last_use))
            lru = a;
    }
    int rc;
    if (!e) {
        e = lru;
        e->ok = 0;
        count_request rq = {.magic = COUNT_MAGIC, .level = level, .axis = axis,
                            .clip_on = clip.on, .need_range = level > 0 && !ranged,
                            .n = {n[0], n[1], n[2]},
                            .lod_min = level == 0 ? v->min : ranged ? ranged->lod_min : 0,
                            .lod_max = level == 0 ? v->max : ranged ? ranged->lod_max : 0,
                            .clip_n = {clip.n[0], clip.n[1], clip.n[2]}, .clip_d = clip.d};
        const own_part own = {.ctx = ctx, .p = p, .rv = h->rv};
        if ((rc = count_parts(&rq, &own, &e->vc, err)) ||
            (rc = assign_plan(&e->plan, &e->vc, mode, P, (int)want, err)))
            return rc;
        e->key = key;
        e->lod_min = rq.lod_min;
        e->lod_max = rq.lod_max;
        e->ok = 1;
    }
    e->last_use = ++g.ahead_clock;
    g.level = level;
    g.lod_min = e->lod_min;
    g.lod_max = e->lod_max;
    if ((rc = mpi_data_frame_volume(h->rv, &e->plan, level, 0, g.nranks, g.first, slab, err)))
        return rc;
    g.ahead_cur = e;
    g.ahead = 1;
    return 0;
}

bool mpi_frame_ahead(void)
{
    return g.rank == 0 && g.ahead;
}

/* Ranks > 0: this rank's part of the counts for the request rank 0 sent
 * (its home slab's voxels at the frame's level and under its transfer
 * function), summed into rank 0's. */
static void answer_counts(render_context *ctx, const render_params *p, mpi_rank_volume *rv)
{
    double t0 = now_ms();
    count_request rq;
    MPI_Recv(&rq, (int)sizeof rq, MPI_BYTE, 0, TAG_COUNT, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
    g.creq = rq;
    sp_err err = {0};
    voxel_parts vp;
    memset(&vp, 0, sizeof vp);
    if (rq.magic != COUNT_MAGIC) {
        /* the same binary on every rank: never; nothing to take part in */
        log_msg(LOG_INFO, "MPI rank %d: malformed count request", g.rank);
        return;
    }
    int rc = voxel_parts_init(&vp, rq.n, rq.axis, &err);
    bool lost;
    rc = home_part(ctx, p, rv, rc, &rq, &vp, &lost, &err);
    if (lost) {
        voxel_parts_free(&vp); /* a lost rank 0 ends this process */
        return;
    }
    /* Every rank takes part in the sum, with zeros and a failure when it
     * could not count; its entries are known from the request (the shape
     * is set even when the memory for it was not had). */
    size_t entries = vp.ncells + vp.nrows + 1;
    if (rc) {
        log_msg(LOG_INFO, "MPI rank %d: counting its part: %d %s", g.rank, rc, err.text);
        if (vp.data) {
            memset(vp.data, 0, entries * sizeof *vp.data);
            vp.data[entries - 1] = 1;
        }
    }
    g.count_ms = now_ms() - t0;
    (void)reduce_counts(vp.data, entries); /* a lost rank 0 ends this process */
    voxel_parts_free(&vp);
}

void mpi_frame_rank_bytes(uint64_t *read, uint64_t *resident, int *slices, int *runs)
{
    *read = *resident = 0;
    *slices = *runs = 0;
    if (g.rank == 0 && !g.cur) {
        *read = g.read0;
        *resident = g.resident0;
        *slices = g.slices0;
        *runs = g.runs0;
        return;
    }
    if (g.cur)
        mpi_data_bytes(g.cur, read, resident, slices, runs);
}

void mpi_frame_rank_home(uint64_t *home_bytes, double *count_ms)
{
    uint64_t read = 0;
    *home_bytes = 0;
    if (g.cur)
        mpi_data_home_bytes(g.cur, &read, home_bytes);
    *count_ms = g.count_ms;
}

bool mpi_frame_agree(bool ok)
{
    int mine = ok ? 1 : 0, all = 0;
    MPI_Request rq;
    g.pending = 0;
    if (mpi_watch_lost(NULL))
        return false;
    MPI_Iallreduce(&mine, &all, 1, MPI_INT, MPI_LAND, MPI_COMM_WORLD, &rq);
    return mpi_watch_wait(&rq, "the frame's agreement") && all != 0;
}

void mpi_frame_end(void)
{
    g.ahead = 0;
    if (g.rank == 0 && g.pending && !g.plan_sent)
        send_plan(NULL); /* the others wait for it before they vote */
    if (g.pending)
        (void)mpi_frame_agree(false);
    if (g.rank == 0)
        pthread_mutex_unlock(&g.lock);
}

bool mpi_frame_sum(double *v, int n)
{
    MPI_Request rq;
    if (mpi_watch_lost(NULL))
        return false;
    MPI_Iallreduce(MPI_IN_PLACE, v, n, MPI_DOUBLE, MPI_SUM, MPI_COMM_WORLD, &rq);
    return mpi_watch_wait(&rq, "the frame's statistics");
}

bool mpi_frame_lost(sp_err *why)
{
    return mpi_watch_lost(why);
}

static int free_transport(void *tp)
{
    transport_free(tp);
    return 0;
}

int mpi_frame_stop(void)
{
    if (g.nranks < 2 || !g.tp)
        return 0;
    sp_err err = {0};
    bool ok = true;
    if (g.rank == 0) {
        pthread_mutex_lock(&g.lock);
        order o = {ORDER_QUIT, 0, 0};
        ok = !mpi_watch_lost(NULL) && send_order(&o);
        pthread_mutex_unlock(&g.lock);
    }
    /* collective (MPI_Win_free): bounded like a frame's waits; the
     * heartbeats judge until every rank is past it, then ranks may end */
    ok = ok && mpi_watch_call(free_transport, g.tp, "the window's freeing", &err) == 0;
    if (!ok) {
        /* MPI_Win_free and MPI_Finalize would wait for the lost rank */
        if (g.rank == 0)
            mpi_watch_end_job();
        return MPI_WATCH_EXIT_LOST;
    }
    mpi_watch_stopping();
    g.tp = NULL;
    mpi_watch_stop();
    for (int i = 0; i < VOL_KEEP; i++) {
        mpi_data_free(g.vols[i].rv);
        g.vols[i].rv = NULL;
    }
    g.cur = NULL;
    assign_plan_free(&g.plan);
    for (int i = 0; i < AHEAD_KEEP; i++) {
        voxel_counts_free(&g.ahead_keep[i].vc);
        assign_plan_free(&g.ahead_keep[i].plan);
        g.ahead_keep[i].ok = 0;
    }
    mpi_data_close_files();
    return 0;
}

/* The next order.  An idle rank polls with short sleeps instead of
 * blocking in MPI, whose waits spin a core (the ranks share their nodes
 * with the daemon's render threads). */
static void wait_order(order *o)
{
    MPI_Request rq;
    MPI_Irecv(o, (int)sizeof *o, MPI_BYTE, 0, TAG_ORDER, MPI_COMM_WORLD, &rq);
    for (;;) {
        int done = 0;
        MPI_Test(&rq, &done, MPI_STATUS_IGNORE);
        if (done)
            return;
        struct timespec ts = {0, 200 * 1000};
        nanosleep(&ts, NULL);
    }
}

/* Ranks > 0: the plan message of the frame, polled as the orders are
 * (rank 0 sends it once it has classified the volume). */
static void wait_plan(render_context *ctx, const render_params *p, mpi_rank_volume *rv)
{
    int len = 0;
    for (;;) {
        int ready = 0;
        MPI_Status st;
        /* before the plan, rank 0 may ask for this rank's part of the
         * counts it makes the plan from */
        MPI_Iprobe(0, TAG_COUNT, MPI_COMM_WORLD, &ready, &st);
        if (ready) {
            answer_counts(ctx, p, rv);
            continue;
        }
        MPI_Iprobe(0, TAG_PLAN, MPI_COMM_WORLD, &ready, &st);
        if (ready) {
            MPI_Get_count(&st, MPI_BYTE, &len);
            break;
        }
        struct timespec ts = {0, 200 * 1000};
        nanosleep(&ts, NULL);
    }
    unsigned char *buf = len > 0 ? malloc((size_t)len) : NULL;
    unsigned char one;
    MPI_Recv(buf ? buf : &one, buf ? len : 0, MPI_BYTE, 0, TAG_PLAN, MPI_COMM_WORLD,
             MPI_STATUS_IGNORE);
    sp_err err = {0};
    g.plan_ok = buf && !mpi_data_plan_unpack(buf, (size_t)len, &g.plan, &g.level, &g.lod_min,
                                             &g.lod_max, &err);
    if (buf && !g.plan_ok)
        log_msg(LOG_INFO, "MPI rank %d: %s", g.rank, err.text);
    free(buf);
}

/* Ranks > 0: a volume new to them (introduce_volume).  NULL when out of
 * memory (the rank then votes no on its frames). */
static mpi_rank_volume *receive_volume(held *h)
{
    volume hdr;
    bcast_bytes(&hdr, sizeof hdr);
    int32_t has_origin = 0;
    bcast_bytes(&has_origin, sizeof has_origin);
    volume_origin *origin = has_origin ? malloc(sizeof *origin) : NULL;
    volume_origin sink_origin;
    if (has_origin)
        bcast_bytes(origin ? origin : &sink_origin, sizeof *origin);
    mpi_rank_volume *rv = mpi_data_open(&hdr, origin, g.data_root, g.rank);
    free(origin);
    int reads = rv && mpi_data_can_read(rv);
    (void)gather_reads(reads, NULL);
    int32_t send_whole = 0;
    bcast_bytes(&send_whole, sizeof send_whole);
    if (!send_whole) {
        /* a header-only volume on rank 0: every rank reads, or none
         * holds it (introduce_volume) */
        int32_t all = 0;
        bcast_bytes(&all, sizeof all);
        if (!all) {
            if (!reads)
                log_msg(LOG_INFO, "MPI rank %d: %s: the ranks hold its voxels, and this one "
                        "cannot read them", g.rank, hdr.var);
            mpi_data_free(rv);
            h->last_use = 0;
            return NULL;
        }
        return rv;
    }
    if (reads)
        return rv;
    volume *v = volume_alloc(hdr.nx, hdr.ny, hdr.nz);
    size_t n = (size_t)hdr.nx * hdr.ny * hdr.nz;
    if (!v || !rv) {
        /* Out of memory: the bytes must still be taken off the wire. */
        unsigned char *sink = malloc(CHUNK_BYTES);
        for (size_t left = n * (sizeof(float) + 1); left && sink;) {
            size_t k = left < CHUNK_BYTES ? left : CHUNK_BYTES;
            MPI_Recv(sink, (int)k, MPI_BYTE, 0, TAG_WHOLE, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
            left -= k;
        }
        free(sink);
        volume_free(v);
        mpi_data_free(rv);
        return NULL;
    }
    recv_bytes(v->value, n * sizeof *v->value);
    recv_bytes(v->valid, n * sizeof *v->valid);
    float *value = v->value;
    uint8_t *valid = v->valid;
    size_t bytes = v->bytes;
    *v = hdr;
    v->value = value;
    v->valid = valid;
    v->bytes = bytes;
    v->refs = 0;
    v->key = NULL;
    v->origin = NULL;
    v->sub_slices = NULL;
    mpi_data_set_whole(rv, v);
    return rv;
}

/* Ranks > 0: the held slot of an order's volume, the volume received
 * when rank 0 introduces it (the same LRU as rank 0's: rank0_slot). */
static held *serve_slot(const order *o)
{
    int hit;
    held *h = held_slot(o->key, &hit);
    if (!hit || o->new_volume) {
        if (g.cur == h->rv)
            g.cur = NULL;
        mpi_data_free(h->rv);
        h->rv = NULL;
        h->key = o->key;
        h->last_use = ++g.clock;
        if (o->new_volume)
            h->rv = receive_volume(h);
    }
    return h;
}

/* The statistics of this rank's home slices, summed over the ranks
 * (rank 0's header: min, max, nvalid, nmissing); every rank calls it.  A
 * rank that could not read adds to *failed (every rank learns the sum).
 * false when a rank was lost. */
static bool sum_home_stats(mpi_rank_volume *rv, volume *hdr, int *failed)
{
    double mm[2] = {INFINITY, INFINITY}, counts[3] = {0, 0, 0};
    uint64_t nvalid = 0, nmissing = 0;
    sp_err err = {0};
    if (!rv || mpi_data_home_stats(rv, g.nranks, g.first, &mm[0], &mm[1], &nvalid, &nmissing, &err)) {
        log_msg(LOG_INFO, "MPI rank %d: the statistics of its home slab: %s", g.rank,
                rv ? err.text : "no volume");
        counts[2] = 1;
    } else {
        mm[1] = -mm[1];
        counts[0] = (double)nvalid;
        counts[1] = (double)nmissing;
    }
    MPI_Request rq[2];
    MPI_Iallreduce(MPI_IN_PLACE, mm, 2, MPI_DOUBLE, MPI_MIN, MPI_COMM_WORLD, &rq[0]);
    if (!mpi_watch_wait(&rq[0], "the volume's statistics"))
        return false;
    MPI_Iallreduce(MPI_IN_PLACE, counts, 3, MPI_DOUBLE, MPI_SUM, MPI_COMM_WORLD, &rq[1]);
    if (!mpi_watch_wait(&rq[1], "the volume's statistics"))
        return false;
    *failed = (int)counts[2];
    const bool any = counts[0] > 0;
    if (rv)
        mpi_data_set_range(rv, any ? (float)mm[0] : 0.0f, any ? (float)-mm[1] : 0.0f);
    if (hdr) {
        hdr->nvalid = (size_t)counts[0];
        hdr->nmissing = (size_t)counts[1];
        hdr->min = hdr->nvalid ? (float)mm[0] : 0.0f;
        hdr->max = hdr->nvalid ? (float)-mm[1] : 0.0f;
    }
    return true;
}

/* Every rank's part of a histogram of the volume of slot h, summed on
 * rank 0 into count (bins + 1 entries, the last the ranks that failed).
 * false when a rank was lost. */
static bool sum_histogram(held *h, const hist_request *hr, uint64_t *count)
{
    sp_err err = {0};
    memset(count, 0, (size_t)(hr->bins + 1) * sizeof *count);
    if (!h->rv || mpi_data_home_histogram(h->rv, g.nranks, g.first, hr->lo, hr->hi, (long)hr->bins,
                                          count, &err)) {
        log_msg(LOG_INFO, "MPI rank %d: the histogram of its home slab: %s", g.rank,
                h->rv ? err.text : "no volume");
        memset(count, 0, (size_t)hr->bins * sizeof *count);
        count[hr->bins] = 1;
    }
    MPI_Request rq;
    if (g.rank == 0)
        MPI_Ireduce(MPI_IN_PLACE, count, (int)hr->bins + 1, MPI_UINT64_T, MPI_SUM, 0,
                    MPI_COMM_WORLD, &rq);
    else
        MPI_Ireduce(count, NULL, (int)hr->bins + 1, MPI_UINT64_T, MPI_SUM, 0, MPI_COMM_WORLD,
                    &rq);
    return mpi_watch_wait(&rq, "the histogram");
}

/* Ranks > 0: rank 0 asks for a histogram (mpi_frame_histogram). */
static void serve_hist(const order *o)
{
    static uint64_t count[VOCAB_HISTOGRAM_MAX_BINS + 1]; /* the one serving thread's */
    held *h = serve_slot(o);
    hist_request hr;
    bcast_bytes(&hr, sizeof hr);
    (void)sum_histogram(h, &hr, count); /* a lost rank 0 ends this process */
}

int mpi_frame_histogram(const volume *hdr, double lo, double hi, long bins, size_t *count,
                        sp_err *err)
{
    if (!mpi_frame_on() || bins < 1 || bins > VOCAB_HISTOGRAM_MAX_BINS)
        return 1;
    uint64_t *sum = malloc((size_t)(bins + 1) * sizeof *sum);
    if (!sum)
        return 1;
    /* lost before or meanwhile: rank 0 alone goes on, the whole here
     * (mpi_frame_volume_stats) */
    pthread_mutex_lock(&g.lock);
    held *h;
    hist_request hr = {lo, hi, bins};
    bool ok = order_volume(ORDER_HIST, hdr, false, &h) && bcast_bytes(&hr, sizeof hr) &&
              sum_histogram(h, &hr, sum);
    pthread_mutex_unlock(&g.lock);
    if (!ok) {
        free(sum);
        return 1;
    }
    int rc = sum[bins] ? 1 : 0; /* a rank failed: the whole is read here instead */
    for (long b = 0; !rc && b < bins; b++)
        count[b] += (size_t)sum[b];
    free(sum);
    return rc;
}

/* Every rank's OPACITY AUTO sums of its slices, gathered on rank 0 into
 * all[0 .. nz - 2) in z order (slice z at all[z - 1]); a rank that could
 * not adds to the failures summed on rank 0 (*failed).  false when a rank
 * was lost. */
static bool gather_boundary(held *h, int nz, const double spacing[3], boundary_slice *all,
                            int *failed)
{
    int z0, z1;
    mpi_data_boundary_slices(nz, g.rank, g.nranks, g.first, &z0, &z1);
    const size_t mine = (size_t)(z1 - z0);
    boundary_slice *part = calloc(mine ? mine : 1, sizeof *part);
    int bad = 0;
    sp_err err = {0};
    if (!part || !h->rv || mpi_data_home_boundary(h->rv, g.nranks, g.first, spacing, part, &err)) {
        log_msg(LOG_INFO, "MPI rank %d: OPACITY AUTO's sums of its home slab: %s", g.rank,
                err.text[0] ? err.text : "no volume or no memory");
        bad = 1;
    }
    /* whether any rank failed, first: then nobody gathers (rank 0 reads
     * the whole instead) */
    MPI_Request rq;
    int sum = 0;
    MPI_Iallreduce(&bad, &sum, 1, MPI_INT, MPI_SUM, MPI_COMM_WORLD, &rq);
    bool ok = mpi_watch_wait(&rq, "OPACITY AUTO's sums");
    *failed = sum;
    if (ok && sum == 0) {
        int counts[RENDER_MAX_RANKS], displs[RENDER_MAX_RANKS];
        for (int r = 0; r < g.nranks; r++) {
            int a, b;
            mpi_data_boundary_slices(nz, r, g.nranks, g.first, &a, &b);
            counts[r] = (b - a) * (int)sizeof(boundary_slice);
            displs[r] = (a > 0 ? a - 1 : 0) * (int)sizeof(boundary_slice);
        }
        MPI_Igatherv(part, counts[g.rank], MPI_BYTE, all, counts, displs, MPI_BYTE, 0,
                     MPI_COMM_WORLD, &rq);
        ok = mpi_watch_wait(&rq, "OPACITY AUTO's sums");
    }
    free(part);
    return ok;
}

/* Ranks > 0: rank 0 asks for OPACITY AUTO's sums (mpi_frame_boundary). */
static void serve_boundary(const order *o)
{
    held *h = serve_slot(o);
    double spacing[3];
    int32_t nz = 0;
    bcast_bytes(spacing, sizeof spacing);
    bcast_bytes(&nz, sizeof nz);
    int failed;
    (void)gather_boundary(h, nz, spacing, NULL, &failed); /* a lost rank 0 ends this process */
}

int mpi_frame_boundary(const volume *hdr, const double spacing[3], boundary_profile *out,
                       sp_err *err)
{
    (void)err;
    if (!mpi_frame_on() || hdr->nz < 3)
        return 1;
    boundary_slice *all = calloc((size_t)(hdr->nz - 2), sizeof *all);
    if (!all)
        return 1;
    /* lost before or meanwhile: rank 0 alone goes on, the whole here */
    pthread_mutex_lock(&g.lock);
    held *h;
    int failed = 0;
    int32_t nz = hdr->nz;
    double sp[3] = {spacing[0], spacing[1], spacing[2]};
    bool ok = order_volume(ORDER_BOUNDARY, hdr, false, &h) && bcast_bytes(sp, sizeof sp) &&
              bcast_bytes(&nz, sizeof nz) && gather_boundary(h, hdr->nz, sp, all, &failed);
    pthread_mutex_unlock(&g.lock);
    int rc = ok && !failed ? 0 : 1; /* lost or failed: the whole, here */
    if (!rc)
        boundary_profile_sum(all, hdr->nz - 2, hdr->min, hdr->max, out);
    free(all);
    return rc;
}

/* Ranks > 0: rank 0 loads a header (mpi_frame_volume_stats). */
static void serve_stats(const order *o)
{
    held *h = serve_slot(o);
    int32_t go = 0;
    bcast_bytes(&go, sizeof go); /* every rank holds it: the statistics follow */
    int failed = 0;
    if (go && sum_home_stats(h->rv, NULL, &failed) && failed) {
        /* rank 0 reads it whole instead: the tables stay mirrors */
        mpi_data_free(h->rv);
        h->rv = NULL;
        h->last_use = 0;
    }
}

int mpi_frame_volume_stats(void *arg, volume *hdr, sp_err *err)
{
    (void)arg;
    if (!mpi_frame_on())
        return 1;
    /* After a rank was lost rank 0 goes on alone with all but SPLAT
     * frames (mpi_watch.h): it reads the voxels itself. */
    pthread_mutex_lock(&g.lock);
    held *h;
    if (!order_volume(ORDER_STATS, hdr, true, &h)) {
        pthread_mutex_unlock(&g.lock);
        return 1;
    }
    int32_t go = h->rv != NULL;
    int failed = 0;
    bool ok = bcast_bytes(&go, sizeof go) && (!go || sum_home_stats(h->rv, hdr, &failed));
    if (!ok) {
        /* lost meanwhile: the voxels are read here (above) */
        mpi_data_free(h->rv);
        h->rv = NULL;
        pthread_mutex_unlock(&g.lock);
        return 1;
    }
    int rc = 0;
    if (!go || failed) {
        /* a rank cannot read it (its log says why): the whole is read
         * here, and sent to it */
        log_msg(LOG_INFO, "MPI: %s: not every rank can read it; rank 0 reads it whole",
                hdr->var);
        mpi_data_free(h->rv);
        h->rv = NULL;
        h->last_use = 0;
        rc = 1;
    }
    pthread_mutex_unlock(&g.lock);
    return rc;
}

static void forget(void *arg, uint64_t id)
{
    render_context_forget_volume(arg, id);
}

void mpi_frame_rank0_setup(const char *data_root, render_context *ctx)
{
    g.data_root = data_root;
    mpi_data_on_free(ctx ? forget : NULL, ctx);
}

int mpi_frame_serve(render_context *ctx, const char *data_root)
{
    g.data_root = data_root;
    mpi_data_on_free(forget, ctx);
    uint8_t *out = NULL;
    size_t out_cap = 0;
    for (;;) {
        order o;
        wait_order(&o);
        if (o.cmd == ORDER_QUIT)
            break;
        if (o.cmd == ORDER_STATS) {
            serve_stats(&o);
            continue;
        }
        if (o.cmd == ORDER_HIST) {
            serve_hist(&o);
            continue;
        }
        if (o.cmd == ORDER_BOUNDARY) {
            serve_boundary(&o);
            continue;
        }
        render_params p;
        bcast_bytes(&p, sizeof p);
        p.cancel = NULL;
        held *h = serve_slot(&o);
        g.cur = h->rv;
        g.pending = 1;
        g.count_ms = 0;
        wait_plan(ctx, &p, h->rv);
        sp_err err = {0};
        size_t need = (size_t)p.view.width * (size_t)p.view.height * 4;
        if (need > out_cap) {
            free(out);
            out = malloc(need);
            out_cap = out ? need : 0;
        }
        const volume *v = NULL;
        int rc = 0;
        if (g.plan_ok && h->rv &&
            (rc = mpi_data_frame_volume(h->rv, &g.plan, g.level, g.rank, g.nranks, g.first, &v,
                                        &err)))
            log_msg(LOG_INFO, "MPI rank %d: reading its slab: %d %s", g.rank, rc, err.text);
        if (v && out) {
            render_stats st;
            rc = render_frame(ctx, v, &p, out, &st, &err);
            if (rc)
                log_msg(LOG_DEBUG, "rank %d: frame: %d %s", g.rank, rc, err.text);
        }
        g.plan_ok = 0;
        mpi_frame_end(); /* votes no if the frame never reached the agreement */
    }
    free(out);
    return 0;
}

#else /* !SPLATD_HAVE_MPI */

int mpi_frame_start(int rank, int nranks, double timeout_s, bool rank0_serves, sp_err *err)
{
    (void)rank;
    (void)nranks;
    (void)timeout_s;
    (void)rank0_serves;
    return sp_fail(err, SP_BUSY, "--mpi is not available: splatd was built without MPI");
}

int mpi_frame_stop(void)
{
    return 0;
}

bool mpi_frame_lost(sp_err *why)
{
    (void)why;
    return false;
}

bool mpi_frame_on(void)
{
    return false;
}

int mpi_frame_rank(void)
{
    return 0;
}

int mpi_frame_nranks(void)
{
    return 1;
}

int mpi_frame_first_rank(void)
{
    return 0;
}

transport *mpi_frame_transport(void)
{
    return NULL;
}

int mpi_frame_order(const volume *v, const render_params *p, sp_err *err)
{
    (void)v;
    (void)p;
    return sp_fail(err, SP_BUSY, "MPI is not available");
}

void mpi_frame_end(void)
{
}

bool mpi_frame_agree(bool ok)
{
    return ok;
}

bool mpi_frame_sum(double *v, int n)
{
    (void)v;
    (void)n;
    return true;
}

int mpi_frame_serve(render_context *ctx, const char *data_root)
{
    (void)ctx;
    (void)data_root;
    return SP_BUSY;
}

void mpi_frame_note_lod(int level, float min, float max)
{
    (void)level;
    (void)min;
    (void)max;
}

bool mpi_frame_lod_range(int level, float *min, float *max)
{
    (void)level;
    (void)min;
    (void)max;
    return false;
}

int mpi_frame_plan(const block_plan **plan, sp_err *err)
{
    (void)plan;
    return sp_fail(err, SP_INTERNAL, "MPI is not available");
}

void mpi_frame_rank_bytes(uint64_t *read, uint64_t *resident, int *slices, int *runs)
{
    *read = *resident = 0;
    *slices = *runs = 0;
}

void mpi_frame_rank_home(uint64_t *home_bytes, double *count_ms)
{
    *home_bytes = 0;
    *count_ms = 0;
}

int mpi_frame_counts(const splat_frame *f, const int n[3], voxel_counts *vc, sp_err *err)
{
    (void)f;
    (void)n;
    (void)vc;
    return sp_fail(err, SP_INTERNAL, "MPI is not available");
}

int mpi_frame_prepare(render_context *ctx, const volume *v, const render_params *p,
                      const volume **slab, sp_err *err)
{
    (void)ctx;
    (void)v;
    (void)p;
    *slab = NULL;
    return sp_fail(err, SP_INTERNAL, "MPI is not available");
}

bool mpi_frame_ahead(void)
{
    return false;
}

int mpi_frame_volume_stats(void *arg, volume *hdr, sp_err *err)
{
    (void)arg;
    (void)hdr;
    (void)err;
    return 1;
}

void mpi_frame_rank0_setup(const char *data_root, render_context *ctx)
{
    (void)data_root;
    (void)ctx;
}

int mpi_frame_boundary(const volume *hdr, const double spacing[3], boundary_profile *out,
                       sp_err *err)
{
    (void)hdr;
    (void)spacing;
    (void)out;
    (void)err;
    return 1;
}

int mpi_frame_histogram(const volume *hdr, double lo, double hi, long bins, size_t *count,
                        sp_err *err)
{
    (void)hdr;
    (void)lo;
    (void)hi;
    (void)bins;
    (void)count;
    (void)err;
    return 1;
}

#endif
