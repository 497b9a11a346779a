/* What a frame reports back: the code of a frame that was cancelled, and
 * its timings and counts (STATS, docs/protocol.md).  Plain data on
 * params.h, so that the splatter and the parallel wing report without
 * including the renderer's render.h. */
#ifndef SPLATD_STATS_H
#define SPLATD_STATS_H

#include <stdint.h>

#include "server/render/params.h" /* RENDER_MAX_WORKERS */

/* render_frame's result when render_params.cancel was set during the frame
 * (not a protocol code: the client it was for has gone; cf. nginx's 499). */
#define RENDER_CANCELLED 499

/* Ranks whose Table 1 figures a frame reports (mpi_frame_start refuses more). */
#define RENDER_MAX_RANKS 64

/* Timings and counts of the last frame, named as in the T3D paper's Table 1. */
typedef struct render_stats {
    double queue_ms;                  /* waiting for turns (other clients' frames) */
    double total_ms, setup_ms, classify_ms, splat_ms, splat_imbalance_pct;
    double local_composite_ms, final_composite_ms, final_imbalance_pct;
    double communication_ms;
    uint64_t communication_bytes;
    uint64_t splats;                  /* voxels splatted (all workers) */
    uint64_t culled;                  /* voxels skipped behind opaque pixels (splat.h) */
    int workers, blocks;
    uint64_t worker_splats[RENDER_MAX_WORKERS];
    double splat_count_imbalance_pct; /* max/mean - 1 of worker_splats, % */
    int threads;                      /* OS threads that ran the workers */
    int sheet_axis;                   /* SPLAT: the sheets' (and slabs') grid axis; else -1 */
    int sheared;                      /* SPLAT: 1 = splatted into the sheared image
                                         (docs/render.md, "The sheared splat image") */
    /* Under --mpi, the T3D paper's Table 1 per rank (process): its
     * threads' splatting and final compositing (the slowest thread), its
     * voxels splatted, its transport's time and bytes.  ranks 0: not MPI.
     * rank_first: the first rank that renders (1: rank 0 only serves,
     * --mpi-rank0 serve); the figures over the ranks are over those. */
    int ranks, rank_first;
    double rank_splat_ms[RENDER_MAX_RANKS], rank_final_ms[RENDER_MAX_RANKS];
    double rank_comm_ms[RENDER_MAX_RANKS];
    uint64_t rank_splats[RENDER_MAX_RANKS], rank_comm_bytes[RENDER_MAX_RANKS];
    /* and its data (docs/parallel.md, "Each rank reads its blocks"): bytes
     * read from the file for the frame's volume (rank 0: the whole), bytes
     * of it held, and the slices (ghosts included) and runs of slices of
     * its last read (rank 0: that its workers' blocks need). */
    uint64_t rank_read_bytes[RENDER_MAX_RANKS], rank_volume_bytes[RENDER_MAX_RANKS];
    int rank_slices[RENDER_MAX_RANKS], rank_slab_runs[RENDER_MAX_RANKS];
    /* its home slab (the part of the counts it makes the plans from:
     * docs/parallel.md, "Plans from the ranks' counts") and the time it
     * spent on its part in this frame (0: the counts were known) */
    uint64_t rank_home_bytes[RENDER_MAX_RANKS];
    double rank_count_ms[RENDER_MAX_RANKS];
} render_stats;

#endif
