#include "server/render/slice_ref.h"

#include <math.h>
#include <stddef.h>

#include "server/render/classify.h"

static void cell_dims(const int n[3], int c[3])
{
    for (int a = 0; a < 3; a++)
        c[a] = n[a] > 1 ? n[a] - 1 : 1;
}

void slice_cells(const int n[3], const uint16_t *tf, const uint16_t *acode, const uint8_t *keep,
                 uint8_t *cell_empty)
{
    int c[3];
    cell_dims(n, c);
    const size_t sy = (size_t)n[0], sz = (size_t)n[0] * n[1];
    const size_t dx = n[0] > 1, dy = n[1] > 1 ? sy : 0, dz = n[2] > 1 ? sz : 0;
    size_t k = 0;
    for (int z = 0; z < c[2]; z++)
        for (int y = 0; y < c[1]; y++)
            for (int x = 0; x < c[0]; x++, k++) {
                size_t i = (size_t)x + sy * y + sz * z;
                const size_t corner[8] = {i,      i + dx,      i + dy,      i + dx + dy,
                                          i + dz, i + dx + dz, i + dy + dz, i + dx + dy + dz};
                int empty = 1;
                for (int q = 0; q < 8 && empty; q++) {
                    uint16_t t = tf[corner[q]];
                    if (t != CLS_EMPTY && keep[acode ? acode[corner[q]] : t])
                        empty = 0;
                }
                cell_empty[k] = (uint8_t)empty;
            }
}

/* The ray's parameter interval inside the voxel-centre box [0, n-1]^3 and
 * the clip half-space.  Returns 0 if empty. */
static int ray_interval(const slice_input *in, const double o[3], const double d[3], double *t0,
                        double *t1)
{
    double lo = -INFINITY, hi = INFINITY;
    for (int a = 0; a < 3; a++) {
        double top = in->n[a] - 1;
        if (fabs(d[a]) < 1e-12) {
            if (o[a] < 0 || o[a] > top)
                return 0;
            continue;
        }
        double ta = (0 - o[a]) / d[a], tb = (top - o[a]) / d[a];
        if (ta > tb) {
            double s = ta;
            ta = tb;
            tb = s;
        }
        lo = fmax(lo, ta);
        hi = fmin(hi, tb);
    }
    if (in->clip_on) {
        double no = in->clip_n[0] * o[0] + in->clip_n[1] * o[1] + in->clip_n[2] * o[2];
        double nd = in->clip_n[0] * d[0] + in->clip_n[1] * d[1] + in->clip_n[2] * d[2];
        if (fabs(nd) < 1e-12) {
            if (no < in->clip_d)
                return 0;
        } else if (nd > 0) {
            lo = fmax(lo, (in->clip_d - no) / nd);
        } else {
            hi = fmin(hi, (in->clip_d - no) / nd);
        }
    }
    *t0 = lo;
    *t1 = hi;
    return lo <= hi;
}

/* Premultiplied, shaded colour and opacity of voxel i (zero if transparent). */
static inline void voxel_rgba(const slice_input *in, size_t i, float out[4])
{
    uint16_t t = in->tf[i];
    float a = t == CLS_EMPTY ? 0.0f : in->alpha[in->acode ? in->acode[i] : t];
    if (!(a > 0)) {
        out[0] = out[1] = out[2] = out[3] = 0;
        return;
    }
    const float *c = in->rgb[t];
    float dd = 1, ss = 0;
    if (in->lit) {
        dd = in->lit[in->nrm[i]][0];
        ss = in->lit[in->nrm[i]][1];
    }
    out[0] = a * (c[0] * dd + ss);
    out[1] = a * (c[1] * dd + ss);
    out[2] = a * (c[2] * dd + ss);
    out[3] = a;
}

/* Trilinear reconstruction of the classified voxels at grid point g.
 * Returns 0 (and leaves s untouched) when the cell is empty. */
static int sample(const slice_input *in, const double g[3], float s[4])
{
    int i[3], c[3];
    double f[3];
    cell_dims(in->n, c);
    for (int a = 0; a < 3; a++) {
        double fl = floor(g[a]);
        int k = (int)fl;
        if (k < 0)
            k = 0;
        if (k > c[a] - 1)
            k = c[a] - 1;
        i[a] = k;
        f[a] = in->n[a] > 1 ? g[a] - k : 0;
        if (f[a] < 0)
            f[a] = 0;
        if (f[a] > 1)
            f[a] = 1;
    }
    if (in->cell_empty && in->cell_empty[(size_t)i[0] + (size_t)c[0] * (i[1] + (size_t)c[1] * i[2])])
        return 0;
    const size_t sy = (size_t)in->n[0], sz = (size_t)in->n[0] * in->n[1];
    const size_t dx = in->n[0] > 1, dy = in->n[1] > 1 ? sy : 0, dz = in->n[2] > 1 ? sz : 0;
    size_t base = (size_t)i[0] + sy * i[1] + sz * i[2];
    float acc[4] = {0, 0, 0, 0};
    for (int q = 0; q < 8; q++) {
        double w = (q & 1 ? f[0] : 1 - f[0]) * (q & 2 ? f[1] : 1 - f[1]) * (q & 4 ? f[2] : 1 - f[2]);
        if (w <= 0)
            continue;
        size_t idx = base + (q & 1 ? dx : 0) + (q & 2 ? dy : 0) + (q & 4 ? dz : 0);
        float v[4];
        voxel_rgba(in, idx, v);
        for (int k = 0; k < 4; k++)
            acc[k] += (float)w * v[k];
    }
    for (int k = 0; k < 4; k++)
        s[k] = acc[k];
    return 1;
}

/* Marches one ray; returns the accumulated colour in out.  If probe_at > 0,
 * stops at the first sample where opacity reaches it and reports its grid
 * point (return 1). */
static int march(const slice_input *in, double X, double Y, float out[4], double probe_at,
                 double hit[3])
{
    double o[3], d[3], t0, t1;
    out[0] = out[1] = out[2] = out[3] = 0;
    view_ray(in->vx, X, Y, o, d);
    if (!ray_interval(in, o, d, &t0, &t1))
        return 0;
    const double step = in->step;
    double k0 = ceil(t0 / step - 1e-9), k1 = floor(t1 / step + 1e-9);
    float C[4] = {0, 0, 0, 0};
    for (double k = k0; k <= k1; k++) {
        double t = k * step;
        double g[3] = {o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]};
        float s[4];
        if (!sample(in, g, s) || !(s[3] > 0))
            continue;
        float tr = 1.0f - C[3];
        for (int c = 0; c < 4; c++)
            C[c] += tr * s[c];
        if (probe_at > 0 && C[3] >= probe_at) {
            for (int a = 0; a < 3; a++)
                hit[a] = g[a];
            return 1;
        }
        if (C[3] >= in->stop_alpha)
            break;
    }
    for (int c = 0; c < 4; c++)
        out[c] = C[c];
    return 0;
}

void slice_render_pixels(const slice_input *in, float *img, size_t i0, size_t i1)
{
    const view_xform *vx = in->vx;
    for (size_t i = i0; i < i1; i++) {
        int y = (int)(i / (size_t)vx->width), x = (int)(i % (size_t)vx->width);
        march(in, x + 0.5, y + 0.5, img + i * 4, 0, NULL);
    }
}

void slice_render(const slice_input *in, float *img)
{
    slice_render_pixels(in, img, 0, (size_t)in->vx->width * (size_t)in->vx->height);
}

int slice_probe(const slice_input *in, double X, double Y, double threshold, double g[3])
{
    float c[4];
    return march(in, X, Y, c, threshold, g);
}
