/* Frames across MPI processes (`mpirun -np N splatd --mpi`; docs/parallel.md,
 * "Transport over MPI").  Rank 0 runs the daemon; ranks > 0 never listen:
 * they wait in mpi_frame_serve for frame orders.  A SPLAT frame on rank 0
 * sends an order (the render parameters by value, the volume's identity,
 * and, when the other ranks do not hold it yet, its header and the file it
 * came from: each rank reads its own slabs, mpi_data.h, or gets the whole
 * when it cannot); then rank 0 sends the frame's plan, made from every
 * rank's counts of its home slab (mpi_frame_counts, mpi_frame_prepare);
 * then
 * every rank runs the same pipeline on the same inputs, so the frame's plan
 * (blocks, tiles, pieces) is the same everywhere, and par_run on process r
 * runs the logical workers w with w % N == r, their pieces moving through
 * the MPI transport (transport_mpi.h), their tiles gathered to rank 0.
 *
 * Every rank agrees before the frame's first collective call
 * (mpi_frame_agree), so a frame that fails or is cancelled on any rank
 * before its compositing starts is dropped by all of them together; once
 * it runs it completes everywhere (a cancelled frame on rank 0 stops
 * splatting but still reaches the barrier and the gather).
 *
 * One frame at a time: rank 0 holds the MPI frame lock from the order to
 * the last collective call, and every MPI call of the process happens
 * under it (MPI_THREAD_SERIALIZED use).  The parameters and the volume
 * header travel as raw bytes: every rank runs the same binary on the same
 * architecture (homogeneous cluster).
 *
 * Rank 0 may hold a volume's header only (mpi_frame_volume_stats;
 * docs/parallel.md, "Rank 0 holds only its slabs"): it then renders its
 * own slabs of the plan, as every rank does.
 *
 * Faults (mpi_watch.h): every wait of a frame ends when a rank is lost;
 * rank 0 then answers that frame and every later SPLAT frame 503 with the
 * reason, and goes on serving everything else until it is stopped. */
#ifndef SPLATD_MPI_FRAME_H
#define SPLATD_MPI_FRAME_H

#include <stdbool.h>
#include <stdint.h>

#include "server/data/volume.h"
#include "server/parallel/assign.h"
#include "server/parallel/mpi_watch.h"
#include "server/parallel/transport.h"
#include "server/render/boundary.h"
#include "server/render/render.h"
#include "shared/error.h"

/* After transport_mpi_init, on every rank (collective): creates the
 * transport of the frames and the heartbeats (a rank silent for timeout_s
 * seconds is lost).  nranks == 1 leaves frames on threads.  rank0_serves
 * (--mpi-rank0 serve): the workers run on ranks 1..nranks-1 only; refused
 * (503) at nranks == 1. */
int mpi_frame_start(int rank, int nranks, double timeout_s, bool rank0_serves, sp_err *err);
/* Rank 0 at shutdown tells the others to stop (they return from
 * mpi_frame_serve); every rank then frees the transport.  Collective.
 * Returns 0, then MPI_Finalize follows; or, on rank 0 when a rank has
 * been lost, MPI_WATCH_EXIT_LOST once it has told the other ranks to exit
 * (no MPI_Finalize then: it would wait for the lost rank). */
int mpi_frame_stop(void);
/* A rank has been lost: why gets 503 and the reason (may be NULL). */
bool mpi_frame_lost(sp_err *why);

/* More than one MPI process takes part in SPLAT frames. */
bool mpi_frame_on(void);
int mpi_frame_rank(void);
int mpi_frame_nranks(void);
/* The first rank that runs workers: 0, or 1 when rank 0 only serves; the
 * frame's transport_worker_rank(w, mpi_frame_nranks(), this). */
int mpi_frame_first_rank(void);
transport *mpi_frame_transport(void);

/* Rank 0: takes the frame lock and sends the frame's order.  Always pair
 * with mpi_frame_end, whatever it returns. */
int mpi_frame_order(const volume *v, const render_params *p, sp_err *err);
/* The frame is over on this rank: if it never reached the agreement, it
 * votes no there (so the other ranks drop it too); rank 0 releases the lock. */
void mpi_frame_end(void);
/* Before the frame's first collective call, every rank says whether it is
 * ready; true when all are.  Clears the frame's pending vote. */
bool mpi_frame_agree(bool ok);
/* Sums n doubles over all ranks, in place (collective); false when a rank
 * was lost. */
bool mpi_frame_sum(double *v, int n);

/* The frame's plan (assign.h), decided on rank 0 and sent with the frame
 * (docs/parallel.md, "Each rank reads its blocks"): on rank 0 sends
 * *plan to the others; on ranks > 0 sets *plan to the one received.
 * Called by par_begin, once per frame.  Errors (ranks > 0): 500 none. */
struct block_plan;
int mpi_frame_plan(const struct block_plan **plan, sp_err *err);
/* Rank 0: the frame's level of detail and its coarse copy's range, sent
 * with the plan.  Ranks > 0: that range, for a coarse copy of their slab
 * (false when the frame is at another level or has no plan). */
void mpi_frame_note_lod(int level, float min, float max);
bool mpi_frame_lod_range(int level, float *min, float *max);
/* This rank's bytes of the frame's volume: read from the file (rank 0:
 * the whole, once; others: their slabs so far), held now, and the slices
 * and runs of slices of its last read (rank 0: that its blocks need). */
void mpi_frame_rank_bytes(uint64_t *read, uint64_t *resident, int *slices, int *runs);

/* Rank 0, when the frame's plan needs counts it does not have (par_begin,
 * once per list; docs/parallel.md, "Plans from the ranks' counts"): asks
 * every rank for its part, the voxels of its home z slices
 * (mpi_data_home_range) in the frame's list f at the frame's level of
 * detail on the level's grid n, counts its own from f's list meanwhile,
 * and sums them (MPI_Reduce) into vc: the counts voxel_counts_build gives
 * from the whole list.  Errors: 500 (a rank could not count its part; its
 * log says why), 503 a rank was lost. */
int mpi_frame_counts(const splat_frame *f, const int n[3], voxel_counts *vc, sp_err *err);
/* Rank 0 holds only its slabs (docs/parallel.md, "Rank 0 holds only its
 * slabs"): the ds_remote stats of its loads (dataset.h) under --mpi.
 * Introduces the header-only volume hdr to every rank, which opens its
 * file and reads its home slab (rank 0 too, under the --data-root given
 * to mpi_frame_rank0_setup), and sums the slabs' statistics into hdr.
 * Returns 0; 1 when a rank cannot read the file or a rank was lost (rank
 * 0 then reads the voxels itself, and sends them to the ranks that
 * cannot read, as for any volume it holds whole). */
int mpi_frame_volume_stats(void *arg, volume *hdr, sp_err *err);
/* Rank 0, HISTOGRAM of a header-only volume: the ranks bin the valid
 * voxels of the slices they own over [lo, hi] (as the whole is binned)
 * and the bins are summed (MPI_Reduce) and added to count[bins] (as
 * histogram_add adds).  0; 1 when a rank could not or was lost (count
 * untouched: rank 0 then bins the whole itself). */
int mpi_frame_histogram(const volume *hdr, double lo, double hi, long bins, size_t *count,
                        sp_err *err);
/* Rank 0, OPACITY AUTO of a header-only volume: the ranks measure the
 * slices of their home slabs (boundary_measure_slices), rank 0 gathers
 * them (MPI_Gatherv) and sums them in z order into out: the profile
 * boundary_measure gives of the whole, to the last bit.  0; 1 when a rank
 * could not or was lost (rank 0 then measures the whole itself). */
int mpi_frame_boundary(const volume *hdr, const double spacing[3], boundary_profile *out,
                       sp_err *err);
/* Rank 0: where it opens files for its own slabs, and the context whose
 * classifications of them are forgotten with them (NULL: none, once the
 * context is freed). */
void mpi_frame_rank0_setup(const char *data_root, render_context *ctx);
/* Rank 0, a SPLAT frame of a header-only volume v, after mpi_frame_order:
 * the frame's plan, made now from every rank's counts of its home slab
 * (kept for the next frames of the same volume, classification, level,
 * axis, clip and WORKERS), and *slab, rank 0's slabs of v for that plan
 * (read now if need be), which the frame renders as a rank > 0 renders
 * its own; mpi_frame_plan then sends that plan.  Errors: 400 SCREEN, 500,
 * 503, the reads'. */
int mpi_frame_prepare(render_context *ctx, const volume *v, const render_params *p,
                      const volume **slab, sp_err *err);
/* Rank 0 made this frame's plan ahead (mpi_frame_prepare). */
bool mpi_frame_ahead(void);
/* This rank's home slab bytes held (0 on rank 0, which holds the whole)
 * and the time it spent counting its part in this frame (0: no counts). */
void mpi_frame_rank_home(uint64_t *home_bytes, double *count_ms);

/* Ranks > 0: renders the orders rank 0 sends with ctx until it says quit,
 * opening the volumes' files under data_root (mpi_data.h).  Returns 0, or
 * the MPI error that ended it. */
int mpi_frame_serve(render_context *ctx, const char *data_root);

#endif
