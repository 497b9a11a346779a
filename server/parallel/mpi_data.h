/* Each MPI rank reads only its blocks (docs/parallel.md, "Each rank reads
 * its blocks", "Rank 0 holds only its slabs").  Rank 0 decides every
 * frame's plan (assign.h: the slabs across the frame's sheet axis and
 * their workers) from the ranks' counts of their home slabs; the plan
 * travels to the other ranks with the frame, so that ranks that hold
 * only part of the volume compute the same pieces.  Rank 0 holds only its
 * slabs of a volume too (a header in its cache), unless a rank cannot
 * read the file.  A rank opens the volume's file itself (the same path under --data-root on
 * every node, checked to be the same file) and reads, in its own reader
 * process, only the slices its workers' blocks cover plus one slice
 * (one coarse slice at a level of detail) on each side for the gradients:
 * the footprints need nothing beyond a block's own sheets.  It keeps one
 * such slab per sheet axis used so far, so its memory for a volume is about
 * 1/N of the whole per axis used, at most 3/N, and reads again only when
 * the range its workers need is no longer inside the slab it holds (a new
 * axis, WORKERS, a plan that moved) or the volume changes (a time step,
 * a variable: a new volume id).  A rank that cannot open the file gets
 * the whole volume from rank 0 instead (the log says why).  Slabs of
 * several axes are kept only while together they hold no more than the
 * whole (at N = 2 the third axis' slab drops the others): at most
 * min(3/N, 1) of the volume.
 *
 * The plan is independent of MPI: its wire format and the range a rank
 * needs are plain functions, unit-tested without MPI. */
#ifndef SPLATD_MPI_DATA_H
#define SPLATD_MPI_DATA_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "server/data/volume.h"
#include "server/parallel/assign.h"
#include "server/render/boundary.h"
#include "shared/error.h"

/* The plan message: the plan's blocks and workers, and the frame's level
 * of detail with the range of the coarse copy at that level (a rank that
 * holds a slab cannot compute the whole coarse copy's range).  pack: a new
 * buffer (free it).  unpack: into plan (assign_plan_free it); 400 on a
 * malformed message. */
int mpi_data_plan_pack(const block_plan *plan, int level, float lod_min, float lod_max,
                       unsigned char **buf, size_t *len, sp_err *err);
int mpi_data_plan_unpack(const unsigned char *buf, size_t len, block_plan *plan, int *level,
                         float *lod_min, float *lod_max, sp_err *err);

/* Called with the id of every sub-volume a rank frees (mpi_frame.c drops
 * its classification: render_context_forget_volume). */
void mpi_data_on_free(void (*fn)(void *arg, uint64_t id), void *arg);

/* The runs of slices [runs[i][0], runs[i][1]) of the whole volume (level 0
 * grid, n slices along the plan's axis) that rank `rank` of nranks reads
 * for the plan made at `level`: those of the blocks with voxels of the
 * workers it runs (transport_worker_rank(w, nranks, first_rank) == rank;
 * first_rank 1: rank 0 only serves), each with one slice of the level's
 * grid on each side (the gradients' central differences), so that every
 * run starts at a multiple of 2^level and ends at one or at n; runs that
 * meet are merged.  runs has room for plan->nblocks.  Returns their
 * number, 0 when the rank splats nothing. */
int mpi_data_need(const block_plan *plan, int level, int n, int rank, int nranks, int first_rank,
                  int (*runs)[2]);

/* What a rank holds of one volume (by rank 0's id; rank 0's own, of a
 * volume it holds the header of). */
typedef struct mpi_rank_volume mpi_rank_volume;

/* From rank 0's volume header (dimensions, spacing, range, id) and its
 * origin (may be NULL: not from a file): opens the file under data_root
 * when it can.  NULL only when out of memory. */
mpi_rank_volume *mpi_data_open(const volume *hdr, const volume_origin *origin, const char *data_root,
                               int rank);
/* The rank reads its slabs itself (else it needs the whole from rank 0). */
bool mpi_data_can_read(const mpi_rank_volume *rv);
/* The whole volume, received from rank 0 (rv takes it). */
void mpi_data_set_whole(mpi_rank_volume *rv, volume *whole);
/* The volume this rank renders the frame's plan from: the whole, or its
 * slabs for the plan's axis (one sub-volume, volume.h), read now when the
 * slabs held do not cover what the plan needs (mpi_data_need).  Valid until the next call or
 * mpi_data_free.  Errors: the read's (dataset_load_slab). */
int mpi_data_frame_volume(mpi_rank_volume *rv, const block_plan *plan, int level, int rank,
                          int nranks, int first_rank, const volume **out, sp_err *err);
/* The home slab (docs/parallel.md, "Plans from the ranks' counts"):
 * the z slices [lo, hi) of the whole's nz that rank `rank` of nranks owns
 * for the counts the plans are made from, uniform over the ranks from
 * `first` on (1: rank 0 only serves and owns none) and cut at multiples
 * of 2^LOD_MAX_LEVEL (the last rank's ends at nz; empty when nz is
 * small). */
void mpi_data_home_range(int nz, int rank, int nranks, int first, int *lo, int *hi);
/* The volume this rank counts its part from: the whole, when it holds
 * it, else its home slab with 2^LOD_MAX_LEVEL ghost slices each side
 * (one slice of the coarsest level, for the gradients), read the first
 * time (one hyperslab: z is the file's slowest axis) and kept with the
 * volume; NULL when it owns no slices.  *lo, *hi: the range it owns.
 * Errors: the read's. */
int mpi_data_home_volume(mpi_rank_volume *rv, int nranks, int first, const volume **out, int *lo,
                         int *hi, sp_err *err);
/* The statistics of the voxels of the slices this rank owns (valid
 * values' min and max, +inf -inf when none; the valid and missing voxel
 * counts), from its home slab (read now if need be): summed over the
 * ranks, the whole's (volume_finish_stats's).  Errors: the read's. */
int mpi_data_home_stats(mpi_rank_volume *rv, int nranks, int first, double *min, double *max,
                        uint64_t *nvalid, uint64_t *nmissing, sp_err *err);
/* Adds the valid voxels of the slices this rank owns to count[bins],
 * binned over [lo, hi] as HISTOGRAM bins the whole (series_bin): summed
 * over the ranks, the whole's histogram.  Errors: the home slab's read. */
int mpi_data_home_histogram(mpi_rank_volume *rv, int nranks, int first, double lo, double hi,
                            long bins,
                            uint64_t *count, sp_err *err);
/* The slices [z0, z1) of the whole whose OPACITY AUTO sums rank `rank`
 * measures: its home slices with 1 <= z < nz - 1 (0 0: none). */
void mpi_data_boundary_slices(int nz, int rank, int nranks, int first, int *z0, int *z1);
/* OPACITY AUTO's sums (boundary.h) of those slices of this rank into
 * out[0 .. z1 - z0), from its home slab (the ghosts give the
 * neighbours).  Errors: the home slab's read. */
int mpi_data_home_boundary(mpi_rank_volume *rv, int nranks, int first, const double spacing[3],
                           boundary_slice *out, sp_err *err);
/* The whole's range, summed from the home slabs after the header came
 * (mpi_frame_volume_stats): the header's and the slabs' held (their
 * classifications' colour and opacity scale). */
void mpi_data_set_range(mpi_rank_volume *rv, float min, float max);
/* Bytes read for the home slab and held by it (not in mpi_data_bytes). */
void mpi_data_home_bytes(const mpi_rank_volume *rv, uint64_t *read, uint64_t *resident);
/* Bytes read from the file for this volume so far (all slabs), and held
 * now (the slabs' or the whole's values and masks); the last read's
 * slices and runs (0 0: none). */
void mpi_data_bytes(const mpi_rank_volume *rv, uint64_t *read, uint64_t *resident, int *slices,
                    int *runs);
void mpi_data_free(mpi_rank_volume *rv);
/* Closes the files kept open for the next volumes of the same file (at
 * the rank's end). */
void mpi_data_close_files(void);

#endif
