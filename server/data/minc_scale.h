/* MINC1 real values.  A MINC1 file (a netCDF classic file; nibabel's
 * minc1_4d.mnc is one) stores the "image" variable as integers with a
 * per-slice real range in the variables image-min and image-max, whose
 * dimensions are those of image without the two fastest (MINC 1 file
 * format reference, "Pixel values and real values"):
 *     real = (voxel - vmin) / (vmax - vmin) * (image-max - image-min) + image-min
 * where vmin..vmax is image's valid_range (default: the range of its type,
 * after signtype).  Applied when the variable is "image" and both range
 * variables exist with dimensions drawn from image's time, extra and z
 * dimensions; otherwise the voxel values are left as they are. */
#ifndef SPLATD_MINC_SCALE_H
#define SPLATD_MINC_SCALE_H

#include <stdbool.h>

#include "server/data/cf_decode.h"
#include "server/data/dataset.h"

/* Rescales v (variable var of ds at time t, already decoded with rules r).
 * The caller holds nc_lock().  Returns 0 also when the file is not MINC;
 * *applied tells whether it rescaled.  Errors: 500 reading the ranges. */
int minc_rescale(const dataset *ds, const ds_var *var, size_t t, const cf_rules *r, volume *v,
                 bool *applied, sp_err *err);

#endif
