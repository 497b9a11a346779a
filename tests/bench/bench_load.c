/* make bench: the dataset layer, cache bypassed.
 *
 * For one time step of variables of the WRF file (netCDF-4, deflate) and
 * of the NCEP file (classic), and the demo dataset if it is built: median
 * over N runs (default 20) of
 *   open  - dataset_open_netcdf (all metadata, the time axis);
 *   load  - dataset_load without a cache (the nc_get_vara hyperslab, CF
 *           decoding, statistics);
 *   total - open + load + close, what a cold OPEN + VAR costs the server;
 *   next  - a load of the next time step on the open dataset (what TIME
 *           costs once the dataset's reader process runs: nc_reader.h);
 * and the bytes of that hyperslab as stored (nx*ny*nz*element size) next
 * to the file size, to show that only the one step is read; for a chunked
 * netCDF-4 variable also the bytes of the chunks HDF5 must inflate to get
 * it (a chunk holding several time steps is inflated whole).
 *
 *     build/bench/bench_load [--runs N]
 *
 * The open includes starting the dataset's reader process; back to back,
 * the spare reader started by the previous run may not be ready yet.
 *
 * Data folder: $SPLATD_SHARED_DATA, else ../shared/data; demo:
 * $SPLATD_DEMO, else build/demo/atmos_demo.nc. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include <netcdf.h>

#include "server/data/dataset.h"
#include "server/data/nc_reader.h"
#include "shared/timing.h"
#include "tests/bench/bench_common.h"

static size_t elem_size(const char *type_name)
{
    static const struct {
        const char *name;
        size_t size;
    } sizes[] = {{"byte", 1}, {"ubyte", 1}, {"short", 2}, {"ushort", 2}, {"int", 4}, {"uint", 4},
                 {"float", 4}, {"int64", 8}, {"uint64", 8}, {"double", 8}};
    for (size_t i = 0; i < sizeof sizes / sizeof sizes[0]; i++)
        if (strcmp(sizes[i].name, type_name) == 0)
            return sizes[i].size;
    return 0;
}

/* Uncompressed bytes of the chunks that the hyperslab of var at t touches
 * (0 for contiguous storage: then exactly the hyperslab is read). */
static size_t chunk_bytes(const char *path, const ds_var *dv, size_t t, size_t es)
{
    int ncid, storage;
    size_t chunks[NC_MAX_VAR_DIMS];
    size_t total = 0;
    if (nc_open(path, NC_NOWRITE, &ncid) != NC_NOERR)
        return 0;
    if (nc_inq_var_chunking(ncid, dv->varid, &storage, chunks) == NC_NOERR && storage == NC_CHUNKED) {
        total = es;
        for (int p = 0; p < dv->ndims; p++) {
            size_t start = p == dv->time_pos ? t : 0, count = 1;
            if (p == dv->axis_pos[0])
                count = dv->nx;
            else if (p == dv->axis_pos[1])
                count = dv->ny;
            else if (p == dv->axis_pos[2])
                count = dv->nz;
            size_t n = (start + count - 1) / chunks[p] - start / chunks[p] + 1;
            total *= n * chunks[p];
        }
    }
    nc_close(ncid);
    return total;
}

static int bench(const char *path, const char *label, const char *var, size_t t, int runs)
{
    struct stat st;
    if (stat(path, &st) != 0) {
        printf("%-28s %-8s skipped (no %s)\n", label, var, path);
        return 0;
    }
    double *open_ms = malloc((size_t)runs * sizeof *open_ms);
    double *load_ms = malloc((size_t)runs * sizeof *load_ms);
    double *total_ms = malloc((size_t)runs * sizeof *total_ms);
    double *next_ms = malloc((size_t)runs * sizeof *next_ms);
    if (!open_ms || !load_ms || !total_ms || !next_ms)
        return -1;
    size_t hyperslab = 0, voxels = 0, inflated = 0;
    float lo = 0, hi = 0;
    for (int r = 0; r < runs; r++) {
        sp_err err;
        dataset *ds;
        volume *v;
        double t0 = now_ms();
        if (dataset_open_netcdf(path, label, &ds, &err)) {
            fprintf(stderr, "bench_load: %s: %s\n", path, err.text);
            return -1;
        }
        double t1 = now_ms();
        int vi = dataset_find_var(ds, var);
        if (vi < 0 || dataset_load(ds, vi, t, NULL, &v, &err)) {
            fprintf(stderr, "bench_load: %s %s: %s\n", path, var, vi < 0 ? "no such variable" : err.text);
            dataset_close(ds);
            return -1;
        }
        double t2 = now_ms();
        const ds_var *dv = &ds->vars[vi];
        voxels = dv->nx * dv->ny * dv->nz;
        hyperslab = voxels * elem_size(dv->type_name);
        if (r == 0)
            inflated = chunk_bytes(path, dv, t, elem_size(dv->type_name));
        lo = v->min;
        hi = v->max;
        vcache_release(NULL, v);
        double t3 = now_ms();
        size_t nt = dv->time_pos >= 0 ? dv->nt : 1;
        if (dataset_load(ds, vi, (t + 1) % nt, NULL, &v, &err)) {
            fprintf(stderr, "bench_load: %s %s: %s\n", path, var, err.text);
            dataset_close(ds);
            return -1;
        }
        double t4 = now_ms();
        next_ms[r] = t4 - t3;
        vcache_release(NULL, v);
        dataset_close(ds);
        double close_ms = now_ms() - t4;
        open_ms[r] = t1 - t0;
        load_ms[r] = t2 - t1;
        total_ms[r] = t3 - t0 + close_ms;
    }
    printf("%-28s %-8s t=%zu  open %7.3f ms  load %7.3f ms  total %7.3f ms  next %7.3f ms  "
           "hyperslab %zu bytes (%zu voxels) of a %lld-byte file",
           label, var, t, median(open_ms, runs), median(load_ms, runs), median(total_ms, runs),
           median(next_ms, runs), hyperslab, voxels, (long long)st.st_size);
    if (inflated)
        printf(", chunks inflated %zu bytes", inflated);
    printf("  range %.6g..%.6g\n", (double)lo, (double)hi);
    free(open_ms);
    free(load_ms);
    free(total_ms);
    free(next_ms);
    return 0;
}

int main(int argc, char **argv)
{
    nc_reader_entry(argc, argv); /* a reader process started by the benchmark (nc_reader.h) */
    int runs = 20;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--runs") == 0 && i + 1 < argc)
            runs = atoi(argv[++i]);
        else {
            fprintf(stderr, "usage: bench_load [--runs N]\n");
            return 2;
        }
    }
    if (runs < 1)
        runs = 1;
    const char *data = data_dir();
    const char *demo = getenv("SPLATD_DEMO");
    if (!demo || !*demo)
        demo = "build/demo/atmos_demo.nc";
    char wrf[4096], ncep[4096];
    snprintf(wrf, sizeof wrf, "%s/wrf-python_ci_test_file.nc", data);
    snprintf(ncep, sizeof ncep, "%s/geocat_NCEP_06_climo.nc", data);

    printf("bench_load: medians of %d runs, cache bypassed\n", runs);
    int rc = 0;
    rc |= bench(wrf, "wrf-python_ci_test_file.nc", "T", 1, runs);
    rc |= bench(wrf, "wrf-python_ci_test_file.nc", "QVAPOR", 1, runs);
    rc |= bench(ncep, "geocat_NCEP_06_climo.nc", "T", 0, runs);
    rc |= bench(demo, "atmos_demo.nc", "T", 4, runs);
    rc |= bench(demo, "atmos_demo.nc", "WSPD", 4, runs);
    return rc ? 1 : 0;
}
