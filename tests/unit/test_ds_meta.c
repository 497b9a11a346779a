/* The metadata message (server/data/ds_meta.c) the reader sends the daemon
 * instead of the daemon reading the file's header again: a message decodes
 * to the dataset it was made from (its re-encoding is the same bytes, for
 * netCDF files of every kind in ../shared/data), and the decoder, which
 * reads what a process that parsed hostile bytes sent, refuses every
 * truncation, every index out of range and every size that disagrees with
 * its dimension, and never accepts a flipped byte that breaks what the
 * daemon assumes. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>
#include <sys/stat.h>

#include "server/data/dataset.h"
#include "server/data/dataset_internal.h"
#include "server/data/ds_meta.h"
#include "server/data/nc_reader.h"
#include "tests/unit/ds_test_util.h"

static char scratch[1024];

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

/* An empty dataset to decode into, as format_netcdf.c makes one. */
static dataset *blank(void)
{
    struct stat st;
    memset(&st, 0, sizeof st);
    dataset *ds = NULL;
    sp_err err;
    assert_int_equal(ds_new("m.nc", "/nowhere/m.nc", &st, &ds, &err), 0);
    return ds;
}

static int decode(const unsigned char *buf, size_t len, sp_err *err)
{
    dataset *ds = blank();
    int rc = ds_meta_decode(ds, buf, len, err);
    dataset_close(ds);
    return rc;
}

static void test_round_trip(void **state)
{
    (void)state;
    static const char *files[] = {"wrf-python_ci_test_file.nc", "geocat_NCEP_06_climo.nc",
                                  "nibabel_minc1_4d.mnc", "iris_small_theta_colpex.nc"};
    for (size_t f = 0; f < sizeof files / sizeof files[0]; f++) {
        char path[4096];
        shared_path(files[f], path, sizeof path);
        dataset *ds = NULL;
        sp_err err;
        int rc = dataset_open_netcdf(path, files[f], &ds, &err);
        if (rc)
            fail_msg("open %s: %d %s", files[f], rc, err.text);
        unsigned char *a, *b;
        size_t alen, blen;
        assert_int_equal(ds_meta_encode(ds, &a, &alen), 0);
        dataset *copy = blank();
        assert_int_equal(ds_meta_decode(copy, a, alen, &err), 0);
        assert_int_equal(ds_meta_encode(copy, &b, &blen), 0);
        assert_int_equal(alen, blen);
        assert_memory_equal(a, b, alen);
        /* A few fields by name, as the rest of the daemon reads them. */
        assert_int_equal(copy->ndims, ds->ndims);
        assert_int_equal(copy->nvars, ds->nvars);
        assert_int_equal(copy->nt, ds->nt);
        assert_string_equal(copy->format, ds->format);
        for (int v = 0; v < ds->nvars; v++) {
            assert_string_equal(copy->vars[v].name, ds->vars[v].name);
            assert_int_equal(copy->vars[v].nx, ds->vars[v].nx);
            assert_int_equal(copy->vars[v].nattrs, ds->vars[v].nattrs);
        }
        for (size_t t = 0; t < ds->nt; t++)
            assert_true(copy->time_values[t] == ds->time_values[t]);
        assert_int_equal(copy->time_ref.ok, ds->time_ref.ok);
        free(a);
        free(b);
        dataset_close(copy);
        dataset_close(ds);
    }
}

/* A raw brick's dataset (3 dims, 1 variable), to make messages from. */
static dataset *brick(void)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/b.raw", scratch);
    FILE *f = fopen(path, "wb");
    assert_non_null(f);
    for (int i = 0; i < 2 * 3 * 4; i++)
        fputc(i, f);
    fclose(f);
    dataset *ds = NULL;
    sp_err err;
    assert_int_equal(dataset_open_raw(path, "b.raw", 2, 3, 4, "uint8", &ds, &err), 0);
    return ds;
}

static void expect_refused(dataset *ds, const char *what)
{
    unsigned char *m;
    size_t len;
    assert_int_equal(ds_meta_encode(ds, &m, &len), 0);
    sp_err err;
    assert_int_equal(decode(m, len, &err), SP_INTERNAL);
    char want[256];
    snprintf(want, sizeof want, "m.nc: the reader sent damaged metadata (%s)", what);
    assert_string_equal(err.text, want);
    free(m);
}

static void test_inconsistent_messages_are_refused(void **state)
{
    (void)state;
    dataset *ds = brick();
    ds_var *v = &ds->vars[0];
    v->dimids[1] = 3; /* one past the dimensions */
    expect_refused(ds, "a variable's dimension");
    v->dimids[1] = -1;
    expect_refused(ds, "a variable's dimension");
    v->dimids[1] = 1;
    v->nx = 3; /* its x dimension has 2 */
    expect_refused(ds, "a variable's size");
    v->nx = 2;
    v->axis_pos[2] = v->axis_pos[1]; /* two axes on one dimension */
    expect_refused(ds, "a variable's axis position");
    v->axis_pos[2] = 0;
    v->time_pos = 1; /* not the time dimension (there is none) */
    expect_refused(ds, "a variable's time position");
    v->time_pos = -1;
    ds->time_dim = 3;
    expect_refused(ds, "the time dimension");
    ds->time_dim = -1;
    ds->dim_step[0] = -1;
    expect_refused(ds, "a dimension's step");
    ds->dim_step[0] = 0;
    /* As made, it decodes. */
    unsigned char *m;
    size_t len;
    assert_int_equal(ds_meta_encode(ds, &m, &len), 0);
    sp_err err;
    assert_int_equal(decode(m, len, &err), 0);
    /* A text longer than its field: the format's length word (after the
     * 4-byte magic) says 32 bytes; a count beyond the message. */
    uint32_t n32 = 32;
    memcpy(m + 4, &n32, sizeof n32);
    assert_int_equal(decode(m, len, &err), SP_INTERNAL);
    assert_string_equal(err.text, "m.nc: the reader sent damaged metadata (the format)");
    free(m);
    dataset_close(ds);
}

/* Every proper prefix is refused (and, under the sanitizers, read within
 * its bounds); so is a byte more. */
static void test_truncated_messages_are_refused(void **state)
{
    (void)state;
    char path[4096];
    shared_path("wrf-python_ci_test_file.nc", path, sizeof path);
    dataset *ds = NULL;
    sp_err err;
    assert_int_equal(dataset_open_netcdf(path, "wrf.nc", &ds, &err), 0);
    unsigned char *m;
    size_t len;
    assert_int_equal(ds_meta_encode(ds, &m, &len), 0);
    /* Each prefix in a buffer of its own size: an over-read is the
     * sanitizers' to see. */
    size_t step = len / 3000 + 1;
    for (size_t cut = 0; cut < len; cut += (cut < 256 ? 1 : step)) {
        unsigned char *p = malloc(cut ? cut : 1);
        memcpy(p, m, cut);
        assert_int_equal(decode(p, cut, &err), SP_INTERNAL);
        assert_non_null(strstr(err.text, "the reader sent damaged metadata"));
        free(p);
    }
    unsigned char *longer = malloc(len + 1);
    memcpy(longer, m, len);
    longer[len] = 0;
    assert_int_equal(decode(longer, len + 1, &err), SP_INTERNAL);
    assert_string_equal(err.text, "m.nc: the reader sent damaged metadata (bytes after its end)");
    free(longer);
    free(m);
    dataset_close(ds);
}

static uint64_t xorshift(uint64_t *s)
{
    *s ^= *s >> 12;
    *s ^= *s << 25;
    *s ^= *s >> 27;
    return *s * 2685821657736338717ULL;
}

/* Bytes flipped at random: what decodes still holds every index in range
 * and every size equal to its dimension's length, checked here from the
 * decoded fields themselves. */
static void test_flipped_bytes_never_break_the_invariants(void **state)
{
    (void)state;
    char path[4096];
    shared_path("geocat_NCEP_06_climo.nc", path, sizeof path);
    dataset *ds = NULL;
    sp_err err;
    assert_int_equal(dataset_open_netcdf(path, "ncep.nc", &ds, &err), 0);
    unsigned char *m;
    size_t len;
    assert_int_equal(ds_meta_encode(ds, &m, &len), 0);
    unsigned char *p = malloc(len);
    uint64_t s = 0x243F6A8885A308D3ULL;
    int accepted = 0;
    for (int round = 0; round < 3000; round++) {
        memcpy(p, m, len);
        for (int k = 0; k < 1 + round % 4; k++)
            p[xorshift(&s) % len] ^= (unsigned char)(1u << (xorshift(&s) % 8));
        dataset *d = blank();
        int rc = ds_meta_decode(d, p, len, &err);
        assert_true(rc == 0 || rc == SP_INTERNAL);
        if (rc == 0) {
            accepted++;
            assert_true(d->time_dim >= -1 && d->time_dim < d->ndims);
            for (int v = 0; v < d->nvars; v++) {
                const ds_var *dv = &d->vars[v];
                assert_true(dv->ndims >= 0 && dv->ndims <= 16);
                for (int q = 0; q < dv->ndims; q++)
                    assert_true(dv->dimids[q] >= 0 && dv->dimids[q] < d->ndims);
                const size_t n[3] = {dv->nx, dv->ny, dv->nz};
                for (int a = 0; a < 3; a++) {
                    int q = dv->axis_pos[a];
                    assert_true(q >= -1 && q < dv->ndims);
                    assert_int_equal(n[a], q >= 0 ? d->dims[dv->dimids[q]].len : 1);
                }
            }
        }
        dataset_close(d);
    }
    /* Flips in attribute texts and values are harmless, so some decode. */
    assert_true(accepted > 0);
    free(p);
    free(m);
    dataset_close(ds);
}

int main(int argc, char **argv)
{
    nc_reader_entry(argc, argv); /* a reader process started by the tests (nc_reader.h) */
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_round_trip),
        cmocka_unit_test(test_inconsistent_messages_are_refused),
        cmocka_unit_test(test_truncated_messages_are_refused),
        cmocka_unit_test(test_flipped_bytes_never_break_the_invariants),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
