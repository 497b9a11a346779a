/* Semi-automatic boundary opacity: the measurement (g(v), h(v)) and the
 * opacity derived from it.  The model and its equations are in boundary.h
 * (Kindlmann and Durkin 1998). */
#include "server/render/boundary.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Fraction of the largest mean gradient below which a value bin has no
 * boundary to position: p = -sigma^2 h/g divides by g. */
#define GRADIENT_FLOOR 0.05

void boundary_measure_slices(const volume *v, const double spacing[3], double lo, double hi,
                             int z0, int z1, boundary_slice *out)
{
    const int nx = v->nx, ny = v->ny;
    double smin = fmin(spacing[0], fmin(spacing[1], spacing[2]));
    const double s[3] = {spacing[0] / smin, spacing[1] / smin, spacing[2] / smin};
    const double width = (hi - lo) / BOUNDARY_BINS;
    const ptrdiff_t dx = 1, dy = nx, dz = (ptrdiff_t)nx * ny;
    const ptrdiff_t step[3] = {dx, dy, dz};
    for (int z = z0; z < z1; z++) {
        boundary_slice *sl = &out[z - z0];
        memset(sl, 0, sizeof *sl);
        for (int y = 1; y < ny - 1; y++) {
            for (int x = 1; x < nx - 1; x++) {
                ptrdiff_t i = x + dy * y + dz * z;
                bool ok = true;
                for (int k = -1; k <= 1 && ok; k++)
                    for (int j = -1; j <= 1 && ok; j++) {
                        const uint8_t *row = v->valid + i + dz * k + dy * j;
                        ok = row[-1] && row[0] && row[1];
                    }
                if (!ok)
                    continue;
                const float *f = v->value + i;
                double grad[3], hess[3][3];
                for (int a = 0; a < 3; a++) {
                    double fp = f[step[a]], fm = f[-step[a]];
                    grad[a] = (fp - fm) / (2.0 * s[a]);
                    hess[a][a] = (fp - 2.0 * f[0] + fm) / (s[a] * s[a]);
                }
                for (int a = 0; a < 3; a++)
                    for (int b = a + 1; b < 3; b++) {
                        ptrdiff_t pa = step[a], pb = step[b];
                        double d = (f[pa + pb] - f[pa - pb] - f[-pa + pb] + f[-pa - pb]) /
                                   (4.0 * s[a] * s[b]);
                        hess[a][b] = hess[b][a] = d;
                    }
                double g2 = grad[0] * grad[0] + grad[1] * grad[1] + grad[2] * grad[2];
                double h = 0;
                if (g2 > 0) {
                    for (int a = 0; a < 3; a++)
                        for (int b = 0; b < 3; b++)
                            h += grad[a] * hess[a][b] * grad[b];
                    h /= g2;
                }
                long bin = width > 0 ? (long)((f[0] - lo) / width) : 0;
                if (bin >= BOUNDARY_BINS)
                    bin = BOUNDARY_BINS - 1;
                if (bin < 0)
                    bin = 0;
                sl->g[bin] += sqrt(g2);
                sl->h[bin] += h;
                sl->count[bin] += 1;
            }
        }
    }
}

void boundary_profile_sum(const boundary_slice *slices, int n, double lo, double hi,
                          boundary_profile *out)
{
    memset(out, 0, sizeof *out);
    out->lo = lo;
    out->hi = hi;
    double sum_g[BOUNDARY_BINS] = {0}, sum_h[BOUNDARY_BINS] = {0}, count[BOUNDARY_BINS] = {0};
    for (int k = 0; k < n; k++)
        for (int b = 0; b < BOUNDARY_BINS; b++) {
            sum_g[b] += slices[k].g[b];
            sum_h[b] += slices[k].h[b];
            count[b] += slices[k].count[b];
        }
    for (int b = 0; b < BOUNDARY_BINS; b++) {
        out->count[b] = (size_t)count[b];
        if (out->count[b]) {
            out->g[b] = sum_g[b] / count[b];
            out->h[b] = sum_h[b] / count[b];
        }
    }
}

int boundary_measure(const volume *v, const double spacing[3], const atomic_bool *cancel,
                     boundary_profile *out)
{
    /* slice by slice, then the slices in z order: the same sums whoever
     * measures which slices (an MPI rank its own: docs/parallel.md) */
    const int n = v->nz > 2 ? v->nz - 2 : 0;
    boundary_slice *sl = calloc(n > 0 ? (size_t)n : 1, sizeof *sl);
    if (!sl) {
        memset(out, 0, sizeof *out);
        out->lo = v->min;
        out->hi = v->max;
        return 0; /* no memory: no profile (boundary_opacity says no gradient) */
    }
    for (int z = 1; z < v->nz - 1; z++) {
        if (cancel && atomic_load(cancel)) {
            free(sl);
            return 1;
        }
        boundary_measure_slices(v, spacing, v->min, v->max, z, z + 1, &sl[z - 1]);
    }
    boundary_profile_sum(sl, n, v->min, v->max, out);
    free(sl);
    return 0;
}

int boundary_opacity(const boundary_profile *prof, double sigma, double width, double peak,
                     boundary_result *out, sp_err *err)
{
    memset(out, 0, sizeof *out);
    double g_max = 0, h_max = -INFINITY, h_min = INFINITY;
    for (int b = 0; b < BOUNDARY_BINS; b++)
        if (prof->count[b] && prof->g[b] > g_max)
            g_max = prof->g[b];
    if (!(g_max > 0) || !(prof->hi > prof->lo))
        return sp_fail(err, SP_CONFLICT,
                       "OPACITY AUTO: no boundaries: the variable has no gradient at this step");
    const double floor_g = GRADIENT_FLOOR * g_max;
    bool usable[BOUNDARY_BINS];
    for (int b = 0; b < BOUNDARY_BINS; b++) {
        usable[b] = prof->count[b] > 0 && prof->g[b] >= floor_g;
        if (usable[b]) {
            h_max = fmax(h_max, prof->h[b]);
            h_min = fmin(h_min, prof->h[b]);
        }
    }
    if (!(sigma > 0)) {
        /* f'' peaks at +-sigma with |f''| = g_max / (sigma sqrt(e)). */
        if (!(h_max > h_min))
            return sp_fail(err, SP_CONFLICT,
                           "OPACITY AUTO: cannot estimate the boundary width (no second "
                           "derivative); give it: OPACITY AUTO <sigma>");
        sigma = 2.0 * g_max / (sqrt(exp(1.0)) * (h_max - h_min));
    }
    if (!(width > 0))
        width = sigma;
    out->sigma = sigma;
    out->width = width;
    const double bw = (prof->hi - prof->lo) / BOUNDARY_BINS;
    /* p(v) where the gradient is large enough.  A smooth volume leaves
     * value bins empty between the ones its voxels fall in (a few hundred
     * radii in a sphere): across empty bins, and only those, p is
     * interpolated from its neighbours; a non-empty bin of low gradient (a
     * material's plateau) breaks the curve. */
    double p[BOUNDARY_BINS], alpha[BOUNDARY_BINS];
    for (int b = 0; b < BOUNDARY_BINS; b++)
        p[b] = usable[b] ? -sigma * sigma * prof->h[b] / prof->g[b] : NAN;
    for (int b = 0, prev = -1; b < BOUNDARY_BINS; b++) {
        if (prof->count[b] && !usable[b]) {
            prev = -1;
        } else if (usable[b]) {
            for (int k = prev + 1; prev >= 0 && k < b; k++)
                p[k] = p[prev] + (p[b] - p[prev]) * (double)(k - prev) / (double)(b - prev);
            prev = b;
        }
    }
    for (int b = 0; b < BOUNDARY_BINS; b++) {
        double t = isfinite(p[b]) ? 1.0 - fabs(p[b]) / width : 0.0;
        alpha[b] = t > 0 ? peak * t : 0.0;
    }
    /* Boundaries: inside one, p runs from -sigma to +sigma as the value
     * rises across it.  Noise makes p wiggle about 0, so a boundary is
     * counted with hysteresis: p first at or below -sigma/2, then at or
     * above +sigma/2, with no break in the curve; it lies at the last
     * upward zero crossing in between (interpolated linearly). */
    enum { NONE, NEG, POS } state = NONE;
    double candidate = NAN;
    for (int b = 0; b < BOUNDARY_BINS && out->nboundaries < BOUNDARY_MAX; b++) {
        if (!isfinite(p[b])) {
            state = NONE;
            continue;
        }
        if (p[b] <= -0.5 * sigma) {
            state = NEG;
            candidate = NAN;
        }
        if (state == NEG && b > 0 && isfinite(p[b - 1]) && p[b - 1] < 0 && p[b] >= 0)
            candidate = prof->lo + bw * (b - 0.5 + -p[b - 1] / (p[b] - p[b - 1]));
        if (state == NEG && p[b] >= 0.5 * sigma && isfinite(candidate)) {
            out->boundary[out->nboundaries++] = candidate;
            state = POS;
        }
    }
    /* The band: the largest alpha of each group of BOUNDARY_BINS /
     * TF_MAX_POINTS bins at the group's centre, so no peak is lost. */
    const int group = BOUNDARY_BINS / TF_MAX_POINTS;
    for (int k = 0; k < TF_MAX_POINTS; k++) {
        double a = 0;
        for (int b = k * group; b < (k + 1) * group; b++)
            a = fmax(a, alpha[b]);
        out->alpha[k].v = (float)(prof->lo + bw * group * (k + 0.5));
        out->alpha[k].a = (float)a;
    }
    out->nalpha = TF_MAX_POINTS;
    return 0;
}
