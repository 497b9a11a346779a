/* Worker-to-worker traffic of the parallel splatter (docs/design.md, "One frame",
 * step 4; docs/parallel.md, "The parallel splatter").  Everything that moves between workers
 * goes through these calls, so that the renderer does not know whether its
 * workers are threads sharing memory (transport_threads.c, the default) or
 * MPI ranks (an implementation would use MPI_Fetch_and_op for reserve,
 * MPI_Put + MPI_Win_flush + an atomic store of the sequence word for put,
 * MPI_Barrier, and puts of the owners' tiles to rank 0 for gather).
 *
 * Words:
 *  - worker: a logical worker, 0..nworkers-1 (P of WORKERS P R); it owns
 *    the blocks assigned to it and the screen tiles interleaved to it.
 *  - rank: an executor (a thread, or an MPI process); worker w runs on rank
 *    transport_worker_rank(w, nranks, first_rank): w % nranks, or, when
 *    rank 0 only serves (splatd --mpi-rank0 serve), 1 + w % (nranks - 1).
 *    Barriers are between ranks.
 *  - inbox: per owner, a byte buffer that senders fill at offsets reserved
 *    with an atomic fetch-and-add on its offset word (the T3D splatter's
 *    shmem_swap pattern): no locks on the hot path.
 *  - seq: per owner, the pieces it will receive, numbered tile by tile in
 *    visibility order (known to every worker from the frame's setup).  A
 *    put publishes its piece under its seq number; the owner composites a
 *    tile's pieces strictly in seq order, never in arrival order, so images
 *    repeat bit for bit. */
#ifndef SPLATD_TRANSPORT_H
#define SPLATD_TRANSPORT_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "shared/error.h"

/* A piece: the part of one block's sub-image inside one tile, the header
 * followed by w*h premultiplied RGBA floats.  Its bytes are
 * transport_piece_bytes(w, h).  w = h = 0: the block covers nothing there. */
typedef struct transport_piece {
    int32_t block;          /* the block's visibility rank (for checks) */
    int32_t x0, y0, w, h;   /* splat-image pixels */
    int32_t pad[3];         /* 32 bytes: pixels stay 16-byte aligned */
} transport_piece;

static inline size_t transport_piece_bytes(int w, int h)
{
    return sizeof(transport_piece) + (size_t)w * (size_t)h * 4 * sizeof(float);
}

/* The piece's transport_piece_bytes(hdr->w, hdr->h) bytes at dst, as every
 * transport's put sends them: the header, then its rows packed (hdr->h rows
 * of hdr->w pixels read from px with a row stride of `stride` floats). */
static inline void transport_piece_pack(unsigned char *dst, const transport_piece *hdr,
                                        const float *px, size_t stride)
{
    memcpy(dst, hdr, sizeof *hdr);
    float *d = (float *)(void *)(dst + sizeof *hdr);
    const size_t row = (size_t)hdr->w * 4;
    for (int y = 0; y < hdr->h; y++)
        memcpy(d + (size_t)y * row, px + (size_t)y * stride, row * sizeof(float));
}

/* A sequence word, the one per piece put publishes and poll reads: 0 until
 * the piece arrives, TRANSPORT_SEQ_EMPTY for an empty piece, else the
 * piece's offset in its owner's inbox + 1 (0 stays free for "not yet"). */
#define TRANSPORT_SEQ_EMPTY UINT64_MAX

/* poll's answer for the sequence word `word` of an inbox that starts at
 * inbox: NULL (not arrived), an empty piece, or the piece in the inbox. */
static inline const transport_piece *transport_piece_published(const unsigned char *inbox,
                                                               uint64_t word)
{
    static const transport_piece empty = {-1, 0, 0, 0, 0, {0, 0, 0}};
    if (word == 0)
        return NULL;
    if (word == TRANSPORT_SEQ_EMPTY)
        return &empty;
    return (const transport_piece *)(const void *)(inbox + (word - 1));
}

/* The rank that runs worker w: ranks first_rank..nranks-1 in turn.
 * first_rank is 0, or 1 when rank 0 renders nothing (docs/parallel.md,
 * "Rank 0 only serving").  The one mapping of the frame driver, the
 * transports, the ranks' reads and Table 1, so they cannot disagree. */
static inline int transport_worker_rank(int w, int nranks, int first_rank)
{
    return first_rank + w % (nranks - first_rank);
}

typedef struct transport_frame_desc {
    int nworkers;              /* logical workers = tile owners */
    int nranks;                /* executors (transport_worker_rank) */
    const size_t *inbox_bytes; /* [nworkers]: bound on the bytes put to each owner */
    const int *npieces;        /* [nworkers]: pieces each owner receives (seq range) */
    float *frame;              /* rank 0's frame window, premultiplied RGBA */
    int frame_x0, frame_y0, frame_w, frame_h; /* its place in the splat image */
    int first_rank;            /* 0, or 1: rank 0 runs no worker (< nranks) */
} transport_frame_desc;

typedef struct transport_stats {
    uint64_t bytes;            /* bytes put to other workers (headers included) */
    uint64_t pieces;           /* pieces put (to any worker) */
    double ms;                 /* time inside put and gather */
} transport_stats;

typedef struct transport transport;

typedef struct transport_ops {
    const char *name;
    /* Called once per frame by the frame's driver, before any rank starts. */
    int (*begin_frame)(transport *t, const transport_frame_desc *d, sp_err *err);
    /* A byte offset in owner's inbox for a piece of `bytes` (atomic add). */
    size_t (*reserve)(transport *t, int owner, size_t bytes);
    /* Writes the piece (header, then hdr->h rows of hdr->w pixels read from
     * px with a row stride of `stride` floats) at offset and publishes it as
     * owner's piece `seq`.  An empty piece (w or h 0) needs no reserve;
     * offset is then ignored.  `from` is the sending rank (the thread that
     * splatted the block; blocks are shared out at run time); bytes to
     * another rank than the owner's (transport_worker_rank) count as traffic. */
    void (*put)(transport *t, int from, int owner, int seq, size_t offset,
                const transport_piece *hdr, const float *px, size_t stride);
    /* Owner's piece `seq` if it has arrived (header, pixels after it), else
     * NULL.  Called only by the owner's rank. */
    const transport_piece *(*poll)(transport *t, int owner, int seq);
    /* Returns when every rank has called it. */
    void (*barrier)(transport *t, int rank);
    /* Where the workers of `rank` composite their tiles: a window of the
     * frame's size and place (frame_w floats x 4 per row). */
    float *(*frame)(transport *t, int rank);
    /* Makes rank's tiles ([x0, y0, x1, y1) in splat-image pixels, n of
     * them) part of rank 0's frame.  After the last rank's gather, and once
     * the frame's ranks have all returned, rank 0's frame is complete. */
    void (*gather)(transport *t, int rank, const int (*rects)[4], int n);
    void (*stats)(const transport *t, int rank, transport_stats *out);
    void (*destroy)(transport *t);
} transport_ops;

struct transport {
    const transport_ops *ops;
};

static inline int transport_begin_frame(transport *t, const transport_frame_desc *d, sp_err *err)
{
    return t->ops->begin_frame(t, d, err);
}
static inline size_t transport_reserve(transport *t, int owner, size_t bytes)
{
    return t->ops->reserve(t, owner, bytes);
}
static inline void transport_put(transport *t, int from, int owner, int seq, size_t offset,
                                 const transport_piece *hdr, const float *px, size_t stride)
{
    t->ops->put(t, from, owner, seq, offset, hdr, px, stride);
}
static inline const transport_piece *transport_poll(transport *t, int owner, int seq)
{
    return t->ops->poll(t, owner, seq);
}
static inline void transport_barrier(transport *t, int rank)
{
    t->ops->barrier(t, rank);
}
static inline float *transport_frame(transport *t, int rank)
{
    return t->ops->frame(t, rank);
}
static inline void transport_gather(transport *t, int rank, const int (*rects)[4], int n)
{
    t->ops->gather(t, rank, rects, n);
}
static inline void transport_get_stats(const transport *t, int rank, transport_stats *out)
{
    t->ops->stats(t, rank, out);
}
static inline void transport_free(transport *t)
{
    if (t)
        t->ops->destroy(t);
}

/* Shared memory between threads of one process (transport_threads.c):
 * puts are memcpy into the owner's inbox, ranks share one frame, so gather
 * moves nothing.  max_workers bounds nworkers, max_ranks bounds nranks. */
transport *transport_threads_new(int max_workers, int max_ranks);

#endif
