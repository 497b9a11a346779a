/* Westover feed-forward splatting, per block (Westover 1990, "Footprint
 * evaluation for volume rendering"; the block decomposition follows the
 * parallel splatter on the Cray T3D, see docs/render.md, "The renderer").
 *
 * The volume is cut into blocks (boxes of voxels).  A block is splatted on
 * its own into its own sub-image, which covers only the block's screen
 * bounding box: sheet by sheet (the block's slices along the axis most
 * perpendicular to the view, front to back) each non-transparent voxel's
 * footprint stamp is added into a sheet buffer, and the sheet buffer is then
 * composited "under" the sub-image (front-to-back over operator, Porter &
 * Duff 1984).  Pixels whose accumulated opacity passes the early ray
 * termination threshold are closed: later voxels covering only closed pixels
 * are not splatted.  The block sub-images are finally composited front to
 * back in visibility order (server/parallel/parallel.c, the frame driver).
 * Blocks are slabs of whole sheets (see "Blocks are slabs" below), so that
 * this equals splatting one block.  splat_block is the unit the driver
 * distributes; it touches no shared state.
 *
 * Empty space is never visited voxel by voxel: the voxels to splat come from
 * splat_list, per slice and row runs of non-transparent voxels built once
 * per classification (and per sheet axis), with their classification codes
 * stored beside them in traversal order. */
#ifndef SPLATD_SPLAT_H
#define SPLATD_SPLAT_H

#include <stddef.h>
#include <stdint.h>

#include "server/render/classify.h"
#include "server/render/footprint.h"
#include "server/render/vec4.h"
#include "shared/error.h"

/* One non-transparent voxel of a list row. */
typedef struct splat_voxel {
    uint16_t col;   /* position along the row (the sheet's column axis) */
    uint16_t tf;    /* colour index (classify.h) */
    uint16_t nrm;   /* normal code (shade.h) */
    uint16_t acode; /* opacity index into the frame's corrected table */
} splat_voxel;

/* Non-transparent voxels ordered by slice along `axis`, then row, then
 * column.  Axis 2 (z): rows y, columns x; axis 1 (y): rows z, columns x;
 * axis 0 (x): rows z, columns y.  Each row is indexed in chunks of
 * SPLAT_CHUNK columns, so that a block starting at a multiple of
 * SPLAT_CHUNK finds its first voxel of a row in one lookup. */
#define SPLAT_CHUNK 16

typedef struct splat_list {
    int axis, ax_row, ax_col;
    int nslice, nrow, ncol;
    int nchunk;            /* chunks per row: ceil(ncol / SPLAT_CHUNK) */
    uint32_t *chunk_start; /* nslice*nrow*nchunk + 1 offsets into vox: the first
                              voxel of (slice, row) at column >= SPLAT_CHUNK*k */
    splat_voxel *vox;
    size_t count;
    /* Slices are always named in the whole volume's grid.  NULL: the list
     * has them all; else its slice of whole slice s is slice_local[s] (a
     * sub-volume that a rank under MPI holds: slabs across this axis;
     * docs/parallel.md, "Each rank reads its blocks"). */
    const int *slice_local;
} splat_list;

/* The list's own index of whole slice s. */
static inline size_t splat_list_slice(const splat_list *l, int s)
{
    return l->slice_local ? (size_t)l->slice_local[s] : (size_t)s;
}

/* First voxel of (slice, row) at column >= c, and the row's end. */
static inline size_t splat_list_find(const splat_list *l, int slice, int row, int c, size_t *end)
{
    size_t base = (splat_list_slice(l, slice) * l->nrow + row) * l->nchunk;
    *end = l->chunk_start[base + l->nchunk];
    int k = c / SPLAT_CHUNK;
    size_t i = k < l->nchunk ? l->chunk_start[base + k] : *end;
    while (i < *end && l->vox[i].col < c)
        i++;
    return i;
}

/* The in-sheet axes of a sheet axis. */
void splat_list_axes(int axis, int *ax_row, int *ax_col);

/* Builds the list for sheets along axis from the dense per-voxel codes.
 * A voxel is kept when tf[i] != CLS_EMPTY and keep[acode] is non-zero
 * (acode = tf when acode is NULL).  Errors: 413 dimensions over 65535, 500. */
int splat_list_build(splat_list *l, int axis, const int n[3], const uint16_t *tf,
                     const uint16_t *nrm, const uint16_t *acode, const uint8_t keep[CLS_LUT_SIZE],
                     sp_err *err);
void splat_list_free(splat_list *l);

/* Everything a block needs to be splatted: read-only during a frame. */
typedef struct splat_frame {
    const splat_list *list;      /* the list for this frame's sheet axis */
    int axis, ax_row, ax_col;
    int reverse;                 /* front to back = decreasing slice index */
    int buf_w, buf_h;            /* the whole splat image, pixels */
    double org[2];               /* splat-image position of grid point (0,0,0) */
    double step[3][2];           /* splat-image offset of one step along grid axis a */
    double depth_org, depth_step[3]; /* view depth (toward the eye) likewise */
    const footprint *fp;
    const float (*rgb)[4];       /* colour by tf index (r, g, b, 0): one vector load */
    const float *alpha;          /* opacity by acode, corrected for the sheet distance */
    const float *alpha_end;      /* the same for half that distance: the first and
                                    last slice of the domain stand for half a slab */
    int end_lo, end_hi;          /* those two slices (level grid) */
    const float (*lit)[2];       /* shading D, S by normal code; NULL = SHADE OFF */
    int gray;                    /* every rgb entry has r = g = b: a luminance sheet */
    int clip_on;
    double clip_n[3], clip_d;    /* keep n.p >= d, p in grid coordinates */
    /* The reconstruction domain: the box of the volume's outer voxel centres
     * in grid coordinates, as for the trilinear reference; each sheet is
     * composited only inside its projection, so splats do not spill past
     * the volume's faces. */
    double dom_lo[3], dom_hi[3];
    float ert_alpha;             /* early ray termination threshold (render.c);
                                    > 1: nothing closes, every voxel is splatted */
    /* Optional: opacity already in front of the block (at P = 1 the blocks
     * before it: parallel.c), one float per pixel; pixels at or past
     * ert_alpha there are closed from the start.  NULL: none. */
    const float *occlusion;
    int occ_x0, occ_y0, occ_w, occ_h; /* its window in the splat image */
    /* Optional: called before every sheet of a block, on whichever thread
     * splats it (the frame's unit boundary: render.c's frame_unit); a
     * non-zero return stops the block with RENDER_CANCELLED.  NULL: none. */
    int (*unit)(void *arg);
    void *unit_arg;
    /* sheared: the splat image is the sheared one (render.c's shear_frame;
     * docs/render.md, "The sheared splat image"), whose pixel rows are the
     * sheets' rows.  aligned: at a pixel per lattice step, step[ax_col] =
     * (1, 0) and step[ax_row] = (0, 1), so a voxel row is a pixel row and
     * a sheet's voxels share one sub-pixel offset; splat_block then takes
     * its aligned path. */
    int sheared, aligned;
} splat_frame;

typedef struct render_block {
    int lo[3], hi[3];            /* voxel box [lo, hi) */
    /* Rows (along the sheet's row axis) of the box's first slice lo[axis]
     * start at row0, those of its last slice hi[axis] - 1 end at row1 (a
     * single slice: rows [row0, row1)); [lo, hi) along the row axis is
     * whole.  A slice cut so is *shared* with the neighbouring block: its
     * footprints are not composited into img but added into part[0] (the
     * first slice) or part[1] (the last; a single slice: part[0]) as
     * premultiplied RGBA, to be summed with the other block's partial
     * sheet before the sum is composited (Westover's sheet buffer, split
     * across blocks).  Whole slices: row0 = 0, row1 = n[row axis]. */
    int row0, row1;
    float *part[2];              /* partial sheets, like img; NULL unless shared */
    size_t part_cap[2];
    int shared[2];               /* set by splat_block: part[i] was written */
    int x0, y0, x1, y1;          /* screen bounding box in the splat image, [x0,x1) x [y0,y1) */
    /* The splat-image pixel that voxel positions are measured from, in
     * floats: the box's corner (splat_block_bounds), or for a band of
     * image rows (band = 1: SCREEN, docs/parallel.md "Bands of image
     * rows") the corner of the whole volume's box, so that every band
     * rounds each position as the one whole-volume block does.  A band
     * also skips whole voxel rows and runs whose stamps miss its rows. */
    int pos_x0, pos_y0;
    int band;
    float *img;                  /* (x1-x0)*(y1-y0) premultiplied RGBA */
    size_t img_cap;              /* floats allocated */
    double depth;                /* depth of the box centre (larger = nearer) */
    uint64_t splats;             /* voxels splatted (the work count) */
    uint64_t culled;             /* voxels skipped behind closed pixels (occlusion culling) */
    uint64_t culled_tested;      /* of which each by its own stamp's test (not a whole run's) */
    double splat_ms;             /* time spent in splat_block */
} render_block;

/* Per-thread scratch memory of splat_block (kept between frames). */
typedef struct splat_scratch {
    float *sheet;                /* always all-zero between sheets; 4 floats per
                                    pixel, 2 (L, A) for a gray frame */
    size_t sheet_cap;            /* floats */
    uint8_t *closed;             /* 1 = pixel past early ray termination */
    size_t closed_cap;
    uint16_t *open;              /* open pixels per SPLAT_TILE x SPLAT_TILE tile of closed */
    size_t open_cap;
    uint64_t *closed_bits;       /* the aligned path: closed as bits, a row of words per row */
    size_t closed_bits_cap;
    uint64_t *dirty;             /* the aligned path: the 64-pixel words written this sheet,
                                    a bit per word; all zero between sheets */
    size_t dirty_cap;
} splat_scratch;

/* The coarse opacity map's tile side, pixels (a power of two): splat_block
 * keeps the number of open pixels of each tile of the sheet buffer, and
 * skips a run of SPLAT_CHUNK voxels of a row whose stamps all fall on
 * tiles without one.  8: a run at unit scale spans about 3 x 2 tiles. */
#define SPLAT_TILE_SHIFT 3
#define SPLAT_TILE (1 << SPLAT_TILE_SHIFT)

void splat_scratch_free(splat_scratch *s);
void render_block_free(render_block *b);

/* Blocks are slabs: runs of whole rows of sheets along the frame's sheet
 * axis, spanning the volume across it (docs/parallel.md, "No seams").
 * Westover's sheet buffer adds every footprint of a sheet before the sheet
 * is composited: a pixel's colour is over_k (sum of sheet k's footprints),
 * and "over" does not distribute over that sum.  With 3-D blocks a border
 * across a sheet split the sum in two, and the halves were composited one
 * block after the other (and in the wrong depth order for the sheets
 * behind): up to 68/255 off along the borders, measured.  A border between
 * sheets splits nothing: each sheet's footprints all land in one block's
 * sheet buffer, and compositing the slabs front to back is compositing
 * their sheets in order, as "over" is associative.  A border inside a
 * sheet (between two rows, for balance: assign.h) makes it shared: its
 * two partial sheets are added before the sum is composited
 * (render_block), which is again the one sheet buffer.  The image equals
 * one block's but for float rounding and early ray termination, which a
 * block behind cannot see (< 0.02 of the colour).  The slabs themselves
 * are cut by the plan (server/parallel/assign.h). */

/* Sets b's screen bounding box and depth for this frame (and pos_x0,
 * pos_y0 to the box's corner, band to 0). */
void splat_block_bounds(const splat_frame *f, render_block *b);

/* Which of b's slices are shared (render_block): shared[0] its first slice
 * (or its only one), shared[1] its last. */
static inline void splat_block_shared(const render_block *b, int axis, int ax_row, int shared[2])
{
    const int single = b->hi[axis] - b->lo[axis] == 1;
    shared[0] = b->row0 > b->lo[ax_row] || (single && b->row1 < b->hi[ax_row]);
    shared[1] = !single && b->row1 < b->hi[ax_row];
}

/* Splats block b into its sub-image b->img (and its shared slices into
 * b->part, setting b->shared).
 *
 * Occlusion culling (the splatting analogue of VolPack's skipping of
 * voxels behind opaque intermediate-image pixels, Lacroute & Levoy 1994):
 * a pixel whose accumulated opacity (f->occlusion in front
 * of the block, then the block's own sheets) reaches f->ert_alpha is
 * closed, and nothing is splatted where every pixel a stamp writes is
 * closed.  The test is made at four grains, each skipping only voxels
 * the finer one would skip, so that they change no pixel: the block (all
 * of its box closed: nothing to do), the sheet (all closed: the block
 * ends), a run of SPLAT_CHUNK voxels of a row (its stamps' bounding box
 * on tiles with no open pixel: the run is stepped over through the list's
 * chunk index without reading its voxels), and the voxel (every pixel of
 * its stamp closed).  b->culled counts the voxels so skipped.
 * Errors: 500 no memory. */
int splat_block(const splat_frame *f, render_block *b, splat_scratch *s, sp_err *err);

#endif
