/* Blocks and their workers (docs/design.md, "One frame", step 4).
 *
 * Blocks are slabs: runs of whole sheets along the frame's sheet axis,
 * spanning the volume across it, so that no sheet's footprints are split
 * between blocks and the image equals one block's (splat.h, "Blocks are
 * slabs"; docs/parallel.md, "No seams").  A plan is made per
 * sheet axis.
 *
 * INTERLEAVED is the T3D splatter's static scheme: P x R slabs of equal
 * thickness dealt out round robin, slab k to worker
 * k mod P.  On sparse data it is badly balanced.
 *
 * BALANCED (the default) uses the non-empty voxel counts of the
 * classification, the splat-count estimate: the volume, taken as its rows
 * in the voxel list's order (slice by slice, row by row), is cut into
 * P x R runs of rows whose largest count is the smallest possible (the
 * linear partition problem), and the slabs are then assigned greedily,
 * largest first, each to the least loaded worker (Graham's LPT rule).  A
 * cut may fall inside a slice: that sheet is *shared* by the two blocks,
 * each splats its rows of it into a partial sheet that is added, not
 * composited, to the other's before the sum is composited (splat.h,
 * render_block).  Whole slices alone cannot be balanced: one of fuel's
 * slices holds more voxels than 1/16 of the volume.  Uniform slabs
 * cannot be balanced by assignment alone either.  Slabs are in visibility
 * order along their axis, front first, for any view.
 *
 * SCREEN is sort-first (image space): P x R bands of image rows of the
 * one whole-volume block that P = 1 renders, each block of the plan the
 * whole volume, band k dealt to worker k mod P.  The bands' rows depend
 * on the view, so they are cut per frame (assign_screen_bands), into
 * equal parts of the non-empty voxel rows projected onto the image,
 * re-weighted by what the context's last bands measured (screen_memory;
 * docs/parallel.md, "Bands of image rows").
 *
 * Counts come from a summed-volume table over cells of 1, 2, 4... voxels,
 * built from the voxel list once per classification (any box's count is
 * then eight lookups), and the prefix counts of the list's rows (a run of
 * rows in two). */
#ifndef SPLATD_ASSIGN_H
#define SPLATD_ASSIGN_H

#include <stddef.h>
#include <stdint.h>

#include "server/data/volume.h"
#include "server/render/classify.h"
#include "server/render/splat.h"
#include "shared/error.h"

#define ASSIGN_MAX_BLOCKS 4096

typedef struct voxel_counts {
    int n[3];          /* volume, voxels */
    int shift;         /* cell side = 1 << shift voxels */
    int nc[3];         /* cells per axis: ceil(n / side) */
    uint32_t *sat;     /* (nc[0]+1) x (nc[1]+1) x (nc[2]+1) summed-volume table */
    size_t cap;        /* entries allocated */
    uint64_t total;
    /* Along the list's sheet axis: the voxels before each row of each
     * slice, in the list's order (slice, row): nslice x nrow + 1 prefix
     * counts, so that any run of rows (a slab) counts in two lookups. */
    int axis, ax_row, nslice, nrow;
    uint64_t *row_prefix;
    size_t row_cap;
    /* and each row's first and last counted column (0 and 0 when it has
     * none): SCREEN's estimate spreads the row's count between them
     * without reading the list (assign_screen_bands) */
    uint16_t (*row_cols)[2];
    size_t cols_cap;
} voxel_counts;

/* Counts the voxels of list l (an n[0] x n[1] x n[2] volume), keeping only
 * those with clip_n . p >= clip_d when clip_on.  Errors: 500 no memory. */
int voxel_counts_build(voxel_counts *vc, const splat_list *l, const int n[3], int clip_on,
                       const double clip_n[3], double clip_d, sp_err *err);
void voxel_counts_free(voxel_counts *vc);

/* A part of the counts (docs/parallel.md, "Plans from the ranks'
 * counts"): what one MPI rank counts of the voxels it owns, in the same
 * cells and rows as voxel_counts, unsummed, so that the parts of all
 * ranks add up (MPI_Reduce, MPI_SUM over `data`) to the counts of the
 * whole volume's list, exactly: voxel_counts_from_parts then gives the
 * voxel_counts that voxel_counts_build gives from the whole list (not its
 * row_cols: SCREEN, which reads them, is refused under --mpi). */
typedef struct voxel_parts {
    int n[3], shift, nc[3];    /* as voxel_counts for an n volume */
    int axis, ax_row, nslice, nrow; /* the rows: of the frame's sheet axis */
    uint32_t *data;            /* cells (nc[0] x nc[1] x nc[2]), then rows (nslice x nrow) */
    size_t ncells, nrows;
} voxel_parts;

/* Zeroed parts of an n volume with rows along sheet axis `axis`.
 * Errors: 500 no memory, 413 more than UINT32_MAX entries. */
int voxel_parts_init(voxel_parts *vp, const int n[3], int axis, sp_err *err);
/* Adds the voxels of list l (any sheet axis; its slice i is the volume's
 * slice whole_slice[i] along l->axis, or i when whole_slice is NULL) whose
 * coordinate along own_axis lies in [own_lo, own_hi), keeping only those
 * with clip_n . p >= clip_d when clip_on (as voxel_counts_build). */
void voxel_parts_add_list(voxel_parts *vp, const splat_list *l, const int *whole_slice,
                          int own_axis, int own_lo, int own_hi, int clip_on,
                          const double clip_n[3], double clip_d);
/* The same for the voxels of volume v (the whole, or a sub-volume along
 * z: its slice i is the whole's sub_slices[i]) whose z lies in [own_lo,
 * own_hi) and that a list would keep under an alpha band (no ISO): valid,
 * finite and keep[cls_index(r, value)] (splat_list_build's test on the
 * codes render.c makes, without making them). */
void voxel_parts_add_values(voxel_parts *vp, const volume *v, const cls_range *r,
                            const uint8_t keep[CLS_LUT_SIZE], int own_lo, int own_hi, int clip_on,
                            const double clip_n[3], double clip_d);
/* The counts from the summed parts.  Errors: 500 no memory. */
int voxel_counts_from_parts(voxel_counts *vc, const voxel_parts *vp, sp_err *err);
void voxel_parts_free(voxel_parts *vp);

/* Non-empty voxels in the box [lo, hi): exact when the box's faces lie on
 * cell boundaries or the volume's faces, otherwise an upper bound (never
 * 0 for a box that has voxels). */
uint64_t voxel_counts_box(const voxel_counts *vc, const int lo[3], const int hi[3]);

typedef struct block_plan {
    int mode;                 /* enum render_assign */
    int axis, ax_row;         /* the slab axis (the list's sheet axis) and its row axis */
    int nworkers;
    int nblocks;
    int (*lo)[3], (*hi)[3];   /* block boxes [lo, hi) in voxels */
    int *row0, *row1;         /* rows of the box's first / last slice (render_block) */
    uint64_t *count;          /* non-empty voxels per block (the estimate) */
    int *worker;              /* owner per block */
    uint64_t *load;           /* estimated splats per worker [nworkers] */
    int cap;                  /* blocks allocated (nodes: 2 cap) */
    render_block *grid_tmp;   /* scratch: INTERLEAVED's uniform slabs, sort keys */
} block_plan;

/* Cuts the n-voxel volume (counts vc) into up to `nblocks` slabs across
 * the sheet axis of vc's list and assigns them to `nworkers` workers by
 * `mode`.  Fewer blocks result when the volume cannot be cut finer (a row
 * for BALANCED; a slice for INTERLEAVED).  Errors: 500. */
int assign_plan(block_plan *plan, const voxel_counts *vc, int mode, int nworkers, int nblocks,
                sp_err *err);
void assign_plan_free(block_plan *plan);
/* Room in plan for nblocks blocks and nworkers loads (zeroed), for a plan
 * filled by other means than assign_plan (one received from MPI rank 0:
 * mpi_data.h).  Errors: 500. */
int assign_plan_reserve(block_plan *plan, int nblocks, int nworkers, sp_err *err);

/* SCREEN's bands for a view: the rows [y0, y1) of the whole volume's
 * box cut into nb consecutive bands [cut[k], cut[k + 1]) (some may be
 * empty) of about equal estimated work.  The estimate: each list row's
 * counted voxels (vc: the clip's, when on) spread evenly over the image
 * rows between its first and last counted voxel centres (vc->row_cols:
 * the list itself is not read), from org (column 0 of row 0 of slice 0)
 * and steps per voxel (steps[grid axis][image x, y]) as splat_frame gives
 * them; hist[i] gets image row y0 + i's estimate.  weight: NULL, or a
 * factor per image row y0 + i (a screen_memory's, below) applied to the
 * estimate before the cut.  hist: room for y1 - y0 + 1 doubles.
 * Deterministic. */
void assign_screen_bands(const voxel_counts *vc, const double org[2], const double step[3][2],
                         int y0, int y1, int nb, const double *weight, double *hist, int *cut);

/* What the last SCREEN frame of a context measured, for the next one's
 * cuts (docs/parallel.md, "Bands of image rows"): a factor per image row
 * by which the estimate erred there, valid for frames of the same key
 * (the voxel list: volume, classification and sheet axis; P x R; the
 * image buffer).  The bands never change the image: a stale or wrong
 * memory costs balance only. */
typedef struct screen_key {
    const void *list, *vox;
    size_t count;
    int axis, nworkers, nbands, buf_w, buf_h;
} screen_key;

typedef struct screen_memory {
    int valid;
    screen_key key;
    int y0, y1;               /* the image rows w covers */
    double *w;                /* factor per row y0 + i (1: as estimated) */
    size_t w_cap;
} screen_memory;

void screen_memory_free(screen_memory *m);

/* The factors for rows [y0, y1) into weight (y1 - y0 doubles): m's where
 * its key is `key` and it covers the row, else 1.  Returns whether any
 * came from m. */
int screen_memory_weights(const screen_memory *m, const screen_key *key, int y0, int y1,
                          double *weight);

/* Learns from a frame cut with weights `weight` (screen_memory_weights')
 * into bands cut[0..nb] over the estimate hist (assign_screen_bands'),
 * whose bands measured work[k]: each row's factor becomes its weight
 * times its band's measured share over its weighted estimated share
 * (clamped), so that the next cut gives a band that took more than its
 * share fewer of these rows; nb <= ASSIGN_MAX_BLOCKS, as a plan's.
 * Errors: -1, no memory or more bands than that (m left invalid). */
int screen_memory_learn(screen_memory *m, const screen_key *key, int y0, int y1,
                        const double *hist, const double *weight, const int *cut, int nb,
                        const double *work);

/* The plan's blocks front to back (nearest first) for a view whose depth
 * (growing toward the eye) changes by depth_step[a] per voxel along grid
 * axis a: an order in which no block is hidden by a later one. */
void assign_visibility_order(const block_plan *plan, const double depth_step[3], int *order);

/* max/mean - 1 of the first n loads, in percent (0 when the mean is 0). */
double assign_imbalance_pct(const uint64_t *load, int n);

#endif
