#include "server/parallel/tiles.h"

#include <string.h>

#include "server/render/splat.h"

#define TILE_MAX_SIDE 32
#define TILE_MIN_SIDE 8
#define TILES_PER_WORKER 4

void tile_grid_init(tile_grid *g, int x0, int y0, int w, int h, int nworkers)
{
    g->x0 = x0;
    g->y0 = y0;
    g->w = w > 0 ? w : 0;
    g->h = h > 0 ? h : 0;
    g->nworkers = nworkers > 0 ? nworkers : 1;
    /* Large tiles make fewer pieces; enough tiles spread the final
     * compositing evenly over the workers. */
    int side = TILE_MAX_SIDE;
    while (side > TILE_MIN_SIDE) {
        long n = (long)((g->w + side - 1) / side) * ((g->h + side - 1) / side);
        if (n >= (long)TILES_PER_WORKER * g->nworkers)
            break;
        side /= 2;
    }
    g->side = side;
    g->ntx = (g->w + side - 1) / side;
    g->nty = (g->h + side - 1) / side;
    if (g->ntx < 1 || g->nty < 1)
        g->ntx = g->nty = 0;
}

void tile_rect(const tile_grid *g, int t, int r[4])
{
    int tx = t % g->ntx, ty = t / g->ntx;
    r[0] = g->x0 + tx * g->side;
    r[1] = g->y0 + ty * g->side;
    r[2] = r[0] + g->side;
    r[3] = r[1] + g->side;
    if (r[2] > g->x0 + g->w)
        r[2] = g->x0 + g->w;
    if (r[3] > g->y0 + g->h)
        r[3] = g->y0 + g->h;
}

void tile_range(const tile_grid *g, const int b[4], int tr[4])
{
    int x0 = b[0] - g->x0, y0 = b[1] - g->y0, x1 = b[2] - g->x0, y1 = b[3] - g->y0;
    if (x0 < 0)
        x0 = 0;
    if (y0 < 0)
        y0 = 0;
    if (x1 > g->w)
        x1 = g->w;
    if (y1 > g->h)
        y1 = g->h;
    if (x1 <= x0 || y1 <= y0) {
        tr[0] = tr[1] = tr[2] = tr[3] = 0;
        return;
    }
    tr[0] = x0 / g->side;
    tr[1] = y0 / g->side;
    tr[2] = (x1 - 1) / g->side + 1;
    tr[3] = (y1 - 1) / g->side + 1;
}

void tile_row_spans(const float *img, int w, int h, int *span)
{
    for (int y = 0; y < h; y++) {
        const float *row = img + (size_t)y * w * 4;
        int a = 0, b = w;
        while (a < w && !(row[4 * a + 3] > 0))
            a++;
        while (b > a && !(row[4 * (b - 1) + 3] > 0))
            b--;
        span[2 * y] = a < b ? a : w;
        span[2 * y + 1] = a < b ? b : 0;
    }
}

int tile_piece_box(const int *span, const int blk[4], const int tile[4], int out[4])
{
    int y0 = blk[1] > tile[1] ? blk[1] : tile[1];
    int y1 = blk[3] < tile[3] ? blk[3] : tile[3];
    int cx0 = (blk[0] > tile[0] ? blk[0] : tile[0]) - blk[0];
    int cx1 = (blk[2] < tile[2] ? blk[2] : tile[2]) - blk[0];
    int bx0 = cx1, bx1 = cx0, by0 = -1, by1 = -1;
    for (int y = y0; y < y1; y++) {
        const int *s = span + 2 * (y - blk[1]);
        int a = s[0] > cx0 ? s[0] : cx0, b = s[1] < cx1 ? s[1] : cx1;
        if (a >= b)
            continue;
        if (by0 < 0)
            by0 = y;
        by1 = y + 1;
        if (a < bx0)
            bx0 = a;
        if (b > bx1)
            bx1 = b;
    }
    if (by0 < 0) {
        out[0] = out[1] = out[2] = out[3] = 0;
        return 0;
    }
    out[0] = blk[0] + bx0;
    out[1] = by0;
    out[2] = blk[0] + bx1;
    out[3] = by1;
    return 1;
}

void tile_composite(float *frame, int fx0, int fy0, int fw, int x0, int y0, int w, int h,
                    const float *px)
{
    for (int y = 0; y < h; y++) {
        const float *s = px + (size_t)y * w * 4;
        float *d = frame + ((size_t)(y0 + y - fy0) * fw + (size_t)(x0 - fx0)) * 4;
        for (int x = 0; x < w; x++, s += 4, d += 4) {
            if (!(s[3] > 0))
                continue;
            v4_store(d, v4_load(d) + v4_set1(1.0f - d[3]) * v4_load(s));
        }
    }
}

void tile_add(float *acc, int fx0, int fy0, int fw, int x0, int y0, int w, int h,
              const float *px)
{
    for (int y = 0; y < h; y++) {
        const float *s = px + (size_t)y * w * 4;
        float *d = acc + ((size_t)(y0 + y - fy0) * fw + (size_t)(x0 - fx0)) * 4;
        for (int x = 0; x < w; x++, s += 4, d += 4)
            v4_store(d, v4_load(d) + v4_load(s));
    }
}

void tile_flush_sheet(float *frame, float *acc, int fx0, int fy0, int fw, const int r[4])
{
    for (int y = r[1]; y < r[3]; y++) {
        size_t off = ((size_t)(y - fy0) * fw + (size_t)(r[0] - fx0)) * 4;
        float *s = acc + off, *d = frame + off;
        for (int x = r[0]; x < r[2]; x++, s += 4, d += 4) {
            float sa = s[3];
            if (!(sa > 0))
                continue;
            float t = 1.0f - d[3];
            if (sa > 1.0f) /* as composite_row (splat.c) */
                t /= sa;
            v4_store(d, v4_load(d) + v4_set1(t) * v4_load(s));
        }
        memset(acc + off, 0, (size_t)(r[2] - r[0]) * 4 * sizeof(float));
    }
}

void tile_clear(float *frame, int fx0, int fy0, int fw, const int r[4])
{
    for (int y = r[1]; y < r[3]; y++)
        memset(frame + ((size_t)(y - fy0) * fw + (size_t)(r[0] - fx0)) * 4, 0,
               (size_t)(r[2] - r[0]) * 4 * sizeof(float));
}
