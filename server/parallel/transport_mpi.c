/* The MPI transport: see transport_mpi.h for the mapping of transport.h's
 * calls onto MPI one-sided communication. */
#include "server/parallel/transport_mpi.h"

#ifdef SPLATD_HAVE_MPI

#include <mpi.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "server/parallel/mpi_watch.h"
#include "shared/growbuf.h"
#include "shared/timing.h"

#define WIN_ALIGN 64         /* inboxes start on cache lines; pieces are 16-byte multiples */

typedef struct mpi_transport {
    transport base;
    MPI_Comm comm;
    int me, nranks, max_workers;
    int first;             /* this frame's first rank with workers (transport.h) */
    /* The window: this process's bytes (base, win_bytes[me]) and every
     * process's size, which all processes track alike (the layout follows
     * from the frame description every rank has). */
    MPI_Win win;
    unsigned char *win_base;
    MPI_Aint *win_bytes;  /* [nranks] */
    MPI_Aint *need;       /* [nranks] scratch: this frame's sizes */
    /* This frame's layout, per worker: where its offset word (followed by
     * its sequence table) and its inbox bytes are in its host's window. */
    MPI_Aint *ctrl, *data; /* [max_workers] */
    size_t *cap;           /* [max_workers] inbox bytes */
    int *npieces;          /* [max_workers] */
    int nworkers;
    /* The frame: rank 0's is the caller's; the others composite into their
     * own and gather sends their tiles to rank 0. */
    float *frame, *own_frame;
    size_t own_frame_floats;
    int fx0, fy0, fw, fh;
    /* One lock around this process's MPI calls (MPI_THREAD_SERIALIZED). */
    pthread_mutex_t lock;
    unsigned char *pack;   /* a piece packed for MPI_Put */
    size_t pack_cap;
    transport_stats st;
} mpi_transport;

static MPI_Aint align_up(MPI_Aint v)
{
    return (v + WIN_ALIGN - 1) / WIN_ALIGN * WIN_ALIGN;
}

/* (Re)creates the window with win_bytes[me] bytes here: collective. */
static int window_create_now(mpi_transport *mt, sp_err *err)
{
    if (mt->win_base) {
        MPI_Win_unlock_all(mt->win);
        MPI_Win_free(&mt->win);
        mt->win_base = NULL;
    }
    void *base = NULL;
    if (MPI_Win_allocate(mt->win_bytes[mt->me], 1, MPI_INFO_NULL, mt->comm, &base, &mt->win) !=
        MPI_SUCCESS)
        return sp_fail(err, SP_BUSY, "MPI: cannot allocate a window of %ld bytes",
                       (long)mt->win_bytes[mt->me]);
    mt->win_base = base;
    /* errors come back to the caller (a lost rank), not an abort of the job */
    MPI_Win_set_errhandler(mt->win, MPI_ERRORS_RETURN);
    MPI_Win_lock_all(MPI_MODE_NOCHECK, mt->win);
    return 0;
}

typedef struct window_job {
    mpi_transport *mt;
    sp_err err;
} window_job;

static int window_job_run(void *arg)
{
    window_job *j = arg;
    return window_create_now(j->mt, &j->err);
}

/* MPI_Win_allocate and MPI_Win_free wait for every rank and have no
 * nonblocking form: they run where a lost rank cannot hold rank 0
 * (mpi_watch_call). */
static int window_create(mpi_transport *mt, sp_err *err)
{
    static window_job job; /* outlives an abandoned call */
    job.mt = mt;
    job.err.code = 0;
    job.err.text[0] = '\0';
    int rc = mpi_watch_call(window_job_run, &job, "the window's re-creation", err);
    if (rc && !mpi_watch_lost(NULL) && job.err.code) /* the call's own failure */
        *err = job.err;
    return rc;
}

/* A barrier that ends when a rank is lost (mpi_watch.h). */
static bool watched_barrier(mpi_transport *mt, const char *what)
{
    MPI_Request rq;
    if (mpi_watch_lost(NULL))
        return false;
    MPI_Ibarrier(mt->comm, &rq);
    return mpi_watch_wait(&rq, what);
}

static int mt_begin_frame(transport *t, const transport_frame_desc *d, sp_err *err)
{
    mpi_transport *mt = (mpi_transport *)t;
    if (d->nranks != mt->nranks || d->nworkers < 1 || d->nworkers > mt->max_workers ||
        d->first_rank < 0 || d->first_rank >= d->nranks)
        return sp_fail(err, SP_INTERNAL,
                       "transport: %d workers on ranks %d..%d (MPI has %d ranks)", d->nworkers,
                       d->first_rank, d->nranks - 1, mt->nranks);
    mt->first = d->first_rank;
    /* Layout: worker w lives on process transport_worker_rank(w); each
     * process lays its workers out in order, offset word and sequence
     * table, then inbox (a process without workers exposes nothing). */
    for (int p = 0; p < mt->nranks; p++)
        mt->need[p] = 0;
    for (int w = 0; w < d->nworkers; w++) {
        MPI_Aint *off = &mt->need[transport_worker_rank(w, mt->nranks, mt->first)];
        mt->ctrl[w] = *off;
        *off = align_up(*off + (MPI_Aint)(sizeof(uint64_t) * (1 + (size_t)d->npieces[w])));
        mt->data[w] = *off;
        *off = align_up(*off + (MPI_Aint)d->inbox_bytes[w]);
        mt->cap[w] = d->inbox_bytes[w];
        mt->npieces[w] = d->npieces[w];
    }
    mt->nworkers = d->nworkers;
    int regrow = 0;
    for (int p = 0; p < mt->nranks; p++)
        if (mt->need[p] > mt->win_bytes[p])
            regrow = 1;
    if (regrow) {
        /* Every process reaches the same decision from the same layout. */
        for (int p = 0; p < mt->nranks; p++)
            if (mt->need[p] > mt->win_bytes[p])
                mt->win_bytes[p] = align_up(mt->need[p] + mt->need[p] / 4 + 4096);
        int rc = window_create(mt, err);
        if (rc)
            return rc;
    }
    mt->fx0 = d->frame_x0;
    mt->fy0 = d->frame_y0;
    mt->fw = d->frame_w;
    mt->fh = d->frame_h;
    size_t floats = (size_t)d->frame_w * (size_t)d->frame_h * 4;
    if (mt->me == 0 && d->frame) {
        mt->frame = d->frame;
    } else {
        if (floats > mt->own_frame_floats) {
            float *f = malloc(floats * sizeof *f);
            if (!f)
                return sp_fail(err, SP_INTERNAL, "out of memory for the frame window");
            free(mt->own_frame);
            mt->own_frame = f;
            mt->own_frame_floats = floats;
        }
        memset(mt->own_frame, 0, floats * sizeof(float));
        mt->frame = mt->own_frame;
    }
    /* Zero this process's offset words and sequence tables, then let every
     * process start: nobody puts into a table before its owner cleared it. */
    for (int w = 0; w < d->nworkers; w++)
        if (transport_worker_rank(w, mt->nranks, mt->first) == mt->me)
            memset(mt->win_base + mt->ctrl[w], 0, sizeof(uint64_t) * (1 + (size_t)d->npieces[w]));
    memset(&mt->st, 0, sizeof mt->st);
    MPI_Win_sync(mt->win);
    if (!watched_barrier(mt, "the frame's start")) {
        mpi_watch_lost(err);
        return err->code ? err->code : SP_BUSY;
    }
    return 0;
}

static size_t mt_reserve(transport *t, int owner, size_t bytes)
{
    mpi_transport *mt = (mpi_transport *)t;
    uint64_t add = bytes, old = 0;
    int target = transport_worker_rank(owner, mt->nranks, mt->first);
    if (mpi_watch_lost(NULL))
        return 0; /* no MPI call after a loss (mpi_watch.h) */
    pthread_mutex_lock(&mt->lock);
    MPI_Fetch_and_op(&add, &old, MPI_UINT64_T, target, mt->ctrl[owner], MPI_SUM, mt->win);
    MPI_Win_flush(target, mt->win);
    pthread_mutex_unlock(&mt->lock);
    return (size_t)old;
}

static void publish(mpi_transport *mt, int target, int owner, int seq, uint64_t v)
{
    MPI_Accumulate(&v, 1, MPI_UINT64_T, target,
                   mt->ctrl[owner] + (MPI_Aint)(sizeof(uint64_t) * (1 + (size_t)seq)), 1,
                   MPI_UINT64_T, MPI_REPLACE, mt->win);
    MPI_Win_flush(target, mt->win);
}

static void mt_put(transport *t, int from, int owner, int seq, size_t offset,
                   const transport_piece *hdr, const float *px, size_t stride)
{
    mpi_transport *mt = (mpi_transport *)t;
    int target = transport_worker_rank(owner, mt->nranks, mt->first);
    double t0 = now_ms();
    if (mpi_watch_lost(NULL))
        return;
    pthread_mutex_lock(&mt->lock);
    mt->st.pieces++;
    if (hdr->w <= 0 || hdr->h <= 0) {
        publish(mt, target, owner, seq, TRANSPORT_SEQ_EMPTY);
        mt->st.ms += now_ms() - t0;
        pthread_mutex_unlock(&mt->lock);
        return;
    }
    size_t bytes = transport_piece_bytes(hdr->w, hdr->h);
    if (offset + bytes > mt->cap[owner] || growbuf_reserve(&mt->pack, &mt->pack_cap, bytes, 4096)) {
        /* Beyond the bound the frame's setup gave: the driver's bug; the
         * piece is published empty rather than written past the inbox. */
        publish(mt, target, owner, seq, TRANSPORT_SEQ_EMPTY);
        pthread_mutex_unlock(&mt->lock);
        return;
    }
    transport_piece_pack(mt->pack, hdr, px, stride);
    MPI_Put(mt->pack, (int)bytes, MPI_BYTE, target, mt->data[owner] + (MPI_Aint)offset,
            (int)bytes, MPI_BYTE, mt->win);
    /* The bytes are in the owner's memory before their offset is. */
    MPI_Win_flush(target, mt->win);
    publish(mt, target, owner, seq, (uint64_t)offset + 1);
    if (target != mt->me)
        mt->st.bytes += bytes;
    mt->st.ms += now_ms() - t0;
    pthread_mutex_unlock(&mt->lock);
    (void)from;
}

static const transport_piece *mt_poll(transport *t, int owner, int seq)
{
    mpi_transport *mt = (mpi_transport *)t;
    uint64_t none = 0, v = 0;
    if (mpi_watch_lost(NULL))
        return NULL;
    pthread_mutex_lock(&mt->lock);
    MPI_Fetch_and_op(&none, &v, MPI_UINT64_T, mt->me,
                     mt->ctrl[owner] + (MPI_Aint)(sizeof(uint64_t) * (1 + (size_t)seq)), MPI_NO_OP,
                     mt->win);
    MPI_Win_flush(mt->me, mt->win);
    if (v)
        MPI_Win_sync(mt->win); /* the piece's bytes, put before v, are visible to loads */
    pthread_mutex_unlock(&mt->lock);
    return transport_piece_published(mt->win_base + mt->data[owner], v);
}

static void mt_barrier(transport *t, int rank)
{
    mpi_transport *mt = (mpi_transport *)t;
    /* a lost rank: its pieces never come; the owners composite what did,
     * and the frame's driver answers 503 (mpi_frame_lost) */
    (void)watched_barrier(mt, "the barrier after the splatting");
    (void)rank;
}

static float *mt_frame(transport *t, int rank)
{
    (void)rank;
    return ((mpi_transport *)t)->frame;
}

/* Collective: every process sends its tiles' pixels to rank 0, which
 * copies them into its frame (its own tiles are there already). */
static void mt_gather(transport *t, int rank, const int (*rects)[4], int n)
{
    mpi_transport *mt = (mpi_transport *)t;
    (void)rank;
    double t0 = now_ms();
    /* Packed: n, then per rect its four ints and its rows of pixels. */
    size_t bytes = sizeof(int);
    for (int i = 0; i < n; i++)
        bytes += 4 * sizeof(int) +
                 (size_t)(rects[i][2] - rects[i][0]) * (size_t)(rects[i][3] - rects[i][1]) * 16;
    if (mt->me == 0)
        bytes = 0;
    if (growbuf_reserve(&mt->pack, &mt->pack_cap, bytes + sizeof(int), 4096))
        bytes = 0; /* nothing sent: the frame lacks these tiles, and says nothing */
    if (bytes) {
        unsigned char *p = mt->pack;
        memcpy(p, &n, sizeof n);
        p += sizeof n;
        for (int i = 0; i < n; i++) {
            memcpy(p, rects[i], 4 * sizeof(int));
            p += 4 * sizeof(int);
            size_t row = (size_t)(rects[i][2] - rects[i][0]) * 16;
            for (int y = rects[i][1]; y < rects[i][3]; y++) {
                const float *src = mt->frame + ((size_t)(y - mt->fy0) * (size_t)mt->fw +
                                                (size_t)(rects[i][0] - mt->fx0)) * 4;
                memcpy(p, src, row);
                p += row;
            }
        }
    }
    int mine = (int)bytes;
    int *counts = NULL, *displs = NULL;
    unsigned char *all = NULL;
    if (mt->me == 0) {
        counts = calloc((size_t)mt->nranks, sizeof *counts);
        displs = calloc((size_t)mt->nranks, sizeof *displs);
    }
    MPI_Request rq;
    bool ok = !mpi_watch_lost(NULL);
    if (ok) {
        MPI_Igather(&mine, 1, MPI_INT, counts, 1, MPI_INT, 0, mt->comm, &rq);
        ok = mpi_watch_wait(&rq, "the gather of the tiles");
    }
    size_t total = 0;
    if (ok && mt->me == 0 && counts && displs) {
        for (int p = 0; p < mt->nranks; p++) {
            displs[p] = (int)total;
            total += (size_t)counts[p];
        }
        all = malloc(total ? total : 1);
    }
    if (ok) {
        MPI_Igatherv(mt->pack, mine, MPI_BYTE, all, counts, displs, MPI_BYTE, 0, mt->comm, &rq);
        ok = mpi_watch_wait(&rq, "the gather of the tiles");
    }
    if (ok && mt->me == 0 && all) {
        for (int p = 1; p < mt->nranks; p++) {
            const unsigned char *q = all + displs[p];
            if (!counts[p])
                continue;
            int m;
            memcpy(&m, q, sizeof m);
            q += sizeof m;
            for (int i = 0; i < m; i++) {
                int r[4];
                memcpy(r, q, sizeof r);
                q += sizeof r;
                size_t row = (size_t)(r[2] - r[0]) * 16;
                for (int y = r[1]; y < r[3]; y++) {
                    float *dst = mt->frame + ((size_t)(y - mt->fy0) * (size_t)mt->fw +
                                              (size_t)(r[0] - mt->fx0)) * 4;
                    memcpy(dst, q, row);
                    q += row;
                }
            }
        }
    }
    if (mt->me != 0)
        mt->st.bytes += bytes;
    mt->st.ms += now_ms() - t0;
    free(all);
    free(counts);
    free(displs);
}

static void mt_stats(const transport *t, int rank, transport_stats *out)
{
    (void)rank;
    *out = ((const mpi_transport *)t)->st;
}

static void mt_destroy(transport *t)
{
    mpi_transport *mt = (mpi_transport *)t;
    if (mt->win_base) {
        MPI_Win_unlock_all(mt->win);
        MPI_Win_free(&mt->win);
    }
    pthread_mutex_destroy(&mt->lock);
    free(mt->win_bytes);
    free(mt->need);
    free(mt->ctrl);
    free(mt->data);
    free(mt->cap);
    free(mt->npieces);
    free(mt->own_frame);
    free(mt->pack);
    free(mt);
}

static const transport_ops mpi_ops = {
    .name = "mpi",
    .begin_frame = mt_begin_frame,
    .reserve = mt_reserve,
    .put = mt_put,
    .poll = mt_poll,
    .barrier = mt_barrier,
    .frame = mt_frame,
    .gather = mt_gather,
    .stats = mt_stats,
    .destroy = mt_destroy,
};

bool transport_mpi_available(void)
{
    return true;
}

int transport_mpi_init(int *argc, char ***argv, int *rank, int *nranks, sp_err *err)
{
    int provided = 0;
    if (MPI_Init_thread(argc, argv, MPI_THREAD_MULTIPLE, &provided) != MPI_SUCCESS)
        return sp_fail(err, SP_BUSY, "MPI does not start (MPI_Init_thread failed)");
    if (provided < MPI_THREAD_SERIALIZED) {
        MPI_Finalize();
        return sp_fail(err, SP_BUSY,
                       "MPI gives thread level %d; splatd needs MPI_THREAD_SERIALIZED", provided);
    }
    /* A failed call returns its error to the caller instead of aborting the
     * job, so that a lost rank becomes an answer (mpi_watch.h). */
    MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
    MPI_Comm_rank(MPI_COMM_WORLD, rank);
    MPI_Comm_size(MPI_COMM_WORLD, nranks);
    return 0;
}

void transport_mpi_finalize(void)
{
    int up = 0, down = 0;
    MPI_Initialized(&up);
    MPI_Finalized(&down);
    if (up && !down)
        MPI_Finalize();
}

transport *transport_mpi_new(int max_workers, sp_err *err)
{
    mpi_transport *mt = calloc(1, sizeof *mt);
    if (!mt) {
        sp_fail(err, SP_INTERNAL, "out of memory for the MPI transport");
        return NULL;
    }
    mt->base.ops = &mpi_ops;
    mt->comm = MPI_COMM_WORLD;
    MPI_Comm_rank(mt->comm, &mt->me);
    MPI_Comm_size(mt->comm, &mt->nranks);
    mt->max_workers = max_workers < 1 ? 1 : max_workers;
    pthread_mutex_init(&mt->lock, NULL);
    size_t W = (size_t)mt->max_workers, R = (size_t)mt->nranks;
    mt->win_bytes = calloc(R, sizeof *mt->win_bytes);
    mt->need = calloc(R, sizeof *mt->need);
    mt->ctrl = calloc(W, sizeof *mt->ctrl);
    mt->data = calloc(W, sizeof *mt->data);
    mt->cap = calloc(W, sizeof *mt->cap);
    mt->npieces = calloc(W, sizeof *mt->npieces);
    int ok = mt->win_bytes && mt->need && mt->ctrl && mt->data && mt->cap && mt->npieces;
    /* Every process must take part in the window's creation even if its
     * own allocations failed: agree first. */
    int all_ok = 0;
    MPI_Allreduce(&ok, &all_ok, 1, MPI_INT, MPI_LAND, mt->comm);
    if (!all_ok) {
        sp_fail(err, SP_INTERNAL, "out of memory for the MPI transport");
        mt_destroy(&mt->base);
        return NULL;
    }
    for (size_t p = 0; p < R; p++)
        mt->win_bytes[p] = 4096;
    if (window_create(mt, err)) {
        mt_destroy(&mt->base);
        return NULL;
    }
    return &mt->base;
}

#else /* !SPLATD_HAVE_MPI */

bool transport_mpi_available(void)
{
    return false;
}

int transport_mpi_init(int *argc, char ***argv, int *rank, int *nranks, sp_err *err)
{
    (void)argc;
    (void)argv;
    *rank = 0;
    *nranks = 1;
    return sp_fail(err, SP_BUSY, "--mpi is not available: splatd was built without MPI "
                                 "(install libopenmpi-dev and rebuild)");
}

void transport_mpi_finalize(void)
{
}

transport *transport_mpi_new(int max_workers, sp_err *err)
{
    (void)max_workers;
    sp_fail(err, SP_BUSY, "--mpi is not available: splatd was built without MPI");
    return NULL;
}

#endif
