#include "server/data/cf_decode.h"

#include <ctype.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

bool cf_type_is_numeric(nc_type t)
{
    return cf_type_size(t) != 0;
}

size_t cf_type_size(nc_type t)
{
    switch (t) {
    case NC_BYTE:
    case NC_UBYTE:
        return 1;
    case NC_SHORT:
    case NC_USHORT:
        return 2;
    case NC_INT:
    case NC_UINT:
    case NC_FLOAT:
        return 4;
    case NC_INT64:
    case NC_UINT64:
    case NC_DOUBLE:
        return 8;
    default:
        return 0;
    }
}

/* The unsigned type of the same width, for _Unsigned = "true". */
static nc_type unsigned_of(nc_type t)
{
    switch (t) {
    case NC_BYTE:
        return NC_UBYTE;
    case NC_SHORT:
        return NC_USHORT;
    case NC_INT:
        return NC_UINT;
    case NC_INT64:
        return NC_UINT64;
    default:
        return t;
    }
}

/* Element i of a buffer of type t, as a double. */
static double element_as_double(nc_type t, const void *buf, size_t i)
{
    switch (t) {
    case NC_BYTE:
        return ((const signed char *)buf)[i];
    case NC_UBYTE:
        return ((const unsigned char *)buf)[i];
    case NC_SHORT:
        return ((const short *)buf)[i];
    case NC_USHORT:
        return ((const unsigned short *)buf)[i];
    case NC_INT:
        return ((const int *)buf)[i];
    case NC_UINT:
        return ((const unsigned int *)buf)[i];
    case NC_INT64:
        return (double)((const long long *)buf)[i];
    case NC_UINT64:
        return (double)((const unsigned long long *)buf)[i];
    case NC_FLOAT:
        return ((const float *)buf)[i];
    case NC_DOUBLE:
        return ((const double *)buf)[i];
    default:
        return NAN;
    }
}

/* The library's default fill value for storage type t, read as type
 * decoded (the same bits: an _Unsigned short variable's default fill is
 * (unsigned short)NC_FILL_SHORT). */
static double default_fill(nc_type storage, nc_type decoded)
{
    union {
        signed char b;
        short s;
        int i;
        long long l;
        float f;
        double d;
        unsigned char raw[8];
    } u;
    memset(&u, 0, sizeof u);
    switch (storage) {
    case NC_BYTE: u.b = NC_FILL_BYTE; break;
    case NC_UBYTE: { unsigned char x = NC_FILL_UBYTE; memcpy(u.raw, &x, 1); break; }
    case NC_SHORT: u.s = NC_FILL_SHORT; break;
    case NC_USHORT: { unsigned short x = NC_FILL_USHORT; memcpy(u.raw, &x, 2); break; }
    case NC_INT: u.i = NC_FILL_INT; break;
    case NC_UINT: { unsigned int x = NC_FILL_UINT; memcpy(u.raw, &x, 4); break; }
    case NC_INT64: u.l = NC_FILL_INT64; break;
    case NC_UINT64: { unsigned long long x = NC_FILL_UINT64; memcpy(u.raw, &x, 8); break; }
    case NC_FLOAT: u.f = NC_FILL_FLOAT; break;
    case NC_DOUBLE: u.d = NC_FILL_DOUBLE; break;
    default: return NAN;
    }
    return element_as_double(decoded, u.raw, 0);
}

/* Rounds a stored-domain value to the precision of the decoded type, so
 * that equality with a stored float holds for a double attribute too. */
static double to_type_precision(nc_type t, double x)
{
    if (t == NC_FLOAT)
        return (double)(float)x;
    return x;
}

/* Reads up to max numeric values of attribute name into out (as doubles).
 * A signed integer attribute of the variable's own storage type is read as
 * unsigned when the variable is unsigned (the NUG: "_FillValue, valid_min,
 * ... are interpreted as unsigned" too).  *att_type receives the attribute's
 * type.  Returns the count, 0 when absent or not numeric. */
static size_t numeric_att(int ncid, int varid, const char *name, const cf_rules *r,
                          double *out, size_t max, nc_type *att_type)
{
    nc_type at;
    size_t len;
    if (nc_inq_att(ncid, varid, name, &at, &len) != NC_NOERR)
        return 0;
    size_t es = cf_type_size(at);
    if (es == 0 || len == 0)
        return 0;
    void *buf = malloc(len * es);
    if (!buf)
        return 0;
    size_t n = 0;
    if (nc_get_att(ncid, varid, name, buf) == NC_NOERR) {
        nc_type as = at;
        if (at == r->storage_type && r->type != r->storage_type)
            as = r->type;
        n = len < max ? len : max;
        for (size_t i = 0; i < n; i++)
            out[i] = element_as_double(as, buf, i);
    }
    free(buf);
    if (att_type)
        *att_type = at;
    return n;
}

/* A text attribute, trimmed of trailing NULs, underscores and blanks (MINC
 * pads its enumerations: "signed__", "true_"). */
static bool text_att(int ncid, int varid, const char *name, char *out, size_t cap)
{
    nc_type at;
    size_t len;
    out[0] = '\0';
    if (nc_inq_att(ncid, varid, name, &at, &len) != NC_NOERR || at != NC_CHAR || len == 0 ||
        len >= cap)
        return false;
    if (nc_get_att_text(ncid, varid, name, out) != NC_NOERR)
        return false;
    out[len] = '\0';
    while (len > 0 && (out[len - 1] == '\0' || out[len - 1] == '_' || isspace((unsigned char)out[len - 1])))
        out[--len] = '\0';
    return true;
}

void cf_rules_plain(cf_rules *r, nc_type type)
{
    memset(r, 0, sizeof *r);
    r->storage_type = r->type = type;
    r->elem_size = cf_type_size(type);
    r->scale = 1.0;
    r->offset = 0.0;
}

int cf_rules_read(int ncid, int varid, cf_rules *r, sp_err *err)
{
    nc_type storage;
    int status = nc_inq_vartype(ncid, varid, &storage);
    if (status != NC_NOERR)
        return sp_fail(err, SP_INTERNAL, "cannot read variable type: %s", nc_strerror(status));
    if (!cf_type_is_numeric(storage))
        return sp_fail(err, SP_BAD_REQUEST, "variable is not numeric");
    cf_rules_plain(r, storage);

    /* Signedness first: every other attribute is read through it. */
    char text[64];
    if (text_att(ncid, varid, "_Unsigned", text, sizeof text) && strcasecmp(text, "true") == 0)
        r->type = unsigned_of(storage);
    if (text_att(ncid, varid, "signtype", text, sizeof text) && strcasecmp(text, "unsigned") == 0)
        r->type = unsigned_of(storage);

    double v[CF_MAX_MISSING];
    if (numeric_att(ncid, varid, "scale_factor", r, v, 1, NULL) == 1) {
        r->packed = true;
        r->scale = v[0];
    }
    if (numeric_att(ncid, varid, "add_offset", r, v, 1, NULL) == 1) {
        r->packed = true;
        r->offset = v[0];
    }

    if (numeric_att(ncid, varid, "_FillValue", r, v, 1, NULL) == 1) {
        r->has_fill = true;
        r->fill = to_type_precision(r->type, v[0]);
    } else if (r->elem_size > 1) {
        /* No _FillValue: the library's default fill is what unwritten
         * cells hold, unless a netCDF-4 variable was declared NOFILL. */
        int no_fill = 0;
        unsigned char fillbuf[8];
        if (nc_inq_var_fill(ncid, varid, &no_fill, fillbuf) != NC_NOERR)
            no_fill = 0;
        if (!no_fill) {
            r->has_fill = true;
            r->fill = default_fill(storage, r->type);
        }
    }

    size_t nm = numeric_att(ncid, varid, "missing_value", r, r->missing, CF_MAX_MISSING, NULL);
    r->nmissing = (int)nm;
    for (int i = 0; i < r->nmissing; i++)
        r->missing[i] = to_type_precision(r->type, r->missing[i]);

    nc_type at = NC_NAT;
    bool range_of_other_type = false;
    if (numeric_att(ncid, varid, "valid_range", r, v, 2, &at) == 2) {
        r->has_min = r->has_max = true;
        r->valid_min = v[0];
        r->valid_max = v[1];
        range_of_other_type = at != storage;
    } else {
        if (numeric_att(ncid, varid, "valid_min", r, v, 1, &at) == 1) {
            r->has_min = true;
            r->valid_min = v[0];
            range_of_other_type |= at != storage;
        }
        if (numeric_att(ncid, varid, "valid_max", r, v, 1, &at) == 1) {
            r->has_max = true;
            r->valid_max = v[0];
            range_of_other_type |= at != storage;
        }
    }
    r->range_unpacked = r->packed && range_of_other_type;
    return 0;
}

/* One element: the missing tests in the stored domain, unpacking, then
 * the range test in the physical domain when the bounds are physical. */
static inline void decode_one(const cf_rules *r, double x, float *value, uint8_t *valid)
{
    bool ok = x == x; /* NaN stored */
    if (r->has_fill && x == r->fill)
        ok = false;
    for (int m = 0; m < r->nmissing; m++)
        if (x == r->missing[m])
            ok = false;
    if (!r->range_unpacked) {
        if (r->has_min && x < r->valid_min)
            ok = false;
        if (r->has_max && x > r->valid_max)
            ok = false;
    }
    double phys = r->packed ? x * r->scale + r->offset : x;
    if (r->range_unpacked) {
        if (r->has_min && phys < r->valid_min)
            ok = false;
        if (r->has_max && phys > r->valid_max)
            ok = false;
    }
    float f = (float)phys;
    if (ok && isfinite(f)) {
        *value = f;
        *valid = 1;
    } else {
        *value = NAN;
        *valid = 0;
    }
}

#define STAGE_ELEMS 1024

#define DEFINE_DECODER(NAME, CTYPE)                                                        \
    static void NAME(const cf_rules *r, const unsigned char *raw, size_t n, float *value, \
                     uint8_t *valid)                                                       \
    {                                                                                      \
        CTYPE stage[STAGE_ELEMS];                                                          \
        size_t end = n;                                                                    \
        while (end > 0) {                                                                  \
            size_t len = end < STAGE_ELEMS ? end : STAGE_ELEMS;                            \
            size_t start = end - len;                                                      \
            memcpy(stage, raw + start * sizeof(CTYPE), len * sizeof(CTYPE));               \
            for (size_t i = 0; i < len; i++)                                               \
                decode_one(r, (double)stage[i], value + start + i, valid + start + i);     \
            end = start;                                                                   \
        }                                                                                  \
    }

DEFINE_DECODER(decode_byte, signed char)
DEFINE_DECODER(decode_ubyte, unsigned char)
DEFINE_DECODER(decode_short, short)
DEFINE_DECODER(decode_ushort, unsigned short)
DEFINE_DECODER(decode_int, int)
DEFINE_DECODER(decode_uint, unsigned int)
DEFINE_DECODER(decode_int64, long long)
DEFINE_DECODER(decode_uint64, unsigned long long)
DEFINE_DECODER(decode_float, float)
DEFINE_DECODER(decode_double, double)

void cf_decode(const cf_rules *r, const void *raw, size_t n, float *value, uint8_t *valid)
{
    const unsigned char *p = raw;
    switch (r->type) {
    case NC_BYTE: decode_byte(r, p, n, value, valid); break;
    case NC_UBYTE: decode_ubyte(r, p, n, value, valid); break;
    case NC_SHORT: decode_short(r, p, n, value, valid); break;
    case NC_USHORT: decode_ushort(r, p, n, value, valid); break;
    case NC_INT: decode_int(r, p, n, value, valid); break;
    case NC_UINT: decode_uint(r, p, n, value, valid); break;
    case NC_INT64: decode_int64(r, p, n, value, valid); break;
    case NC_UINT64: decode_uint64(r, p, n, value, valid); break;
    case NC_FLOAT: decode_float(r, p, n, value, valid); break;
    case NC_DOUBLE: decode_double(r, p, n, value, valid); break;
    default:
        for (size_t i = 0; i < n; i++) {
            value[i] = NAN;
            valid[i] = 0;
        }
    }
}
