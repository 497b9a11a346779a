#include "server/data/volume.h"

#include <math.h>
#include <stdatomic.h>
#include <stdlib.h>

/* This file's one state: volume ids are unique within the process (caches
 * of data derived from a volume key on them, volume.h), so their counter
 * is the process's. */
static atomic_uint_fast64_t next_volume_id = 1;

volume *volume_alloc(int nx, int ny, int nz)
{
    if (nx <= 0 || ny <= 0 || nz <= 0)
        return NULL;
    size_t n = (size_t)nx * (size_t)ny * (size_t)nz;
    volume *v = calloc(1, sizeof *v);
    if (!v)
        return NULL;
    v->value = malloc(n * sizeof *v->value);
    v->valid = calloc(n, 1);
    if (!v->value || !v->valid) {
        volume_free(v);
        return NULL;
    }
    for (size_t i = 0; i < n; i++)
        v->value[i] = NAN;
    v->id = atomic_fetch_add(&next_volume_id, 1);
    v->nx = nx;
    v->ny = ny;
    v->nz = nz;
    v->spacing[0] = v->spacing[1] = v->spacing[2] = 1.0;
    v->bytes = n * (sizeof *v->value + 1);
    v->stride = 1;
    v->nmissing = n;
    return v;
}

volume *volume_header(int nx, int ny, int nz)
{
    if (nx <= 0 || ny <= 0 || nz <= 0)
        return NULL;
    volume *v = calloc(1, sizeof *v);
    if (!v)
        return NULL;
    v->id = atomic_fetch_add(&next_volume_id, 1);
    v->nx = nx;
    v->ny = ny;
    v->nz = nz;
    v->spacing[0] = v->spacing[1] = v->spacing[2] = 1.0;
    v->stride = 1;
    v->nmissing = (size_t)nx * (size_t)ny * (size_t)nz;
    return v;
}

void volume_finish_stats(volume *v)
{
    size_t n = (size_t)v->nx * (size_t)v->ny * (size_t)v->nz;
    float lo = INFINITY, hi = -INFINITY;
    size_t nvalid = 0;
    for (size_t i = 0; i < n; i++) {
        float x = v->value[i];
        if (v->valid[i] && isfinite(x)) {
            nvalid++;
            if (x < lo)
                lo = x;
            if (x > hi)
                hi = x;
        } else {
            v->valid[i] = 0;
            v->value[i] = NAN;
        }
    }
    v->nvalid = nvalid;
    v->nmissing = n - nvalid;
    v->min = nvalid ? lo : 0.0f;
    v->max = nvalid ? hi : 0.0f;
}

void volume_free(volume *v)
{
    if (!v)
        return;
    free(v->value);
    free(v->valid);
    free(v->key);
    free(v->origin);
    free(v->sub_slices);
    free(v);
}

/* Swaps voxels i and j of both arrays. */
static void swap_voxel(volume *v, size_t i, size_t j)
{
    float t = v->value[i];
    v->value[i] = v->value[j];
    v->value[j] = t;
    uint8_t m = v->valid[i];
    v->valid[i] = v->valid[j];
    v->valid[j] = m;
}

void volume_flip(volume *v, const bool flip[3])
{
    const size_t nx = (size_t)v->nx, ny = (size_t)v->ny, nz = (size_t)v->nz;
    if (flip[0])
        for (size_t z = 0; z < nz; z++)
            for (size_t y = 0; y < ny; y++) {
                size_t row = (z * ny + y) * nx;
                for (size_t x = 0; x < nx / 2; x++)
                    swap_voxel(v, row + x, row + nx - 1 - x);
            }
    if (flip[1])
        for (size_t z = 0; z < nz; z++)
            for (size_t y = 0; y < ny / 2; y++) {
                size_t a = (z * ny + y) * nx, b = (z * ny + ny - 1 - y) * nx;
                for (size_t x = 0; x < nx; x++)
                    swap_voxel(v, a + x, b + x);
            }
    if (flip[2])
        for (size_t z = 0; z < nz / 2; z++) {
            size_t a = z * ny * nx, b = (nz - 1 - z) * ny * nx;
            for (size_t i = 0; i < nx * ny; i++)
                swap_voxel(v, a + i, b + i);
        }
}
