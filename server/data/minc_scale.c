#include "server/data/minc_scale.h"

#include <stdlib.h>
#include <string.h>

#include <netcdf.h>

/* Default valid range of an integer MINC image: the whole type. */
static bool type_range(nc_type t, double *lo, double *hi)
{
    switch (t) {
    case NC_BYTE: *lo = -128; *hi = 127; return true;
    case NC_UBYTE: *lo = 0; *hi = 255; return true;
    case NC_SHORT: *lo = -32768; *hi = 32767; return true;
    case NC_USHORT: *lo = 0; *hi = 65535; return true;
    case NC_INT: *lo = -2147483648.0; *hi = 2147483647.0; return true;
    case NC_UINT: *lo = 0; *hi = 4294967295.0; return true;
    default: return false; /* floating-point images hold real values already */
    }
}

/* Reads the slab of a range variable for time t: one value per z slice
 * (nz values) when it varies along z, else one.  Returns 1 when read, 0
 * when its dimensions are not drawn from image's time/extra/z dimensions,
 * or a negative netCDF status. */
static int read_range(const dataset *ds, const ds_var *var, int rid, size_t t, double *out,
                      bool *per_z)
{
    int ndims;
    int dimids[NC_MAX_VAR_DIMS];
    size_t start[NC_MAX_VAR_DIMS], count[NC_MAX_VAR_DIMS];
    int status = nc_inq_varndims(ds->ncid, rid, &ndims);
    if (status == NC_NOERR)
        status = nc_inq_vardimid(ds->ncid, rid, dimids);
    if (status != NC_NOERR)
        return status < 0 ? status : -1;
    *per_z = false;
    for (int i = 0; i < ndims; i++) {
        char name[NC_MAX_NAME + 1];
        if (nc_inq_dimname(ds->ncid, dimids[i], name) != NC_NOERR)
            return -1;
        int pos = -1;
        for (int p = 0; p < var->ndims; p++)
            if (strcmp(ds->dims[var->dimids[p]].name, name) == 0)
                pos = p;
        if (pos < 0 || pos == var->axis_pos[0] || pos == var->axis_pos[1])
            return 0;
        if (pos == var->time_pos) {
            start[i] = t;
            count[i] = 1;
        } else if (pos == var->axis_pos[2]) {
            start[i] = 0;
            count[i] = var->nz;
            *per_z = true;
        } else {
            start[i] = 0;
            count[i] = 1;
        }
    }
    status = nc_get_vara_double(ds->ncid, rid, start, count, out);
    return status == NC_NOERR ? 1 : (status < 0 ? status : -1);
}

int minc_rescale(const dataset *ds, const ds_var *var, size_t t, const cf_rules *r, volume *v,
                 bool *applied, sp_err *err)
{
    *applied = false;
    int min_id, max_id;
    if (strcmp(var->name, "image") != 0 || nc_inq_varid(ds->ncid, "image-min", &min_id) != NC_NOERR ||
        nc_inq_varid(ds->ncid, "image-max", &max_id) != NC_NOERR)
        return 0;
    double vmin, vmax;
    if (!type_range(r->type, &vmin, &vmax) || r->packed)
        return 0;
    if (r->has_min)
        vmin = r->valid_min;
    if (r->has_max)
        vmax = r->valid_max;
    if (vmax == vmin)
        return 0;

    double *imin = malloc(var->nz * sizeof *imin);
    double *imax = malloc(var->nz * sizeof *imax);
    if (!imin || !imax) {
        free(imin);
        free(imax);
        return sp_fail(err, SP_INTERNAL, "out of memory");
    }
    bool zmin, zmax;
    int a = read_range(ds, var, min_id, t, imin, &zmin);
    int b = a == 1 ? read_range(ds, var, max_id, t, imax, &zmax) : 0;
    if (a < 0 || b < 0) {
        free(imin);
        free(imax);
        return sp_fail(err, SP_INTERNAL, "cannot read image-min/image-max of %s", ds->relpath);
    }
    if (a == 1 && b == 1) {
        size_t slice = var->nx * var->ny;
        for (size_t z = 0; z < var->nz; z++) {
            double lo = imin[zmin ? z : 0], hi = imax[zmax ? z : 0];
            double s = (hi - lo) / (vmax - vmin);
            float *val = v->value + z * slice;
            const uint8_t *ok = v->valid + z * slice;
            for (size_t i = 0; i < slice; i++)
                if (ok[i])
                    val[i] = (float)((val[i] - vmin) * s + lo);
        }
        *applied = true;
    }
    free(imin);
    free(imax);
    return 0;
}
