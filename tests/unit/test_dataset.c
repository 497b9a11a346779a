/* Datasets on the real files in ../shared/data (or $SPLATD_SHARED_DATA) and
 * on files written here: dimensions, renderable variables, time steps, and
 * the min/max of one variable at one step compared with numbers read
 * independently (ncdump's text for netCDF, fread for raw bricks) with the
 * CF rules applied here.  Also every open and load error, cache keys of a
 * changed file, attribute text, axis selection, and concurrent loads. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>
#include <fcntl.h>
#include <netcdf.h>
#include <pthread.h>
#include <sys/stat.h>

#include "server/data/dataset.h"
#include "server/data/nc_reader.h"
#include "tests/unit/ds_test_util.h"

static char scratch[1024];
static vcache *cache;

#define NC_OK(call) assert_int_equal((call), NC_NOERR)

static int setup(void **state)
{
    (void)state;
    cache = vcache_new(64u << 20);
    return scratch_make(scratch, sizeof scratch);
}

static int teardown(void **state)
{
    (void)state;
    vcache_free(cache);
    scratch_remove(scratch);
    return 0;
}

static dataset *open_shared(const char *name)
{
    char path[4096];
    sp_err err;
    dataset *ds = NULL;
    shared_path(name, path, sizeof path);
    int rc = dataset_open_netcdf(path, name, &ds, &err);
    if (rc)
        fail_msg("open %s: %d %s", path, rc, err.text);
    return ds;
}

static void expect_dims(const dataset *ds, const char *const *names, const size_t *lens, int n)
{
    assert_int_equal(ds->ndims, n);
    for (int i = 0; i < n; i++) {
        assert_string_equal(ds->dims[i].name, names[i]);
        assert_int_equal(ds->dims[i].len, lens[i]);
    }
}

/* The renderable variables, in file order, must be exactly these. */
static void expect_renderable(const dataset *ds, const char *const *names, int n)
{
    int k = 0;
    for (int i = 0; i < ds->nvars; i++)
        if (ds->vars[i].renderable) {
            if (k >= n)
                fail_msg("unexpected renderable variable %s", ds->vars[i].name);
            assert_string_equal(ds->vars[i].name, names[k]);
            k++;
        }
    assert_int_equal(k, n);
    assert_int_equal(dataset_first_renderable(ds), dataset_find_var(ds, names[0]));
}

/* Min and max over [first, first + n) of ncdump values, skipping "_" and
 * any of the listed missing values. */
typedef struct stats {
    double min, max;
    size_t nvalid;
} stats;

static stats slice_stats(const double *v, const bool *fill, size_t first, size_t n, const double *missing,
                         int nmissing)
{
    stats s = {INFINITY, -INFINITY, 0};
    for (size_t i = first; i < first + n; i++) {
        if (fill[i])
            continue;
        bool skip = false;
        for (int m = 0; m < nmissing; m++)
            if (v[i] == missing[m])
                skip = true;
        if (skip || !isfinite(v[i]))
            continue;
        s.nvalid++;
        if (v[i] < s.min)
            s.min = v[i];
        if (v[i] > s.max)
            s.max = v[i];
    }
    return s;
}

static void assert_close(double got, double want)
{
    double tol = 1e-6 * fabs(want) + 1e-12;
    if (fabs(got - want) > tol)
        fail_msg("got %.9g, want %.9g", got, want);
}

/* Loads ds/var at t and checks its min, max, valid count against s. */
static volume *load_and_compare(dataset *ds, const char *var, size_t t, stats s)
{
    int vi = dataset_find_var(ds, var);
    assert_true(vi >= 0);
    volume *v;
    sp_err err;
    int rc = dataset_load(ds, vi, t, cache, &v, &err);
    if (rc)
        fail_msg("load %s t=%zu: %d %s", var, t, rc, err.text);
    assert_close(v->min, s.min);
    assert_close(v->max, s.max);
    assert_int_equal(v->nvalid, s.nvalid);
    assert_int_equal(v->nvalid + v->nmissing, (size_t)v->nx * v->ny * v->nz);
    assert_int_equal(v->t, t);
    assert_string_equal(v->var, var);
    return v;
}

/* ncdump's text contains every string of labels, in order. */
static void expect_ncdump_contains(const char *path, const char *var, char **labels, size_t n)
{
    char cmd[8192];
    snprintf(cmd, sizeof cmd, "ncdump -v '%s' '%s'", var, path);
    FILE *p = popen(cmd, "r");
    assert_non_null(p);
    static char text[1 << 20];
    size_t len = fread(text, 1, sizeof text - 1, p);
    pclose(p);
    text[len] = '\0';
    const char *at = strstr(text, "\ndata:");
    assert_non_null(at);
    for (size_t i = 0; i < n; i++) {
        char quoted[512];
        snprintf(quoted, sizeof quoted, "\"%s\"", labels[i]);
        at = strstr(at, quoted);
        if (!at)
            fail_msg("label %zu (%s) not in ncdump -v %s", i, labels[i], var);
    }
}

static void expect_time_values(const char *path, const char *var, const dataset *ds)
{
    double *v;
    bool *f;
    size_t n = ncdump_values(path, var, &v, &f);
    assert_int_equal(n, ds->nt);
    for (size_t i = 0; i < n; i++)
        assert_close(ds->time_values[i], v[i]);
    free(v);
    free(f);
}

/* ---------------------------------------------------------------- WRF */
static void test_wrf(void **state)
{
    (void)state;
    const char *name = "wrf-python_ci_test_file.nc";
    char path[4096];
    shared_path(name, path, sizeof path);
    dataset *ds = open_shared(name);
    assert_string_equal(ds->format, "netCDF-4");
    const char *dn[] = {"Time", "DateStrLen", "west_east", "south_north", "bottom_top",
                        "bottom_top_stag", "soil_layers_stag", "west_east_stag", "south_north_stag"};
    const size_t dl[] = {4, 19, 48, 48, 14, 15, 4, 49, 49};
    expect_dims(ds, dn, dl, 9);
    for (int i = 0; i < ds->ndims; i++)
        assert_false(ds->dims[i].unlimited);
    const char *rn[] = {"U", "V", "W", "PH", "PHB", "T", "P", "PB", "QVAPOR", "QCLOUD", "QRAIN"};
    expect_renderable(ds, rn, 11);

    assert_int_equal(ds->nt, 4);
    assert_string_equal(ds->dims[ds->time_dim].name, "Time");
    assert_string_equal(ds->time_units, "minutes since 2005-08-28 00:00:00");
    expect_time_values(path, "XTIME", ds);
    assert_non_null(ds->time_labels);
    expect_ncdump_contains(path, "Times", ds->time_labels, ds->nt);
    assert_int_equal(strlen(ds->time_labels[0]), 19);

    const ds_var *t = &ds->vars[dataset_find_var(ds, "T")];
    assert_int_equal(t->nx, 48);
    assert_int_equal(t->ny, 48);
    assert_int_equal(t->nz, 14);
    assert_int_equal(t->nt, 4);
    assert_int_equal(t->time_pos, 0);
    assert_string_equal(t->units, "K");
    assert_string_equal(t->type_name, "float");
    const ds_var *u = &ds->vars[dataset_find_var(ds, "U")];
    assert_int_equal(u->nx, 49); /* staggered in x */
    const ds_var *t2 = &ds->vars[dataset_find_var(ds, "T2")];
    assert_false(t2->renderable);

    /* T at step 1 against ncdump; no fill attributes, and the default fill
     * (ncdump's "_") does not occur. */
    double *val;
    bool *fill;
    size_t n = ncdump_values(path, "T", &val, &fill);
    size_t step = 48 * 48 * 14;
    assert_int_equal(n, 4 * step);
    volume *v = load_and_compare(ds, "T", 1, slice_stats(val, fill, step, step, NULL, 0));
    /* Layout: x fastest (the last dimension). */
    size_t x = 5, y = 7, z = 3;
    assert_close(v->value[x + 48 * (y + 48 * z)], val[step + z * 48 * 48 + y * 48 + x]);
    assert_true(v->spacing[0] == 1 && v->spacing[1] == 1 && v->spacing[2] == 1);
    /* The second load comes from the cache: the same volume. */
    volume *again;
    sp_err err;
    assert_int_equal(dataset_load(ds, dataset_find_var(ds, "T"), 1, cache, &again, &err), 0);
    assert_ptr_equal(again, v);
    vcache_release(cache, again);
    vcache_release(cache, v);
    free(val);
    free(fill);

    n = ncdump_values(path, "QVAPOR", &val, &fill);
    assert_int_equal(n, 4 * step);
    vcache_release(cache, load_and_compare(ds, "QVAPOR", 2, slice_stats(val, fill, 2 * step, step, NULL, 0)));
    free(val);
    free(fill);
    dataset_close(ds);
}

/* ------------------------------------------------------------- NCEP */
static void test_ncep(void **state)
{
    (void)state;
    const char *name = "geocat_NCEP_06_climo.nc";
    char path[4096];
    shared_path(name, path, sizeof path);
    dataset *ds = open_shared(name);
    assert_string_equal(ds->format, "classic");
    const char *dn[] = {"time", "lat", "lon", "lev1", "lev2", "lev", "date"};
    const size_t dl[] = {1, 64, 128, 12, 8, 17, 1};
    expect_dims(ds, dn, dl, 7);
    assert_true(ds->dims[0].unlimited);
    const char *rn[] = {"OMEGA", "RELHUM", "SHUM", "T", "U", "V", "Z3"};
    expect_renderable(ds, rn, 7);
    assert_int_equal(ds->nt, 1);
    assert_int_equal(ds->time_dim, 0);
    expect_time_values(path, "time", ds);

    /* T: _FillValue 1e36 (ncdump "_") and missing_value -999. */
    double *val;
    bool *fill;
    size_t n = ncdump_values(path, "T", &val, &fill);
    assert_int_equal(n, 17 * 64 * 128);
    double missing = -999.0;
    volume *v = load_and_compare(ds, "T", 0, slice_stats(val, fill, 0, n, &missing, 1));
    free(val);
    free(fill);

    /* Spacing: lon is uniform (step from its own values), the Gaussian
     * latitudes are within 1%, pressure levels are not uniform. */
    n = ncdump_values(path, "lon", &val, &fill);
    assert_int_equal(n, 128);
    assert_close(v->spacing[0], (val[127] - val[0]) / 127.0);
    free(val);
    free(fill);
    n = ncdump_values(path, "lat", &val, &fill);
    assert_close(v->spacing[1], (val[63] - val[0]) / 63.0);
    free(val);
    free(fill);
    /* A longitude-latitude grid: the vertical scale makes the box a
     * quarter as high as it is wide (dataset.h, GEO_HEIGHT_FRACTION). */
    assert_close(v->spacing[2], 0.25 * fmax(127 * v->spacing[0], 63 * v->spacing[1]) / (v->nz - 1));
    vcache_release(cache, v);

    n = ncdump_values(path, "OMEGA", &val, &fill);
    assert_int_equal(n, 12 * 64 * 128);
    vcache_release(cache, load_and_compare(ds, "OMEGA", 0, slice_stats(val, fill, 0, n, &missing, 1)));
    free(val);
    free(fill);
    dataset_close(ds);
}

/* ------------------------------------------------------------- iris */
static void test_iris(void **state)
{
    (void)state;
    const char *name = "iris_small_theta_colpex.nc";
    char path[4096];
    shared_path(name, path, sizeof path);
    dataset *ds = open_shared(name);
    assert_string_equal(ds->format, "netCDF-4");
    const char *dn[] = {"time", "model_level_number", "grid_latitude", "grid_longitude", "bnds"};
    const size_t dl[] = {6, 10, 83, 83, 2};
    expect_dims(ds, dn, dl, 5);
    assert_true(ds->dims[0].unlimited);
    const char *rn[] = {"air_potential_temperature"};
    expect_renderable(ds, rn, 1);
    assert_int_equal(ds->nt, 6);
    assert_string_equal(ds->time_units, "hours since 1970-01-01 00:00:00");
    expect_time_values(path, "time", ds);
    assert_null(ds->time_labels);

    double *val;
    bool *fill;
    size_t n = ncdump_values(path, "air_potential_temperature", &val, &fill);
    size_t step = 10 * 83 * 83;
    assert_int_equal(n, 6 * step);
    vcache_release(cache, load_and_compare(ds, "air_potential_temperature", 3,
                                           slice_stats(val, fill, 3 * step, step, NULL, 0)));
    free(val);
    free(fill);
    dataset_close(ds);
}

/* ------------------------------------------------------------- MINC */
static void test_minc(void **state)
{
    (void)state;
    const char *name = "nibabel_minc1_4d.mnc";
    char path[4096];
    shared_path(name, path, sizeof path);
    dataset *ds = open_shared(name);
    assert_string_equal(ds->format, "classic");
    const char *dn[] = {"time", "zspace", "yspace", "xspace"};
    const size_t dl[] = {2, 10, 20, 20};
    expect_dims(ds, dn, dl, 4);
    const char *rn[] = {"image"};
    expect_renderable(ds, rn, 1);
    assert_int_equal(ds->nt, 2);
    assert_string_equal(ds->dims[ds->time_dim].name, "time");

    /* The MINC rule, applied here: a byte voxel is unsigned (signtype),
     * valid_range 0..255, and real = (voxel - 0) / 255 * (max - min) + min
     * with image-min/image-max of its (time, z) slice. */
    double *img, *imin, *imax;
    bool *f1, *f2, *f3;
    size_t n = ncdump_values(path, "image", &img, &f1);
    assert_int_equal(n, 2 * 10 * 20 * 20);
    assert_int_equal(ncdump_values(path, "image-min", &imin, &f2), 20);
    assert_int_equal(ncdump_values(path, "image-max", &imax, &f3), 20);
    for (size_t t = 0; t < 2; t++) {
        double lo = INFINITY, hi = -INFINITY;
        static double expected[10 * 20 * 20];
        for (size_t z = 0; z < 10; z++)
            for (size_t i = 0; i < 400; i++) {
                size_t k = t * 4000 + z * 400 + i;
                /* ncdump prints bytes signed, and "_" for the default byte
                 * fill -127 when there is no _FillValue. */
                double b = f1[k] ? -127.0 : img[k];
                double voxel = b < 0 ? b + 256.0 : b;
                double real = voxel / 255.0 * (imax[t * 10 + z] - imin[t * 10 + z]) + imin[t * 10 + z];
                expected[z * 400 + i] = real;
                lo = real < lo ? real : lo;
                hi = real > hi ? real : hi;
            }
        stats s = {lo, hi, 4000};
        volume *v = load_and_compare(ds, "image", t, s);
        assert_true(v->spacing[0] == 2.0 && v->spacing[1] == 2.0 && v->spacing[2] == 2.0);
        for (size_t i = 0; i < 4000; i += 37)
            assert_close(v->value[i], expected[i]);
        vcache_release(cache, v);
    }
    free(img);
    free(imin);
    free(imax);
    free(f1);
    free(f2);
    free(f3);
    dataset_close(ds);
}

/* -------------------------------------------------------- raw bricks */
static void test_raw_bricks(void **state)
{
    (void)state;
    static const struct {
        const char *file;
        long nx, ny, nz;
        const char *type;
    } bricks[] = {
        {"neghip_64x64x64_uint8.raw", 64, 64, 64, "uint8"},
        {"fuel_64x64x64_uint8.raw", 64, 64, 64, "uint8"},
        {"silicium_98x34x34_uint8.raw", 98, 34, 34, "uint8"},
        {"nucleon_41x41x41_uint8.raw", 41, 41, 41, "uint8"},
        {"bucky_32x32x32_uint8.raw", 32, 32, 32, "uint8"},
        {"walnut_128x96x114_uint16le.raw", 128, 96, 114, "uint16"},
    };
    for (size_t b = 0; b < sizeof bricks / sizeof bricks[0]; b++) {
        char path[4096];
        shared_path(bricks[b].file, path, sizeof path);
        size_t n = (size_t)(bricks[b].nx * bricks[b].ny * bricks[b].nz);
        size_t es = strcmp(bricks[b].type, "uint16") == 0 ? 2 : 1;
        unsigned char *bytes = malloc(n * es);
        FILE *f = fopen(path, "rb");
        assert_non_null(f);
        assert_int_equal(fread(bytes, 1, n * es, f), n * es);
        fclose(f);
        double lo = INFINITY, hi = -INFINITY;
        for (size_t i = 0; i < n; i++) {
            double x = es == 1 ? bytes[i] : (double)(bytes[2 * i] | (bytes[2 * i + 1] << 8));
            lo = x < lo ? x : lo;
            hi = x > hi ? x : hi;
        }

        dataset *ds;
        sp_err err;
        int rc = dataset_open_raw(path, bricks[b].file, bricks[b].nx, bricks[b].ny, bricks[b].nz,
                                  bricks[b].type, &ds, &err);
        if (rc)
            fail_msg("%s: %d %s", bricks[b].file, rc, err.text);
        assert_string_equal(ds->format, "raw");
        assert_int_equal(ds->nvars, 1);
        assert_string_equal(ds->vars[0].name, "value");
        assert_true(ds->vars[0].renderable);
        assert_int_equal(ds->nt, 1);
        assert_int_equal(ds->vars[0].nx, (size_t)bricks[b].nx);
        assert_int_equal(ds->vars[0].nz, (size_t)bricks[b].nz);
        volume *v = load_and_compare(ds, "value", 0, (stats){lo, hi, n});
        /* x fastest: voxel (x, y, z) is element x + nx*(y + ny*z). */
        size_t i = 3 + (size_t)bricks[b].nx * (2 + (size_t)bricks[b].ny * 1);
        double want = es == 1 ? bytes[i] : (double)(bytes[2 * i] | (bytes[2 * i + 1] << 8));
        assert_close(v->value[i], want);
        vcache_release(cache, v);
        free(bytes);
        dataset_close(ds);
    }
}

/* ------------------------------------------------------- open errors */
static void test_open_errors(void **state)
{
    (void)state;
    char path[4096], src[4096];
    dataset *ds = (dataset *)1;
    sp_err err;

    snprintf(path, sizeof path, "%s/nope.nc", scratch);
    assert_int_equal(dataset_open_netcdf(path, "nope.nc", &ds, &err), 404);
    assert_null(ds);
    assert_non_null(strstr(err.text, "nope.nc"));

    snprintf(path, sizeof path, "%s/empty.nc", scratch);
    fclose(fopen(path, "wb"));
    assert_int_equal(dataset_open_netcdf(path, "empty.nc", &ds, &err), 400);
    assert_non_null(strstr(err.text, "empty file"));

    snprintf(path, sizeof path, "%s/text.nc", scratch);
    FILE *f = fopen(path, "wb");
    fputs("this is not a netCDF file, only some text\n", f);
    fclose(f);
    assert_int_equal(dataset_open_netcdf(path, "text.nc", &ds, &err), 400);
    assert_non_null(strstr(err.text, "not a netCDF file"));
    assert_non_null(strstr(err.text, "NetCDF: Unknown file format")); /* nc_strerror(NC_ENOTNC) */

    snprintf(path, sizeof path, "%s/adir.nc", scratch);
    mkdir(path, 0700);
    assert_int_equal(dataset_open_netcdf(path, "adir.nc", &ds, &err), 400);
    assert_non_null(strstr(err.text, "not a regular file"));

    /* Truncated copies of real files: classic (header intact, data cut),
     * classic (header cut), MINC, and netCDF-4 (HDF5). */
    static const struct {
        const char *file;
        size_t keep;
        const char *says;
    } cuts[] = {
        {"geocat_NCEP_06_climo.nc", 1000000, "truncated"},
        {"geocat_NCEP_06_climo.nc", 3578896 - 16, "truncated"},
        {"geocat_NCEP_06_climo.nc", 100, "truncated"},
        {"geocat_NCEP_06_climo.nc", 3000, "cannot open"},
        {"nibabel_minc1_4d.mnc", 6000, "truncated"},
        {"wrf-python_ci_test_file.nc", 1500000, "cannot open"},
        {"iris_small_theta_colpex.nc", 4096, "cannot open"},
    };
    for (size_t i = 0; i < sizeof cuts / sizeof cuts[0]; i++) {
        shared_path(cuts[i].file, src, sizeof src);
        snprintf(path, sizeof path, "%s/cut%zu.nc", scratch, i);
        assert_int_equal(copy_prefix(src, path, cuts[i].keep), 0);
        ds = (dataset *)1;
        int rc = dataset_open_netcdf(path, "cut.nc", &ds, &err);
        if (rc != 400 || !strstr(err.text, cuts[i].says))
            fail_msg("%s cut to %zu: %d %s", cuts[i].file, cuts[i].keep, rc, rc ? err.text : "");
        assert_null(ds);
    }
    /* The whole copy opens: the check is not a false alarm. */
    shared_path("geocat_NCEP_06_climo.nc", src, sizeof src);
    snprintf(path, sizeof path, "%s/whole.nc", scratch);
    assert_int_equal(copy_prefix(src, path, (size_t)-1), 0);
    assert_int_equal(dataset_open_netcdf(path, "whole.nc", &ds, &err), 0);
    dataset_close(ds);
}

/* The truncation bound is exact for each classic variant (CDF-1, CDF-2 with
 * 8-byte offsets, CDF-5 with 8-byte counts) when no padding is involved:
 * the whole file opens, four bytes less is truncated. */
static void test_classic_variants_truncation(void **state)
{
    (void)state;
    const int modes[] = {NC_CLASSIC_MODEL, NC_64BIT_OFFSET, NC_64BIT_DATA};
    const char *formats[] = {"classic", "64-bit offset", "64-bit data"};
    for (int m = 0; m < 3; m++) {
        char path[4096], cut[4096];
        snprintf(path, sizeof path, "%s/variant%d.nc", scratch, m);
        snprintf(cut, sizeof cut, "%s/variant%d-cut.nc", scratch, m);
        int ncid, dt, dz, dy, dx, vrec, vrec2, vfix;
        NC_OK(nc_create(path, modes[m] | NC_CLOBBER, &ncid));
        NC_OK(nc_def_dim(ncid, "time", NC_UNLIMITED, &dt));
        NC_OK(nc_def_dim(ncid, "z", 3, &dz));
        NC_OK(nc_def_dim(ncid, "y", 4, &dy));
        NC_OK(nc_def_dim(ncid, "x", 5, &dx));
        int d4[4] = {dt, dz, dy, dx}, d3[3] = {dz, dy, dx};
        NC_OK(nc_def_var(ncid, "rec_a", NC_FLOAT, 4, d4, &vrec));
        NC_OK(nc_def_var(ncid, "rec_b", NC_INT, 4, d4, &vrec2));
        NC_OK(nc_def_var(ncid, "fixed", NC_DOUBLE, 3, d3, &vfix));
        NC_OK(nc_put_att_text(ncid, NC_GLOBAL, "title", 5, "three"));
        short sv[3] = {1, 2, 3};
        NC_OK(nc_put_att_short(ncid, vrec, "odd", NC_SHORT, 3, sv));
        NC_OK(nc_enddef(ncid));
        static float a[3][3][4][5];
        static int b[3][3][4][5];
        static double f[3][4][5];
        size_t start[4] = {0, 0, 0, 0}, count[4] = {3, 3, 4, 5};
        NC_OK(nc_put_vara_float(ncid, vrec, start, count, &a[0][0][0][0]));
        NC_OK(nc_put_vara_int(ncid, vrec2, start, count, &b[0][0][0][0]));
        NC_OK(nc_put_var_double(ncid, vfix, &f[0][0][0]));
        NC_OK(nc_close(ncid));

        struct stat st;
        assert_int_equal(stat(path, &st), 0);
        dataset *ds;
        sp_err err;
        int rc = dataset_open_netcdf(path, "variant.nc", &ds, &err);
        if (rc)
            fail_msg("%s: %d %s", formats[m], rc, err.text);
        assert_string_equal(ds->format, formats[m]);
        assert_int_equal(ds->nt, 3);
        dataset_close(ds);
        assert_int_equal(copy_prefix(path, cut, (size_t)st.st_size - 4), 0);
        assert_int_equal(dataset_open_netcdf(cut, "variant-cut.nc", &ds, &err), 400);
        assert_non_null(strstr(err.text, "truncated"));
    }
}

static void test_raw_errors(void **state)
{
    (void)state;
    char path[4096];
    dataset *ds = (dataset *)1;
    sp_err err;
    shared_path("neghip_64x64x64_uint8.raw", path, sizeof path);

    assert_int_equal(dataset_open_raw(path, "neghip", 64, 64, 63, "uint8", &ds, &err), 400);
    assert_null(ds);
    /* It says how many bytes it expected and how many there are. */
    assert_non_null(strstr(err.text, "258048"));
    assert_non_null(strstr(err.text, "262144"));
    assert_int_equal(dataset_open_raw(path, "neghip", 64, 64, 64, "uint16", &ds, &err), 400);
    assert_non_null(strstr(err.text, "524288"));
    assert_int_equal(dataset_open_raw(path, "neghip", 64, 64, 64, "int8", &ds, &err), 400);
    assert_non_null(strstr(err.text, "unknown raw type"));
    assert_int_equal(dataset_open_raw(path, "neghip", 0, 64, 64, "uint8", &ds, &err), 400);
    assert_int_equal(dataset_open_raw(path, "neghip", -1, 64, 64, "uint8", &ds, &err), 400);
    assert_int_equal(dataset_open_raw(path, "neghip", 1L << 30, 1L << 30, 1L << 30, "float32", &ds, &err), 400);

    /* The same file read with another shape is another volume, not the
     * cached one. */
    dataset *a, *b;
    volume *va, *vb;
    assert_int_equal(dataset_open_raw(path, "neghip", 64, 64, 64, "uint8", &a, &err), 0);
    assert_int_equal(dataset_open_raw(path, "neghip", 128, 64, 32, "uint8", &b, &err), 0);
    assert_string_not_equal(a->cache_id, b->cache_id);
    assert_int_equal(dataset_load(a, 0, 0, cache, &va, &err), 0);
    assert_int_equal(dataset_load(b, 0, 0, cache, &vb, &err), 0);
    assert_ptr_not_equal(va, vb);
    assert_int_equal(va->nx, 64);
    assert_int_equal(vb->nx, 128);
    vcache_release(cache, va);
    vcache_release(cache, vb);
    dataset_close(a);
    dataset_close(b);

    snprintf(path, sizeof path, "%s/missing.raw", scratch);
    assert_int_equal(dataset_open_raw(path, "missing.raw", 4, 4, 4, "uint8", &ds, &err), 404);
    snprintf(path, sizeof path, "%s/empty.raw", scratch);
    fclose(fopen(path, "wb"));
    assert_int_equal(dataset_open_raw(path, "empty.raw", 4, 4, 4, "uint8", &ds, &err), 400);
    assert_non_null(strstr(err.text, "64 bytes"));

    /* A float32 brick with NaN and Inf: those voxels are missing. */
    snprintf(path, sizeof path, "%s/f32.raw", scratch);
    float vals[8] = {1.0f, NAN, 3.0f, INFINITY, -2.0f, 0.5f, 7.0f, -INFINITY};
    unsigned char le[32];
    for (int i = 0; i < 8; i++) {
        uint32_t u;
        memcpy(&u, &vals[i], 4);
        for (int k = 0; k < 4; k++)
            le[4 * i + k] = (unsigned char)(u >> (8 * k));
    }
    FILE *f = fopen(path, "wb");
    fwrite(le, 1, sizeof le, f);
    fclose(f);
    assert_int_equal(dataset_open_raw(path, "f32.raw", 2, 2, 2, "float32", &ds, &err), 0);
    vcache_release(cache, load_and_compare(ds, "value", 0, (stats){-2.0, 7.0, 5}));
    dataset_close(ds);

    /* int16 little-endian, negative values. */
    snprintf(path, sizeof path, "%s/i16.raw", scratch);
    short sv[8] = {-300, 2, 3, 4, 5, 6, 7, 1200};
    f = fopen(path, "wb");
    for (int i = 0; i < 8; i++) {
        unsigned char two[2] = {(unsigned char)(sv[i] & 0xff), (unsigned char)((unsigned short)sv[i] >> 8)};
        fwrite(two, 1, 2, f);
    }
    fclose(f);
    assert_int_equal(dataset_open_raw(path, "i16.raw", 2, 2, 2, "int16", &ds, &err), 0);
    assert_string_equal(ds->vars[0].type_name, "short");
    vcache_release(cache, load_and_compare(ds, "value", 0, (stats){-300.0, 1200.0, 8}));
    dataset_close(ds);
}

/* ------------------------------------------------------- load errors */
static void test_load_errors(void **state)
{
    (void)state;
    dataset *ds = open_shared("wrf-python_ci_test_file.nc");
    volume *v = (volume *)1;
    sp_err err;
    assert_int_equal(dataset_load(ds, dataset_find_var(ds, "T2"), 0, cache, &v, &err), 400);
    assert_null(v);
    assert_non_null(strstr(err.text, "not renderable"));
    assert_int_equal(dataset_load(ds, dataset_find_var(ds, "Times"), 0, cache, &v, &err), 400);
    assert_int_equal(dataset_load(ds, dataset_find_var(ds, "T"), 4, cache, &v, &err), 400);
    assert_non_null(strstr(err.text, "time index"));
    assert_int_equal(dataset_load(ds, -1, 0, cache, &v, &err), 400);
    assert_int_equal(dataset_load(ds, ds->nvars, 0, cache, &v, &err), 400);
    assert_int_equal(dataset_find_var(ds, "no_such_var"), -1);

    /* 48*48*14 voxels * 5 bytes = 161280: one byte less of budget is 413,
     * and nothing enters the cache. */
    vcache *small = vcache_new(48 * 48 * 14 * 5 - 1);
    assert_int_equal(dataset_load(ds, dataset_find_var(ds, "T"), 0, small, &v, &err), 413);
    assert_int_equal(err.code, 413);
    assert_int_equal(vcache_count(small), 0);
    vcache_free(small);
    small = vcache_new(48 * 48 * 14 * 5);
    assert_int_equal(dataset_load(ds, dataset_find_var(ds, "T"), 0, small, &v, &err), 0);
    vcache_release(small, v);
    vcache_free(small);

    /* Without a cache: a private volume, released the same way. */
    assert_int_equal(dataset_load(ds, dataset_find_var(ds, "T"), 0, NULL, &v, &err), 0);
    assert_int_equal(v->refs, 1);
    vcache_release(NULL, v);
    dataset_close(ds);
}

/* ------------------------------------------- a changed file, new key */
static void test_cache_id_follows_changes(void **state)
{
    (void)state;
    char src[4096], path[4096];
    sp_err err;
    shared_path("nibabel_minc1_4d.mnc", src, sizeof src);
    snprintf(path, sizeof path, "%s/copy.mnc", scratch);
    assert_int_equal(copy_prefix(src, path, (size_t)-1), 0);
    struct timespec times[2] = {{1000000000, 0}, {1000000000, 0}};
    assert_int_equal(utimensat(AT_FDCWD, path, times, 0), 0);

    dataset *a, *b;
    assert_int_equal(dataset_open_netcdf(path, "copy.mnc", &a, &err), 0);
    volume *va;
    assert_int_equal(dataset_load(a, 0, 0, cache, &va, &err), 0);

    times[0].tv_sec = times[1].tv_sec = 1000000001;
    assert_int_equal(utimensat(AT_FDCWD, path, times, 0), 0);
    assert_int_equal(dataset_open_netcdf(path, "copy.mnc", &b, &err), 0);
    assert_string_not_equal(a->cache_id, b->cache_id);
    assert_non_null(strstr(b->cache_id, b->abspath));
    volume *vb;
    assert_int_equal(dataset_load(b, 0, 0, cache, &vb, &err), 0);
    assert_ptr_not_equal(va, vb); /* decoded anew, not served stale */
    vcache_release(cache, va);
    vcache_release(cache, vb);
    dataset_close(a);
    dataset_close(b);
}

/* ---------------------------------------------------- attribute text */
static void test_attribute_text(void **state)
{
    (void)state;
    char path[4096];
    snprintf(path, sizeof path, "%s/attrs.nc", scratch);
    int ncid, dx, var;
    NC_OK(nc_create(path, NC_NETCDF4 | NC_CLOBBER, &ncid));
    NC_OK(nc_def_dim(ncid, "x", 2, &dx));
    NC_OK(nc_def_var(ncid, "v", NC_FLOAT, 1, &dx, &var));
    float f = 0.1f;
    double d[2] = {1e36, -2.5};
    int iv[3] = {1, -2, 3};
    unsigned char ub = 200;
    long long big = 9007199254740993LL;
    NC_OK(nc_put_att_float(ncid, var, "f", NC_FLOAT, 1, &f));
    NC_OK(nc_put_att_double(ncid, var, "d", NC_DOUBLE, 2, d));
    NC_OK(nc_put_att_int(ncid, var, "i", NC_INT, 3, iv));
    NC_OK(nc_put_att_uchar(ncid, var, "ub", NC_UBYTE, 1, &ub));
    NC_OK(nc_put_att_longlong(ncid, var, "big", NC_INT64, 1, &big));
    NC_OK(nc_put_att_text(ncid, var, "units", 8, "m s-1\0\0\0"));
    NC_OK(nc_put_att_text(ncid, NC_GLOBAL, "history", 13, "line1\nline2\r\n"));
    const char *strs[2] = {"alpha", "beta"};
    NC_OK(nc_put_att_string(ncid, NC_GLOBAL, "names", 2, strs));
    NC_OK(nc_put_att_text(ncid, NC_GLOBAL, "title", 0, ""));
    NC_OK(nc_close(ncid));

    dataset *ds;
    sp_err err;
    assert_int_equal(dataset_open_netcdf(path, "attrs.nc", &ds, &err), 0);
    const ds_var *v = &ds->vars[0];
    const char *want[][2] = {{"f", "0.1"}, {"d", "1e+36,-2.5"}, {"i", "1,-2,3"},
                             {"ub", "200"}, {"big", "9007199254740993"}, {"units", "m s-1"}};
    assert_int_equal(v->nattrs, 6);
    for (int i = 0; i < 6; i++) {
        assert_string_equal(v->attrs[i].name, want[i][0]);
        assert_string_equal(v->attrs[i].value, want[i][1]);
    }
    assert_string_equal(v->units, "m s-1");
    assert_string_equal(v->type_name, "float");
    assert_int_equal(ds->ngattrs, 3);
    assert_string_equal(ds->gattrs[0].value, "line1 line2  ");
    assert_string_equal(ds->gattrs[1].value, "alpha,beta");
    assert_string_equal(ds->gattrs[2].value, "");
    for (int i = 0; i < ds->ngattrs; i++)
        assert_null(strpbrk(ds->gattrs[i].value, "\r\n"));
    dataset_close(ds);

    /* Every value of the real files is one line, and CDL type names. */
    const char *files[] = {"wrf-python_ci_test_file.nc", "geocat_NCEP_06_climo.nc",
                           "iris_small_theta_colpex.nc", "nibabel_minc1_4d.mnc"};
    for (int k = 0; k < 4; k++) {
        ds = open_shared(files[k]);
        for (int i = 0; i < ds->ngattrs; i++)
            assert_null(strpbrk(ds->gattrs[i].value, "\r\n"));
        for (int j = 0; j < ds->nvars; j++)
            for (int i = 0; i < ds->vars[j].nattrs; i++)
                assert_null(strpbrk(ds->vars[j].attrs[i].value, "\r\n"));
        dataset_close(ds);
    }
    ds = open_shared("nibabel_minc1_4d.mnc");
    assert_string_equal(ds->vars[dataset_find_var(ds, "image")].type_name, "byte");
    assert_string_equal(ds->vars[dataset_find_var(ds, "image-min")].type_name, "double");
    assert_string_equal(ds->vars[dataset_find_var(ds, "xspace")].type_name, "int");
    const ds_var *img = &ds->vars[dataset_find_var(ds, "image")];
    for (int i = 0; i < img->nattrs; i++)
        if (strcmp(img->attrs[i].name, "valid_range") == 0)
            assert_string_equal(img->attrs[i].value, "0,255");
    dataset_close(ds);
}

/* -------------------------------------- axes, time position, extras */
#define NX 5
#define NY 4
#define NZ 3

static float cell(int e, int t, int z, int y, int x)
{
    return (float)(10000 * e + 1000 * t + 100 * z + 10 * y + x);
}

static void test_axes_and_positions(void **state)
{
    (void)state;
    char path[4096];
    snprintf(path, sizeof path, "%s/axes.nc", scratch);
    int ncid, dt, dz, dy, dx, de, d1, va, vb, vc, vd, ve, vxc, vyc;
    NC_OK(nc_create(path, NC_NETCDF4 | NC_CLOBBER, &ncid));
    NC_OK(nc_def_dim(ncid, "time", 2, &dt));
    NC_OK(nc_def_dim(ncid, "z", NZ, &dz));
    NC_OK(nc_def_dim(ncid, "y", NY, &dy));
    NC_OK(nc_def_dim(ncid, "x", NX, &dx));
    NC_OK(nc_def_dim(ncid, "ens", 2, &de));
    NC_OK(nc_def_dim(ncid, "one", 1, &d1));
    int da[4] = {dz, dt, dy, dx};          /* time in the middle */
    int db[5] = {de, dt, dz, dy, dx};      /* an extra leading dimension */
    int dc[5] = {dt, dz, d1, dy, dx};      /* a size-1 dimension among the axes */
    int dd[4] = {dt, d1, dy, dx};          /* only two dims of size >= 2 */
    int de3[3] = {dz, dy, dx};             /* no time */
    NC_OK(nc_def_var(ncid, "a", NC_FLOAT, 4, da, &va));
    NC_OK(nc_def_var(ncid, "b", NC_FLOAT, 5, db, &vb));
    NC_OK(nc_def_var(ncid, "c", NC_FLOAT, 5, dc, &vc));
    NC_OK(nc_def_var(ncid, "d", NC_FLOAT, 4, dd, &vd));
    NC_OK(nc_def_var(ncid, "e", NC_FLOAT, 3, de3, &ve));
    NC_OK(nc_def_var(ncid, "x", NC_DOUBLE, 1, &dx, &vxc)); /* uniform: step 0.25 */
    NC_OK(nc_def_var(ncid, "y", NC_DOUBLE, 1, &dy, &vyc)); /* not uniform */
    NC_OK(nc_enddef(ncid));
    static float a[NZ][2][NY][NX], b[2][2][NZ][NY][NX], c[2][NZ][1][NY][NX], d[2][1][NY][NX], e[NZ][NY][NX];
    for (int ee = 0; ee < 2; ee++)
        for (int t = 0; t < 2; t++)
            for (int z = 0; z < NZ; z++)
                for (int y = 0; y < NY; y++)
                    for (int x = 0; x < NX; x++) {
                        b[ee][t][z][y][x] = cell(ee, t, z, y, x);
                        if (ee == 0) {
                            a[z][t][y][x] = cell(0, t, z, y, x);
                            c[t][z][0][y][x] = cell(0, t, z, y, x);
                            d[t][0][y][x] = cell(0, t, 0, y, x);
                            e[z][y][x] = cell(0, 0, z, y, x);
                        }
                    }
    NC_OK(nc_put_var_float(ncid, va, &a[0][0][0][0]));
    NC_OK(nc_put_var_float(ncid, vb, &b[0][0][0][0][0]));
    NC_OK(nc_put_var_float(ncid, vc, &c[0][0][0][0][0]));
    NC_OK(nc_put_var_float(ncid, vd, &d[0][0][0][0]));
    NC_OK(nc_put_var_float(ncid, ve, &e[0][0][0]));
    double xs[NX] = {10.0, 10.25, 10.5, 10.75, 11.0}, ys[NY] = {0, 1, 3, 4};
    NC_OK(nc_put_var_double(ncid, vxc, xs));
    NC_OK(nc_put_var_double(ncid, vyc, ys));
    NC_OK(nc_close(ncid));

    dataset *ds;
    sp_err err;
    assert_int_equal(dataset_open_netcdf(path, "axes.nc", &ds, &err), 0);
    assert_int_equal(ds->nt, 2);
    const char *names[] = {"a", "b", "c", "e"};
    const int time_pos[] = {1, 1, 0, -1};
    const int nextra[] = {0, 1, 1, 0};
    for (int k = 0; k < 4; k++) {
        int vi = dataset_find_var(ds, names[k]);
        const ds_var *dv = &ds->vars[vi];
        assert_true(dv->renderable);
        assert_int_equal(dv->time_pos, time_pos[k]);
        assert_int_equal(dv->nextra, nextra[k]);
        assert_int_equal(dv->nx, NX);
        assert_int_equal(dv->ny, NY);
        assert_int_equal(dv->nz, NZ);
        for (size_t t = 0; t < 2; t++) {
            volume *v;
            assert_int_equal(dataset_load(ds, vi, t, cache, &v, &err), 0);
            size_t tt = dv->time_pos >= 0 ? t : 0;
            for (int z = 0; z < NZ; z++)
                for (int y = 0; y < NY; y++)
                    for (int x = 0; x < NX; x++)
                        assert_true(v->value[x + NX * (y + NY * z)] == cell(0, (int)tt, z, y, x));
            assert_true(v->spacing[0] == 0.25);
            assert_true(v->spacing[1] == 1.0);
            assert_true(v->spacing[2] == 1.0);
            vcache_release(cache, v);
        }
    }
    const ds_var *dv = &ds->vars[dataset_find_var(ds, "d")];
    assert_false(dv->renderable);
    assert_int_equal(dv->nx, NX);
    assert_int_equal(dv->ny, NY);
    assert_int_equal(dv->nz, 1);
    /* "e" has no time dimension: the same volume at every step, t < nt. */
    volume *v0, *v1;
    int ei = dataset_find_var(ds, "e");
    assert_int_equal(dataset_load(ds, ei, 0, cache, &v0, &err), 0);
    assert_int_equal(dataset_load(ds, ei, 1, cache, &v1, &err), 0);
    assert_ptr_equal(v0, v1);
    assert_int_equal(dataset_load(ds, ei, 2, cache, &v1, &err), 400);
    vcache_release(cache, v0);
    vcache_release(cache, v0);
    dataset_close(ds);
}

/* ---------------------------------------------- concurrent loading */
typedef struct load_job {
    dataset *ds;
    const char *var;
    size_t t;
    volume *v;
    int rc;
} load_job;

static void *load_thread(void *p)
{
    load_job *j = p;
    sp_err err;
    for (int i = 0; i < 5 && j->rc == 0; i++) {
        volume *v;
        /* A private decode every time (no cache): real concurrent I/O. */
        j->rc = dataset_load(j->ds, dataset_find_var(j->ds, j->var), j->t, NULL, &v, &err);
        if (j->rc == 0) {
            if (j->v) {
                if (memcmp(j->v->value, v->value, v->bytes / 5 * sizeof(float)) != 0)
                    j->rc = -1;
                vcache_release(NULL, v);
            } else {
                j->v = v;
            }
        }
    }
    return NULL;
}

static void test_concurrent_loads(void **state)
{
    (void)state;
    dataset *wrf = open_shared("wrf-python_ci_test_file.nc");
    dataset *ncep = open_shared("geocat_NCEP_06_climo.nc");
    load_job jobs[3] = {{wrf, "QVAPOR", 3, NULL, 0}, {wrf, "P", 2, NULL, 0}, {ncep, "Z3", 0, NULL, 0}};
    pthread_t th[3];
    for (int i = 0; i < 3; i++)
        assert_int_equal(pthread_create(&th[i], NULL, load_thread, &jobs[i]), 0);
    for (int i = 0; i < 3; i++) {
        pthread_join(th[i], NULL);
        assert_int_equal(jobs[i].rc, 0);
        /* Matches a load on this thread alone. */
        volume *v;
        sp_err err;
        assert_int_equal(dataset_load(jobs[i].ds, dataset_find_var(jobs[i].ds, jobs[i].var), jobs[i].t,
                                      NULL, &v, &err),
                         0);
        assert_memory_equal(v->value, jobs[i].v->value, v->bytes / 5 * sizeof(float));
        vcache_release(NULL, v);
        vcache_release(NULL, jobs[i].v);
    }
    dataset_close(wrf);
    dataset_close(ncep);
}

/* ------------------------------------------------- the demo dataset */
static void test_demo_dataset(void **state)
{
    (void)state;
    const char *env = getenv("SPLATD_DEMO");
    const char *path = env && *env ? env : "build/demo/atmos_demo.nc";
    struct stat st;
    if (stat(path, &st) != 0) {
        print_message("demo dataset %s not built; skipped\n", path);
        skip();
    }
    char abs[4096];
    if (!realpath(path, abs))
        fail();
    dataset *ds;
    sp_err err;
    assert_int_equal(dataset_open_netcdf(abs, "atmos_demo.nc", &ds, &err), 0);
    assert_string_equal(ds->format, "netCDF-4");
    const char *dn[] = {"time", "lev", "lat", "lon"};
    const size_t dl[] = {8, 32, 64, 64};
    expect_dims(ds, dn, dl, 4);
    assert_true(ds->dims[0].unlimited);
    const char *rn[] = {"T", "WSPD", "QVAPOR"};
    expect_renderable(ds, rn, 3);
    assert_int_equal(ds->nt, 8);
    assert_string_equal(ds->time_units, "hours since 2026-01-01 00:00:00");
    expect_time_values(abs, "time", ds);
    bool found_conventions = false;
    for (int i = 0; i < ds->ngattrs; i++)
        if (strcmp(ds->gattrs[i].name, "Conventions") == 0)
            found_conventions = strcmp(ds->gattrs[i].value, "CF-1.8") == 0;
    assert_true(found_conventions);

    /* WSPD: packed short; physical = raw * scale_factor + add_offset, with
     * the attributes read here with libnetcdf. */
    int ncid, wid;
    float scale, offset;
    NC_OK(nc_open(abs, NC_NOWRITE, &ncid));
    NC_OK(nc_inq_varid(ncid, "WSPD", &wid));
    NC_OK(nc_get_att_float(ncid, wid, "scale_factor", &scale));
    NC_OK(nc_get_att_float(ncid, wid, "add_offset", &offset));
    NC_OK(nc_close(ncid));
    double *val;
    bool *fill;
    size_t step = 32 * 64 * 64;
    assert_int_equal(ncdump_values(abs, "WSPD", &val, &fill), 8 * step);
    for (size_t i = 0; i < 8 * step; i++)
        val[i] = val[i] * (double)scale + (double)offset;
    vcache_release(cache, load_and_compare(ds, "WSPD", 2, slice_stats(val, fill, 2 * step, step, NULL, 0)));
    free(val);
    free(fill);

    /* QVAPOR: missing exactly below the terrain (lev km * 1000 < HGT m). */
    double *lev, *hgt;
    bool *f1, *f2;
    assert_int_equal(ncdump_values(abs, "lev", &lev, &f1), 32);
    assert_int_equal(ncdump_values(abs, "HGT", &hgt, &f2), 64 * 64);
    size_t below = 0;
    for (size_t k = 0; k < 32; k++)
        for (size_t i = 0; i < 64 * 64; i++)
            below += lev[k] * 1000.0 < hgt[i];
    assert_true(below > 0);
    int qi = dataset_find_var(ds, "QVAPOR");
    volume *q;
    assert_int_equal(dataset_load(ds, qi, 5, cache, &q, &err), 0);
    assert_int_equal(q->nmissing, below);
    /* 0.5 degree steps across; levels scaled so the box is a quarter as
     * high as it is wide (GEO_HEIGHT_FRACTION), not 0.5 km per 0.5 degree */
    assert_true(q->spacing[0] == 0.5 && q->spacing[1] == 0.5);
    assert_close(q->spacing[2], 0.25 * 63 * 0.5 / 31.0);
    vcache_release(cache, q);
    free(lev);
    free(hgt);
    free(f1);
    free(f2);
    dataset_close(ds);
}

/* ------------------------------------------------- the one open */
static void write_bytes(const char *path, unsigned char first, size_t n)
{
    FILE *f = fopen(path, "wb");
    assert_non_null(f);
    for (size_t i = 0; i < n; i++)
        fputc(first + (int)i, f);
    fclose(f);
}

/* The file is opened once, at OPEN (ds_open_file): a symbolic link made on
 * the resolved path after its check (a directory or the file itself) is
 * refused, and a file renamed over the name later is never read: loads
 * read the bytes that were opened. */
static void test_opened_once_by_descriptor(void **state)
{
    (void)state;
    char dir[2048], path[4096], link[2048], via[4096], last[4096], other[4096];
    sp_err err;
    dataset *ds = NULL;
    snprintf(dir, sizeof dir, "%s/real", scratch);
    assert_int_equal(mkdir(dir, 0755), 0);
    snprintf(path, sizeof path, "%s/a.raw", dir);
    write_bytes(path, 0, 8);
    snprintf(link, sizeof link, "%s/link", scratch);
    assert_int_equal(symlink(dir, link), 0);
    snprintf(via, sizeof via, "%s/a.raw", link);
    assert_int_equal(dataset_open_raw(via, "a.raw", 2, 2, 2, "uint8", &ds, &err), SP_FORBIDDEN);
    assert_string_equal(err.text, "a.raw: a symbolic link was made on its path");
    assert_null(ds);
    assert_int_equal(dataset_open_netcdf(via, "a.nc", &ds, &err), SP_FORBIDDEN);
    assert_string_equal(err.text, "a.nc: a symbolic link was made on its path");
    snprintf(last, sizeof last, "%s/b.raw", dir);
    assert_int_equal(symlink(path, last), 0);
    assert_int_equal(dataset_open_raw(last, "b.raw", 2, 2, 2, "uint8", &ds, &err), SP_FORBIDDEN);
    assert_string_equal(err.text, "b.raw: a symbolic link was made on its path");
    assert_null(ds);

    assert_int_equal(dataset_open_raw(path, "a.raw", 2, 2, 2, "uint8", &ds, &err), 0);
    snprintf(other, sizeof other, "%s/c.raw", dir);
    write_bytes(other, 100, 8);
    assert_int_equal(rename(other, path), 0);
    vcache_release(cache, load_and_compare(ds, "value", 0, (stats){0.0, 7.0, 8}));
    dataset_close(ds);
    /* A new OPEN opens the new file. */
    assert_int_equal(dataset_open_raw(path, "a.raw", 2, 2, 2, "uint8", &ds, &err), 0);
    vcache_release(cache, load_and_compare(ds, "value", 0, (stats){100.0, 107.0, 8}));
    dataset_close(ds);
}

int main(int argc, char **argv)
{
    nc_reader_entry(argc, argv); /* a reader process started by the tests (nc_reader.h) */
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_wrf),
        cmocka_unit_test(test_ncep),
        cmocka_unit_test(test_iris),
        cmocka_unit_test(test_minc),
        cmocka_unit_test(test_raw_bricks),
        cmocka_unit_test(test_open_errors),
        cmocka_unit_test(test_classic_variants_truncation),
        cmocka_unit_test(test_raw_errors),
        cmocka_unit_test(test_load_errors),
        cmocka_unit_test(test_cache_id_follows_changes),
        cmocka_unit_test(test_attribute_text),
        cmocka_unit_test(test_axes_and_positions),
        cmocka_unit_test(test_concurrent_loads),
        cmocka_unit_test(test_demo_dataset),
        cmocka_unit_test(test_opened_once_by_descriptor),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
