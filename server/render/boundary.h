/* Semi-automatic boundary opacity (Kindlmann and Durkin, "Semi-Automatic
 * Generation of Transfer Functions for Direct Volume Rendering", IEEE
 * VolVis 1998), the opacity TRex offered its users; docs/render.md
 * "Boundary opacity".
 *
 * A boundary between two materials, blurred by the acquisition or the
 * model, is modelled as a step smoothed by a Gaussian of width sigma.
 * Along the gradient, at distance x from the boundary's centre,
 *     f'(x)  = g_max exp(-x^2 / 2 sigma^2)
 *     f''(x) = -(x / sigma^2) f'(x)
 * so x = -sigma^2 f''/f'.  Averaged per data value v over the volume, the
 * first derivative g(v) = |grad f| and the second derivative along the
 * gradient h(v) = (grad f . H grad f) / |grad f|^2 give the position
 * function p(v) = -sigma^2 h(v) / g(v): how far from a boundary voxels of
 * value v lie.  An opacity that is a function of p(v) (a tent of the given
 * width about 0) then shows the boundaries, whatever their values are.
 * sigma itself follows from the same model: f''(x) peaks at x = +-sigma
 * with |f''| = g_max / (sigma sqrt(e)), so
 *     sigma = 2 g_max / (sqrt(e) (h_max - h_min)).
 * Distances are in the renderer's unit of length, the smallest voxel
 * spacing (render.h). */
#ifndef SPLATD_BOUNDARY_H
#define SPLATD_BOUNDARY_H

#include <stdatomic.h>
#include <stddef.h>

#include "server/render/params.h"
#include "server/data/volume.h"
#include "shared/error.h"

#define BOUNDARY_BINS 256   /* value bins of g(v), h(v); 4 per alpha point */
#define BOUNDARY_MAX 32     /* boundaries reported */

typedef struct boundary_profile {
    double lo, hi;                  /* value range binned (the volume's) */
    double g[BOUNDARY_BINS];        /* mean |grad f| per value bin; 0 where empty */
    double h[BOUNDARY_BINS];        /* mean second derivative along the gradient */
    size_t count[BOUNDARY_BINS];    /* voxels measured per bin */
} boundary_profile;

typedef struct boundary_result {
    double sigma;                   /* boundary width used (estimated or given) */
    double width;                   /* half-width of the opacity tent in p */
    int nboundaries;
    double boundary[BOUNDARY_MAX];  /* values where p(v) crosses 0 upwards */
    int nalpha;
    tf_alpha_point alpha[TF_MAX_POINTS];
} boundary_result;

/* One z slice's sums of the measurement, per value bin (counts as doubles:
 * they travel with the sums). */
typedef struct boundary_slice {
    double g[BOUNDARY_BINS], h[BOUNDARY_BINS], count[BOUNDARY_BINS];
} boundary_slice;

/* The sums of slices z0 .. z1 - 1 of v (1 <= z0, z1 <= nz - 1: every voxel
 * measured has its neighbours in v) into out[0 .. z1 - z0), binned over
 * [lo, hi] (the whole volume's range); as boundary_measure, which is
 * these over the whole then boundary_profile_sum, so that slices measured
 * apart (an MPI rank's home slab: docs/parallel.md) and summed in z order
 * give the same profile to the last bit. */
void boundary_measure_slices(const volume *v, const double spacing[3], double lo, double hi,
                             int z0, int z1, boundary_slice *out);
/* The profile of n slices' sums, added in their order. */
void boundary_profile_sum(const boundary_slice *slices, int n, double lo, double hi,
                          boundary_profile *out);

/* Measures g(v) and h(v) over the voxels whose 3x3x3 neighbourhood is all
 * valid, with central differences at the given spacing (scaled so that the
 * smallest is 1).  Returns 0, or 1 when *cancel became true (checked every
 * z slice; cancel may be NULL). */
int boundary_measure(const volume *v, const double spacing[3], const atomic_bool *cancel,
                     boundary_profile *out);

/* From a profile: sigma (sigma > 0 given, else estimated), p(v), the
 * boundaries, and an alpha band of at most TF_MAX_POINTS points peaking at
 * `peak` opacity where |p| = 0 and falling to 0 at |p| = width (width > 0
 * given, else sigma).  Only values whose mean gradient is at least 5% of
 * the largest count (elsewhere p is noise over nothing).  SP_CONFLICT when
 * the volume has no gradient to speak of. */
int boundary_opacity(const boundary_profile *prof, double sigma, double width, double peak,
                     boundary_result *out, sp_err *err);

#endif
