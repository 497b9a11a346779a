/* Time-axis detection on files written here with libnetcdf: the unlimited
 * dimension, a "days since" coordinate on a fixed dimension, axis = "T", a
 * dimension named t, WRF's Times/XTIME, no time at all, and which rule
 * wins when several apply; the calendar attribute and the dates it gives. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>
#include <netcdf.h>

#include "server/data/time_axis.h"
#include "tests/unit/ds_test_util.h"

static char scratch[1024];

#define NC_OK(call) assert_int_equal((call), NC_NOERR)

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

static int create(const char *name, int cmode, char *path)
{
    snprintf(path, 4096, "%s/%s", scratch, name);
    int ncid;
    NC_OK(nc_create(path, cmode | NC_CLOBBER, &ncid));
    return ncid;
}

static void detect(const char *path, time_axis *ta, char *dimname)
{
    int ncid;
    sp_err err;
    NC_OK(nc_open(path, NC_NOWRITE, &ncid));
    assert_int_equal(time_axis_detect(ncid, ta, &err), 0);
    dimname[0] = '\0';
    if (ta->dimid >= 0)
        NC_OK(nc_inq_dimname(ncid, ta->dimid, dimname));
    NC_OK(nc_close(ncid));
}

static void put_text(int ncid, int var, const char *name, const char *value)
{
    NC_OK(nc_put_att_text(ncid, var, name, strlen(value), value));
}

static void test_unlimited_dimension(void **state)
{
    (void)state;
    char path[4096], dim[NC_MAX_NAME + 1];
    int ncid = create("unlim.nc", NC_CLASSIC_MODEL, path);
    int drec, dx, vrec, vdata;
    NC_OK(nc_def_dim(ncid, "rec", NC_UNLIMITED, &drec));
    NC_OK(nc_def_dim(ncid, "x", 3, &dx));
    NC_OK(nc_def_var(ncid, "rec", NC_DOUBLE, 1, &drec, &vrec)); /* no units, no axis */
    int dims[2] = {drec, dx};
    NC_OK(nc_def_var(ncid, "data", NC_FLOAT, 2, dims, &vdata));
    NC_OK(nc_enddef(ncid));
    double recs[5] = {10, 20, 30, 40, 50};
    size_t start = 0, count = 5;
    NC_OK(nc_put_vara_double(ncid, vrec, &start, &count, recs));
    NC_OK(nc_close(ncid));

    time_axis ta;
    detect(path, &ta, dim);
    assert_string_equal(dim, "rec");
    assert_string_equal(ta.rule, "unlimited");
    assert_int_equal(ta.nt, 5);
    for (int i = 0; i < 5; i++)
        assert_true(ta.values[i] == recs[i]);
    assert_string_equal(ta.units, "");
    assert_null(ta.labels);
    time_axis_free(&ta);
}

static void test_days_since_on_fixed_dimension(void **state)
{
    (void)state;
    char path[4096], dim[NC_MAX_NAME + 1];
    int ncid = create("days.nc", NC_CLASSIC_MODEL, path);
    int dd, dz, vd;
    NC_OK(nc_def_dim(ncid, "zz", 2, &dz));
    NC_OK(nc_def_dim(ncid, "obs_date", 3, &dd));
    NC_OK(nc_def_var(ncid, "obs_date", NC_INT, 1, &dd, &vd));
    put_text(ncid, vd, "units", "days since 2000-01-01");
    NC_OK(nc_enddef(ncid));
    int days[3] = {0, 31, 60};
    NC_OK(nc_put_var_int(ncid, vd, days));
    NC_OK(nc_close(ncid));

    time_axis ta;
    detect(path, &ta, dim);
    assert_string_equal(dim, "obs_date");
    assert_string_equal(ta.rule, "coordinate");
    assert_int_equal(ta.nt, 3);
    assert_true(ta.values[1] == 31.0 && ta.values[2] == 60.0);
    assert_string_equal(ta.units, "days since 2000-01-01");
    /* No calendar attribute: standard (2000 is a leap year). */
    assert_string_equal(ta.calendar, "");
    char date[64];
    assert_true(ta.ref.ok);
    assert_true(time_ref_date(&ta.ref, ta.values[2], date, sizeof date));
    assert_string_equal(date, "2000-03-01T00:00:00Z");
    time_axis_free(&ta);
}

/* The values' calendar attribute, as written, decides the dates; one the
 * daemon does not know, or month units, give none. */
static void test_calendar_attribute(void **state)
{
    (void)state;
    static const struct {
        const char *calendar, *units, *want1; /* want1: the date of value 59.5 */
    } cases[] = {
        {"noleap", "days since 2001-01-01", "2001-03-01T12:00:00Z"},
        {"all_leap", "days since 2001-01-01", "2001-02-29T12:00:00Z"},
        {"360_day", "days since 2001-01-01", "2001-02-30T12:00:00Z"},
        {"julian", "days since 1900-01-01", "1900-02-29T12:00:00Z"},
        {"Gregorian", "days since 1900-01-01", "1900-03-01T12:00:00Z"},
        {"lunar", "days since 1900-01-01", NULL},
        {"360_day", "months since 1900-01-01", NULL},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        char path[4096], dim[NC_MAX_NAME + 1], name[32];
        snprintf(name, sizeof name, "cal%zu.nc", i);
        int ncid = create(name, NC_CLASSIC_MODEL, path);
        int dt, vt;
        NC_OK(nc_def_dim(ncid, "time", 2, &dt));
        NC_OK(nc_def_var(ncid, "time", NC_DOUBLE, 1, &dt, &vt));
        put_text(ncid, vt, "units", cases[i].units);
        put_text(ncid, vt, "calendar", cases[i].calendar);
        NC_OK(nc_enddef(ncid));
        double v[2] = {0, 59.5};
        NC_OK(nc_put_var_double(ncid, vt, v));
        NC_OK(nc_close(ncid));

        time_axis ta;
        detect(path, &ta, dim);
        assert_string_equal(ta.calendar, cases[i].calendar);
        char date[64];
        if (cases[i].want1) {
            assert_true(ta.ref.ok);
            assert_true(time_ref_date(&ta.ref, ta.values[1], date, sizeof date));
            assert_string_equal(date, cases[i].want1);
        } else {
            assert_false(ta.ref.ok);
            assert_false(time_ref_date(&ta.ref, ta.values[1], date, sizeof date));
        }
        time_axis_free(&ta);
    }
}

static void test_axis_t(void **state)
{
    (void)state;
    char path[4096], dim[NC_MAX_NAME + 1];
    int ncid = create("axis.nc", NC_NETCDF4, path);
    int ds, vs;
    NC_OK(nc_def_dim(ncid, "step", 4, &ds));
    NC_OK(nc_def_var(ncid, "step", NC_FLOAT, 1, &ds, &vs));
    put_text(ncid, vs, "axis", "T");
    put_text(ncid, vs, "units", "s");
    NC_OK(nc_enddef(ncid));
    float secs[4] = {0.5f, 1.0f, 1.5f, 2.0f};
    NC_OK(nc_put_var_float(ncid, vs, secs));
    NC_OK(nc_close(ncid));

    time_axis ta;
    detect(path, &ta, dim);
    assert_string_equal(dim, "step");
    assert_string_equal(ta.rule, "coordinate");
    assert_int_equal(ta.nt, 4);
    assert_true(ta.values[0] == 0.5 && ta.values[3] == 2.0);
    assert_string_equal(ta.units, "s");
    time_axis_free(&ta);
}

static void test_named_t_without_coordinate(void **state)
{
    (void)state;
    char path[4096], dim[NC_MAX_NAME + 1];
    int ncid = create("named.nc", NC_CLASSIC_MODEL, path);
    int dt, dx;
    NC_OK(nc_def_dim(ncid, "x", 5, &dx));
    NC_OK(nc_def_dim(ncid, "t", 3, &dt));
    NC_OK(nc_close(ncid));

    time_axis ta;
    detect(path, &ta, dim);
    assert_string_equal(dim, "t");
    assert_string_equal(ta.rule, "name");
    assert_int_equal(ta.nt, 3);
    for (int i = 0; i < 3; i++)
        assert_true(ta.values[i] == (double)i);
    assert_string_equal(ta.units, "");
    time_axis_free(&ta);
}

static void test_no_time_axis(void **state)
{
    (void)state;
    char path[4096], dim[NC_MAX_NAME + 1];
    int ncid = create("none.nc", NC_CLASSIC_MODEL, path);
    int d[3], v;
    NC_OK(nc_def_dim(ncid, "z", 2, &d[0]));
    NC_OK(nc_def_dim(ncid, "y", 3, &d[1]));
    NC_OK(nc_def_dim(ncid, "x", 4, &d[2]));
    NC_OK(nc_def_var(ncid, "x", NC_FLOAT, 1, &d[2], &v));
    put_text(ncid, v, "units", "m");
    NC_OK(nc_close(ncid));

    time_axis ta;
    detect(path, &ta, dim);
    assert_int_equal(ta.dimid, -1);
    assert_int_equal(ta.nt, 1);
    assert_string_equal(ta.rule, "none");
    assert_null(ta.values);
    time_axis_free(&ta);
}

/* WRF: dimension Time (fixed), no coordinate variable, XTIME(Time) in
 * "minutes since", labels in char Times(Time, DateStrLen). */
static void test_wrf_times(void **state)
{
    (void)state;
    char path[4096], dim[NC_MAX_NAME + 1];
    int ncid = create("wrf.nc", NC_NETCDF4, path);
    int dt, dl, vtimes, vx;
    NC_OK(nc_def_dim(ncid, "Time", 2, &dt));
    NC_OK(nc_def_dim(ncid, "DateStrLen", 19, &dl));
    int dims[2] = {dt, dl};
    NC_OK(nc_def_var(ncid, "Times", NC_CHAR, 2, dims, &vtimes));
    NC_OK(nc_def_var(ncid, "XTIME", NC_FLOAT, 1, &dt, &vx));
    put_text(ncid, vx, "units", "minutes since 2005-08-28 00:00:00");
    NC_OK(nc_enddef(ncid));
    NC_OK(nc_put_var_text(ncid, vtimes, "2005-08-28_12:00:002005-08-28_15:00:00"));
    float minutes[2] = {720, 900};
    NC_OK(nc_put_var_float(ncid, vx, minutes));
    NC_OK(nc_close(ncid));

    time_axis ta;
    detect(path, &ta, dim);
    assert_string_equal(dim, "Time");
    assert_string_equal(ta.rule, "name");
    assert_int_equal(ta.nt, 2);
    assert_true(ta.values[0] == 720.0 && ta.values[1] == 900.0);
    assert_string_equal(ta.units, "minutes since 2005-08-28 00:00:00");
    assert_string_equal(ta.values_from, "XTIME");
    assert_non_null(ta.labels);
    assert_string_equal(ta.labels[0], "2005-08-28_12:00:00");
    assert_string_equal(ta.labels[1], "2005-08-28_15:00:00");
    char date[64];
    assert_true(time_ref_date(&ta.ref, ta.values[1], date, sizeof date));
    assert_string_equal(date, "2005-08-28T15:00:00Z");
    time_axis_free(&ta);
}

/* A "since" coordinate beats the unlimited dimension, which beats a name. */
static void test_rule_priority(void **state)
{
    (void)state;
    char path[4096], dim[NC_MAX_NAME + 1];
    int ncid = create("prio.nc", NC_NETCDF4, path);
    int drec, dtime, dvt, vvt;
    NC_OK(nc_def_dim(ncid, "rec", NC_UNLIMITED, &drec));
    NC_OK(nc_def_dim(ncid, "time", 2, &dtime));
    NC_OK(nc_def_dim(ncid, "valid_time", 3, &dvt));
    NC_OK(nc_def_var(ncid, "valid_time", NC_DOUBLE, 1, &dvt, &vvt));
    put_text(ncid, vvt, "units", "hours since 2026-01-01 00:00:00");
    NC_OK(nc_close(ncid));
    time_axis ta;
    detect(path, &ta, dim);
    assert_string_equal(dim, "valid_time");
    time_axis_free(&ta);

    ncid = create("prio2.nc", NC_NETCDF4, path);
    NC_OK(nc_def_dim(ncid, "time", 2, &dtime));
    NC_OK(nc_def_dim(ncid, "rec", NC_UNLIMITED, &drec));
    NC_OK(nc_close(ncid));
    detect(path, &ta, dim);
    assert_string_equal(dim, "rec");
    assert_string_equal(ta.rule, "unlimited");
    assert_int_equal(ta.nt, 0); /* no records written */
    time_axis_free(&ta);
}

static void test_since_units_grammar(void **state)
{
    (void)state;
    assert_true(time_units_is_since("hours since 2026-01-01 00:00:00"));
    assert_true(time_units_is_since("days  since 1-1-1"));
    assert_true(time_units_is_since("Seconds SINCE 1970-01-01T00:00:00Z"));
    assert_false(time_units_is_since("since 2000"));
    assert_false(time_units_is_since("days since "));
    assert_false(time_units_is_since("degrees_north"));
    assert_false(time_units_is_since("months"));
    assert_false(time_units_is_since(""));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_unlimited_dimension),
        cmocka_unit_test(test_days_since_on_fixed_dimension),
        cmocka_unit_test(test_calendar_attribute),
        cmocka_unit_test(test_axis_t),
        cmocka_unit_test(test_named_t_without_coordinate),
        cmocka_unit_test(test_no_time_axis),
        cmocka_unit_test(test_wrf_times),
        cmocka_unit_test(test_rule_priority),
        cmocka_unit_test(test_since_units_grammar),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
