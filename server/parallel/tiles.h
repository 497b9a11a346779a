/* Image-space side of the parallel splatter (docs/design.md, "One frame", step 4):
 * the frame window is cut into square tiles interleaved among the workers
 * (the T3D splatter's final compositing); a finished block's sub-image is
 * cut along tile lines into pieces, each trimmed to the box of its
 * non-transparent pixels; an owner composites the pieces of a tile front
 * to back in visibility order. */
#ifndef SPLATD_TILES_H
#define SPLATD_TILES_H

typedef struct tile_grid {
    int x0, y0, w, h;   /* the frame window, splat-image pixels */
    int side;           /* tile side, pixels */
    int ntx, nty;       /* tiles across and down */
    int nworkers;
} tile_grid;

/* Tiles of 8..32 pixels, small enough that every worker gets about four. */
void tile_grid_init(tile_grid *g, int x0, int y0, int w, int h, int nworkers);

static inline int tile_count(const tile_grid *g)
{
    return g->ntx * g->nty;
}

/* Interleaved ownership: tiles in row order dealt out round robin, rows
 * shifted by one when the row length is a multiple of the worker count, so
 * that a worker's tiles never line up in columns (2 workers: a
 * checkerboard). */
static inline int tile_owner(const tile_grid *g, int t)
{
    int ty = t / g->ntx;
    return (t + (g->ntx % g->nworkers == 0 ? ty : 0)) % g->nworkers;
}

/* Tile t's pixels [r0, r2) x [r1, r3), clipped to the window. */
void tile_rect(const tile_grid *g, int t, int r[4]);

/* The tiles [tr0, tr2) x [tr1, tr3) (tile columns, rows) that meet the
 * pixel box b = [b0, b2) x [b1, b3); an empty range if none. */
void tile_range(const tile_grid *g, const int b[4], int tr[4]);

/* For each row y of a w x h premultiplied RGBA image, the columns
 * [span[2y], span[2y+1]) hold every pixel with alpha > 0 (empty: w, 0). */
void tile_row_spans(const float *img, int w, int h, int *span);

/* The box (out, [x0, x1) x [y0, y1)) of a block image's non-transparent
 * pixels inside tile rectangle `tile`; the image covers blk = [x0, x1) x
 * [y0, y1) and has row spans `span`.  Returns 0 if there are none. */
int tile_piece_box(const int *span, const int blk[4], const int tile[4], int out[4]);

/* dst = dst + (1 - dst.alpha) * src over a w x h piece at (x0, y0): the
 * front-to-back over operator, pieces taken front first.  The frame window
 * starts at (fx0, fy0) and is fw pixels wide. */
void tile_composite(float *frame, int fx0, int fy0, int fw, int x0, int y0, int w, int h,
                    const float *px);

/* acc += src over a w x h piece at (x0, y0) of a window like the frame's:
 * the partial sheets of a shared slice are summed, as the footprints of a
 * sheet are in Westover's sheet buffer (splat.h, render_block). */
void tile_add(float *acc, int fx0, int fy0, int fw, int x0, int y0, int w, int h,
              const float *px);

/* Composites the summed sheet acc under the frame over rectangle r (as a
 * block composites a sheet: dst += (1 - dst.alpha) sheet, the sheet's
 * opacity capped at 1), then zeroes acc there. */
void tile_flush_sheet(float *frame, float *acc, int fx0, int fy0, int fw, const int r[4]);

/* Zeroes rectangle r of the frame window. */
void tile_clear(float *frame, int fx0, int fy0, int fw, const int r[4]);

#endif
