/* Fuzz harness: the netCDF/HDF5 open path OPEN takes (docs/testing.md,
 * "Fuzzing").  Each input is written to a file in a temp data root and
 * opened with dataset_open_netcdf, which first has a reader process
 * (server/data/nc_reader.c) open it and read its metadata, then reads the
 * metadata itself; then the first and the last time step of up to two
 * renderable variables are loaded through that reader with dataset_load
 * (CF decoding, the cache's budget), the volumes' values are read, and the
 * dataset is closed.  An error must carry a protocol code and a text.
 *
 * The reader process is this executable again (it is where libnetcdf and
 * HDF5 meet the hostile bytes first); a crash there is the daemon's
 * expected 400 "damaged netCDF file", so only what reaches the daemon side
 * (the metadata it re-reads, the reader's replies, the decoded volume) can
 * fail this harness. */
#include <signal.h>

#include "server/data/dataset.h"
#include "server/data/nc_reader.h"
#include "server/data/vcache.h"
#include "server/data/volume.h"
#include "shared/log.h"
#include "tests/fuzz/fuzz_util.h"

/* The daemon's own bound on a volume is the cache budget (--cache-mb; 413
 * above it): a small one keeps each input fast. */
#define CACHE_BYTES (8u << 20)
#define MAX_LOADS 2

static char root_dir[512];
static char file_path[600];
static vcache *cache;
static unsigned long serial;

static void remove_tree(void)
{
    fuzz_empty_dir(root_dir);
    rmdir(root_dir);
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    /* A reader process started by the harness (nc_reader.h): libFuzzer
     * calls this before it reads the arguments. */
    nc_reader_entry(*argc, *argv);
    log_set_level(getenv("FUZZ_VERBOSE") ? LOG_INFO : LOG_ERROR);
    /* The reader's bound (nc_reader.h): a file that makes libnetcdf loop
     * costs this much per input. */
    setenv("SPLATD_READER_TIMEOUT", "3", 0);
    signal(SIGPIPE, SIG_IGN);
    fuzz_mkdtemp(root_dir, sizeof root_dir, "nc");
    atexit(remove_tree);
    cache = vcache_new(CACHE_BYTES);
    if (!cache)
        fuzz_die("vcache_new");
    nc_reader_prestart();
    return 0;
}

static void check_err(int rc, const sp_err *err)
{
    static const int codes[] = {400, 401, 403, 404, 409, 413, 500, 503};
    bool known = false;
    for (size_t i = 0; i < sizeof codes / sizeof codes[0]; i++)
        known |= rc == codes[i];
    if (!known || !err->text[0]) {
        fprintf(stderr, "fuzz_netcdf: error %d without a protocol code or text: '%s'\n", rc,
                err->text);
        abort();
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    /* A new name each time: the cache key and the reader's identity
     * include the file, and a stale entry must not answer for new bytes. */
    char rel[64];
    snprintf(rel, sizeof rel, "input-%lu.nc", ++serial);
    snprintf(file_path, sizeof file_path, "%s/%s", root_dir, rel);
    if (fuzz_write_file(file_path, data, size) != 0)
        fuzz_die("cannot write the input file");

    dataset *ds = NULL;
    sp_err err = {0};
    int rc = dataset_open_netcdf(file_path, rel, &ds, &err);
    if (getenv("FUZZ_VERBOSE"))
        fprintf(stderr, "fuzz_netcdf: open: %d %s\n", rc, rc ? err.text : (ds ? ds->format : ""));
    if (rc) {
        check_err(rc, &err);
    } else {
        int loads = 0;
        for (int v = 0; v < ds->nvars && loads < MAX_LOADS; v++) {
            if (!ds->vars[v].renderable)
                continue;
            loads++;
            size_t nt = ds->vars[v].nt;
            size_t ts[2] = {0, nt ? nt - 1 : 0};
            for (int k = 0; k < (nt > 1 ? 2 : 1); k++) {
                volume *vol = NULL;
                sp_err lerr = {0};
                int lrc = dataset_load(ds, v, ts[k], cache, &vol, &lerr);
                if (lrc) {
                    check_err(lrc, &lerr);
                    continue;
                }
                /* Touch every value, so that a short volume is caught. */
                size_t n = (size_t)vol->nx * (size_t)vol->ny * (size_t)vol->nz;
                volatile float sum = 0;
                volatile unsigned nvalid = 0;
                for (size_t i = 0; i < n; i += 7) {
                    sum += vol->value[i];
                    nvalid += vol->valid[i];
                }
                (void)sum;
                (void)nvalid;
                if (n && (vol->value[n - 1] != vol->value[n - 1]) != !vol->valid[n - 1]) {
                    fprintf(stderr, "fuzz_netcdf: voxel validity and value disagree\n");
                    abort();
                }
                vcache_release(cache, vol);
            }
        }
        /* Read all the metadata a client can ask for (INFO, DIMS, VARS,
         * ATTRS, TIME), so that a bad string or count is caught here. */
        volatile size_t chars = 0;
        for (int d = 0; d < ds->ndims; d++)
            chars += strlen(ds->dims[d].name);
        for (int v = 0; v < ds->nvars; v++) {
            const ds_var *dv = &ds->vars[v];
            chars += strlen(dv->name) + strlen(dv->units) + strlen(dv->long_name);
            for (int k = 0; k < dv->ndims; k++)
                if (dv->dimids[k] < 0 || dv->dimids[k] >= ds->ndims) {
                    fprintf(stderr, "fuzz_netcdf: variable %s has a bad dimension index\n", dv->name);
                    abort();
                }
            for (int a = 0; a < dv->nattrs; a++)
                chars += strlen(dv->attrs[a].name) + strlen(dv->attrs[a].value);
        }
        for (int a = 0; a < ds->ngattrs; a++)
            chars += strlen(ds->gattrs[a].name) + strlen(ds->gattrs[a].value);
        for (size_t t = 0; t < ds->nt; t++) {
            chars += ds->time_values[t] == ds->time_values[t];  /* read it */
            if (ds->time_labels)
                chars += strlen(ds->time_labels[t]);
        }
        (void)chars;
        double spacing[3];
        int first = dataset_first_renderable(ds);
        if (first >= 0)
            dataset_spacing(ds, first, spacing);
        dataset_close(ds);
    }
    unlink(file_path);
    return 0;
}
