/* A decoded volume: one variable at one time step, as float32 physical values
 * (scale_factor/add_offset applied) plus a validity mask.  Immutable once
 * built; shared between clients and render jobs through the volume cache
 * (reference counted there). */
#ifndef SPLATD_VOLUME_H
#define SPLATD_VOLUME_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

/* Where a volume was decoded from, so that another process that opens
 * the same file can read the same voxels (or a slab of them) itself: MPI
 * ranks > 0 (docs/parallel.md, "Each rank reads its blocks").  Set by
 * dataset_load; ok false for a volume made otherwise. */
typedef struct volume_origin {
    bool ok;
    bool raw;                  /* a raw brick: its shape and type, as OPEN gave them */
    long raw_n[3];
    char raw_type[16];
    char abspath[4096];        /* as the data root resolved it */
    char relpath[1024];
    char cache_id[4200];       /* the file's identity (path, size, mtime) */
    char var[256];
    uint64_t t;                /* the variable's own time index */
    bool flip[3];              /* the orientation applied (the file's and FLIP's) */
    uint64_t extra[16];        /* INDEX, by dimension position */
    uint32_t stride;           /* a preview's (1: all) */
    size_t elem_bytes;         /* bytes of one element in the file */
} volume_origin;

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
    /* A sub-volume (sub true: an MPI rank's slabs of the whole) holds some
     * of the whole's slices along sub_axis, all of the other two axes: its
     * slice i is the whole's slice sub_slices[i] (increasing; owned).
     * full[] are the whole's dimensions, which place the camera
     * (volume_full_dims); min, max are the whole's.  false (also
     * zero-initialised): the whole volume. */
    bool sub;
    int sub_axis;
    int *sub_slices;
    int full[3];
    volume_origin *origin; /* owned; NULL when unknown */
    /* owned by vcache: */
    int refs;
    char *key;
} volume;

/* A volume's header without its voxels (value and valid NULL, bytes 0):
 * MPI rank 0's volume when the ranks hold the voxels (docs/parallel.md,
 * "Rank 0 holds only its slabs"); min, max, nvalid, nmissing are the
 * caller's to set.  NULL when out of memory or a side is < 1. */
volume *volume_header(int nx, int ny, int nz);
/* The volume holds its voxels (not a header only). */
static inline bool volume_has_voxels(const volume *v)
{
    return v->value != NULL && v->valid != NULL;
}
/* Allocates a volume with nx*ny*nz voxels, all missing (value NAN, valid 0).
 * Returns NULL when out of memory. */
volume *volume_alloc(int nx, int ny, int nz);
/* The whole volume's dimensions: v's own, or a sub-volume's whole's. */
static inline void volume_full_dims(const volume *v, int n[3])
{
    n[0] = v->sub ? v->full[0] : v->nx;
    n[1] = v->sub ? v->full[1] : v->ny;
    n[2] = v->sub ? v->full[2] : v->nz;
}

/* Recomputes min, max, nvalid, nmissing from value/valid (also sets
 * valid=0 and value=NAN for any NaN or infinite value). */
void volume_finish_stats(volume *v);
void volume_free(volume *v);
/* Reverses the voxels along each axis k with flip[k] (in place). */
void volume_flip(volume *v, const bool flip[3]);

#endif
