/* A decoded volume: one variable at one time step, as float32 physical values
 * (scale_factor/add_offset applied) plus a validity mask.  Immutable once
 * built; shared between clients and render jobs through the volume cache
 * (reference counted there). */
#ifndef SPLATD_VOLUME_H
#define SPLATD_VOLUME_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef struct volume {
    uint64_t id;        /* unique per decoded volume (cache keys of derived data) */
    int nx, ny, nz;     /* x fastest: index = x + nx*(y + ny*z) */
    float *value;       /* nx*ny*nz physical values; missing voxels hold NAN */
    uint8_t *valid;     /* 1 = valid value, 0 = missing (fill, missing_value,
                           outside valid range, NaN) */
    float min, max;     /* over valid voxels only; 0 0 when none is valid */
    size_t nvalid, nmissing;
    double spacing[3];  /* physical voxel spacing from coordinates, else 1 1 1 */
    size_t bytes;       /* memory held by value + valid */
    unsigned stride;    /* 1, or a preview: every stride-th sample of the variable */
    char var[128];      /* variable name, for logs */
    size_t t;           /* time index */
    /* owned by vcache: */
    int refs;
    char *key;
} volume;

/* Allocates a volume with nx*ny*nz voxels, all missing (value NAN, valid 0).
 * Returns NULL when out of memory. */
volume *volume_alloc(int nx, int ny, int nz);
/* Recomputes min, max, nvalid, nmissing from value/valid (also sets
 * valid=0 and value=NAN for any NaN or infinite value). */
void volume_finish_stats(volume *v);
void volume_free(volume *v);
/* Reverses the voxels along each axis k with flip[k] (in place). */
void volume_flip(volume *v, const bool flip[3]);

#endif
