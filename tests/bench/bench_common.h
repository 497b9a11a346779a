/* What the benchmarks share: the data folder, the test volumes (neghip and
 * fuel from ../shared/data, the synthetic 128^3 and 256^3 blobs), the
 * rotating views, medians, PSNR and the VolPack set-up.  A header of static
 * functions rather than a .c file because the Makefile builds every .c file
 * in tests/bench into a program of its own (build/bench/NAME, one
 * translation unit each).
 *
 * tests/bench/bench_vtk.py rebuilds bench_volumes(), make_synthetic() and
 * view_of_frame() in python: a change to any of them
 * here must be made there too, or VTK and splatd are no longer compared on
 * the same volumes and views. */
#ifndef SPLATD_BENCH_COMMON_H
#define SPLATD_BENCH_COMMON_H

#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <volpack.h>

#include "server/parallel/render_frame.h"
#include "server/render/render.h"
#include "shared/timing.h"

#define IMG 512 /* image side, both renderers */

/* ---- statistics ---------------------------------------------------------- */

static inline int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Median of t[0..n-1]; t is left as it is (bench_parallel takes medians of
 * arrays it still reads afterwards). */
static inline double median(const double *t, int n)
{
    double *s = malloc((size_t)n * sizeof *s);
    if (!s)
        return NAN;
    memcpy(s, t, (size_t)n * sizeof *t);
    qsort(s, (size_t)n, sizeof *s, cmp_double);
    double m = n % 2 ? s[n / 2] : 0.5 * (s[n / 2 - 1] + s[n / 2]);
    free(s);
    return m;
}

static inline double min_of(const double *t, int n)
{
    double m = t[0];
    for (int k = 1; k < n; k++)
        m = t[k] < m ? t[k] : m;
    return m;
}

/* PSNR over the r g b of two r g b a images of n pixels (99 if equal). */
static inline double psnr_rgb(const uint8_t *a, const uint8_t *b, int n)
{
    double se = 0;
    for (int i = 0; i < n; i++)
        for (int c = 0; c < 3; c++) {
            double d = (double)a[4 * i + c] - b[4 * i + c];
            se += d * d;
        }
    se /= 3.0 * n;
    return se > 0 ? 10 * log10(255.0 * 255.0 / se) : 99.0;
}

/* ---- volumes --------------------------------------------------------------- */

static inline const char *data_dir(void)
{
    const char *d = getenv("SPLATD_SHARED_DATA");
    return d && *d ? d : "../shared/data";
}

typedef struct bench_volume {
    const char *name;
    volume *v;
    unsigned char *u8; /* the same values as bytes, for VolPack */
} bench_volume;

/* bv->v from the n^3 bytes already in bv->u8. */
static inline void finish_volume(bench_volume *bv, const char *name, int n)
{
    size_t nv = (size_t)n * n * n;
    bv->v = volume_alloc(n, n, n);
    for (size_t i = 0; i < nv; i++) {
        bv->v->value[i] = bv->u8[i];
        bv->v->valid[i] = 1;
    }
    volume_finish_stats(bv->v);
    bv->name = name;
}

/* The first `bytes` bytes of file in the data folder, in a new buffer
 * (NULL, with a message, when it cannot be opened or is shorter). */
static inline unsigned char *read_data_file(const char *file, size_t bytes)
{
    char path[1024];
    snprintf(path, sizeof path, "%s/%s", data_dir(), file);
    FILE *f = fopen(path, "rb");
    if (!f) {
        fprintf(stderr, "bench: cannot open %s (set SPLATD_SHARED_DATA)\n", path);
        return NULL;
    }
    unsigned char *buf = malloc(bytes ? bytes : 1);
    size_t got = buf ? fread(buf, 1, bytes, f) : 0;
    fclose(f);
    if (got != bytes) {
        fprintf(stderr, "bench: short read on %s\n", path);
        free(buf);
        return NULL;
    }
    return buf;
}

static inline int load_raw(bench_volume *bv, const char *name, const char *file, int n)
{
    bv->u8 = read_data_file(file, (size_t)n * n * n);
    if (!bv->u8)
        return -1;
    finish_volume(bv, name, n);
    return 0;
}

/* The k-th smallest of a[0..n-1] (0-based), by quickselect; reorders a. */
static inline float nth_smallest(float *a, size_t n, size_t k)
{
    size_t lo = 0, hi = n - 1;
    while (lo < hi) {
        float pivot = a[(lo + hi) / 2];
        size_t i = lo, j = hi;
        while (i <= j) {
            while (a[i] < pivot)
                i++;
            while (a[j] > pivot)
                j--;
            if (i <= j) {
                float t = a[i];
                a[i] = a[j];
                a[j] = t;
                i++;
                if (j == 0) /* size_t: j-- would wrap */
                    break;
                j--;
            }
        }
        if (k <= j)
            hi = j;
        else if (k >= i)
            lo = i;
        else
            break; /* a[j+1..i-1] all equal the pivot */
    }
    return a[k];
}


/* A smooth field of 40 random blobs (a fixed linear congruential sequence,
 * so every run and bench_vtk.py get the same volume) with a ripple, so that
 * shading has something to show; thresholded at the value of rank
 * (1 - fraction) n^3, so that `fraction` of the voxels are non-zero, scaled
 * to 0..255 (integers, like 8-bit data).  Every bench and bench_vtk.py use
 * this one volume. */
static inline int make_synthetic(bench_volume *bv, const char *name, int n, double fraction)
{
    size_t nv = (size_t)n * n * n;
    float *f = malloc(nv * sizeof *f);
    float *sorted = malloc(nv * sizeof *sorted);
    bv->u8 = malloc(nv);
    if (!f || !sorted || !bv->u8) {
        free(f);
        free(sorted);
        free(bv->u8);
        bv->u8 = NULL;
        return -1;
    }
    enum { NBLOB = 40 };
    double c[NBLOB][3], r[NBLOB];
    unsigned s = 12345;
    for (int b = 0; b < NBLOB; b++) {
        for (int a = 0; a < 3; a++) {
            s = s * 1103515245u + 12345u;
            c[b][a] = (0.15 + 0.7 * ((s >> 8) & 0xFFFF) / 65535.0) * n;
        }
        s = s * 1103515245u + 12345u;
        r[b] = (0.05 + 0.08 * ((s >> 8) & 0xFFFF) / 65535.0) * n;
    }
    size_t i = 0;
    float top = 0;
    for (int z = 0; z < n; z++)
        for (int y = 0; y < n; y++)
            for (int x = 0; x < n; x++, i++) {
                double sum = 0;
                for (int b = 0; b < NBLOB; b++) {
                    double dx = x - c[b][0], dy = y - c[b][1], dz = z - c[b][2];
                    double d2 = (dx * dx + dy * dy + dz * dz) / (r[b] * r[b]);
                    if (d2 < 9)
                        sum += exp(-d2);
                }
                sum *= 1 + 0.15 * sin(x * 0.3) * sin(y * 0.25) * sin(z * 0.2);
                f[i] = (float)sum;
                if (f[i] > top)
                    top = f[i];
            }
    size_t k = (size_t)((1 - fraction) * nv);
    memcpy(sorted, f, nv * sizeof *f);
    float thr = nth_smallest(sorted, nv, k);
    free(sorted);
    for (i = 0; i < nv; i++) {
        double t = f[i] > thr ? (f[i] - thr) / (top - thr) : 0;
        int q = (int)ceil(t * 255);
        bv->u8[i] = (unsigned char)(q > 255 ? 255 : q);
    }
    free(f);
    finish_volume(bv, name, n);
    return 0;
}

#define BENCH_MAX_VOLUMES 4

/* neghip, fuel, synth128 (25% non-empty), synth256 (15%), or only the one
 * named `only`; a volume that cannot be made is left out (with a message).
 * Returns how many are in vols. */
static inline int bench_volumes(bench_volume vols[BENCH_MAX_VOLUMES], const char *only)
{
    int nv = 0;
    memset(vols, 0, BENCH_MAX_VOLUMES * sizeof *vols);
    if ((!only || !strcmp(only, "neghip")) &&
        !load_raw(&vols[nv], "neghip", "neghip_64x64x64_uint8.raw", 64))
        nv++;
    if ((!only || !strcmp(only, "fuel")) &&
        !load_raw(&vols[nv], "fuel", "fuel_64x64x64_uint8.raw", 64))
        nv++;
    if ((!only || !strcmp(only, "synth128")) &&
        !make_synthetic(&vols[nv], "synth128", 128, 0.25))
        nv++;
    if ((!only || !strcmp(only, "synth256")) &&
        !make_synthetic(&vols[nv], "synth256", 256, 0.15))
        nv++;
    return nv;
}

static inline void bench_volumes_free(bench_volume *vols, int nv)
{
    for (int k = 0; k < nv; k++) {
        volume_free(vols[k].v);
        free(vols[k].u8);
    }
}

/* Percentage of voxels above the volume's minimum. */
static inline double nonempty_pct(const volume *v)
{
    size_t n = (size_t)v->nx * v->ny * v->nz, ne = 0;
    for (size_t i = 0; i < n; i++)
        ne += v->value[i] > v->min;
    return 100.0 * ne / n;
}

/* ---- views ----------------------------------------------------------------- */

/* View k of the rotating sequence every renderer draws. */
static inline void view_of_frame(int k, double *az, double *el)
{
    *az = 18.0 * k + 7;
    *el = 25.0 * sin(k * 0.7);
}

/* splatd's defaults (shading on, gray colour band, alpha ramp 0 -> 0.4 per
 * unit) at IMG x IMG. */
static inline void bench_params(render_params *p, const volume *v)
{
    render_params_default(p, v);
    p->view.width = p->view.height = IMG;
}

/* ---- VolPack --------------------------------------------------------------- */

typedef struct vp_voxel {
    short normal;
    unsigned char density;
    unsigned char gradient;
} vp_voxel;

#define VP_CHECK(call)                                                                            \
    do {                                                                                          \
        if ((call) != VP_OK) {                                                                    \
            fprintf(stderr, "bench: VolPack %s: %s\n", #call, vpGetErrorString(vpGetError(vpc))); \
            exit(1);                                                                              \
        }                                                                                         \
    } while (0)

typedef struct bench_vp {
    vpContext *vpc;
    vp_voxel *vox;
    unsigned char *img; /* IMG x IMG x channels */
    int channels;
} bench_vp;

/* VolPack (Lacroute & Levoy 1994, shear-warp) on its classified path, set up
 * to draw what splatd draws: the same opacity per unit, shading, lights,
 * scale and early termination; the volume classified once here.  same_tf:
 * RGB with splatd's gray colour band as two materials blended by density
 * (the fair comparison); else luminance with one white material, VolPack's
 * fastest classified path.  One context at a time: the tables VolPack
 * keeps pointers to are static. */
/* The opaque alpha band of bench_cull, in data values t = (d - min) / (max
 * - min): 0 at the minimum, 0.9 per unit from t = 0.05 on, linear between
 * (dense opaque material, where occlusion culling matters). */
#define BENCH_OPAQUE_T 0.05
#define BENCH_OPAQUE_A 0.9

static inline void bench_opaque_params(render_params *p, const volume *v)
{
    float span = v->max - v->min;
    p->tf.nalpha = 3;
    p->tf.alpha[0] = (tf_alpha_point){v->min, 0};
    p->tf.alpha[1] = (tf_alpha_point){v->min + (float)BENCH_OPAQUE_T * span, (float)BENCH_OPAQUE_A};
    p->tf.alpha[2] = (tf_alpha_point){v->max, (float)BENCH_OPAQUE_A};
}

/* bench_vp_open with the default ramp (opaque 0) or bench_opaque_params'
 * band (opaque 1). */
static inline void bench_vp_open_tf(bench_vp *b, const bench_volume *bv, int same_tf, int opaque);

static inline void bench_vp_open(bench_vp *b, const bench_volume *bv, int same_tf)
{
    bench_vp_open_tf(b, bv, same_tf, 0);
}

static inline void bench_vp_open_tf(bench_vp *b, const bench_volume *bv, int same_tf, int opaque)
{
    const volume *v = bv->v;
    const int nx = v->nx, ny = v->ny, nz = v->nz, channels = same_tf ? 3 : 1;
    size_t nv = (size_t)nx * ny * nz;
    vpContext *vpc = vpCreateContext();
    vp_voxel *vox = malloc(nv * sizeof *vox);
    VP_CHECK(vpSetVolumeSize(vpc, nx, ny, nz));
    VP_CHECK(vpSetVoxelSize(vpc, sizeof(vp_voxel), 3, 2, 1));
    VP_CHECK(vpSetVoxelField(vpc, 0, sizeof(short), (int)offsetof(vp_voxel, normal), VP_NORM_MAX));
    VP_CHECK(vpSetVoxelField(vpc, 1, 1, (int)offsetof(vp_voxel, density), 255));
    VP_CHECK(vpSetVoxelField(vpc, 2, 1, (int)offsetof(vp_voxel, gradient), VP_GRAD_MAX));
    VP_CHECK(vpSetRawVoxels(vpc, vox, (int)(nv * sizeof *vox), sizeof *vox, nx * (int)sizeof *vox,
                            nx * ny * (int)sizeof *vox));
    VP_CHECK(vpVolumeNormals(vpc, bv->u8, (int)nv, 1, 2, 0));
    /* The same opacity per unit as splatd's default ramp: 0 at the minimum,
     * 0.4 at the maximum, linear in between. */
    static float density_ramp[256];
    for (int d = 0; d < 256; d++) {
        double t = v->max > v->min ? (d - v->min) / (v->max - v->min) : 0;
        if (opaque)
            density_ramp[d] = (float)(t <= 0                ? 0
                                      : t >= BENCH_OPAQUE_T ? BENCH_OPAQUE_A
                                                            : BENCH_OPAQUE_A * t / BENCH_OPAQUE_T);
        else
            density_ramp[d] = (float)(t <= 0 ? 0 : t >= 1 ? 0.4 : 0.4 * t);
    }
    VP_CHECK(vpSetClassifierTable(vpc, 0, 1, density_ramp, sizeof density_ramp));
    VP_CHECK(vpSetd(vpc, VP_MIN_VOXEL_OPACITY, 0.001));
    VP_CHECK(vpClassifyVolume(vpc));

    /* The colour band (gray over [min, max]) as two materials blended by a
     * weight table on the density: black and white, both with the same
     * specular term, so colour = t * (ka + kd D) + ks S as in splatd. */
    static float shade_table[(VP_NORM_MAX + 1) * 2 * 3];
    static float weight_table[256][2];
    for (int d = 0; d < 256; d++) {
        double t = v->max > v->min ? (d - v->min) / (v->max - v->min) : 0;
        t = t < 0 ? 0 : t > 1 ? 1 : t;
        weight_table[d][0] = (float)(1 - t);
        weight_table[d][1] = (float)t;
    }
    int nmat = same_tf ? 2 : 1;
    VP_CHECK(vpSetLookupShader(vpc, channels, nmat, 0, shade_table,
                               (int)(sizeof(float) * (VP_NORM_MAX + 1) * (size_t)nmat *
                                     (size_t)channels),
                               same_tf ? 1 : 0, same_tf ? &weight_table[0][0] : NULL,
                               same_tf ? (int)sizeof weight_table : 0));
    int white = same_tf ? VP_MATERIAL1 : VP_MATERIAL0;
    if (same_tf) {
        VP_CHECK(vpSetMaterial(vpc, VP_MATERIAL0, VP_AMBIENT, VP_BOTH_SIDES, 0, 0, 0));
        VP_CHECK(vpSetMaterial(vpc, VP_MATERIAL0, VP_DIFFUSE, VP_BOTH_SIDES, 0, 0, 0));
        VP_CHECK(vpSetMaterial(vpc, VP_MATERIAL0, VP_SPECULAR, VP_BOTH_SIDES, 0.3, 0.3, 0.3));
        VP_CHECK(vpSetMaterial(vpc, VP_MATERIAL0, VP_SHINYNESS, VP_BOTH_SIDES, 20.0, 0.0, 0.0));
    }
    VP_CHECK(vpSetMaterial(vpc, white, VP_AMBIENT, VP_BOTH_SIDES, 0.3, 0.3, 0.3));
    VP_CHECK(vpSetMaterial(vpc, white, VP_DIFFUSE, VP_BOTH_SIDES, 0.6, 0.6, 0.6));
    VP_CHECK(vpSetMaterial(vpc, white, VP_SPECULAR, VP_BOTH_SIDES, 0.3, 0.3, 0.3));
    VP_CHECK(vpSetMaterial(vpc, white, VP_SHINYNESS, VP_BOTH_SIDES, 20.0, 0.0, 0.0));
    VP_CHECK(vpSetLight(vpc, VP_LIGHT0, VP_DIRECTION, -0.5, 0.5, 1.0));
    VP_CHECK(vpSetLight(vpc, VP_LIGHT0, VP_COLOR, 0.8, 0.8, 0.8));
    VP_CHECK(vpSetLight(vpc, VP_LIGHT1, VP_DIRECTION, 0.5, -0.5, 1.0));
    VP_CHECK(vpSetLight(vpc, VP_LIGHT1, VP_COLOR, 0.4, 0.4, 0.4));
    VP_CHECK(vpEnable(vpc, VP_LIGHT0, 1));
    VP_CHECK(vpEnable(vpc, VP_LIGHT1, 1));
    VP_CHECK(vpEnable(vpc, VP_LIGHT_BOTH_SIDES, 1));
    /* Same scale as splatd's ZOOM 1: the bounding sphere of the voxel
     * centres fits the image; VolPack scales the longest side to 1. */
    const int longest = nx > ny ? (nx > nz ? nx : nz) : (ny > nz ? ny : nz);
    double half = 0.5 * sqrt((double)(nx - 1) * (nx - 1) + (double)(ny - 1) * (ny - 1) +
                             (double)(nz - 1) * (nz - 1)) / longest;
    VP_CHECK(vpCurrentMatrix(vpc, VP_PROJECT));
    VP_CHECK(vpIdentityMatrix(vpc));
    VP_CHECK(vpWindow(vpc, VP_PARALLEL, -half, half, -half, half, -half, half));
    VP_CHECK(vpCurrentMatrix(vpc, VP_MODEL));
    unsigned char *img = malloc((size_t)IMG * IMG * (size_t)channels);
    VP_CHECK(vpSetImage(vpc, img, IMG, IMG, IMG * channels, channels == 3 ? VP_RGB : VP_LUMINANCE));
    VP_CHECK(vpSetd(vpc, VP_MAX_RAY_OPACITY, 0.98));
    b->vpc = vpc;
    b->vox = vox;
    b->img = img;
    b->channels = channels;
}

/* Draws view k into b->img; returns the ms of vpShadeTable +
 * vpRenderClassifiedVolume, what both benches count as VolPack's frame
 * (setting the view matrix is left out). */
static inline double bench_vp_frame(bench_vp *b, int k)
{
    vpContext *vpc = b->vpc;
    double az, el;
    view_of_frame(k, &az, &el);
    VP_CHECK(vpIdentityMatrix(vpc));
    VP_CHECK(vpRotate(vpc, VP_X_AXIS, -90 + el));
    VP_CHECK(vpRotate(vpc, VP_Z_AXIS, -az));
    double t0 = now_ms();
    VP_CHECK(vpShadeTable(vpc));
    VP_CHECK(vpRenderClassifiedVolume(vpc));
    return now_ms() - t0;
}

static inline void bench_vp_close(bench_vp *b)
{
    free(b->img);
    free(b->vox);
    vpDestroyContext(b->vpc);
}

#endif
