#include "server/data/nc_classic_size.h"

#include <string.h>

#include <netcdf.h>

#include "server/data/cf_decode.h"

/* Sizes of external types (classic files store them big-endian, packed). */
static uint64_t ext_size(nc_type t)
{
    if (t == NC_CHAR)
        return 1;
    return cf_type_size(t);
}

static uint64_t pad4(uint64_t n)
{
    return (n + 3) & ~(uint64_t)3;
}

/* name = nelems namestring, padded to 4 bytes. */
static uint64_t name_size(const char *name, uint64_t count_size)
{
    return count_size + pad4(strlen(name));
}

/* att_list = ABSENT | NC_ATTRIBUTE nelems [attr ...];
 * attr = name nc_type nelems [values], values padded to 4 bytes. */
static int att_list_size(int ncid, int varid, uint64_t cs, uint64_t *size)
{
    int natts, status;
    status = varid == NC_GLOBAL ? nc_inq_natts(ncid, &natts) : nc_inq_varnatts(ncid, varid, &natts);
    if (status != NC_NOERR)
        return status;
    uint64_t s = 4 + cs;
    for (int i = 0; i < natts; i++) {
        char name[NC_MAX_NAME + 1];
        nc_type t;
        size_t len;
        if ((status = nc_inq_attname(ncid, varid, i, name)) != NC_NOERR ||
            (status = nc_inq_att(ncid, varid, name, &t, &len)) != NC_NOERR)
            return status;
        s += name_size(name, cs) + 4 + cs + pad4((uint64_t)len * ext_size(t));
    }
    *size = s;
    return NC_NOERR;
}

int nc_classic_min_size(int ncid, int format, uint64_t *min_size, uint64_t *header_size)
{
    /* Counts (nelems, dim lengths, vsize, numrecs) are 4 bytes in CDF-1 and
     * CDF-2 and 8 in CDF-5; variable offsets are 4 bytes only in CDF-1. */
    uint64_t cs = format == NC_FORMAT_CDF5 ? 8 : 4;
    uint64_t os = format == NC_FORMAT_CLASSIC ? 4 : 8;
    int status, ndims, nvars, unlimdim;
    if ((status = nc_inq(ncid, &ndims, &nvars, NULL, &unlimdim)) != NC_NOERR)
        return status;

    uint64_t h = 4 + cs;     /* magic, numrecs */
    h += 4 + cs;             /* dim_list tag and count (ABSENT is the same size) */
    for (int d = 0; d < ndims; d++) {
        char name[NC_MAX_NAME + 1];
        if ((status = nc_inq_dimname(ncid, d, name)) != NC_NOERR)
            return status;
        h += name_size(name, cs) + cs;
    }
    uint64_t s;
    if ((status = att_list_size(ncid, NC_GLOBAL, cs, &s)) != NC_NOERR)
        return status;
    h += s;
    h += 4 + cs;             /* var_list tag and count */

    size_t numrecs = 0;
    if (unlimdim >= 0 && (status = nc_inq_dimlen(ncid, unlimdim, &numrecs)) != NC_NOERR)
        return status;
    uint64_t fixed = 0, per_record = 0;
    for (int v = 0; v < nvars; v++) {
        char name[NC_MAX_NAME + 1];
        int vdims, dimids[NC_MAX_VAR_DIMS];
        nc_type t;
        if ((status = nc_inq_var(ncid, v, name, &t, &vdims, dimids, NULL)) != NC_NOERR)
            return status;
        if ((status = att_list_size(ncid, v, cs, &s)) != NC_NOERR)
            return status;
        h += name_size(name, cs) + cs + (uint64_t)vdims * cs + s + 4 + cs + os;
        uint64_t bytes = ext_size(t);
        int is_record = 0;
        for (int i = 0; i < vdims; i++) {
            if (dimids[i] == unlimdim) {
                is_record = 1;
                continue;
            }
            size_t len;
            if ((status = nc_inq_dimlen(ncid, dimids[i], &len)) != NC_NOERR)
                return status;
            bytes *= len;
        }
        if (is_record)
            per_record += bytes;
        else
            fixed += bytes;
    }
    *header_size = h;
    *min_size = h + fixed + (uint64_t)numrecs * per_record;
    return NC_NOERR;
}
