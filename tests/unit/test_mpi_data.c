/* Each MPI rank reads only its blocks (server/parallel/mpi_data.h,
 * docs/parallel.md "Each rank reads its blocks"), without MPI: the slices
 * a rank needs for a plan, the plan's wire format, and dataset_load_slab,
 * whose slices must be the very voxels of the whole volume dataset_load_sel
 * decodes (the file's orientation, FLIP and a preview's stride applied),
 * for netCDF (nc_get_vara / nc_get_vars in the reader process) and raw
 * bricks (pread of the rows). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "ds_test_util.h"
#include "server/data/dataset.h"
#include "server/data/nc_reader.h"
#include "server/parallel/mpi_data.h"
#include "server/parallel/transport.h"

/* A plan of nb slabs along axis 2 of a 10 x 10 x n volume, given their
 * bounds (nb + 1 of them), workers and counts. */
static void make_plan(block_plan *plan, int n, int nb, const int *cut, const int *worker,
                      const uint64_t *count, int nworkers)
{
    sp_err err = {0};
    memset(plan, 0, sizeof *plan);
    assert_int_equal(assign_plan_reserve(plan, nb, nworkers, &err), 0);
    plan->axis = 2;
    plan->ax_row = 1;
    plan->nworkers = nworkers;
    plan->nblocks = nb;
    for (int b = 0; b < nb; b++) {
        plan->lo[b][0] = plan->lo[b][1] = 0;
        plan->hi[b][0] = plan->hi[b][1] = 10;
        plan->lo[b][2] = cut[b];
        plan->hi[b][2] = cut[b + 1];
        plan->row0[b] = 0;
        plan->row1[b] = 10;
        plan->worker[b] = worker[b];
        plan->count[b] = count[b];
    }
    (void)n;
}

/* The home slabs the ranks count the plans' counts from: consecutive,
 * covering [0, nz) once, every inner cut a multiple of 4 (a coarse
 * slice of level 2 is one rank's), about nz / N each; with rank 0 only
 * serving, over ranks 1..N-1, rank 0 owning none. */
static void test_home_ranges(void **state)
{
    (void)state;
    static const int nzs[] = {1, 3, 4, 17, 33, 64, 100, 257, 4096};
    for (size_t i = 0; i < sizeof nzs / sizeof *nzs; i++)
        for (int nranks = 1; nranks <= 16; nranks++)
            for (int first = 0; first < 2 && first < nranks; first++) {
                const int nz = nzs[i], n = nranks - first;
                int at = 0;
                for (int r = 0; r < nranks; r++) {
                    int lo, hi;
                    mpi_data_home_range(nz, r, nranks, first, &lo, &hi);
                    if (r < first) {
                        /* rank 0 only serving owns nothing */
                        assert_int_equal(hi, lo);
                        continue;
                    }
                    assert_int_equal(lo, at);
                    assert_true(hi >= lo);
                    if (r < nranks - 1)
                        assert_int_equal(hi % 4, 0);
                    /* within one coarse slice of the even share */
                    const double share = (double)nz * (r - first + 1) / n;
                    if (r < nranks - 1)
                        assert_true(hi <= share + 1e-9 && hi > share - 4);
                    at = hi;
                }
                assert_int_equal(at, nz);
            }
}

static void test_need(void **state)
{
    (void)state;
    block_plan plan;
    /* 40 slices in 4 slabs of 10, worker k % 4; blocks 0 and 2 on rank 0
     * of 2, 1 and 3 on rank 1 */
    const int cut[] = {0, 10, 20, 30, 40}, worker[] = {0, 1, 2, 3};
    const uint64_t count[] = {5, 5, 5, 5};
    make_plan(&plan, 40, 4, cut, worker, count, 4);
    int runs[4][2];
    assert_int_equal(mpi_data_need(&plan, 0, 40, 0, 2, 0, runs), 2);
    assert_int_equal(runs[0][0], 0); /* no ghost below the volume */
    assert_int_equal(runs[0][1], 11);
    assert_int_equal(runs[1][0], 19);
    assert_int_equal(runs[1][1], 31);
    assert_int_equal(mpi_data_need(&plan, 0, 40, 1, 2, 0, runs), 2);
    assert_int_equal(runs[0][0], 9);
    assert_int_equal(runs[0][1], 21);
    assert_int_equal(runs[1][0], 29);
    assert_int_equal(runs[1][1], 40); /* none above it either */
    /* four ranks: one slab each */
    assert_int_equal(mpi_data_need(&plan, 0, 40, 2, 4, 0, runs), 1);
    assert_int_equal(runs[0][0], 19);
    assert_int_equal(runs[0][1], 31);
    /* the plan of a level of detail 1 (coarse slices, 2 fine each, of a
     * fine volume of 79 slices): runs in fine slices, on even bounds, the
     * last at the volume's end */
    assert_int_equal(mpi_data_need(&plan, 1, 79, 1, 2, 0, runs), 2);
    assert_int_equal(runs[0][0], 18);
    assert_int_equal(runs[0][1], 42);
    assert_int_equal(runs[1][0], 58);
    assert_int_equal(runs[1][1], 79);
    /* one rank: the blocks meet, one run; a rank without blocks: none */
    assert_int_equal(mpi_data_need(&plan, 0, 40, 0, 1, 0, runs), 1);
    assert_int_equal(runs[0][0], 0);
    assert_int_equal(runs[0][1], 40);
    assert_int_equal(mpi_data_need(&plan, 0, 40, 5, 6, 0, runs), 0);
    /* rank 0 only serving (first rank 1): 3 ranks, workers 0..3 on ranks
     * 1, 2, 1, 2; rank 0 reads nothing */
    assert_int_equal(mpi_data_need(&plan, 0, 40, 0, 3, 1, runs), 0);
    assert_int_equal(mpi_data_need(&plan, 0, 40, 1, 3, 1, runs), 2);
    assert_int_equal(runs[0][0], 0);
    assert_int_equal(runs[0][1], 11);
    assert_int_equal(runs[1][0], 19);
    assert_int_equal(runs[1][1], 31);
    assert_int_equal(mpi_data_need(&plan, 0, 40, 2, 3, 1, runs), 2);
    assert_int_equal(runs[0][0], 9);
    assert_int_equal(runs[0][1], 21);
    assert_int_equal(runs[1][0], 29);
    assert_int_equal(runs[1][1], 40);
    /* 2 ranks: rank 1 runs every worker, the blocks meet in one run */
    assert_int_equal(mpi_data_need(&plan, 0, 40, 0, 2, 1, runs), 0);
    assert_int_equal(mpi_data_need(&plan, 0, 40, 1, 2, 1, runs), 1);
    assert_int_equal(runs[0][0], 0);
    assert_int_equal(runs[0][1], 40);
    /* the mapping itself: worker w on rank first + w % (nranks - first) */
    assert_int_equal(transport_worker_rank(5, 4, 0), 1);
    assert_int_equal(transport_worker_rank(5, 4, 1), 3);
    assert_int_equal(transport_worker_rank(3, 4, 1), 1);
    assert_int_equal(transport_worker_rank(7, 2, 1), 1);
    assign_plan_free(&plan);
    /* empty blocks are dropped for the frame: not read */
    const uint64_t sparse[] = {5, 0, 5, 0};
    make_plan(&plan, 40, 4, cut, worker, sparse, 4);
    assert_int_equal(mpi_data_need(&plan, 0, 40, 1, 2, 0, runs), 0);
    assert_int_equal(mpi_data_need(&plan, 0, 40, 0, 2, 0, runs), 2);
    assign_plan_free(&plan);
}

static void test_plan_wire(void **state)
{
    (void)state;
    block_plan plan, back;
    const int cut[] = {0, 3, 7, 7, 12}, worker[] = {2, 0, 1, 2};
    const uint64_t count[] = {9, 0, 70000000000ull, 1};
    make_plan(&plan, 12, 4, cut, worker, count, 3);
    plan.row0[2] = 4; /* a shared slice */
    plan.row1[2] = 6;
    unsigned char *buf;
    size_t len;
    sp_err err = {0};
    assert_int_equal(mpi_data_plan_pack(&plan, 1, -2.5f, 7.25f, &buf, &len, &err), 0);
    memset(&back, 0, sizeof back);
    int level;
    float lo, hi;
    assert_int_equal(mpi_data_plan_unpack(buf, len, &back, &level, &lo, &hi, &err), 0);
    assert_int_equal(level, 1);
    assert_true(lo == -2.5f && hi == 7.25f);
    assert_int_equal(back.nblocks, 4);
    assert_int_equal(back.axis, 2);
    assert_int_equal(back.nworkers, 3);
    for (int b = 0; b < 4; b++) {
        assert_memory_equal(back.lo[b], plan.lo[b], sizeof plan.lo[b]);
        assert_memory_equal(back.hi[b], plan.hi[b], sizeof plan.hi[b]);
        assert_int_equal(back.row0[b], plan.row0[b]);
        assert_int_equal(back.row1[b], plan.row1[b]);
        assert_int_equal(back.worker[b], plan.worker[b]);
        assert_true(back.count[b] == plan.count[b]);
    }
    assert_true(back.load[2] == 10 && back.load[1] == 70000000000ull && back.load[0] == 0);
    /* malformed: short, a length that does not match, a worker out of range */
    assert_int_equal(mpi_data_plan_unpack(buf, 8, &back, &level, &lo, &hi, &err), SP_BAD_REQUEST);
    assert_int_equal(mpi_data_plan_unpack(buf, len - 1, &back, &level, &lo, &hi, &err),
                     SP_BAD_REQUEST);
    int32_t bad = 7;
    memcpy(buf + len - 16, &bad, sizeof bad); /* the last block's worker */
    assert_int_equal(mpi_data_plan_unpack(buf, len, &back, &level, &lo, &hi, &err), SP_BAD_REQUEST);
    free(buf);
    assign_plan_free(&back);
    assign_plan_free(&plan);
}

/* The slab [lo, hi) along axis equals those slices of the whole. */
static void check_slab(const volume *whole, const volume *s, int axis, int lo, int hi)
{
    int n[3] = {whole->nx, whole->ny, whole->nz};
    int m[3] = {n[0], n[1], n[2]};
    m[axis] = hi - lo;
    assert_int_equal(s->nx, m[0]);
    assert_int_equal(s->ny, m[1]);
    assert_int_equal(s->nz, m[2]);
    size_t bad = 0;
    for (int z = 0; z < m[2]; z++)
        for (int y = 0; y < m[1]; y++)
            for (int x = 0; x < m[0]; x++) {
                int g[3] = {x, y, z};
                g[axis] += lo;
                size_t i = (size_t)x + (size_t)m[0] * ((size_t)y + (size_t)m[1] * z);
                size_t j = (size_t)g[0] + (size_t)n[0] * ((size_t)g[1] + (size_t)n[1] * g[2]);
                if (s->valid[i] != whole->valid[j] ||
                    (whole->valid[j] && memcmp(&s->value[i], &whole->value[j], sizeof(float))))
                    bad++;
            }
    assert_int_equal(bad, 0);
}

static void slabs_of(dataset *ds, int var, const ds_selection *sel, size_t elem)
{
    volume *whole;
    sp_err err = {0};
    assert_int_equal(dataset_load_sel(ds, var, 0, sel, NULL, &whole, &err), 0);
    const int n[3] = {whole->nx, whole->ny, whole->nz};
    for (int a = 0; a < 3; a++) {
        const int cuts[3][2] = {{0, 1}, {n[a] / 3, n[a] / 3 + 5 < n[a] ? n[a] / 3 + 5 : n[a]},
                                {n[a] - 2, n[a]}};
        for (int c = 0; c < 3; c++) {
            volume *s;
            size_t bytes;
            assert_int_equal(dataset_load_slab(ds, var, 0, sel, a, cuts[c][0], cuts[c][1], &s,
                                               &bytes, &err),
                             0);
            check_slab(whole, s, a, cuts[c][0], cuts[c][1]);
            assert_int_equal(bytes, (size_t)s->nx * s->ny * s->nz * elem);
            volume_free(s);
        }
        volume *s;
        size_t bytes;
        assert_int_equal(dataset_load_slab(ds, var, 0, sel, a, 0, n[a] + 1, &s, &bytes, &err),
                         SP_BAD_REQUEST);
        assert_int_equal(dataset_load_slab(ds, var, 0, sel, a, 3, 3, &s, &bytes, &err),
                         SP_BAD_REQUEST);
    }
    volume_free(whole);
}

static void test_slabs_netcdf(void **state)
{
    (void)state;
    char path[4096];
    shared_path("geocat_NCEP_06_climo.nc", path, sizeof path);
    dataset *ds;
    sp_err err = {0};
    assert_int_equal(dataset_open_netcdf(path, "geocat_NCEP_06_climo.nc", &ds, &err), 0);
    int var = dataset_find_var(ds, "T");
    assert_true(var >= 0);
    assert_true(dataset_can_slab(ds, var));
    assert_int_equal(dataset_elem_bytes(ds, var), 4);
    ds_selection sel;
    memset(&sel, 0, sizeof sel);
    slabs_of(ds, var, &sel, 4);
    sel.flip[0] = sel.flip[2] = true;   /* FLIP on top of the file's orientation */
    slabs_of(ds, var, &sel, 4);
    sel.stride = 3;                     /* a preview: nc_get_vars */
    slabs_of(ds, var, &sel, 4);
    dataset_close(ds);
}

static void test_slabs_raw(void **state)
{
    (void)state;
    char path[4096];
    shared_path("walnut_128x96x114_uint16le.raw", path, sizeof path);
    dataset *ds;
    sp_err err = {0};
    assert_int_equal(
        dataset_open_raw(path, "walnut_128x96x114_uint16le.raw", 128, 96, 114, "uint16", &ds, &err), 0);
    assert_int_equal(dataset_elem_bytes(ds, 0), 2);
    ds_selection sel;
    memset(&sel, 0, sizeof sel);
    slabs_of(ds, 0, &sel, 2);
    sel.flip[1] = true;
    sel.stride = 2;
    slabs_of(ds, 0, &sel, 2);
    dataset_close(ds);
}

static void test_minc_is_read_whole(void **state)
{
    (void)state;
    char path[4096];
    shared_path("nibabel_minc1_4d.mnc", path, sizeof path);
    dataset *ds;
    sp_err err = {0};
    if (dataset_open_netcdf(path, "nibabel_minc1_4d.mnc", &ds, &err) != 0)
        fail_msg("cannot open the MINC file: %s", err.text);
    int var = dataset_find_var(ds, "image");
    assert_true(var >= 0);
    if (dataset_find_var(ds, "image-max") >= 0) {
        assert_false(dataset_can_slab(ds, var));
        volume *s;
        size_t bytes;
        assert_int_equal(dataset_load_slab(ds, var, 0, NULL, 2, 0, 1, &s, &bytes, &err),
                         SP_BAD_REQUEST);
    }
    dataset_close(ds);
}

int main(int argc, char **argv)
{
    nc_reader_entry(argc, argv); /* a reader process started by the tests (nc_reader.h) */
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_home_ranges),
        cmocka_unit_test(test_need),
        cmocka_unit_test(test_plan_wire),
        cmocka_unit_test(test_slabs_netcdf),
        cmocka_unit_test(test_slabs_raw),
        cmocka_unit_test(test_minc_is_read_whole),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
