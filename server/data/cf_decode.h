/* CF / NUG decoding of stored numbers into physical float32 values and a
 * validity mask.
 *
 * The rules come from the variable's attributes (NetCDF User Guide,
 * "Attribute Conventions"; CF-1.8 sections 2.5.1 "Missing data, valid and
 * actual range of data" and 8.1 "Packed data"):
 *   - _Unsigned = "true" (NUG; netCDF-3 has no unsigned types) or MINC's
 *     signtype = "unsigned" make a signed integer variable unsigned;
 *   - _FillValue, or when there is none the library's default fill for the
 *     type (NC_FILL_SHORT, NC_FILL_FLOAT, ...), marks a voxel missing.  The
 *     default is NOT applied to 8-bit types (byte, ubyte), following the NUG
 *     advice that byte data commonly uses every value, nor to netCDF-4
 *     variables declared NOFILL;
 *   - every value of missing_value (a scalar or a vector) marks missing;
 *   - valid_range (2 values), else valid_min and/or valid_max, bound the
 *     valid values.  Bounds of the variable's own (packed) type are compared
 *     with the stored numbers; bounds of another type on a packed variable
 *     are in physical units and compared after unpacking (netCDF-Java's
 *     EnhanceScaleMissing does the same);
 *   - scale_factor and add_offset unpack: physical = stored * scale + offset
 *     (any sign of scale);
 *   - NaN and infinite results are missing.
 * Fill and missing values are compared for equality with the stored number
 * (in the stored type's precision), not as the NUG's "fill defines a valid
 * maximum" heuristic.  64-bit integers are compared as doubles (exact up to
 * 2^53). */
#ifndef SPLATD_CF_DECODE_H
#define SPLATD_CF_DECODE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include <netcdf.h>

#include "shared/error.h"

#define CF_MAX_MISSING 16

typedef struct cf_rules {
    nc_type storage_type;   /* as stored in the file */
    nc_type type;           /* as decoded: NC_BYTE + unsigned -> NC_UBYTE, ... */
    size_t elem_size;       /* bytes per stored element */
    bool packed;            /* scale_factor or add_offset present */
    double scale, offset;   /* 1 and 0 when not packed */
    bool has_fill;
    double fill;            /* stored-domain fill value (explicit or default) */
    int nmissing;
    double missing[CF_MAX_MISSING];   /* stored-domain missing values */
    bool has_min, has_max;
    double valid_min, valid_max;
    bool range_unpacked;    /* valid_* are physical, compared after unpacking */
} cf_rules;

/* True for the atomic numeric types (not char, string or user types). */
bool cf_type_is_numeric(nc_type t);
/* Bytes of one element of an atomic numeric type, 0 otherwise. */
size_t cf_type_size(nc_type t);

/* Reads the decoding rules of variable varid.  The caller holds nc_lock().
 * Errors: 400 when the variable is not of a numeric type. */
int cf_rules_read(int ncid, int varid, cf_rules *r, sp_err *err);

/* Rules for numbers with no attributes (raw bricks): type is the element
 * type, nothing missing but NaN/Inf. */
void cf_rules_plain(cf_rules *r, nc_type type);

/* Decodes n stored elements (host byte order, r->storage_type) into value
 * and valid.  raw may be the same memory as value when r->elem_size <= 4
 * (decoding runs from the end through a small staging block, so an element
 * is always read before its bytes are overwritten); otherwise the buffers
 * must not overlap. */
void cf_decode(const cf_rules *r, const void *raw, size_t n, float *value, uint8_t *valid);

#endif
