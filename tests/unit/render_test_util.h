/* Helpers shared by the renderer's unit tests (header-only, static). */
#ifndef SPLATD_RENDER_TEST_UTIL_H
#define SPLATD_RENDER_TEST_UTIL_H

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "server/parallel/render_frame.h"
#include "server/render/render.h"

/* Parameters for tests: image size, white colour band and a two-point
 * alpha band over [lo, hi], shading off. */
static inline void test_params(render_params *p, const volume *v, int w, int h)
{
    render_params_default(p, v);
    p->view.width = w;
    p->view.height = h;
    p->tf.ncolor = 1;
    p->tf.color[0] = (tf_color_point){v->min, 1, 1, 1};
    p->shade.on = false;
}

static inline uint8_t *test_image(int w, int h)
{
    uint8_t *img = malloc((size_t)w * h * 4);
    if (!img)
        abort();
    return img;
}

/* PSNR of the RGB channels of two RGBA images. */
static inline double test_psnr(const uint8_t *a, const uint8_t *b, int npix)
{
    double se = 0;
    for (int i = 0; i < npix; i++)
        for (int c = 0; c < 3; c++) {
            double d = (double)a[4 * i + c] - (double)b[4 * i + c];
            se += d * d;
        }
    se /= 3.0 * npix;
    return se > 0 ? 10.0 * log10(255.0 * 255.0 / se) : 99.0;
}

/* The largest difference of two byte images in any channel. */
static inline int test_worst_pixel(const uint8_t *a, const uint8_t *b, size_t n)
{
    int w = 0;
    for (size_t i = 0; i < n; i++) {
        int d = abs((int)a[i] - (int)b[i]);
        w = d > w ? d : w;
    }
    return w;
}

/* n^3 voxels: a ball of radius 0.45 n filled with a ripple of values in
 * [0.2, 1], 0 outside: 38% of the voxels non-transparent (dense data for
 * the culling tests). */
static inline volume *test_dense_ball(int n)
{
    volume *v = volume_alloc(n, n, n);
    size_t i = 0;
    const double c = 0.5 * (n - 1), r = 0.45 * n;
    for (int z = 0; z < n; z++)
        for (int y = 0; y < n; y++)
            for (int x = 0; x < n; x++, i++) {
                double d = sqrt((x - c) * (x - c) + (y - c) * (y - c) + (z - c) * (z - c));
                double s = 0.6 + 0.4 * sin(x * 0.21) * sin(y * 0.17) * sin(z * 0.23);
                v->value[i] = d < r ? (float)s : 0.0f;
                v->valid[i] = 1;
            }
    volume_finish_stats(v);
    return v;
}

/* The data folder of ../shared/data (env SPLATD_SHARED_DATA overrides). */
static inline const char *test_data_dir(void)
{
    const char *d = getenv("SPLATD_SHARED_DATA");
    return d && *d ? d : "../shared/data";
}

/* A raw brick from the data folder: 1 byte (uint8) or 2 bytes (uint16,
 * little-endian) a voxel, x fastest, every voxel valid.  NULL (and a
 * message) when the file is missing or short. */
static inline volume *test_load_brick(const char *file, int nx, int ny, int nz, int bytes)
{
    char path[1024];
    snprintf(path, sizeof path, "%s/%s", test_data_dir(), file);
    FILE *f = fopen(path, "rb");
    if (!f) {
        fprintf(stderr, "cannot open %s (set SPLATD_SHARED_DATA)\n", path);
        return NULL;
    }
    size_t n = (size_t)nx * ny * nz;
    uint8_t *buf = malloc(n * (size_t)bytes);
    size_t got = buf ? fread(buf, (size_t)bytes, n, f) : 0;
    fclose(f);
    if (got != n) {
        free(buf);
        return NULL;
    }
    volume *v = volume_alloc(nx, ny, nz);
    for (size_t i = 0; i < n; i++) {
        v->value[i] = bytes == 1 ? buf[i] : (float)(buf[2 * i] | buf[2 * i + 1] << 8);
        v->valid[i] = 1;
    }
    free(buf);
    volume_finish_stats(v);
    return v;
}

#endif
