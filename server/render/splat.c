#include "server/render/splat.h"

#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "server/render/stats.h"
#include "shared/growbuf.h"
#include "shared/timing.h"

/* ---- voxel lists --------------------------------------------------------- */

void splat_list_axes(int axis, int *ax_row, int *ax_col)
{
    /* Columns run along the fastest memory axis available, so that a row
     * of a list is built from (and for z and y sheets, read like) memory. */
    static const int row_of[3] = {2, 2, 1}, col_of[3] = {1, 0, 0};
    *ax_row = row_of[axis];
    *ax_col = col_of[axis];
}

void splat_list_free(splat_list *l)
{
    free(l->chunk_start);
    free(l->vox);
    memset(l, 0, sizeof *l);
}

int splat_list_build(splat_list *l, int axis, const int n[3], const uint16_t *tf,
                     const uint16_t *nrm, const uint16_t *acode, const uint8_t keep[CLS_LUT_SIZE],
                     sp_err *err)
{
    memset(l, 0, sizeof *l);
    if (n[0] > 65535 || n[1] > 65535 || n[2] > 65535)
        return sp_fail(err, SP_TOO_LARGE, "volume side over 65535 voxels");
    l->axis = axis;
    splat_list_axes(axis, &l->ax_row, &l->ax_col);
    l->nslice = n[axis];
    l->nrow = n[l->ax_row];
    l->ncol = n[l->ax_col];
    l->nchunk = (l->ncol + SPLAT_CHUNK - 1) / SPLAT_CHUNK;
    size_t nchunks = (size_t)l->nslice * (size_t)l->nrow * (size_t)l->nchunk;
    l->chunk_start = calloc(nchunks + 1, sizeof *l->chunk_start);
    if (!l->chunk_start)
        return sp_fail(err, SP_INTERNAL, "out of memory for voxel lists");

    /* Counting sort in memory order: within a chunk of a list row the
     * voxels arrive with increasing column, so two passes suffice. */
#define CHUNK_OF(p) (((size_t)(p)[axis] * l->nrow + (size_t)(p)[l->ax_row]) * l->nchunk + \
                     (size_t)((p)[l->ax_col] / SPLAT_CHUNK))
    int p[3];
    size_t i = 0, count = 0;
    for (p[2] = 0; p[2] < n[2]; p[2]++)
        for (p[1] = 0; p[1] < n[1]; p[1]++)
            for (p[0] = 0; p[0] < n[0]; p[0]++, i++) {
                uint16_t t = tf[i];
                if (t == CLS_EMPTY || !keep[acode ? acode[i] : t])
                    continue;
                l->chunk_start[CHUNK_OF(p) + 1]++;
                count++;
            }
    if (count > UINT32_MAX) {
        splat_list_free(l);
        return sp_fail(err, SP_TOO_LARGE, "too many non-transparent voxels");
    }
    for (size_t k = 0; k < nchunks; k++)
        l->chunk_start[k + 1] += l->chunk_start[k];
    l->count = count;
    l->vox = malloc((count ? count : 1) * sizeof *l->vox);
    uint32_t *fill = malloc((nchunks ? nchunks : 1) * sizeof *fill);
    if (!l->vox || !fill) {
        free(fill);
        splat_list_free(l);
        return sp_fail(err, SP_INTERNAL, "out of memory for voxel lists");
    }
    memcpy(fill, l->chunk_start, nchunks * sizeof *fill);
    i = 0;
    for (p[2] = 0; p[2] < n[2]; p[2]++)
        for (p[1] = 0; p[1] < n[1]; p[1]++)
            for (p[0] = 0; p[0] < n[0]; p[0]++, i++) {
                uint16_t t = tf[i];
                uint16_t a = acode ? acode[i] : t;
                if (t == CLS_EMPTY || !keep[a])
                    continue;
                l->vox[fill[CHUNK_OF(p)]++] = (splat_voxel){(uint16_t)p[l->ax_col], t, nrm[i], a};
            }
#undef CHUNK_OF
    free(fill);
    return 0;
}

/* ---- blocks ---------------------------------------------------------------- */

void splat_scratch_free(splat_scratch *s)
{
    free(s->sheet);
    free(s->closed);
    free(s->open);
    free(s->closed_bits);
    free(s->dirty);
    memset(s, 0, sizeof *s);
}

void render_block_free(render_block *b)
{
    free(b->img);
    b->img = NULL;
    b->img_cap = 0;
    for (int i = 0; i < 2; i++) {
        free(b->part[i]);
        b->part[i] = NULL;
        b->part_cap[i] = 0;
    }
}

void splat_block_bounds(const splat_frame *f, render_block *b)
{
    double xmin = INFINITY, xmax = -INFINITY, ymin = INFINITY, ymax = -INFINITY;
    for (int corner = 0; corner < 8; corner++) {
        double X = f->org[0], Y = f->org[1];
        for (int a = 0; a < 3; a++) {
            int g = (corner >> a) & 1 ? b->hi[a] - 1 : b->lo[a];
            X += g * f->step[a][0];
            Y += g * f->step[a][1];
        }
        xmin = fmin(xmin, X);
        xmax = fmax(xmax, X);
        ymin = fmin(ymin, Y);
        ymax = fmax(ymax, Y);
    }
    /* Every stamp lies in [floor(X) + ox, floor(X) + ox + kw). */
    double x0 = floor(xmin) + f->fp->ox, x1 = floor(xmax) + f->fp->ox + f->fp->kw;
    double y0 = floor(ymin) + f->fp->oy, y1 = floor(ymax) + f->fp->oy + f->fp->kh;
    x0 = fmax(x0, 0);
    y0 = fmax(y0, 0);
    x1 = fmin(x1, f->buf_w);
    y1 = fmin(y1, f->buf_h);
    if (!(x1 > x0 && y1 > y0)) /* off screen (also NaN) */
        x0 = x1 = y0 = y1 = 0;
    b->x0 = (int)x0;
    b->x1 = (int)x1;
    b->y0 = (int)y0;
    b->y1 = (int)y1;
    b->pos_x0 = b->x0;
    b->pos_y0 = b->y0;
    b->band = 0;
    b->depth = f->depth_org;
    for (int a = 0; a < 3; a++)
        b->depth += 0.5 * (b->lo[a] + b->hi[a] - 1) * f->depth_step[a];
}

/* The column range [*c0, *c1) of row (s, r) that keeps n.p >= d. */
static void clip_columns(const splat_frame *f, int s, int r, int *c0, int *c1)
{
    const double *n = f->clip_n;
    double rest = n[f->axis] * s + n[f->ax_row] * r;
    double nc = n[f->ax_col];
    double need = f->clip_d - rest; /* nc * c >= need */
    if (fabs(nc) < 1e-12) {
        if (need > 1e-9)
            *c1 = *c0;
        return;
    }
    double lim = need / nc;
    if (nc > 0) {
        double c = ceil(lim - 1e-9);
        if (c > *c0)
            *c0 = c > *c1 ? *c1 : (int)c;
    } else {
        double c = floor(lim + 1e-9) + 1;
        if (c < *c1)
            *c1 = c < *c0 ? *c0 : (int)c;
    }
}

/* The sheet's domain clip (see splat_frame.dom_lo): lattice coordinates
 * (column, row) of a sheet-buffer pixel are an affine function of it; a
 * pixel is inside when both lie in [lo, hi].  Pixels within half a pixel of
 * the edge are weighted by their coverage, so that the clip does not
 * staircase when a coarse splat image is upsampled. */
typedef struct sheet_domain {
    double inv[2][2];   /* pixel offset -> lattice offset */
    double lo[2], hi[2];
    double px[2];       /* lattice units per pixel across each edge */
    double inv_px[2];   /* 1 / px */
    double per_x[2];    /* 1 / inv[k][0]: pixels per lattice unit along a row (0: none) */
} sheet_domain;

static void sheet_domain_finish(sheet_domain *d)
{
    for (int k = 0; k < 2; k++) {
        d->px[k] = hypot(d->inv[k][0], d->inv[k][1]);
        d->inv_px[k] = 1.0 / d->px[k];
        d->per_x[k] = fabs(d->inv[k][0]) < 1e-12 ? 0.0 : 1.0 / d->inv[k][0];
    }
}

/* floor and ceil of pixel positions (|x| < 2^62): the library calls cost
 * more than the rest of a row's span on baseline x86-64 (no SSE4.1). */
static inline double floor_px(double x)
{
    double i = (double)(long long)x;
    return i > x ? i - 1 : i;
}

static inline double ceil_px(double x)
{
    double i = (double)(long long)x;
    return i < x ? i + 1 : i;
}

/* Signed distance in pixels of lattice coordinate value t inside [lo, hi]. */
static inline double edge_distance(const sheet_domain *d, int k, double t)
{
    double a = t - d->lo[k], b = d->hi[k] - t;
    return (a < b ? a : b) * d->inv_px[k];
}

/* The pixels [*x0, *x1) of sheet row y whose centres lie within `grow`
 * pixels of the domain (grow < 0 shrinks it). */
static void domain_span(const sheet_domain *d, const double base[2], int y, double grow, int *x0,
                        int *x1)
{
    double xa = *x0, xb = *x1 - 1;
    for (int k = 0; k < 2; k++) {
        double at0 = d->inv[k][0] * (0.5 - base[0]) + d->inv[k][1] * (y + 0.5 - base[1]);
        double lo = d->lo[k] - grow * d->px[k], hi = d->hi[k] + grow * d->px[k];
        if (d->per_x[k] == 0.0) {
            if (at0 < lo || at0 > hi)
                xb = xa - 1;
            continue;
        }
        double p = (lo - at0) * d->per_x[k], q = (hi - at0) * d->per_x[k];
        if (p > q) {
            double t = p;
            p = q;
            q = t;
        }
        /* outside +-2^40 pixels the row is cut by the other bound anyway */
        p = p > -0x1p40 ? p : -0x1p40;
        q = q < 0x1p40 ? q : 0x1p40;
        double cp = ceil_px(p), fq = floor_px(q);
        xa = xa > cp ? xa : cp;
        xb = xb < fq ? xb : fq;
    }
    if (xb < xa) {
        *x1 = *x0;
        return;
    }
    *x0 = (int)xa;
    *x1 = (int)xb + 1;
}

/* The fraction of sheet pixel (x, y) inside the domain: 1 inside, falling
 * linearly over the last half pixel to each edge (composite_row and
 * partial_row weigh the pixels outside [in0, in1) by it). */
static inline float domain_cover(const sheet_domain *dom, const double base[2], int x, int y)
{
    double c = 1;
    for (int k = 0; k < 2; k++) {
        double t = dom->inv[k][0] * (x + 0.5 - base[0]) + dom->inv[k][1] * (y + 0.5 - base[1]);
        double e = edge_distance(dom, k, t) + 0.5;
        c *= e <= 0 ? 0 : e >= 1 ? 1 : e;
    }
    return (float)c;
}

/* Front-to-back "over" of one sheet pixel s (spp floats) under the block
 * image's pixel d, weighed by its domain coverage; returns whether the
 * pixel closed (passed the termination threshold ert). */
static inline int composite_pixel(const float *s, int spp, float *d, float cover, float ert)
{
    float sa = s[spp - 1];
    float t = 1.0f - d[3];
    /* Partition of unity keeps sa <= 1 up to rounding. */
    if (sa > 1.0f)
        t /= sa;
    /* a luminance sheet (spp 2) holds (L, A) for (L, L, L, A) */
    v4f sv = spp == 4 ? v4_load(s) : (v4f){s[0], s[0], s[0], s[1]};
    v4f acc = v4_load(d) + v4_set1(t * cover) * sv;
    v4_store(d, acc);
    return acc[3] >= ert;
}

/* Front-to-back "over" of sheet pixels [x0, x1) of row y (sheet
 * coordinates) into the block image; pixels outside [in0, in1) are edge
 * pixels of the domain and count with their coverage.  Returns how many
 * pixels closed (passed the termination threshold); their tiles' open
 * counts (open_row: the tile row of y) go down by as many. */
static inline int composite_row(const float *sheet, int spp, int sw, int mx, int my, int y, int x0,
                                int x1, int in0, int in1, const sheet_domain *dom,
                                const double base[2], int shx, int shy, float *img, int iw,
                                uint8_t *closed, float ert, uint16_t *open_row)
{
    int newly_closed = 0;
    const float *s = sheet + ((size_t)y * sw + x0) * spp;
    float *d = img + ((size_t)(y - my) * iw + (x0 - mx)) * 4;
    uint8_t *cl = closed + (size_t)y * sw + x0;
    for (int x = x0; x < x1; x++, s += spp, d += 4, cl++) {
        if ((x & (SPLAT_TILE - 1)) == 0 && !open_row[x >> SPLAT_TILE_SHIFT]) {
            /* a tile of closed pixels (the coarse opacity map): to the
             * next one */
            int n = (x1 - x < SPLAT_TILE ? x1 - x : SPLAT_TILE) - 1;
            x += n;
            s += (size_t)n * spp;
            d += (size_t)n * 4;
            cl += n;
            continue;
        }
        if (!(s[spp - 1] > 0) || *cl)
            continue;
        float cover = x < in0 || x >= in1 ? domain_cover(dom, base, x + shx, y + shy) : 1.0f;
        if (composite_pixel(s, spp, d, cover, ert)) {
            *cl = 1;
            open_row[x >> SPLAT_TILE_SHIFT]--;
            newly_closed++;
        }
    }
    return newly_closed;
}

/* The aligned path's composite of row y: only the 64-pixel words a stamp
 * wrote this sheet (dirty_row, a bit per word) and in them only the open
 * pixels (bits_row), in [x0, x1), pixels outside [in0, in1) weighed by
 * their domain coverage; the pixels are those composite_row would blend,
 * in the same way.  A pixel that closes is marked in bits_row, the aligned
 * path's only closed state past the block's start (the closed bytes and
 * tile counts are the screen path's).  Returns how many pixels closed. */
static inline int composite_words(const float *sheet, int spp, int sw, int mx, int my, int y,
                                  int x0, int x1, int in0, int in1, const sheet_domain *dom,
                                  const double base[2], int shx, int shy, float *img, int iw,
                                  float ert, uint64_t *bits_row, const uint64_t *dirty_row,
                                  size_t ndw)
{
    int newly_closed = 0;
    const float *srow = sheet + (size_t)y * sw * spp;
    float *drow = img + (size_t)(y - my) * iw * 4 - (size_t)mx * 4;
    for (size_t k = 0; k < ndw; k++) {
        for (uint64_t m = dirty_row[k]; m; m &= m - 1) {
            const int w = (int)(k * 64 + (size_t)__builtin_ctzll(m)), wx = w * 64;
            const int a = x0 > wx ? x0 : wx, b = x1 < wx + 64 ? x1 : wx + 64;
            if (a >= b)
                continue;
            uint64_t open = ~bits_row[w] & (~UINT64_C(0) << (a - wx));
            if (b - wx < 64)
                open &= (UINT64_C(1) << (b - wx)) - 1;
            for (; open; open &= open - 1) {
                const int x = wx + __builtin_ctzll(open);
                const float *sp = srow + (size_t)x * spp;
                if (!(sp[spp - 1] > 0))
                    continue;
                float cover =
                    x < in0 || x >= in1 ? domain_cover(dom, base, x + shx, y + shy) : 1.0f;
                if (composite_pixel(sp, spp, drow + (size_t)x * 4, cover, ert)) {
                    bits_row[x >> 6] |= UINT64_C(1) << (x & 63);
                    newly_closed++;
                }
            }
        }
    }
    return newly_closed;
}

/* A shared sheet's row: its pixels in [x0, x1), times their domain
 * coverage (as composite_row weighs them), added to the partial sheet
 * `part` as premultiplied RGBA.  Coverage is linear, so the partial sheets
 * of a shared slice add up to the whole sheet as composite_row would see
 * it.  Closed pixels are kept: the blocks behind see no closing either. */
static inline void partial_row(const float *sheet, int spp, int sw, int mx, int my, int y, int x0,
                               int x1, int in0, int in1, const sheet_domain *dom,
                               const double base[2], int shx, int shy, float *part, int iw)
{
    const float *s = sheet + ((size_t)y * sw + x0) * spp;
    float *d = part + ((size_t)(y - my) * iw + (x0 - mx)) * 4;
    for (int x = x0; x < x1; x++, s += spp, d += 4) {
        float sa = s[spp - 1];
        if (!(sa > 0))
            continue;
        float cover = x < in0 || x >= in1 ? domain_cover(dom, base, x + shx, y + shy) : 1.0f;
        v4f sv = spp == 4 ? v4_load(s) : (v4f){s[0], s[0], s[0], s[1]};
        v4_store(d, v4_load(d) + v4_set1(cover) * sv);
    }
}

/* A stamp as one block splats it: where its kept weights start, where
 * their first pixel is relative to the stamp origin in the sheet buffer,
 * and which unrolled shape writes them.  Built per block (the sheet's row
 * stride is the block's) from the footprint's spans, so that a voxel
 * costs one table entry instead of the span arithmetic. */
#define CLOSED_WORD 8 /* bytes of a uint64_t: stamp_closed_word */

typedef struct stamp_info {
    const float *w;       /* weights at the first kept (row, column); d/dx, d/dy follow */
    size_t dst_off;       /* floats from the stamp origin's pixel */
    int kind;             /* STAMP_KIND(cols, rows), STAMP_GENERIC or STAMP_EMPTY */
    int j0, i0;           /* first kept row and column (the generic shape) */
    const uint8_t *span;  /* the footprint's spans of the stamp */
    /* Stamps at most CLOSED_WORD pixels wide and high: rows [cj0, cj1) of
     * the spans as byte masks of one 8-byte load of the closed flags from
     * the stamp origin's column (stamp_closed_word); cj0 < 0: too large. */
    int cj0, cj1;
    uint64_t cmask[CLOSED_WORD];
} stamp_info;

#define STAMP_KIND(cols, rows) (((cols) - 2) * 4 + (rows) - 2) /* 2..5 x 2..5 */
#define STAMP_GENERIC 16
#define STAMP_EMPTY 17

static void stamp_table(const footprint *fp, size_t row_floats, int spp, stamp_info st[FP_STAMPS])
{
    for (int q = 0; q < FP_STAMPS; q++) {
        const int qx = q % FP_SUB, qy = q / FP_SUB, kh = fp->kh, kw = fp->kw;
        const uint8_t *span = footprint_spans(fp, qx, qy);
        const int j0 = span[2 * kh], rows = span[2 * kh + 1] - j0;
        const int i0 = span[2 * kh + 2], cols = span[2 * kh + 3] - i0;
        stamp_info *t = &st[q];
        t->w = footprint_stamp(fp, qx, qy) + j0 * kw + i0;
        t->dst_off = (size_t)j0 * row_floats + (size_t)spp * i0;
        t->j0 = j0;
        t->i0 = i0;
        t->span = span;
        t->cj0 = -1;
        if (kw <= CLOSED_WORD && kh <= CLOSED_WORD) {
            t->cj0 = span[2 * kh];
            t->cj1 = span[2 * kh + 1];
            for (int j = t->cj0; j < t->cj1; j++) {
                uint8_t m[CLOSED_WORD] = {0}; /* bytes in memory order: any endianness */
                for (int i = span[2 * j]; i < span[2 * j + 1]; i++)
                    m[i] = 0xFF;
                memcpy(&t->cmask[j], m, sizeof m);
            }
        }
        t->kind = rows <= 0 || cols <= 0                              ? STAMP_EMPTY
                  : cols >= 2 && cols <= 5 && rows >= 2 && rows <= 5 ? STAMP_KIND(cols, rows)
                                                                     : STAMP_GENERIC;
    }
}

typedef float v2f __attribute__((vector_size(8)));

/* Adds col * w into the kept box of a stamp (dst: its first pixel, row
 * stride in floats), where w = w0 + ex * dw/dx + ey * dw/dy is the stamp
 * corrected for the centre's residual sub-pixel offset (footprint.h; near
 * the support's edge w may dip a hair below 0, which compositing tolerates:
 * pixels of alpha <= 0 are skipped and every touched pixel is cleared after
 * each sheet).  Weights are computed 4 at a time; the tables are padded, so
 * reading past a row's end is safe (those lanes are not used), and weights
 * inside the box but outside a row's span are 0 (dropped with their
 * derivatives), so adding them changes nothing.
 *
 * gray: a luminance sheet (two floats, L and A, per pixel; col = (L, A, L,
 * A)), two pixels per vector operation; else RGBA, one pixel per
 * operation.  Callers pass a constant and the function is always inlined,
 * so each copy keeps one sheet's code (left to the compiler it was called
 * out of line and tested gray per pixel: +11% instructions per frame). */
static inline __attribute__((always_inline)) void add_stamp(float *dst, size_t stride, const stamp_info *t, int tstride, int kw,
                             int kh, v4f ex, v4f ey, v4f col, const int gray)
{
    const float *w0 = t->w, *gx = w0 + tstride, *gy = w0 + 2 * tstride;
    const v2f col1 = {col[0], col[1]};
#define WEIGHTS(k) (v4_load(w0 + (k)) + ex * v4_load(gx + (k)) + ey * v4_load(gy + (k)))
    /* RGBA: pixel i += wi col */
#define ADD_PIXEL(i, wi) v4_store(d + 4 * (i), v4_load(d + 4 * (i)) + v4_set1(wi) * col)
    /* luminance: pixels i, i+1 += (wa[a], wa[b]) (L, A); pixel i alone */
#define ADD_PAIR(i, wa, a, b)                                                                      \
    v4_store(d + 2 * (i), v4_load(d + 2 * (i)) + __builtin_shufflevector(wa, wa, a, a, b, b) * col)
#define ADD_ONE(i, wi)                                                                             \
    do {                                                                                           \
        v2f p_;                                                                                    \
        __builtin_memcpy(&p_, d + 2 * (i), sizeof p_);                                             \
        p_ += (v2f){wi, wi} * col1;                                                                \
        __builtin_memcpy(d + 2 * (i), &p_, sizeof p_);                                             \
    } while (0)
    /* one kept pixel, whatever the sheet */
#define ADD(i, wi)                                                                                 \
    do {                                                                                           \
        if (gray)                                                                                  \
            ADD_ONE(i, wi);                                                                        \
        else                                                                                       \
            ADD_PIXEL(i, wi);                                                                      \
    } while (0)
    /* pixels i and i + 1, weights wa[a] and wa[b] */
#define ADD2(i, wa, a, b)                                                                          \
    do {                                                                                           \
        if (gray) {                                                                                \
            ADD_PAIR(i, wa, a, b);                                                                 \
        } else {                                                                                   \
            ADD_PIXEL(i, wa[a]);                                                                   \
            ADD_PIXEL((i) + 1, wa[b]);                                                             \
        }                                                                                          \
    } while (0)
#define ROW2(j)                                                                                    \
    do {                                                                                           \
        float *d = dst + (size_t)(j) * stride;                                                     \
        v4f wa = WEIGHTS(kw * (j));                                                                \
        ADD2(0, wa, 0, 1);                                                                         \
    } while (0)
#define ROW3(j)                                                                                    \
    do {                                                                                           \
        float *d = dst + (size_t)(j) * stride;                                                     \
        v4f wa = WEIGHTS(kw * (j));                                                                \
        ADD2(0, wa, 0, 1);                                                                         \
        ADD(2, wa[2]);                                                                             \
    } while (0)
#define ROW4(j)                                                                                    \
    do {                                                                                           \
        float *d = dst + (size_t)(j) * stride;                                                     \
        v4f wa = WEIGHTS(kw * (j));                                                                \
        ADD2(0, wa, 0, 1);                                                                         \
        ADD2(2, wa, 2, 3);                                                                         \
    } while (0)
#define ROW5(j)                                                                                    \
    do {                                                                                           \
        float *d = dst + (size_t)(j) * stride;                                                     \
        v4f wa = WEIGHTS(kw * (j)), wb = WEIGHTS(kw * (j) + 4);                                    \
        ADD2(0, wa, 0, 1);                                                                         \
        ADD2(2, wa, 2, 3);                                                                         \
        ADD(4, wb[0]);                                                                             \
    } while (0)
#define ROWS(R, KH)                                                                                \
    do {                                                                                           \
        R(0);                                                                                      \
        R(1);                                                                                      \
        if ((KH) > 2)                                                                              \
            R(2);                                                                                  \
        if ((KH) > 3)                                                                              \
            R(3);                                                                                  \
        if ((KH) > 4)                                                                              \
            R(4);                                                                                  \
    } while (0)
    /* Stamps of 2..5 x 2..5 kept pixels, the usual ones at about a pixel
     * per voxel, are written out whole. */
    switch (t->kind) {
    case STAMP_KIND(2, 2): ROWS(ROW2, 2); return;
    case STAMP_KIND(2, 3): ROWS(ROW2, 3); return;
    case STAMP_KIND(2, 4): ROWS(ROW2, 4); return;
    case STAMP_KIND(2, 5): ROWS(ROW2, 5); return;
    case STAMP_KIND(3, 2): ROWS(ROW3, 2); return;
    case STAMP_KIND(3, 3): ROWS(ROW3, 3); return;
    case STAMP_KIND(3, 4): ROWS(ROW3, 4); return;
    case STAMP_KIND(3, 5): ROWS(ROW3, 5); return;
    case STAMP_KIND(4, 2): ROWS(ROW4, 2); return;
    case STAMP_KIND(4, 3): ROWS(ROW4, 3); return;
    case STAMP_KIND(4, 4): ROWS(ROW4, 4); return;
    case STAMP_KIND(4, 5): ROWS(ROW4, 5); return;
    case STAMP_KIND(5, 2): ROWS(ROW5, 2); return;
    case STAMP_KIND(5, 3): ROWS(ROW5, 3); return;
    case STAMP_KIND(5, 4): ROWS(ROW5, 4); return;
    case STAMP_KIND(5, 5): ROWS(ROW5, 5); return;
    case STAMP_EMPTY: return;
    default: {
        const uint8_t *span = t->span;
        const int j0 = t->j0, i0 = t->i0, rows = span[2 * kh + 1] - j0;
        for (int j = 0; j < rows; j++) {
            float *d = dst + (size_t)j * stride;
            for (int i = span[2 * (j0 + j)] - i0; i < span[2 * (j0 + j) + 1] - i0; i++) {
                int k = j * kw + i;
                ADD(i, w0[k] + ex[0] * gx[k] + ey[0] * gy[k]);
            }
        }
    }
    }
#undef ROWS
#undef ROW5
#undef ROW4
#undef ROW3
#undef ROW2
#undef ADD2
#undef ADD
#undef ADD_ONE
#undef ADD_PAIR
#undef ADD_PIXEL
#undef WEIGHTS
}

/* Whether every pixel a stamp writes (its spans: footprint.h) is closed;
 * cl is the closed flag of the stamp origin, rows sw bytes apart. */
static inline int stamp_closed(const uint8_t *cl, size_t sw, const uint8_t *span, int kh)
{
    for (int j = span[2 * kh]; j < span[2 * kh + 1]; j++) {
        const uint8_t *r = cl + (size_t)j * sw;
        for (int i = span[2 * j]; i < span[2 * j + 1]; i++)
            if (!r[i])
                return 0;
    }
    return 1;
}

/* stamp_closed for a stamp of at most CLOSED_WORD x CLOSED_WORD pixels: a
 * row of the stamp is closed when its flag bytes (0 or 1) under the row's
 * mask are all 1, one 8-byte load a row.  The flags are read as bytes in
 * memory order (memcpy), compared to the mask's low bits likewise. */
static inline int stamp_closed_word(const uint8_t *cl, size_t sw, const stamp_info *t)
{
    for (int j = t->cj0; j < t->cj1; j++) {
        uint64_t w;
        memcpy(&w, cl + (size_t)j * sw, sizeof w);
        const uint64_t m = t->cmask[j];
        if ((w & m) != (m & UINT64_C(0x0101010101010101)))
            return 0;
    }
    return 1;
}

/* Marks pixels of the block that are already opaque in front of it
 * (f->occlusion) as closed; the margins are closed too.  Counts the open
 * pixels of each SPLAT_TILE tile of the sheet buffer into open (ntx tiles
 * a row).  Returns the block's open pixels. */
static long init_closed(const splat_frame *f, const render_block *b, uint8_t *closed,
                        uint16_t *open, int ntx, int nty, int sw, int sh, int mx, int my)
{
    int iw = b->x1 - b->x0, ih = b->y1 - b->y0;
    long nopen = 0;
    memset(closed, 1, (size_t)sw * sh + CLOSED_WORD); /* + the last word's overrun */
    memset(open, 0, (size_t)ntx * nty * sizeof *open);
    for (int y = 0; y < ih; y++) {
        uint8_t *cl = closed + (size_t)(y + my) * sw + mx;
        uint16_t *orow = open + (size_t)((y + my) >> SPLAT_TILE_SHIFT) * ntx;
        memset(cl, 0, (size_t)iw);
        int gy = b->y0 + y - f->occ_y0;
        if (f->occlusion && gy >= 0 && gy < f->occ_h) {
            const float *occ = f->occlusion + (size_t)gy * f->occ_w;
            for (int x = 0; x < iw; x++) {
                int gx = b->x0 + x - f->occ_x0;
                if (gx >= 0 && gx < f->occ_w && occ[gx] >= f->ert_alpha)
                    cl[x] = 1;
            }
        }
        for (int x = 0; x < iw; x++)
            if (!cl[x]) {
                orow[(x + mx) >> SPLAT_TILE_SHIFT]++;
                nopen++;
            }
    }
    return nopen;
}

/* Whether tiles [tx0, tx1] x [ty0, ty1] have no open pixel. */
static inline int tiles_closed(const uint16_t *open, int ntx, int tx0, int ty0, int tx1, int ty1)
{
    for (int ty = ty0; ty <= ty1; ty++) {
        const uint16_t *o = open + (size_t)ty * ntx;
        for (int tx = tx0; tx <= tx1; tx++)
            if (o[tx])
                return 0;
    }
    return 1;
}

/* Whether the stamps of the voxels [v0, v1) of a list row, whose column 0
 * lies at (px, py) in a block's position frame (render_block.pos_x0), can
 * none of them pass splat_block's test that a stamp lies in the sheet
 * buffer (X in [xlo, xhi), Y in [ylo, yhi)).  Positions are computed as
 * splat_block computes them, px + col * cdx in floats, which is monotone
 * in col: the first and last voxels bound every other's. */
static inline int row_misses(const splat_voxel *vox, size_t v0, size_t last, float px, float py,
                             float cdx, float cdy, float xlo, float xhi, float ylo, float yhi)
{
    float Xa = px + vox[v0].col * cdx, Xb = px + vox[last].col * cdx;
    float Ya = py + vox[v0].col * cdy, Yb = py + vox[last].col * cdy;
    float xmin = Xa < Xb ? Xa : Xb, xmax = Xa < Xb ? Xb : Xa;
    float ymin = Ya < Yb ? Ya : Yb, ymax = Ya < Yb ? Yb : Ya;
    return !(xmax >= xlo && xmin < xhi && ymax >= ylo && ymin < yhi);
}

/* For a band: narrows the columns [*c0, *c1) of a row whose column 0 lies
 * at py (cdy per column) to a range that holds every column whose
 * position Y = py + col * cdy (floats) can be in [ylo, yhi): worked out in
 * doubles, widened by 0.01 pixel (far over the floats' rounding, < 1e-4
 * pixel at these magnitudes) and one column, so that only columns the
 * per-voxel test rejects are dropped, and a band does not walk the runs
 * of the other bands' rows. */
static inline void band_columns(float py, float cdy, float ylo, float yhi, int *c0, int *c1)
{
    if (!(fabsf(cdy) > 1e-6f))
        return; /* the row is level on screen: the row test decides */
    double a = ((double)ylo - 0.01 - py) / cdy, b = ((double)yhi + 0.01 - py) / cdy;
    if (a > b) {
        double t = a;
        a = b;
        b = t;
    }
    if (!(b >= *c0 - 1.0 && a <= *c1 + 1.0)) { /* (also NaN) */
        if (b == b && a == a)
            *c1 = *c0;
        return;
    }
    a = a > *c0 - 1.0 ? a : *c0 - 1.0; /* in int range */
    b = b < *c1 + 1.0 ? b : *c1 + 1.0;
    int lo = (int)floor(a) - 1, hi = (int)ceil(b) + 2;
    if (lo > *c0)
        *c0 = lo;
    if (hi < *c1)
        *c1 = hi;
}

/* The voxels of b's slices from the k-th in splatting order on, in the
 * clip (the ones a block that ends early does not visit); for a band
 * (render_block.band), only the rows whose stamps may meet its rows, the
 * window [xlo, xhi) x [ylo, yhi) of positions (splat_block). */
static uint64_t voxels_from(const splat_frame *f, const render_block *b, int k, double bx,
                            double by, float xlo, float xhi, float ylo, float yhi)
{
    const splat_list *l = f->list;
    const int a = f->axis, ar = f->ax_row, ac = f->ax_col;
    uint64_t n = 0;
    for (int nsl = b->hi[a] - b->lo[a]; k < nsl; k++) {
        int sl = f->reverse ? b->hi[a] - 1 - k : b->lo[a] + k;
        int r_lo = sl == b->lo[a] && b->row0 > b->lo[ar] ? b->row0 : b->lo[ar];
        int r_hi = sl == b->hi[a] - 1 && b->row1 < b->hi[ar] ? b->row1 : b->hi[ar];
        for (int r = r_lo; r < r_hi; r++) {
            int c0 = b->lo[ac], c1 = b->hi[ac];
            if (f->clip_on)
                clip_columns(f, sl, r, &c0, &c1);
            if (c0 >= c1)
                continue;
            size_t e0, e1, v0 = splat_list_find(l, sl, r, c0, &e0);
            size_t v1 = c1 < l->ncol ? splat_list_find(l, sl, r, c1, &e1) : e0;
            if (b->band && v1 > v0) {
                const float px = (float)(f->org[0] + sl * f->step[a][0] + r * f->step[ar][0] - bx);
                const float py = (float)(f->org[1] + sl * f->step[a][1] + r * f->step[ar][1] - by);
                if (row_misses(l->vox, v0, v1 - 1, px, py, (float)f->step[ac][0],
                               (float)f->step[ac][1], xlo, xhi, ylo, yhi))
                    continue;
            }
            n += v1 - v0;
        }
    }
    return n;
}

/* The voxels [*v0, *v1) of list row (sl, r) in columns [c0, c1), each end
 * found through the chunk index (a band's narrowed c1 is often far from
 * the row's end, which a scan back would walk); 0 when there are none. */
static inline int row_voxels(const splat_list *l, int sl, int r, int c0, int c1, size_t *v0,
                             size_t *v1)
{
    if (c0 >= c1)
        return 0;
    *v0 = splat_list_find(l, sl, r, c0, v1);
    if (c1 < l->ncol) {
        size_t row_end;
        *v1 = splat_list_find(l, sl, r, c1, &row_end);
    }
    return *v0 < *v1;
}

/* A voxel's premultiplied colour: classification and shading, three table
 * lookups.  Premultiplied (op (c D + S), op): with c's fourth lane 0,
 * op (c D + S (1,1,1,0) + (0,0,0,1)). */
static inline v4f voxel_colour(const splat_frame *f, const float *alpha, splat_voxel vx)
{
    const v4f op = v4_set1(alpha[vx.acode]), c = v4_load(f->rgb[vx.tf]);
    const v4f rgb_mask = {1, 1, 1, 0}, alpha_lane = {0, 0, 0, 1};
    if (f->lit)
        return op * (c * v4_set1(f->lit[vx.nrm][0]) + v4_set1(f->lit[vx.nrm][1]) * rgb_mask +
                     alpha_lane);
    return op * (c + alpha_lane);
}

/* ---- the aligned path ------------------------------------------------------
 * In the sheared splat image at a pixel per lattice step (splat_frame.aligned;
 * docs/render.md, "The sheared splat image") a voxel row is a pixel row and
 * every voxel of a sheet sits at the same sub-pixel offset: the sheet's
 * stamp, corrected for that offset, is computed once, a voxel costs its
 * colour and the stamp's adds, and the closed test of a row is a few word
 * operations on a bitmap of the closed pixels, which also finds the next
 * open column directly (the run of hidden columns is stepped over through
 * the chunk index, as VolPack steps over opaque pixels with its run-length
 * links, Lacroute & Levoy 1994, section 4.2). */
#define ALIGNED_MAX 8 /* the largest kept box side the aligned path takes */
#define ROW_PREFETCH 6 /* rows ahead whose first voxels are prefetched */

typedef struct sheet_stamp {
    int ix, iy;          /* floor of column 0's X and row 0's Y (position frame) */
    const stamp_info *t; /* the sheet's stamp: its kept box and offset */
    int rows, cols;      /* the kept box */
    int nvec;            /* vectors per row of w */
    /* corrected weights of the box, row by row: gray, (w, w) per pixel
     * (two pixels a vector, the last padded with 0); RGBA, one per pixel */
    float w[ALIGNED_MAX][2 * ALIGNED_MAX + 4] __attribute__((aligned(16)));
} sheet_stamp;

/* The sheet stamp for the sheet whose column 0, row 0 lies at (bxs, bys)
 * in the splat image; bx, by: the position frame's corner (integers). */
static void sheet_stamp_make(sheet_stamp *ss, const stamp_info stamps[FP_STAMPS],
                             const footprint *fp, double bxs, double bys, double bx, double by,
                             int gray)
{
    /* The fraction is taken before the frame's corner is subtracted, so
     * that every block and band of a frame sees the same offsets. */
    const double fx0 = floor(bxs), fy0 = floor(bys);
    const double frx = bxs - fx0, fry = bys - fy0;
    int qx = (int)(frx * FP_SUB), qy = (int)(fry * FP_SUB);
    qx = qx < FP_SUB - 1 ? qx : FP_SUB - 1;
    qy = qy < FP_SUB - 1 ? qy : FP_SUB - 1;
    const float ex = (float)((frx * FP_SUB - qx - 0.5) / FP_SUB);
    const float ey = (float)((fry * FP_SUB - qy - 0.5) / FP_SUB);
    const stamp_info *t = &stamps[qy * FP_SUB + qx];
    ss->ix = (int)(fx0 - bx);
    ss->iy = (int)(fy0 - by);
    ss->t = t;
    const int kw = fp->kw, kh = fp->kh;
    const uint8_t *span = t->span;
    ss->rows = t->kind == STAMP_EMPTY ? 0 : span[2 * kh + 1] - span[2 * kh];
    ss->cols = t->kind == STAMP_EMPTY ? 0 : span[2 * kh + 3] - span[2 * kh + 2];
    ss->nvec = gray ? (ss->cols + 1) / 2 : ss->cols;
    const float *w0 = t->w, *gx = w0 + fp->stride, *gy = w0 + 2 * fp->stride;
    memset(ss->w, 0, sizeof ss->w);
    for (int j = 0; j < ss->rows; j++)
        for (int i = 0; i < ss->cols; i++) {
            int k = j * kw + i;
            float wt = w0[k] + ex * gx[k] + ey * gy[k];
            if (gray) {
                ss->w[j][2 * i] = wt;
                ss->w[j][2 * i + 1] = wt;
            } else {
                ss->w[j][i] = wt;
            }
        }
}

/* The sheet stamp's weights times col added at dst (its kept box's first
 * pixel; rows `stride` floats apart).  gray: col = (L, A, L, A). */
static inline __attribute__((always_inline)) void add_sheet_stamp(float *dst, size_t stride,
                                                                   const sheet_stamp *ss, v4f col,
                                                                   const int gray)
{
    for (int j = 0; j < ss->rows; j++) {
        float *d = dst + (size_t)j * stride;
        const float *w = ss->w[j];
        if (gray)
            for (int v = 0; v < ss->nvec; v++)
                v4_store(d + 4 * v, v4_load(d + 4 * v) + v4_load(w + 4 * v) * col);
        else
            for (int i = 0; i < ss->cols; i++)
                v4_store(d + 4 * i, v4_load(d + 4 * i) + v4_set1(w[i]) * col);
    }
}

/* The hidden columns of a row from word wi of the closed bitmap: bit k set
 * when the box of `rows` bitmap rows (from `bits`, nwb words apart) and
 * `cols` columns from column 64 wi + k is closed throughout. */
static inline uint64_t hidden_word(const uint64_t *bits, size_t nwb, int rows, int cols,
                                   size_t wi)
{
    uint64_t a = ~UINT64_C(0), a1 = ~UINT64_C(0);
    for (int j = 0; j < rows; j++) {
        a &= bits[j * nwb + wi];
        a1 &= bits[j * nwb + wi + 1];
    }
    uint64_t e = a;
    for (int i = 1; i < cols; i++)
        e &= (a >> i) | (a1 << (64 - i));
    return e;
}

/* Sets closed_bits from the closed bytes (a row of nwb words per buffer
 * row; the columns past sw count as closed). */
static void closed_bits_init(uint64_t *bits, size_t nwb, const uint8_t *closed, int sw, int sh)
{
    for (int y = 0; y < sh; y++) {
        uint64_t *row = bits + (size_t)y * nwb;
        const uint8_t *cl = closed + (size_t)y * sw;
        const size_t full = (size_t)sw / 64;
        for (size_t w = 0; w < full; w++) {
            /* 8 flag bytes (0 or 1) to 8 bits at a time: the multiply
             * gathers byte k's low bit into bit 56 + k */
            uint64_t v = 0;
            for (int k = 0; k < 8; k++) {
                uint64_t b8;
                memcpy(&b8, cl + w * 64 + 8 * (size_t)k, 8);
                v |= (((b8 & UINT64_C(0x0101010101010101)) * UINT64_C(0x0102040810204080)) >> 56)
                     << (8 * k);
            }
            row[w] = v;
        }
        for (size_t w = full; w < nwb; w++) {
            uint64_t v = 0;
            for (int k = 0; k < 64; k++) {
                size_t x = w * 64 + (size_t)k;
                if (x >= (size_t)sw || cl[x])
                    v |= UINT64_C(1) << k;
            }
            row[w] = v;
        }
    }
}

/* The voxels [v0, v1) of list row r of slice sl in the aligned path, their
 * stamp origins (sx0 + col, sy) in the sheet buffer (row_start = sy sw);
 * chunk: the row's chunk index.  Counts splats and voxels culled by the closed test. */
typedef struct aligned_row_out {
    uint64_t splats, culled; /* culled: of which `tested` one by one (the rest by runs) */
    uint64_t tested;
    int first_x, last_x; /* the first and last stamp origin splatted (INT_MAX: none) */
} aligned_row_out;

static inline __attribute__((always_inline)) void
aligned_row(const splat_frame *f, const splat_list *l, const uint32_t *chunk, size_t v0, size_t v1,
            int c1, int sx0, size_t row_start, const sheet_stamp *ss, const float *alpha,
            float *sheet, size_t row_floats, const uint64_t *bits, size_t nwb, int test,
            uint64_t *dirty, size_t ndw, aligned_row_out *out, const int gray)
{
    const splat_voxel *vox = l->vox;
    const int spp = gray ? 2 : 4;
    /* box column of the voxel in column c: c + cxo; its word's hidden bits */
    const int cxo = sx0 + ss->t->i0;
    size_t cur_w = SIZE_MAX, dirty_to = 0; /* words [.., dirty_to) marked dirty */
    uint64_t hid = 0;
    /* the row's first pixel; a voxel's stamp origin is sx0 + col columns on
     * (sx0 may be negative when the sheared image is cut: the voxels left
     * of the buffer are outside [c0, c1)) */
    float *const base = sheet + row_start * spp + ss->t->dst_off;
    for (size_t vi = v0; vi < v1; vi++) {
        const splat_voxel vx = vox[vi];
        if (test) {
            const size_t xb = (size_t)(vx.col + cxo), wi = xb >> 6;
            if (wi != cur_w) {
                cur_w = wi;
                hid = hidden_word(bits, nwb, ss->rows, ss->cols, wi);
            }
            if ((hid >> (xb & 63)) & 1) {
                /* to the next open column, then the first voxel at or
                 * after it */
                uint64_t m = ~hid & (~UINT64_C(0) << (xb & 63));
                size_t w = wi;
                while (!m) {
                    w++;
                    if ((long)(w << 6) - cxo >= c1)
                        break;
                    cur_w = w;
                    hid = hidden_word(bits, nwb, ss->rows, ss->cols, w);
                    m = ~hid;
                }
                long cn = m ? (long)((w << 6) + (size_t)__builtin_ctzll(m)) - cxo : (long)c1;
                if (cn >= c1) {
                    out->culled += v1 - vi;
                    break;
                }
                if (cn - vx.col <= SPLAT_CHUNK) {
                    /* a short run: the next voxels' tests are one bit each,
                     * cheaper than finding the first voxel after it */
                    out->culled++;
                    out->tested++;
                    continue;
                }
                size_t vj = chunk[cn / SPLAT_CHUNK];
                if (vj <= vi)
                    vj = vi + 1;
                while (vj < v1 && vox[vj].col < cn)
                    vj++;
                out->culled += vj - vi;
                vi = vj - 1;
                continue;
            }
        }
        v4f col = voxel_colour(f, alpha, vx);
        if (gray)
            col = __builtin_shufflevector(col, col, 0, 3, 0, 3);
        add_sheet_stamp(base + (size_t)(sx0 + vx.col) * spp, row_floats, ss, col, gray);
        /* the words of the box's columns, marked in the box's rows (the
         * columns grow along the row: each word once) */
        const size_t xb = (size_t)(vx.col + cxo), wlast = (xb + (size_t)ss->cols - 1) >> 6;
        if (wlast >= dirty_to) {
            size_t w = xb >> 6 > dirty_to ? xb >> 6 : dirty_to;
            for (; w <= wlast; w++)
                for (int j = 0; j < ss->rows; j++)
                    dirty[(size_t)j * ndw + (w >> 6)] |= UINT64_C(1) << (w & 63);
            dirty_to = wlast + 1;
        }
        if (out->first_x == INT_MAX)
            out->first_x = sx0 + vx.col;
        out->last_x = sx0 + vx.col;
        out->splats++;
    }
}

int splat_block(const splat_frame *f, render_block *b, splat_scratch *s, sp_err *err)
{
    double t0 = now_ms();
    b->splats = b->culled = b->culled_tested = 0;
    int iw = b->x1 - b->x0, ih = b->y1 - b->y0;
    if (iw <= 0 || ih <= 0) {
        b->splat_ms = 0;
        return 0;
    }
    const footprint *fp = f->fp;
    const int kw = fp->kw, kh = fp->kh, ox = fp->ox, oy = fp->oy, tstride = fp->stride;
    /* The sheet buffer is the block's box with a margin of one stamp on each
     * side, so that stamps cut by the box edge need no clipping. */
    const int mx = kw, my = kh;
    const int sw = iw + 2 * mx, sh = ih + 2 * my;
    /* A gray colour band (and white lights) makes every voxel's colour
     * (L, L, L, A): the sheet then holds (L, A), half the floats to add,
     * composite and clear (VolPack's luminance path does the same). */
    const int gray = f->gray != 0, spp = gray ? 2 : 4;
    size_t npix = (size_t)sw * (size_t)sh;
    const int ntx = (sw + SPLAT_TILE - 1) >> SPLAT_TILE_SHIFT;
    const int nty = (sh + SPLAT_TILE - 1) >> SPLAT_TILE_SHIFT;
    /* The sheet is all zeros between sheets (each is cleared as it is
     * composited): what it grows by starts zeroed. */
    const size_t sheet_had = s->sheet_cap;
    /* the aligned path: stamps of at most ALIGNED_MAX pixels a side (the
     * sheet stamp's fixed table) */
    const int aligned = f->aligned && kw <= ALIGNED_MAX && kh <= ALIGNED_MAX;
    const size_t nwb = ((size_t)sw >> 6) + 2, ndw = (nwb + 63) / 64;
    const size_t dirty_had = s->dirty_cap;
    if (aligned && (growbuf_fit(&s->closed_bits, &s->closed_bits_cap, nwb * sh) ||
                    growbuf_fit(&s->dirty, &s->dirty_cap, ndw * sh)))
        return sp_fail(err, SP_INTERNAL, "out of memory for the sheet buffers");
    /* dirty is all zeros between sheets, like the sheet */
    if (s->dirty_cap > dirty_had)
        memset(s->dirty + dirty_had, 0, (s->dirty_cap - dirty_had) * sizeof *s->dirty);
    /* (+ 4 floats: the aligned path's gray stamps may add a zero weight
     * one pixel past their box) */
    if (growbuf_fit(&b->img, &b->img_cap, (size_t)iw * ih * 4) ||
        growbuf_fit(&s->sheet, &s->sheet_cap, npix * spp + 4) ||
        growbuf_fit(&s->closed, &s->closed_cap, npix + CLOSED_WORD) ||
        growbuf_fit(&s->open, &s->open_cap, (size_t)ntx * nty))
        return sp_fail(err, SP_INTERNAL, "out of memory for the sheet buffers");
    if (s->sheet_cap > sheet_had)
        memset(s->sheet + sheet_had, 0, (s->sheet_cap - sheet_had) * sizeof *s->sheet);
    memset(b->img, 0, (size_t)iw * ih * 4 * sizeof(float));
    /* Shared slices (render_block): the first and last slice when the rows
     * stop short of the box's; a single slice is part[0]. */
    splat_block_shared(b, f->axis, f->ax_row, b->shared);
    for (int i = 0; i < 2; i++) {
        if (!b->shared[i])
            continue;
        if (growbuf_fit(&b->part[i], &b->part_cap[i], (size_t)iw * ih * 4))
            return sp_fail(err, SP_INTERNAL, "out of memory for the sheet buffers");
        memset(b->part[i], 0, (size_t)iw * ih * 4 * sizeof(float));
    }
    long nopen = init_closed(f, b, s->closed, s->open, ntx, nty, sw, sh, mx, my);
    int any_closed = nopen < (long)iw * ih;
    if (aligned)
        closed_bits_init(s->closed_bits, nwb, s->closed, sw, sh);

    const splat_list *l = f->list;
    const int a = f->axis, ar = f->ax_row, ac = f->ax_col;
    const float ert = f->ert_alpha;
    const size_t row_floats = (size_t)sw * spp;
    float *const sheet = s->sheet;
    stamp_info stamps[FP_STAMPS];
    stamp_table(fp, row_floats, spp, stamps);
    /* Voxel positions in pixels from the buffer corner of the block's
     * position frame (render_block.pos_x0), which is the sheet buffer's
     * corner shifted by whole pixels (shx, shy): a stamp at floor(X) + ox
     * - shx must start at >= 0 and end at <= sw (likewise in y).  The
     * shifts are integers, so the rounding of X and Y (and of everything
     * made from them) is the same as in the frame of the whole-volume box. */
    const int shx = b->x0 - b->pos_x0, shy = b->y0 - b->pos_y0;
    const float xlo = (float)(shx - ox), xhi = (float)(sw - kw - ox + 1 + shx);
    const float ylo = (float)(shy - oy), yhi = (float)(sh - kh - oy + 1 + shy);
    const double bx = b->pos_x0 - mx, by = b->pos_y0 - my;
    const int band = b->band;
    const float cdx = (float)f->step[ac][0], cdy = (float)f->step[ac][1];
    const size_t cl_mid = (size_t)(kh / 2) * sw + kw / 2;
    /* Sheet-buffer pixel -> (column, row) lattice coordinates, for the
     * domain clip of each sheet. */
    sheet_domain dom;
    const double det = f->step[ac][0] * f->step[ar][1] - f->step[ar][0] * f->step[ac][1];
    dom.inv[0][0] = f->step[ar][1] / det;
    dom.inv[0][1] = -f->step[ar][0] / det;
    dom.inv[1][0] = -f->step[ac][1] / det;
    dom.inv[1][1] = f->step[ac][0] / det;
    dom.lo[0] = f->dom_lo[ac];
    dom.lo[1] = f->dom_lo[ar];
    dom.hi[0] = f->dom_hi[ac];
    dom.hi[1] = f->dom_hi[ar];
    sheet_domain_finish(&dom);
    uint64_t splats = 0, culled = 0, tested = 0;

    int nsl = b->hi[a] - b->lo[a];
    for (int k = 0; k < nsl; k++) {
        if (nopen == 0) {
            /* Every pixel of the box is closed: the rest of the block is
             * hidden (the whole block, when the blocks in front
             * closed them all). */
            culled += voxels_from(f, b, k, bx, by, xlo, xhi, ylo, yhi);
            break;
        }
        /* A unit boundary (fair_gate.h): another client's frame may take a
         * turn here, and a frame whose client left stops here. */
        if (f->unit && f->unit(f->unit_arg) != 0)
            return sp_fail(err, RENDER_CANCELLED, "render cancelled");
        int sl = f->reverse ? b->hi[a] - 1 - k : b->lo[a] + k;
        const float *alpha = sl == f->end_lo || sl == f->end_hi ? f->alpha_end : f->alpha;
        /* this slice's rows, and the partial sheet it goes to (-1: none) */
        int r_lo = b->lo[ar], r_hi = b->hi[ar], part = -1;
        if (sl == b->lo[a] && b->row0 > r_lo)
            r_lo = b->row0;
        if (sl == b->hi[a] - 1 && b->row1 < r_hi)
            r_hi = b->row1;
        if (sl == b->lo[a] && b->shared[0])
            part = 0;
        else if (sl == b->hi[a] - 1 && b->shared[1])
            part = 1;
        /* The sheet's dirty box (stamp origins): positions are linear along
         * a row, so each row's first and last splat bound it. */
        int dx0 = INT_MAX, dx1 = INT_MIN, dy0 = INT_MAX, dy1 = INT_MIN;
        sheet_stamp ss;
        /* the sheet's chunk index (the aligned path's rows and prefetch) */
        const uint32_t *sheet_chunks =
            l->chunk_start + splat_list_slice(l, sl) * (size_t)l->nrow * l->nchunk;
        if (aligned) {
            sheet_stamp_make(&ss, stamps, fp, f->org[0] + sl * f->step[a][0],
                             f->org[1] + sl * f->step[a][1], bx, by, gray);
            /* rows whose stamps lie in the buffer: Y = iy + r + fraction in
             * [ylo, yhi), ylo and yhi integers */
            int ra = (int)ylo - ss.iy, rb = (int)yhi - ss.iy;
            r_lo = r_lo > ra ? r_lo : ra;
            r_hi = r_hi < rb ? r_hi : rb;
        }
        for (int r = r_lo; r < r_hi; r++) {
            int c0 = b->lo[ac], c1 = b->hi[ac];
            if (f->clip_on)
                clip_columns(f, sl, r, &c0, &c1);
            if (aligned) {
                /* columns whose stamps lie in the buffer: X = ix + c +
                 * fraction in [xlo, xhi) */
                int ca = (int)xlo - ss.ix, cb = (int)xhi - ss.ix;
                c0 = c0 > ca ? c0 : ca;
                c1 = c1 < cb ? c1 : cb;
                /* the voxels of a row ROW_PREFETCH ahead: their first cache line (a
                 * row's start is otherwise a miss: the list is far larger
                 * than the caches and culling leaves most of it unread) */
                const uint32_t *chunk = sheet_chunks + (size_t)r * l->nchunk;
                if (r + ROW_PREFETCH < r_hi)
                    __builtin_prefetch(&l->vox[chunk[(size_t)ROW_PREFETCH * l->nchunk]]);
                const int sx0 = ss.ix + ox - shx, sy = ss.iy + r + oy - shy;
                size_t v0, v1;
                if (ss.rows == 0 || !row_voxels(l, sl, r, c0, c1, &v0, &v1))
                    continue;
                aligned_row_out ro = {0, 0, 0, INT_MAX, 0};
                const uint64_t *brow = s->closed_bits + (size_t)(sy + ss.t->j0) * nwb;
                const size_t orow = (size_t)sy * sw;
                uint64_t *drow = s->dirty + (size_t)(sy + ss.t->j0) * ndw;
                if (gray)
                    aligned_row(f, l, chunk, v0, v1, c1, sx0, orow, &ss, alpha, sheet, row_floats,
                                brow, nwb, any_closed, drow, ndw, &ro, 1);
                else
                    aligned_row(f, l, chunk, v0, v1, c1, sx0, orow, &ss, alpha, sheet, row_floats,
                                brow, nwb, any_closed, drow, ndw, &ro, 0);
                splats += ro.splats;
                culled += ro.culled - ro.tested;
                tested += ro.tested;
                if (ro.first_x == INT_MAX)
                    continue;
                dx0 = ro.first_x < dx0 ? ro.first_x : dx0;
                dx1 = ro.last_x > dx1 ? ro.last_x : dx1;
                dy0 = sy < dy0 ? sy : dy0;
                dy1 = sy > dy1 ? sy : dy1;
                continue;
            }
            /* Position of column 0 of this row. */
            const float px = (float)(f->org[0] + sl * f->step[a][0] + r * f->step[ar][0] - bx);
            const float py = (float)(f->org[1] + sl * f->step[a][1] + r * f->step[ar][1] - by);
            if (band)
                band_columns(py, cdy, ylo, yhi, &c0, &c1);
            size_t v0, v1;
            if (!row_voxels(l, sl, r, c0, c1, &v0, &v1))
                continue;
            /* A band's row whose stamps all miss its buffer: every voxel of
             * it would fail the test below. */
            if (band && row_misses(l->vox, v0, v1 - 1, px, py, cdx, cdy, xlo, xhi, ylo, yhi))
                continue;
            int first_x = INT_MAX, first_y = 0, last_x = 0, last_y = 0;
            const uint32_t *chunk =
                l->chunk_start + (splat_list_slice(l, sl) * l->nrow + r) * l->nchunk;
            size_t run_end = v0; /* the voxels of the current chunk end here */
            for (size_t vi = v0; vi < v1; vi++) {
                const splat_voxel vx = l->vox[vi];
                if (vi >= run_end && (any_closed || band)) {
                    /* A new run (the voxels of one chunk of the row): if
                     * the bounding box of its stamps misses a band's
                     * buffer, or lies on tiles with no open pixel, every
                     * voxel of it would be skipped below. */
                    int kc = vx.col / SPLAT_CHUNK;
                    run_end = chunk[kc + 1];
                    size_t last = (run_end < v1 ? run_end : v1) - 1;
                    if (band && row_misses(l->vox, vi, last, px, py, cdx, cdy, xlo, xhi, ylo, yhi)) {
                        vi = last;
                        continue;
                    }
                    float Xa = px + vx.col * cdx, Ya = py + vx.col * cdy;
                    float Xb = px + l->vox[last].col * cdx, Yb = py + l->vox[last].col * cdy;
                    float x0f = (Xa < Xb ? Xa : Xb) + ox, x1f = (Xa < Xb ? Xb : Xa) + ox + kw;
                    float y0f = (Ya < Yb ? Ya : Yb) + oy, y1f = (Ya < Yb ? Yb : Ya) + oy + kh;
                    /* to the buffer (shifted: the position frame's pixels) */
                    const float bx0 = (float)shx, by0 = (float)shy;
                    const float bx1 = (float)(shx + sw - 1), by1 = (float)(shy + sh - 1);
                    x0f = x0f > bx0 ? x0f : bx0;
                    y0f = y0f > by0 ? y0f : by0;
                    x1f = x1f < bx1 ? x1f : bx1;
                    y1f = y1f < by1 ? y1f : by1;
                    if (any_closed && x0f <= x1f && y0f <= y1f &&
                        tiles_closed(s->open, ntx, ((int)x0f - shx) >> SPLAT_TILE_SHIFT,
                                     ((int)y0f - shy) >> SPLAT_TILE_SHIFT,
                                     ((int)x1f - shx) >> SPLAT_TILE_SHIFT,
                                     ((int)y1f - shy) >> SPLAT_TILE_SHIFT)) {
                        culled += last + 1 - vi;
                        vi = last;
                        continue;
                    }
                }
                float X = px + vx.col * cdx, Y = py + vx.col * cdy;
                if (!(X >= xlo && X < xhi && Y >= ylo && Y < yhi))
                    continue;
                /* Fixed point: the pixel, the sub-pixel cell (the stamp) and
                 * the residual offset within the cell. */
                float sub_x = X * FP_SUB, sub_y = Y * FP_SUB;
                int qx = (int)sub_x, qy = (int)sub_y;
                int sx = (qx >> FP_SUB_BITS) + ox - shx, sy = (qy >> FP_SUB_BITS) + oy - shy;
                size_t origin = (size_t)sy * sw + sx;
                if (any_closed) {
                    /* Early ray termination (Levoy 1990, carried to splatting
                     * as in the T3D splatter): skip a voxel when every pixel
                     * its stamp writes is closed.  (Only the centre and corners
                     * were tested before: a voxel whose stamp still covered
                     * open pixels was dropped, up to 9/255 of colour that
                     * the slabs behind a closing one do add, measured on
                     * walnut; every pixel keeps the image within the 0.02
                     * left at closing.) */
                    const uint8_t *cl = s->closed + origin;
                    const stamp_info *t =
                        &stamps[(qy & (FP_SUB - 1)) * FP_SUB + (qx & (FP_SUB - 1))];
                    if (cl[cl_mid] && (t->cj0 >= 0 ? stamp_closed_word(cl, (size_t)sw, t)
                                                   : stamp_closed(cl, (size_t)sw, t->span, kh))) {
                        tested++;
                        continue;
                    }
                }
                /* Classification and shading: three table lookups. */
                const v4f col = voxel_colour(f, alpha, vx);
                /* The footprint: one weighted RGBA add per stamp pixel. */
                const stamp_info *t = &stamps[(qy & (FP_SUB - 1)) * FP_SUB + (qx & (FP_SUB - 1))];
                const v4f ex = v4_set1((sub_x - (float)qx - 0.5f) * (1.0f / FP_SUB));
                const v4f ey = v4_set1((sub_y - (float)qy - 0.5f) * (1.0f / FP_SUB));
                if (gray) /* two call sites: each inlined copy has gray constant */
                    add_stamp(sheet + origin * 2 + t->dst_off, row_floats, t, tstride, kw, kh, ex,
                              ey, __builtin_shufflevector(col, col, 0, 3, 0, 3), 1);
                else
                    add_stamp(sheet + origin * 4 + t->dst_off, row_floats, t, tstride, kw, kh, ex,
                              ey, col, 0);
                if (first_x == INT_MAX) {
                    first_x = sx;
                    first_y = sy;
                }
                last_x = sx;
                last_y = sy;
                splats++;
            }
            if (first_x == INT_MAX)
                continue;
            dx0 = first_x < dx0 ? first_x : dx0;
            dx0 = last_x < dx0 ? last_x : dx0;
            dx1 = first_x > dx1 ? first_x : dx1;
            dx1 = last_x > dx1 ? last_x : dx1;
            dy0 = first_y < dy0 ? first_y : dy0;
            dy0 = last_y < dy0 ? last_y : dy0;
            dy1 = first_y > dy1 ? first_y : dy1;
            dy1 = last_y > dy1 ? last_y : dy1;
        }
        if (dx0 > dx1)
            continue; /* nothing splatted in this sheet */
        int x0 = dx0, x1 = dx1 + kw, y0 = dy0, y1 = dy1 + kh;
        /* Composite the part inside the block box and the domain; clear
         * everything touched. */
        int cx0 = x0 < mx ? mx : x0, cx1 = x1 > mx + iw ? mx + iw : x1;
        int cy0 = y0 < my ? my : y0, cy1 = y1 > my + ih ? my + ih : y1;
        const double base[2] = {f->org[0] + sl * f->step[a][0] - bx,
                                f->org[1] + sl * f->step[a][1] - by};
        for (int y = cy0; y < cy1 && cx0 < cx1; y++) {
            /* the domain in the position frame's pixels (base is its) */
            int rx0 = cx0 + shx, rx1 = cx1 + shx, in0 = cx0 + shx, in1 = cx1 + shx;
            domain_span(&dom, base, y + shy, 0.5, &rx0, &rx1);
            domain_span(&dom, base, y + shy, -0.5, &in0, &in1);
            rx0 -= shx;
            rx1 -= shx;
            in0 -= shx;
            in1 -= shx;
            if (part >= 0) {
                if (rx0 < rx1)
                    partial_row(s->sheet, spp, sw, mx, my, y, rx0, rx1, in0, in1, &dom, base, shx,
                                shy, b->part[part], iw);
                continue;
            }
            if (rx0 < rx1 && aligned) {
                uint64_t *brow = s->closed_bits + (size_t)y * nwb;
                const uint64_t *drow = s->dirty + (size_t)y * ndw;
                int nc = gray ? composite_words(s->sheet, 2, sw, mx, my, y, rx0, rx1, in0, in1,
                                                &dom, base, shx, shy, b->img, iw, ert, brow, drow,
                                                ndw)
                              : composite_words(s->sheet, 4, sw, mx, my, y, rx0, rx1, in0, in1,
                                                &dom, base, shx, shy, b->img, iw, ert, brow, drow,
                                                ndw);
                if (nc) {
                    nopen -= nc;
                    any_closed = 1;
                }
            } else if (rx0 < rx1) {
                uint16_t *orow = s->open + (size_t)(y >> SPLAT_TILE_SHIFT) * ntx;
                int nc = gray ? composite_row(s->sheet, 2, sw, mx, my, y, rx0, rx1, in0, in1, &dom,
                                              base, shx, shy, b->img, iw, s->closed, ert, orow)
                              : composite_row(s->sheet, 4, sw, mx, my, y, rx0, rx1, in0, in1, &dom,
                                              base, shx, shy, b->img, iw, s->closed, ert, orow);
                if (nc) {
                    nopen -= nc;
                    any_closed = 1;
                }
            }
        }
        if (aligned) {
            /* clear the dirty words only, and their marks */
            for (int y = y0; y < y1; y++) {
                uint64_t *drow = s->dirty + (size_t)y * ndw;
                for (size_t q = 0; q < ndw; q++) {
                    for (uint64_t m = drow[q]; m; m &= m - 1) {
                        size_t x = (q * 64 + (size_t)__builtin_ctzll(m)) * 64;
                        size_t n = x + 64 <= (size_t)sw ? 64 : (size_t)sw - x;
                        memset(s->sheet + ((size_t)y * sw + x) * spp, 0, n * spp * sizeof(float));
                    }
                    drow[q] = 0;
                }
            }
        } else {
            for (int y = y0; y < y1; y++)
                memset(s->sheet + ((size_t)y * sw + x0) * spp, 0,
                       (size_t)(x1 - x0) * spp * sizeof(float));
        }
    }
    b->splats = splats;
    b->culled = culled + tested;
    b->culled_tested = tested;
    b->splat_ms = now_ms() - t0;
    return 0;
}
