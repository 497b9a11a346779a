/* CF / NUG decoding: packing, fill, missing_value, valid range, NaN,
 * unsigned conventions.  Each case writes a small netCDF file with
 * libnetcdf, reads the rules back with cf_rules_read and decodes the stored
 * numbers; the expected physical values are computed here from the
 * conventions' formulas. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>
#include <netcdf.h>

#include "server/data/cf_decode.h"
#include "tests/unit/ds_test_util.h"

static char scratch[1024];

#define NC_OK(call) assert_int_equal((call), NC_NOERR)
#define MISSING (-1e300) /* marker in expected arrays */

static int setup(void **state)
{
    (void)state;
    return scratch_make(scratch, sizeof scratch);
}

static int teardown(void **state)
{
    (void)state;
    scratch_remove(scratch);
    return 0;
}

typedef void (*attr_writer)(int ncid, int varid);

/* Writes a file with one 1-D variable "v" of type t holding n values, with
 * the attributes attrs() defines; returns its path in path. */
static void write_var(const char *name, int cmode, nc_type t, size_t n, const void *data, attr_writer attrs,
                      char *path)
{
    snprintf(path, 4096, "%s/%s", scratch, name);
    int ncid, dim, var;
    NC_OK(nc_create(path, cmode | NC_CLOBBER, &ncid));
    NC_OK(nc_def_dim(ncid, "n", n, &dim));
    NC_OK(nc_def_var(ncid, "v", t, 1, &dim, &var));
    if (attrs)
        attrs(ncid, var);
    NC_OK(nc_enddef(ncid));
    NC_OK(nc_put_var(ncid, var, data));
    NC_OK(nc_close(ncid));
}

/* Reads the rules of "v" and decodes all n values. */
static void decode_file(const char *path, size_t n, cf_rules *r, float *value, uint8_t *valid)
{
    int ncid, var;
    sp_err err;
    NC_OK(nc_open(path, NC_NOWRITE, &ncid));
    NC_OK(nc_inq_varid(ncid, "v", &var));
    assert_int_equal(cf_rules_read(ncid, var, r, &err), 0);
    unsigned char raw[8 * 64];
    assert_true(n * r->elem_size <= sizeof raw);
    NC_OK(nc_get_var(ncid, var, raw));
    cf_decode(r, raw, n, value, valid);
    NC_OK(nc_close(ncid));
}

/* Checks decoded values against expected (MISSING = must be missing). */
static void expect(const float *value, const uint8_t *valid, const double *expected, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        if (expected[i] == MISSING) {
            if (valid[i])
                fail_msg("element %zu: expected missing, got %.9g", i, (double)value[i]);
            assert_true(isnan(value[i]));
        } else {
            if (!valid[i])
                fail_msg("element %zu: expected %.9g, got missing", i, expected[i]);
            double tol = 1e-6 * fabs(expected[i]) + 1e-9;
            if (fabs(value[i] - expected[i]) > tol)
                fail_msg("element %zu: expected %.9g, got %.9g", i, expected[i], (double)value[i]);
        }
    }
}

/* ---- packed short, positive scale: physical = raw * 0.01 + 273.15 ---- */
static void attrs_pos_scale(int ncid, int var)
{
    float scale = 0.01f, offset = 273.15f;
    short fill = -32767;
    NC_OK(nc_put_att_float(ncid, var, "scale_factor", NC_FLOAT, 1, &scale));
    NC_OK(nc_put_att_float(ncid, var, "add_offset", NC_FLOAT, 1, &offset));
    NC_OK(nc_put_att_short(ncid, var, "_FillValue", NC_SHORT, 1, &fill));
}

static void test_packed_short_positive_scale(void **state)
{
    (void)state;
    short raw[] = {-32767, 0, 100, -100, 32767, -32766};
    size_t n = sizeof raw / sizeof raw[0];
    char path[4096];
    write_var("pos.nc", NC_CLASSIC_MODEL, NC_SHORT, n, raw, attrs_pos_scale, path);
    cf_rules r;
    float v[16];
    uint8_t ok[16];
    decode_file(path, n, &r, v, ok);
    assert_true(r.packed);
    /* scale and offset are float attributes: the values they hold. */
    double s = (double)0.01f, o = (double)273.15f;
    double expected[] = {MISSING, o, 100 * s + o, -100 * s + o, 32767 * s + o, -32766 * s + o};
    expect(v, ok, expected, n);
}

/* ---- packed short, negative scale, packed valid_range ---- */
static void attrs_neg_scale(int ncid, int var)
{
    double scale = -0.5, offset = 10.0;
    short range[2] = {-10, 10};
    short fill = 999;
    NC_OK(nc_put_att_double(ncid, var, "scale_factor", NC_DOUBLE, 1, &scale));
    NC_OK(nc_put_att_double(ncid, var, "add_offset", NC_DOUBLE, 1, &offset));
    NC_OK(nc_put_att_short(ncid, var, "valid_range", NC_SHORT, 2, range));
    NC_OK(nc_put_att_short(ncid, var, "_FillValue", NC_SHORT, 1, &fill));
}

static void test_packed_short_negative_scale(void **state)
{
    (void)state;
    short raw[] = {0, 2, -2, 999, 10, -10, 11, -11};
    size_t n = sizeof raw / sizeof raw[0];
    char path[4096];
    write_var("neg.nc", NC_CLASSIC_MODEL, NC_SHORT, n, raw, attrs_neg_scale, path);
    cf_rules r;
    float v[16];
    uint8_t ok[16];
    decode_file(path, n, &r, v, ok);
    /* valid_range is of the packed type: compared with raw numbers, so
     * raw 11 and -11 are out whatever the sign of the scale. */
    assert_false(r.range_unpacked);
    double expected[] = {10.0, 9.0, 11.0, MISSING, 5.0, 15.0, MISSING, MISSING};
    expect(v, ok, expected, n);
}

/* ---- valid_range in physical units on a packed variable ---- */
static void attrs_phys_range(int ncid, int var)
{
    float scale = 0.5f, offset = 100.0f;
    float range[2] = {99.0f, 103.0f};
    NC_OK(nc_put_att_float(ncid, var, "scale_factor", NC_FLOAT, 1, &scale));
    NC_OK(nc_put_att_float(ncid, var, "add_offset", NC_FLOAT, 1, &offset));
    NC_OK(nc_put_att_float(ncid, var, "valid_range", NC_FLOAT, 2, range));
}

static void test_packed_physical_valid_range(void **state)
{
    (void)state;
    short raw[] = {-3, -2, 0, 6, 7};   /* physical 98.5, 99, 100, 103, 103.5 */
    size_t n = sizeof raw / sizeof raw[0];
    char path[4096];
    write_var("physrange.nc", NC_CLASSIC_MODEL, NC_SHORT, n, raw, attrs_phys_range, path);
    cf_rules r;
    float v[16];
    uint8_t ok[16];
    decode_file(path, n, &r, v, ok);
    assert_true(r.range_unpacked);
    double expected[] = {MISSING, 99.0, 100.0, 103.0, MISSING};
    expect(v, ok, expected, n);
}

/* ---- explicit _FillValue on float, NaN and infinities ---- */
static void attrs_float_fill(int ncid, int var)
{
    float fill = 1e36f;
    NC_OK(nc_put_att_float(ncid, var, "_FillValue", NC_FLOAT, 1, &fill));
}

static void test_float_fill_nan_inf(void **state)
{
    (void)state;
    float raw[] = {1.5f, 1e36f, NAN, INFINITY, -INFINITY, -2.25f, 9.96921e36f};
    size_t n = sizeof raw / sizeof raw[0];
    char path[4096];
    write_var("ffill.nc", NC_CLASSIC_MODEL, NC_FLOAT, n, raw, attrs_float_fill, path);
    cf_rules r;
    float v[16];
    uint8_t ok[16];
    decode_file(path, n, &r, v, ok);
    /* With an explicit _FillValue the default fill is an ordinary number. */
    double expected[] = {1.5, MISSING, MISSING, MISSING, MISSING, -2.25, (double)9.96921e36f};
    expect(v, ok, expected, n);
}

/* ---- no _FillValue: the default fill for non-byte types ---- */
static void test_default_fill(void **state)
{
    (void)state;
    char path[4096];
    cf_rules r;
    float v[16];
    uint8_t ok[16];

    float fraw[] = {NC_FILL_FLOAT, 3.0f};
    write_var("fdef.nc", NC_CLASSIC_MODEL, NC_FLOAT, 2, fraw, NULL, path);
    decode_file(path, 2, &r, v, ok);
    expect(v, ok, (double[]){MISSING, 3.0}, 2);

    short sraw[] = {NC_FILL_SHORT, -32766, 7};
    write_var("sdef.nc", NC_CLASSIC_MODEL, NC_SHORT, 3, sraw, NULL, path);
    decode_file(path, 3, &r, v, ok);
    expect(v, ok, (double[]){MISSING, -32766.0, 7.0}, 3);

    int iraw[] = {NC_FILL_INT, 1};
    write_var("idef.nc", NC_CLASSIC_MODEL, NC_INT, 2, iraw, NULL, path);
    decode_file(path, 2, &r, v, ok);
    expect(v, ok, (double[]){MISSING, 1.0}, 2);

    /* 8-bit data commonly uses every value: no default fill (NUG). */
    signed char braw[] = {NC_FILL_BYTE, 0, 127};
    write_var("bdef.nc", NC_CLASSIC_MODEL, NC_BYTE, 3, braw, NULL, path);
    decode_file(path, 3, &r, v, ok);
    expect(v, ok, (double[]){-127.0, 0.0, 127.0}, 3);

    unsigned char ubraw[] = {NC_FILL_UBYTE, 1};
    write_var("ubdef.nc", NC_NETCDF4, NC_UBYTE, 2, ubraw, NULL, path);
    decode_file(path, 2, &r, v, ok);
    expect(v, ok, (double[]){255.0, 1.0}, 2);
}

/* ---- a netCDF-4 variable declared NOFILL has no default fill ---- */
static void attrs_nofill(int ncid, int var)
{
    NC_OK(nc_def_var_fill(ncid, var, NC_NOFILL, NULL));
}

static void test_nofill_variable(void **state)
{
    (void)state;
    float raw[] = {NC_FILL_FLOAT, 2.0f};
    char path[4096];
    write_var("nofill.nc", NC_NETCDF4, NC_FLOAT, 2, raw, attrs_nofill, path);
    cf_rules r;
    float v[4];
    uint8_t ok[4];
    decode_file(path, 2, &r, v, ok);
    expect(v, ok, (double[]){(double)NC_FILL_FLOAT, 2.0}, 2);
}

/* ---- missing_value: a scalar or a vector ---- */
static void attrs_missing_vector(int ncid, int var)
{
    float missing[3] = {-999.0f, -888.0f, 0.1f};
    NC_OK(nc_put_att_float(ncid, var, "missing_value", NC_FLOAT, 3, missing));
}

static void test_missing_value_vector(void **state)
{
    (void)state;
    float raw[] = {-999.0f, -888.0f, -777.0f, 0.1f, 0.2f};
    size_t n = sizeof raw / sizeof raw[0];
    char path[4096];
    write_var("missvec.nc", NC_CLASSIC_MODEL, NC_FLOAT, n, raw, attrs_missing_vector, path);
    cf_rules r;
    float v[8];
    uint8_t ok[8];
    decode_file(path, n, &r, v, ok);
    assert_int_equal(r.nmissing, 3);
    expect(v, ok, (double[]){MISSING, MISSING, -777.0, MISSING, (double)0.2f}, n);
}

static void attrs_missing_scalar_double(int ncid, int var)
{
    double missing = -1.0; /* a double attribute on a short variable */
    NC_OK(nc_put_att_double(ncid, var, "missing_value", NC_DOUBLE, 1, &missing));
}

static void test_missing_value_scalar(void **state)
{
    (void)state;
    short raw[] = {-1, 0, 1};
    char path[4096];
    write_var("missone.nc", NC_CLASSIC_MODEL, NC_SHORT, 3, raw, attrs_missing_scalar_double, path);
    cf_rules r;
    float v[4];
    uint8_t ok[4];
    decode_file(path, 3, &r, v, ok);
    expect(v, ok, (double[]){MISSING, 0.0, 1.0}, 3);
}

/* ---- valid_range, valid_min, valid_max on an unpacked variable ---- */
static void attrs_valid_range(int ncid, int var)
{
    float range[2] = {0.0f, 100.0f};
    NC_OK(nc_put_att_float(ncid, var, "valid_range", NC_FLOAT, 2, range));
}

static void attrs_valid_min(int ncid, int var)
{
    double lo = -5.0;
    NC_OK(nc_put_att_double(ncid, var, "valid_min", NC_DOUBLE, 1, &lo));
}

static void attrs_valid_max(int ncid, int var)
{
    float hi = 5.0f;
    NC_OK(nc_put_att_float(ncid, var, "valid_max", NC_FLOAT, 1, &hi));
}

static void test_valid_range(void **state)
{
    (void)state;
    float raw[] = {-1.0f, 0.0f, 50.0f, 100.0f, 100.5f, -6.0f, 6.0f};
    size_t n = sizeof raw / sizeof raw[0];
    char path[4096];
    cf_rules r;
    float v[8];
    uint8_t ok[8];
    write_var("vrange.nc", NC_CLASSIC_MODEL, NC_FLOAT, n, raw, attrs_valid_range, path);
    decode_file(path, n, &r, v, ok);
    expect(v, ok, (double[]){MISSING, 0.0, 50.0, 100.0, MISSING, MISSING, 6.0}, n);

    write_var("vmin.nc", NC_CLASSIC_MODEL, NC_FLOAT, n, raw, attrs_valid_min, path);
    decode_file(path, n, &r, v, ok);
    assert_true(r.has_min && !r.has_max);
    expect(v, ok, (double[]){-1.0, 0.0, 50.0, 100.0, 100.5, MISSING, 6.0}, n);

    write_var("vmax.nc", NC_CLASSIC_MODEL, NC_FLOAT, n, raw, attrs_valid_max, path);
    decode_file(path, n, &r, v, ok);
    assert_true(!r.has_min && r.has_max);
    expect(v, ok, (double[]){-1.0, 0.0, MISSING, MISSING, MISSING, -6.0, MISSING}, n);
}

/* ---- _Unsigned = "true": a classic byte read as 0..255, fill too ---- */
static void attrs_unsigned(int ncid, int var)
{
    signed char fill = -2; /* = 254 unsigned */
    NC_OK(nc_put_att_text(ncid, var, "_Unsigned", 4, "true"));
    NC_OK(nc_put_att_schar(ncid, var, "_FillValue", NC_BYTE, 1, &fill));
}

static void test_unsigned_attribute(void **state)
{
    (void)state;
    signed char raw[] = {-1, -2, 5, -128, 127};
    size_t n = sizeof raw / sizeof raw[0];
    char path[4096];
    write_var("unsigned.nc", NC_CLASSIC_MODEL, NC_BYTE, n, raw, attrs_unsigned, path);
    cf_rules r;
    float v[8];
    uint8_t ok[8];
    decode_file(path, n, &r, v, ok);
    assert_int_equal(r.type, NC_UBYTE);
    expect(v, ok, (double[]){255.0, MISSING, 5.0, 128.0, 127.0}, n);
}

static void attrs_unsigned_short(int ncid, int var)
{
    NC_OK(nc_put_att_text(ncid, var, "_Unsigned", 4, "true"));
}

static void test_unsigned_short_default_fill(void **state)
{
    (void)state;
    /* The default fill is a bit pattern: NC_FILL_SHORT read unsigned. */
    short raw[] = {-1, NC_FILL_SHORT, 1000};
    char path[4096];
    write_var("ushort.nc", NC_CLASSIC_MODEL, NC_SHORT, 3, raw, attrs_unsigned_short, path);
    cf_rules r;
    float v[4];
    uint8_t ok[4];
    decode_file(path, 3, &r, v, ok);
    expect(v, ok, (double[]){65535.0, MISSING, 1000.0}, 3);
}

/* ---- MINC: signtype = "unsigned" and a double valid_range ---- */
static void attrs_minc(int ncid, int var)
{
    double range[2] = {0.0, 250.0};
    NC_OK(nc_put_att_text(ncid, var, "signtype", 8, "unsigned"));
    NC_OK(nc_put_att_double(ncid, var, "valid_range", NC_DOUBLE, 2, range));
}

static void test_minc_signtype(void **state)
{
    (void)state;
    signed char raw[] = {-1, -6, -7, 0, 100, -127};  /* 255, 250, 249, 0, 100, 129 */
    size_t n = sizeof raw / sizeof raw[0];
    char path[4096];
    write_var("minc.nc", NC_CLASSIC_MODEL, NC_BYTE, n, raw, attrs_minc, path);
    cf_rules r;
    float v[8];
    uint8_t ok[8];
    decode_file(path, n, &r, v, ok);
    expect(v, ok, (double[]){MISSING, 250.0, 249.0, 0.0, 100.0, 129.0}, n);
}

/* ---- wider and unsigned netCDF-4 types ---- */
static void attrs_int64(int ncid, int var)
{
    long long fill = -1;
    double scale = 0.001;
    NC_OK(nc_put_att_longlong(ncid, var, "_FillValue", NC_INT64, 1, &fill));
    NC_OK(nc_put_att_double(ncid, var, "scale_factor", NC_DOUBLE, 1, &scale));
}

static void test_netcdf4_types(void **state)
{
    (void)state;
    char path[4096];
    cf_rules r;
    float v[8];
    uint8_t ok[8];

    long long l[] = {1LL << 40, -1, -5000};
    write_var("i64.nc", NC_NETCDF4, NC_INT64, 3, l, attrs_int64, path);
    decode_file(path, 3, &r, v, ok);
    expect(v, ok, (double[]){(double)(1LL << 40) * 0.001, MISSING, -5.0}, 3);

    unsigned int u[] = {4000000000u, NC_FILL_UINT, 7};
    write_var("u32.nc", NC_NETCDF4, NC_UINT, 3, u, NULL, path);
    decode_file(path, 3, &r, v, ok);
    expect(v, ok, (double[]){4000000000.0, MISSING, 7.0}, 3);

    unsigned short us[] = {65535, NC_FILL_USHORT, 65534};
    write_var("u16.nc", NC_NETCDF4, NC_USHORT, 3, us, NULL, path);
    decode_file(path, 3, &r, v, ok);
    expect(v, ok, (double[]){MISSING, MISSING, 65534.0}, 3); /* NC_FILL_USHORT is 65535 */

    double d[] = {1e-300, NC_FILL_DOUBLE, 1e300, -0.5};
    write_var("dbl.nc", NC_NETCDF4, NC_DOUBLE, 4, d, NULL, path);
    decode_file(path, 4, &r, v, ok);
    /* 1e-300 underflows float to 0 (a valid zero); 1e300 overflows to inf
     * (missing: not representable). */
    expect(v, ok, (double[]){0.0, MISSING, MISSING, -0.5}, 4);
}

/* ---- decoding in place (raw in the value array) = decoding apart ---- */
static void test_in_place_decode(void **state)
{
    (void)state;
    enum { N = 5000 }; /* several staging blocks */
    cf_rules r;
    cf_rules_plain(&r, NC_SHORT);
    r.packed = true;
    r.scale = -0.25;
    r.offset = 3.0;
    r.has_fill = true;
    r.fill = -7;
    float *apart = malloc(N * sizeof *apart), *inplace = malloc(N * sizeof *inplace);
    uint8_t *ok1 = malloc(N), *ok2 = malloc(N);
    short *raw = malloc(N * sizeof *raw);
    assert_non_null(apart && inplace && ok1 && ok2 && raw);
    for (int i = 0; i < N; i++)
        raw[i] = (short)((i * 37) % 2001 - 1000);
    cf_decode(&r, raw, N, apart, ok1);
    memcpy(inplace, raw, N * sizeof *raw);
    cf_decode(&r, inplace, N, inplace, ok2);
    for (int i = 0; i < N; i++) {
        double want = raw[i] == -7 ? MISSING : raw[i] * -0.25 + 3.0;
        if (want == MISSING) {
            assert_int_equal(ok1[i], 0);
            assert_int_equal(ok2[i], 0);
        } else {
            assert_int_equal(ok1[i], 1);
            assert_int_equal(ok2[i], 1);
            assert_true(apart[i] == (float)want);
            assert_true(inplace[i] == (float)want);
        }
    }

    /* Bytes: four stored elements per output float. */
    cf_rules_plain(&r, NC_UBYTE);
    unsigned char *bytes = (unsigned char *)inplace;
    for (int i = 0; i < N; i++)
        bytes[i] = (unsigned char)(i * 7);
    cf_decode(&r, inplace, N, inplace, ok2);
    for (int i = 0; i < N; i++) {
        assert_int_equal(ok2[i], 1);
        assert_true(inplace[i] == (float)(unsigned char)(i * 7));
    }
    free(apart);
    free(inplace);
    free(ok1);
    free(ok2);
    free(raw);
}

static void test_char_variable_is_not_numeric(void **state)
{
    (void)state;
    char path[4096], text[4] = "abc";
    write_var("char.nc", NC_CLASSIC_MODEL, NC_CHAR, 3, text, NULL, path);
    int ncid, var;
    cf_rules r;
    sp_err err;
    NC_OK(nc_open(path, NC_NOWRITE, &ncid));
    NC_OK(nc_inq_varid(ncid, "v", &var));
    assert_int_equal(cf_rules_read(ncid, var, &r, &err), 400);
    assert_non_null(strstr(err.text, "numeric"));
    NC_OK(nc_close(ncid));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_packed_short_positive_scale),
        cmocka_unit_test(test_packed_short_negative_scale),
        cmocka_unit_test(test_packed_physical_valid_range),
        cmocka_unit_test(test_float_fill_nan_inf),
        cmocka_unit_test(test_default_fill),
        cmocka_unit_test(test_nofill_variable),
        cmocka_unit_test(test_missing_value_vector),
        cmocka_unit_test(test_missing_value_scalar),
        cmocka_unit_test(test_valid_range),
        cmocka_unit_test(test_unsigned_attribute),
        cmocka_unit_test(test_unsigned_short_default_fill),
        cmocka_unit_test(test_minc_signtype),
        cmocka_unit_test(test_netcdf4_types),
        cmocka_unit_test(test_in_place_decode),
        cmocka_unit_test(test_char_variable_is_not_numeric),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
