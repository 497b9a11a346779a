#include "server/render/resample.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "server/render/vec4.h"
#include "shared/growbuf.h"

typedef uint8_t u8x4 __attribute__((vector_size(4)));
typedef uint8_t u8x16 __attribute__((vector_size(16)));
typedef int32_t i32x4 __attribute__((vector_size(16)));
typedef uint16_t u16x16 __attribute__((vector_size(32)));

void resample_free(resample_buffers *b)
{
    free(b->bg_row);
    free(b->row);
    free(b->packed);
    free(b->tap_index);
    free(b->tap_weight);
    free(b->tap_weight8);
    free(b->warped);
    memset(b, 0, sizeof *b);
}

/* The three tap arrays share one capacity: it grows only once all three
 * hold need (a failure leaves each valid at its old size or more). */
static int grow_taps(resample_buffers *b, size_t need)
{
    size_t ci = b->taps_cap, cw = b->taps_cap, c8 = b->taps_cap;
    if (growbuf_fit(&b->tap_index, &ci, need) || growbuf_fit(&b->tap_weight, &cw, need) ||
        growbuf_fit(&b->tap_weight8, &c8, need))
        return -1;
    if (need > b->taps_cap)
        b->taps_cap = need;
    return 0;
}

static inline float clamp_display(float v)
{
    return v > 0 ? (v < 255.0f ? v : 255.0f) : 0.0f; /* also NaN -> 0 */
}

static v4f display_background(const resample_job *j)
{
    return (v4f){(float)j->bg[0] * 255.0f, (float)j->bg[1] * 255.0f, (float)j->bg[2] * 255.0f,
                 0.0f};
}

/* Bilinear upsampling (r <= 1, also r == 1).  Background and clamping are
 * applied first, on the (small) splat image: both commute with the linear
 * interpolation except where a value leaves [0, 1].  The display image is
 * padded with background pixels (one column/row before, two after), so
 * that every tap lands inside it.  Pass 1 interpolates each padded row
 * horizontally, in float, to the output columns that see the window, and
 * rounds it to 8 bits: a few hundred rows of the window's height.  Pass 2
 * interpolates between two of those rows for each output row, on 8-bit
 * channels in 16-bit lanes, 16 bytes at a time: the output's height times
 * its width is the large count, and it costs the least per pixel there. */
static int upsample_prepare(resample_buffers *b, sp_err *err)
{
    resample_job *j = &b->job;
    const int W = j->W, H = j->H, ww = j->ww, wh = j->wh;
    const int pw = ww + 3, ph = wh + 3;
    if (growbuf_fit(&b->bg_row, &b->bg_row_cap, (size_t)W) ||
        growbuf_fit(&b->row, &b->row_cap, (size_t)pw * 4 * j->nthreads) ||
        growbuf_fit(&b->packed, &b->packed_cap, (size_t)W * ph) ||
        grow_taps(b, (size_t)W + H))
        return sp_fail(err, SP_INTERNAL, "out of memory resampling the image");
    /* Taps: the first of two padded-image indices and the second's weight
     * (x in float, y in 1/256); output pixels with only padding around get
     * (0 or n+1, weight 0). */
    int *xi = b->tap_index, *yi = b->tap_index + W;
    float *xf = b->tap_weight;
    uint16_t *yf = b->tap_weight8 + W;
    for (int o = 0; o < W + H; o++) {
        int isx = o < W;
        int c = isx ? o : o - W, w0 = isx ? j->wx0 : j->wy0, n = isx ? ww : wh;
        double u = (c + 0.5) * j->r - 0.5 - w0;
        double fl = floor(u);
        int i = (int)fl;
        double f = u - fl;
        if (i < -1 || i >= n) {
            i = i < -1 ? -1 : n;
            f = 0;
        }
        if (isx) {
            xi[c] = i + 1;
            xf[c] = (float)f;
        } else {
            yi[c] = i + 1;
            yf[c] = (uint16_t)lrint(f * 256.0);
        }
    }
    /* A row of background pixels, copied where the window is not. */
    const v4f bg = display_background(j);
    uint8_t bgpx[4] = {(uint8_t)(bg[0] + 0.5f), (uint8_t)(bg[1] + 0.5f), (uint8_t)(bg[2] + 0.5f), 0};
    uint32_t bg32;
    memcpy(&bg32, bgpx, 4);
    for (int x = 0; x < W; x++)
        b->bg_row[x] = bg32;
    /* The output columns [ox0, ox1) that see the window. */
    j->ox0 = W;
    j->ox1 = 0;
    for (int x = 0; x < W; x++)
        if (xf[x] != 0 || (xi[x] != 0 && xi[x] != ww + 1)) {
            j->ox0 = x < j->ox0 ? x : j->ox0;
            j->ox1 = x + 1;
        }
    return 0;
}

/* Pass 1: padded rows [y0, y1) in display units, each interpolated to the
 * output columns [ox0, ox1) as 8-bit pixels (row y at packed + y * W). */
static void upsample_display_rows(resample_buffers *b, int y0, int y1, float *row)
{
    const resample_job *j = &b->job;
    const int W = j->W, ww = j->ww, wh = j->wh, pw = ww + 3;
    const int ox0 = j->ox0, ox1 = j->ox1;
    const int *xi = b->tap_index;
    const float *xf = b->tap_weight;
    const v4f bg = display_background(j);
    for (int y = y0; y < y1; y++) {
        float *d = row;
        int wy = y - 1;
        for (int x = 0; x < pw; x++, d += 4) {
            int wx = x - 1;
            if (wy < 0 || wy >= wh || wx < 0 || wx >= ww) {
                v4_store(d, bg);
                continue;
            }
            const float *c = j->win + ((size_t)wy * ww + wx) * 4;
            float a = c[3] > 0 ? (c[3] < 1 ? c[3] : 1) : 0;
            v4f v = v4_load(c) * v4_set1(255.0f) + v4_set1(1.0f - a) * bg;
            for (int k = 0; k < 4; k++)
                v[k] = clamp_display(v[k]);
            v4_store(d, v);
        }
        uint32_t *out = b->packed + (size_t)y * W;
        for (int x = ox0; x < ox1; x++) {
            v4f va = v4_load(row + 4 * xi[x]);
            v4f v = va + v4_set1(xf[x]) * (v4_load(row + 4 * xi[x] + 4) - va) + v4_set1(0.5f);
            /* in [0.5, 255.5]: truncation rounds (one vector conversion) */
            u8x4 px = __builtin_convertvector(__builtin_convertvector(v, i32x4), u8x4);
            memcpy(&out[x], &px, 4);
        }
    }
}

/* (a (256 - f) + b f + 128) >> 8 per channel of n pixels: 16-bit lanes,
 * which the sum never leaves. */
static void lerp_rows8(uint8_t *dst, const uint8_t *ra, const uint8_t *rb, uint16_t f, int n)
{
    size_t bytes = (size_t)n * 4, i = 0;
    const u16x16 fv = (u16x16){0} + f, gv = 256 - fv;
    for (; i + 16 <= bytes; i += 16) {
        u8x16 a8, b8;
        memcpy(&a8, ra + i, 16);
        memcpy(&b8, rb + i, 16);
        u16x16 v = (__builtin_convertvector(a8, u16x16) * gv +
                    __builtin_convertvector(b8, u16x16) * fv + 128) >>
                   8;
        u8x16 o = __builtin_convertvector(v, u8x16);
        memcpy(dst + i, &o, 16);
    }
    for (; i < bytes; i++)
        dst[i] = (uint8_t)((ra[i] * (256 - f) + rb[i] * f + 128) >> 8);
}

/* Pass 2: output rows [y0, y1). */
static void upsample_output_rows(resample_buffers *b, int y0, int y1)
{
    const resample_job *j = &b->job;
    const int W = j->W, wh = j->wh;
    const int ox0 = j->ox0, ox1 = j->ox1;
    const int *yi = b->tap_index + W;
    const uint16_t *yf = b->tap_weight8 + W;
    const uint8_t *bgrow = (const uint8_t *)b->bg_row;
    for (int y = y0; y < y1; y++) {
        uint8_t *o = j->out + (size_t)y * W * 4;
        int bg_row = ox0 >= ox1 || (yf[y] == 0 && (yi[y] == 0 || yi[y] == wh + 1));
        if (bg_row) {
            memcpy(o, bgrow, (size_t)W * 4);
            continue;
        }
        memcpy(o, bgrow, (size_t)ox0 * 4);
        memcpy(o + 4 * (size_t)ox1, bgrow, (size_t)(W - ox1) * 4);
        const uint32_t *ra = b->packed + (size_t)yi[y] * W, *rb = ra + W;
        lerp_rows8(o + 4 * (size_t)ox0, (const uint8_t *)(ra + ox0), (const uint8_t *)(rb + ox0),
                   yf[y], ox1 - ox0);
    }
}

#define MAX_TAPS 8

/* Box-filter taps of output index o along one axis (r > 1): the splat
 * pixels under [o r, (o+1) r), window-relative (-1: outside), weighted by
 * overlap. */
static void box_taps(int o, double r, int w0, int wn, int *idx, float *wt)
{
    for (int k = 0; k < MAX_TAPS; k++) {
        idx[k] = -1;
        wt[k] = 0;
    }
    double a = o * r, bnd = (o + 1) * r;
    int k = 0;
    for (int i = (int)floor(a); i < bnd && k < MAX_TAPS; i++, k++) {
        double cover = fmin(bnd, i + 1.0) - fmax(a, (double)i);
        int j = i - w0;
        if (j >= 0 && j < wn && cover > 0) {
            idx[k] = j;
            wt[k] = (float)(cover / r);
        }
    }
}

static inline uint8_t to_byte(float v)
{
    v = v > 0 ? (v < 1 ? v : 1) : 0; /* NaN -> 0 */
    return (uint8_t)(v * 255.0f + 0.5f);
}

static void put_pixel(uint8_t *o, v4f c, const double bg[3])
{
    float a = c[3] > 0 ? (c[3] < 1 ? c[3] : 1) : 0;
    for (int k = 0; k < 3; k++)
        o[k] = to_byte(c[k] + (1 - a) * (float)bg[k]);
    o[3] = to_byte(a);
}

/* put_pixel on four lanes at once, the same operations on each (bg: the
 * background with a 0 alpha lane): the clamp to [0, 1] (NaN -> 0), times
 * 255, + 0.5, truncated. */
static inline void put_pixel_v(uint8_t *o, v4f c, v4f bg)
{
    float a = c[3] > 0 ? (c[3] < 1 ? c[3] : 1) : 0;
    v4f t = c + v4_set1(1 - a) * bg;
    i32x4 ti = (i32x4)t & (t > v4_set1(0.0f)); /* <= 0 and NaN -> 0 */
    i32x4 lt1 = (v4f)ti < v4_set1(1.0f);
    ti = (ti & lt1) | ((i32x4)v4_set1(1.0f) & ~lt1); /* >= 1 -> 1 */
    v4f r = (v4f)ti * v4_set1(255.0f) + v4_set1(0.5f);
    u8x4 px = __builtin_convertvector(__builtin_convertvector(r, i32x4), u8x4);
    memcpy(o, &px, 4);
}

/* Box-filtered downsampling (r > 1: the splat image supersamples). */
static int downsample_prepare(resample_buffers *b, sp_err *err)
{
    const resample_job *j = &b->job;
    const int W = j->W, H = j->H, ww = j->ww;
    if (grow_taps(b, (size_t)(W + H) * MAX_TAPS) ||
        growbuf_fit(&b->row, &b->row_cap, (size_t)(ww > 0 ? ww : 1) * 4 * j->nthreads))
        return sp_fail(err, SP_INTERNAL, "out of memory resampling the image");
    int *xi = b->tap_index, *yi = b->tap_index + (size_t)W * MAX_TAPS;
    float *xw = b->tap_weight, *yw = b->tap_weight + (size_t)W * MAX_TAPS;
    for (int x = 0; x < W; x++)
        box_taps(x, j->r, j->wx0, ww, xi + x * MAX_TAPS, xw + x * MAX_TAPS);
    for (int y = 0; y < H; y++)
        box_taps(y, j->r, j->wy0, j->wh, yi + y * MAX_TAPS, yw + y * MAX_TAPS);
    return 0;
}

/* Output rows [y0, y1), with this thread's window row. */
static void downsample_output_rows(resample_buffers *b, int y0, int y1, float *row)
{
    const resample_job *j = &b->job;
    const int W = j->W, ww = j->ww;
    uint8_t bgpx[4];
    put_pixel(bgpx, (v4f){0, 0, 0, 0}, j->bg);
    const int *xi = b->tap_index, *yi = b->tap_index + (size_t)W * MAX_TAPS;
    const float *xw = b->tap_weight, *yw = b->tap_weight + (size_t)W * MAX_TAPS;
    for (int y = y0; y < y1; y++) {
        uint8_t *o = j->out + (size_t)y * W * 4;
        const int *ty = yi + y * MAX_TAPS;
        const float *tyw = yw + y * MAX_TAPS;
        int any = 0;
        for (int k = 0; k < MAX_TAPS; k++)
            any |= ty[k] >= 0;
        if (!any || ww <= 0) {
            for (int x = 0; x < W; x++)
                memcpy(o + 4 * x, bgpx, 4);
            continue;
        }
        /* Vertical pass into one window row, then horizontal taps. */
        memset(row, 0, (size_t)ww * 4 * sizeof *row);
        for (int k = 0; k < MAX_TAPS; k++) {
            if (ty[k] < 0)
                continue;
            const float *src = j->win + (size_t)ty[k] * ww * 4;
            v4f wk = v4_set1(tyw[k]);
            for (int i = 0; i < ww; i++)
                v4_store(row + 4 * i, v4_load(row + 4 * i) + wk * v4_load(src + 4 * i));
        }
        for (int x = 0; x < W; x++) {
            const int *tx = xi + x * MAX_TAPS;
            const float *txw = xw + x * MAX_TAPS;
            v4f c = v4_set1(0.0f);
            for (int k = 0; k < MAX_TAPS; k++)
                if (tx[k] >= 0)
                    c += v4_set1(txw[k]) * v4_load(row + (size_t)tx[k] * 4);
            put_pixel(o + 4 * x, c, j->bg);
        }
    }
}

/* r == 1: the window is on the output grid; convert pixel by pixel. */
static void convert_output_rows(const resample_job *j, int y0, int y1)
{
    uint8_t bgpx[4];
    put_pixel(bgpx, (v4f){0, 0, 0, 0}, j->bg);
    for (int y = y0; y < y1; y++) {
        uint8_t *o = j->out + (size_t)y * j->W * 4;
        int wy = y - j->wy0;
        for (int x = 0; x < j->W; x++) {
            int wx = x - j->wx0;
            if (wy < 0 || wy >= j->wh || wx < 0 || wx >= j->ww)
                memcpy(o + 4 * x, bgpx, 4);
            else
                put_pixel(o + 4 * x, v4_load(j->win + ((size_t)wy * j->ww + wx) * 4), j->bg);
        }
    }
}

/* ---- the warp of the sheared splat image ---------------------------------- */

/* The bilinear blend of the 2 x 2 pixels from p0 (rows `row` floats
 * apart) at fractions fu, fv. */
static inline v4f bilerp(const float *p0, size_t row, v4f fu, v4f fv)
{
    const float *p1 = p0 + row;
    const v4f a = v4_load(p0), b = v4_load(p0 + 4), c = v4_load(p1), d = v4_load(p1 + 4);
    const v4f top = a + fu * (b - a), bot = c + fu * (d - c);
    return top + fv * (bot - top);
}

/* A bilinear sample of the sheared window at its pixel coordinates (u, v)
 * relative to its corner, pixel centres at +0.5; outside it, transparent. */
static inline v4f sheared_sample(const resample_job *j, double u, double v)
{
    u -= 0.5;
    v -= 0.5;
    if (!(u > -0x1p30 && u < 0x1p30 && v > -0x1p30 && v < 0x1p30))
        return v4_set1(0.0f); /* (also NaN) far outside */
    /* floor by conversion: floor() is a library call on baseline x86-64 */
    int iu = (int)u, iv = (int)v;
    iu -= iu > u;
    iv -= iv > v;
    const double fu0 = iu, fv0 = iv;
    float fu = (float)(u - fu0), fv = (float)(v - fv0);
    const int ww = j->src_w, wh = j->src_h;
    const float *src = j->src;
    if (iu >= 0 && iu + 1 < ww && iv >= 0 && iv + 1 < wh)
        return bilerp(src + ((size_t)iv * ww + iu) * 4, (size_t)ww * 4, v4_set1(fu), v4_set1(fv));
    v4f acc = v4_set1(0.0f);
    for (int k = 0; k < 4; k++) {
        int x = iu + (k & 1), y = iv + (k >> 1);
        if (x < 0 || x >= ww || y < 0 || y >= wh)
            continue;
        float w = ((k & 1) ? fu : 1 - fu) * ((k >> 1) ? fv : 1 - fv);
        acc += v4_set1(w) * v4_load(src + ((size_t)y * ww + x) * 4);
    }
    return acc;
}

/* The warp's pass: rows [y0, y1) of the screen window (job.win), each
 * pixel the sheared window's bilinear sample at map (its centre). */
static void warp_rows(resample_job *j, int y0, int y1)
{
    const double (*m)[3] = j->map;
    float *dst = (float *)j->win;
    for (int y = y0; y < y1; y++) {
        double py = j->wy0 + y + 0.5, px = j->wx0 + 0.5;
        double u = m[0][0] * px + m[0][1] * py + m[0][2] - j->src_x0;
        double v = m[1][0] * px + m[1][1] * py + m[1][2] - j->src_y0;
        float *d = dst + (size_t)y * j->ww * 4;
        for (int x = 0; x < j->ww; x++, u += m[0][0], v += m[1][0], d += 4)
            v4_store(d, sheared_sample(j, u, v));
    }
}

/* Narrows [*ia, *ib) to the columns x >= x0 where t = t0 + dt (x - x0)
 * lies in [0, n), two columns in from each bound (the incremental sums
 * drift by far less). */
static void interior_columns(double t0, double dt, int n, int x0, int *ia, int *ib)
{
    if (n <= 0 || !(t0 == t0) || !(dt == dt)) {
        *ib = *ia;
        return;
    }
    double lo, hi;
    if (fabs(dt) < 1e-12) {
        if (t0 >= 0 && t0 < n)
            return;
        *ib = *ia;
        return;
    }
    lo = (0 - t0) / dt;
    hi = (n - t0) / dt;
    if (lo > hi) {
        double t = lo;
        lo = hi;
        hi = t;
    }
    lo = fmax(lo + 2, -1e9);
    hi = fmin(hi - 2, 1e9);
    int a = x0 + (int)ceil(lo), b = x0 + (int)floor(hi) + 1;
    *ia = a > *ia ? a : *ia;
    *ib = b < *ib ? b : *ib;
    if (*ib < *ia)
        *ib = *ia;
}

/* The warp at the output's own density (r = 1): output rows [y0, y1)
 * sampled from the sheared window and converted at once, as warp_rows and
 * convert_output_rows would make them, without the float window between. */
static void warp_convert_rows(const resample_job *j, int y0, int y1)
{
    const double (*m)[3] = j->map;
    uint8_t bgpx[4];
    put_pixel(bgpx, (v4f){0, 0, 0, 0}, j->bg);
    const v4f bg = {(float)j->bg[0], (float)j->bg[1], (float)j->bg[2], 0.0f};
    for (int y = y0; y < y1; y++) {
        uint8_t *o = j->out + (size_t)y * j->W * 4;
        const int wy = y - j->wy0;
        int xa = j->wx0 > 0 ? j->wx0 : 0, xb = j->wx0 + j->ww < j->W ? j->wx0 + j->ww : j->W;
        if (wy < 0 || wy >= j->wh || xa >= xb)
            xa = xb = j->W;
        for (int x = 0; x < xa; x++)
            memcpy(o + 4 * x, bgpx, 4);
        const double py = y + 0.5, px = xa + 0.5;
        double u = m[0][0] * px + m[0][1] * py + m[0][2] - j->src_x0;
        double v = m[1][0] * px + m[1][1] * py + m[1][2] - j->src_y0;
        /* the columns [ia, ib) whose four taps all lie inside the sheared
         * window (u - 0.5 in [0, src_w - 1), likewise v), two pixels in
         * from the exact bounds: no tests there */
        int ia = xa, ib = xb;
        interior_columns(u - 0.5, m[0][0], j->src_w - 1, xa, &ia, &ib);
        interior_columns(v - 0.5, m[1][0], j->src_h - 1, xa, &ia, &ib);
        ia = ia < xb ? ia : xb;
        ib = ib > ia ? (ib < xb ? ib : xb) : ia;
        int x = xa;
        for (; x < ia; x++, u += m[0][0], v += m[1][0])
            put_pixel_v(o + 4 * x, sheared_sample(j, u, v), bg);
        const size_t sw4 = (size_t)j->src_w * 4;
        for (; x < ib; x++, u += m[0][0], v += m[1][0]) {
            const double us = u - 0.5, vs = v - 0.5;
            const int iu = (int)us, iv = (int)vs; /* >= 0 here: truncation floors */
            const v4f fu = v4_set1((float)(us - iu)), fv = v4_set1((float)(vs - iv));
            const float *p0 = j->src + ((size_t)iv * j->src_w + (size_t)iu) * 4;
            put_pixel_v(o + 4 * x, bilerp(p0, sw4, fu, fv), bg);
        }
        for (; x < xb; x++, u += m[0][0], v += m[1][0])
            put_pixel_v(o + 4 * x, sheared_sample(j, u, v), bg);
        for (x = xb; x < j->W; x++)
            memcpy(o + 4 * x, bgpx, 4);
    }
}

int resample_prepare_warp(resample_buffers *b, const float *win, int wx0, int wy0, int ww, int wh,
                          const double map[2][3], double r, int W, int H,
                          const double background[3], uint8_t *out, int nthreads, sp_err *err)
{
    /* The screen window is sampled at twice the splat image's density (at
     * most the output's), so that the second resampling adds half the blur
     * of the first: neghip 512x512, 20 views, 0.6-1.1 dB closer to SLICE
     * than at r. */
    const double rw = r * 2 < 1 ? r * 2 : 1;
    const double map_w[2][3] = {{map[0][0] * r / rw, map[0][1] * r / rw, map[0][2]},
                                {map[1][0] * r / rw, map[1][1] * r / rw, map[1][2]}};
    map = map_w;
    r = rw;
    /* The screen window: the sheared window's corners through the inverse
     * map, a pixel more each side, within the splat image at r. */
    const double det = map[0][0] * map[1][1] - map[0][1] * map[1][0];
    double xmin = INFINITY, xmax = -INFINITY, ymin = INFINITY, ymax = -INFINITY;
    for (int k = 0; k < 4 && ww > 0 && wh > 0 && det != 0; k++) {
        double u = wx0 + ((k & 1) ? ww : 0) - map[0][2], v = wy0 + ((k >> 1) ? wh : 0) - map[1][2];
        double x = (map[1][1] * u - map[0][1] * v) / det, y = (-map[1][0] * u + map[0][0] * v) / det;
        xmin = fmin(xmin, x);
        xmax = fmax(xmax, x);
        ymin = fmin(ymin, y);
        ymax = fmax(ymax, y);
    }
    const double bw = ceil(W * r - 1e-9), bh = ceil(H * r - 1e-9);
    xmin = fmax(floor(xmin) - 1, 0);
    ymin = fmax(floor(ymin) - 1, 0);
    xmax = fmin(ceil(xmax) + 1, bw);
    ymax = fmin(ceil(ymax) + 1, bh);
    int sx0 = 0, sy0 = 0, sw = 0, sh = 0;
    if (xmax > xmin && ymax > ymin) { /* (also NaN: nothing) */
        sx0 = (int)xmin;
        sy0 = (int)ymin;
        sw = (int)(xmax - xmin);
        sh = (int)(ymax - ymin);
    }
    /* the float window between the passes (none at r = 1: warp_convert_rows) */
    if (r < 1.0 &&
        growbuf_fit(&b->warped, &b->warped_cap, (size_t)(sw > 0 ? sw : 1) * (sh > 0 ? sh : 1) * 4))
        return sp_fail(err, SP_INTERNAL, "out of memory resampling the image");
    int rc = resample_prepare(b, r < 1.0 ? b->warped : NULL, sx0, sy0, sw, sh, r, W, H,
                              background, out, nthreads, err);
    if (rc)
        return rc;
    resample_job *j = &b->job;
    j->warp = true;
    memcpy(j->map, map, sizeof j->map);
    j->src = win;
    j->src_x0 = wx0;
    j->src_y0 = wy0;
    j->src_w = ww;
    j->src_h = wh;
    return 0;
}

int resample_prepare(resample_buffers *b, const float *win, int wx0, int wy0, int ww, int wh,
                     double r, int W, int H, const double background[3], uint8_t *out,
                     int nthreads, sp_err *err)
{
    resample_job *j = &b->job;
    j->win = win;
    j->wx0 = wx0;
    j->wy0 = wy0;
    j->ww = ww;
    j->wh = wh;
    j->r = r;
    j->W = W;
    j->H = H;
    memcpy(j->bg, background, sizeof j->bg);
    j->out = out;
    j->warp = false;
    j->nthreads = nthreads < 1 ? 1 : nthreads;
    atomic_store_explicit(&b->next_band[0], 0, memory_order_relaxed);
    atomic_store_explicit(&b->next_band[1], 0, memory_order_relaxed);
    atomic_store_explicit(&b->next_band[2], 0, memory_order_relaxed);
    if (r == 1.0)
        return 0;
    return r < 1.0 ? upsample_prepare(b, err) : downsample_prepare(b, err);
}

/* The next band of rows [*y0, *y1) of n for this pass, or 0 when all are
 * taken; one thread takes them all in one band. */
static int next_band(resample_buffers *b, int pass, int n, int nthreads, int *y0, int *y1)
{
    if (nthreads == 1) {
        int first = atomic_fetch_add_explicit(&b->next_band[pass], 1, memory_order_relaxed) == 0;
        *y0 = 0;
        *y1 = n;
        return first && n > 0;
    }
    int k = atomic_fetch_add_explicit(&b->next_band[pass], 1, memory_order_relaxed);
    long a = (long)k * RESAMPLE_BAND_ROWS;
    if (a >= n)
        return 0;
    *y0 = (int)a;
    *y1 = a + RESAMPLE_BAND_ROWS < n ? (int)a + RESAMPLE_BAND_ROWS : n;
    return 1;
}

void resample_run(resample_buffers *b, int thread, int nthreads, const render_barrier *sync)
{
    const resample_job *j = &b->job;
    int y0, y1;
    if (j->warp && j->r == 1.0) {
        while (next_band(b, 1, j->H, nthreads, &y0, &y1))
            warp_convert_rows(j, y0, y1);
        return;
    }
    if (j->warp) {
        while (next_band(b, 2, j->wh, nthreads, &y0, &y1))
            warp_rows(&b->job, y0, y1);
        if (nthreads > 1)
            render_barrier_wait(sync, nthreads);
    }
    if (j->r == 1.0) {
        while (next_band(b, 1, j->H, nthreads, &y0, &y1))
            convert_output_rows(j, y0, y1);
    } else if (j->r > 1.0) {
        float *row = b->row + (size_t)thread * (j->ww > 0 ? j->ww : 1) * 4;
        while (next_band(b, 1, j->H, nthreads, &y0, &y1))
            downsample_output_rows(b, y0, y1, row);
    } else {
        float *row = b->row + (size_t)thread * (j->ww + 3) * 4;
        while (next_band(b, 0, j->wh + 3, nthreads, &y0, &y1))
            upsample_display_rows(b, y0, y1, row);
        if (nthreads > 1)
            render_barrier_wait(sync, nthreads);
        while (next_band(b, 1, j->H, nthreads, &y0, &y1))
            upsample_output_rows(b, y0, y1);
    }
}

int resample_to_output(resample_buffers *b, const float *win, int wx0, int wy0, int ww, int wh,
                       double r, int W, int H, const double background[3], uint8_t *out,
                       sp_err *err)
{
    int rc = resample_prepare(b, win, wx0, wy0, ww, wh, r, W, H, background, out, 1, err);
    if (rc)
        return rc;
    resample_run(b, 0, 1, NULL);
    return 0;
}
