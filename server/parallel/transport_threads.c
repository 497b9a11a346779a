/* The shared-memory transport (transport.h): the ranks are threads of this
 * process.  reserve is an atomic fetch-and-add on the owner's inbox offset;
 * put copies the piece into the inbox and then publishes its offset in the
 * owner's sequence table with a release store, which the owner's poll reads
 * with an acquire load: a piece is never seen half written.  All ranks
 * composite into the same frame (their tiles are disjoint), so gather has
 * nothing to move. */
#include <stdalign.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

#include "server/parallel/transport.h"
#include "server/parallel/workers.h"
#include "shared/growbuf.h"
#include "shared/timing.h"

/* One owner's inbox, on its own cache lines: senders hammer `offset`. */
typedef struct inbox {
    alignas(64) atomic_size_t offset;
    unsigned char *buf;
    size_t cap;
    _Atomic uint64_t *seq;     /* piece k's sequence word (transport.h) */
    size_t seq_cap;
    int npieces;
} inbox;

/* Per-rank counters, written only by their rank. */
typedef struct rank_stats {
    alignas(64) transport_stats s;
} rank_stats;

typedef struct threads_transport {
    transport base;
    int max_workers, max_ranks;
    int nworkers, nranks, first; /* transport_worker_rank */
    inbox *in;
    rank_stats *st;
    pool_barrier barrier;
    float *frame;
} threads_transport;

static int tt_begin_frame(transport *t, const transport_frame_desc *d, sp_err *err)
{
    threads_transport *tt = (threads_transport *)t;
    if (d->nworkers < 1 || d->nworkers > tt->max_workers || d->nranks < 1 ||
        d->nranks > tt->max_ranks || d->first_rank < 0 || d->first_rank >= d->nranks)
        return sp_fail(err, SP_INTERNAL, "transport: %d workers on %d ranks out of range",
                       d->nworkers, d->nranks);
    tt->nworkers = d->nworkers;
    tt->nranks = d->nranks;
    tt->first = d->first_rank;
    tt->frame = d->frame;
    for (int w = 0; w < d->nworkers; w++) {
        inbox *ib = &tt->in[w];
        if (d->inbox_bytes[w] > ib->cap) {
            /* 16-byte alignment of every piece: sizes are multiples of 16 */
            size_t cap = d->inbox_bytes[w] + d->inbox_bytes[w] / 4 + 4096;
            void *b = aligned_alloc(64, (cap + 63) / 64 * 64);
            if (!b)
                return sp_fail(err, SP_INTERNAL, "out of memory for the workers' inboxes");
            free(ib->buf);
            ib->buf = b;
            ib->cap = cap;
        }
        if (growbuf_reserve(&ib->seq, &ib->seq_cap, (size_t)d->npieces[w], 64))
            return sp_fail(err, SP_INTERNAL, "out of memory for the workers' inboxes");
        ib->npieces = d->npieces[w];
        atomic_store_explicit(&ib->offset, 0, memory_order_relaxed);
        for (int k = 0; k < ib->npieces; k++)
            atomic_init(&ib->seq[k], 0);
    }
    for (int r = 0; r < d->nranks; r++)
        memset(&tt->st[r].s, 0, sizeof tt->st[r].s);
    /* The ranks start after this returns (a thread start or a barrier
     * orders these plain stores before their loads). */
    return 0;
}

static size_t tt_reserve(transport *t, int owner, size_t bytes)
{
    threads_transport *tt = (threads_transport *)t;
    return atomic_fetch_add_explicit(&tt->in[owner].offset, bytes, memory_order_relaxed);
}

static void tt_put(transport *t, int from, int owner, int seq, size_t offset,
                   const transport_piece *hdr, const float *px, size_t stride)
{
    threads_transport *tt = (threads_transport *)t;
    inbox *ib = &tt->in[owner];
    transport_stats *st = &tt->st[from].s;
    double t0 = now_ms();
    st->pieces++;
    if (hdr->w <= 0 || hdr->h <= 0) {
        atomic_store_explicit(&ib->seq[seq], TRANSPORT_SEQ_EMPTY, memory_order_release);
        st->ms += now_ms() - t0;
        return;
    }
    size_t bytes = transport_piece_bytes(hdr->w, hdr->h);
    transport_piece_pack(ib->buf + offset, hdr, px, stride);
    atomic_store_explicit(&ib->seq[seq], (uint64_t)offset + 1, memory_order_release);
    if (from != transport_worker_rank(owner, tt->nranks, tt->first))
        st->bytes += bytes;
    st->ms += now_ms() - t0;
}

static const transport_piece *tt_poll(transport *t, int owner, int seq)
{
    threads_transport *tt = (threads_transport *)t;
    uint64_t v = atomic_load_explicit(&tt->in[owner].seq[seq], memory_order_acquire);
    return transport_piece_published(tt->in[owner].buf, v);
}

static void tt_barrier(transport *t, int rank)
{
    threads_transport *tt = (threads_transport *)t;
    pool_barrier_wait(&tt->barrier, tt->nranks);
}

static float *tt_frame(transport *t, int rank)
{
    return ((threads_transport *)t)->frame;
}

static void tt_gather(transport *t, int rank, const int (*rects)[4], int n)
{
    /* The tiles were composited in place, in the one shared frame. */
}

static void tt_stats(const transport *t, int rank, transport_stats *out)
{
    const threads_transport *tt = (const threads_transport *)t;
    *out = tt->st[rank].s;
}

static void tt_destroy(transport *t)
{
    threads_transport *tt = (threads_transport *)t;
    for (int w = 0; w < tt->max_workers; w++) {
        free(tt->in[w].buf);
        free(tt->in[w].seq);
    }
    free(tt->in);
    free(tt->st);
    pool_barrier_destroy(&tt->barrier);
    free(tt);
}

static const transport_ops threads_ops = {
    .name = "threads",
    .begin_frame = tt_begin_frame,
    .reserve = tt_reserve,
    .put = tt_put,
    .poll = tt_poll,
    .barrier = tt_barrier,
    .frame = tt_frame,
    .gather = tt_gather,
    .stats = tt_stats,
    .destroy = tt_destroy,
};

transport *transport_threads_new(int max_workers, int max_ranks)
{
    threads_transport *tt = calloc(1, sizeof *tt);
    if (!tt)
        return NULL;
    tt->base.ops = &threads_ops;
    tt->max_workers = max_workers < 1 ? 1 : max_workers;
    tt->max_ranks = max_ranks < 1 ? 1 : max_ranks;
    tt->in = aligned_alloc(64, ((size_t)tt->max_workers * sizeof *tt->in + 63) / 64 * 64);
    tt->st = aligned_alloc(64, ((size_t)tt->max_ranks * sizeof *tt->st + 63) / 64 * 64);
    if (!tt->in || !tt->st || pool_barrier_init(&tt->barrier) != 0) {
        free(tt->in);
        free(tt->st);
        free(tt);
        return NULL;
    }
    memset(tt->in, 0, (size_t)tt->max_workers * sizeof *tt->in);
    memset(tt->st, 0, (size_t)tt->max_ranks * sizeof *tt->st);
    for (int w = 0; w < tt->max_workers; w++)
        atomic_init(&tt->in[w].offset, 0);
    return &tt->base;
}
