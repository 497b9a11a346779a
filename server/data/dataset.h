/* Datasets: an opened netCDF file (classic, 64-bit offset, netCDF-4) or raw
 * brick, its metadata (dimensions, variables, attributes, time axis) and the
 * decoding of one variable at one time step into a volume.
 *
 * Formats sit behind one table (format.h); every libnetcdf call on a
 * file's bytes runs in the dataset's reader process (nc_reader.h), where
 * one lock serialises them (nc_lock.h).  Dataset functions may be called
 * from job threads.
 *
 * Every failing function returns a protocol code (see shared/error.h). */
#ifndef SPLATD_DATASET_H
#define SPLATD_DATASET_H

#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "server/data/time_axis.h"
#include "server/data/vcache.h"
#include "server/data/volume.h"
#include "shared/error.h"

typedef struct ds_attr {
    char *name;
    char *value;        /* formatted: a string as is, numbers joined by "," */
} ds_attr;

typedef struct ds_dim {
    char name[256];
    size_t len;
    bool unlimited;
} ds_dim;

typedef struct ds_var {
    char name[256];
    int varid;                   /* netCDF id; -1 for a raw brick */
    char type_name[16];          /* byte ubyte short ushort int uint int64 uint64 float double char */
    int ndims;
    int dimids[16];              /* indices into dataset.dims, file order */
    char units[128];             /* "" when none */
    char long_name[256];         /* "" when none */
    ds_attr *attrs;
    int nattrs;
    bool renderable;             /* >= 3 dims of size >= 2 after time is removed */
    int time_pos;                /* position in dimids of the time dim, -1 */
    int axis_pos[3];             /* positions in dimids of x, y, z (x fastest = last) */
    int nextra;                  /* other dims, held at index 0 */
    size_t nx, ny, nz, nt;       /* nt = 1 without a time dimension */
} ds_var;

typedef struct dataset {
    char relpath[1024];          /* as the client named it, relative to the data root */
    char abspath[4096];          /* resolved path (opened once at OPEN; "" in a reader) */
    char format[32];             /* "classic", "64-bit offset", "64-bit data",
                                    "netCDF-4", "netCDF-4 classic model", "raw" */
    ds_dim *dims;
    int ndims;
    ds_var *vars;
    int nvars;
    ds_attr *gattrs;
    int ngattrs;
    int time_dim;                /* index into dims, -1 if none */
    size_t nt;                   /* time steps (1 if no time dim) */
    double *time_values;         /* nt values (the coordinate, else 0..nt-1) */
    char **time_labels;          /* nt labels (WRF Times) or NULL */
    char time_units[128];        /* e.g. "hours since 1970-01-01", "" */
    char time_calendar[64];      /* the calendar attribute as written (one word), "" */
    time_ref time_ref;           /* dates of time_values (time_ref.ok false: none) */
    char time_why[96];           /* time_ref.why's text when it came from the reader (ds_meta.h) */
    char cache_id[4200];         /* abspath + size + mtime: the vcache key prefix */
    /* private */
    int ncid;                    /* -1 in the daemon (netCDF: open only inside the
                                    reader process, see nc_reader.h) */
    int fd;                      /* raw: the file, open since OPEN (ds_open_file); else -1 */
    int raw_type;                /* raw brick element type */
    double *dim_step;            /* ndims uniform coordinate steps, 0 = none (read at
                                    open, so dataset_spacing needs no I/O) */
    const struct format_ops *fmt; /* its format: open, load, close (format.h) */
    struct nc_reader *reader;    /* netCDF: the reader process (nc_reader.h) */
    struct cf_axis *dim_axis;    /* ndims: what each dimension's coordinate says (cf_axes.h) */
    atomic_int extra_holders;    /* dataset_ref calls not yet closed (0: one holder) */
    const struct ds_remote *remote; /* dataset_set_remote; NULL: voxels are read here */
} dataset;

/* Opens a netCDF file (read-only) and reads all its metadata: the file is
 * opened once (ds_open_file: abspath as path_resolve_under resolved and
 * checked it) and its descriptor handed to the dataset's reader process
 * (nc_reader.h), which reads the header, HDF5 guard first, and sends the
 * metadata back as one message (ds_meta.h).  Errors: 404 missing file, 403
 * a symbolic link made on the path since its check; 400 not netCDF /
 * truncated / empty (the text says why), a file that crashes or hangs the
 * reader: "<file>: damaged netCDF file (the reader crashed: signal N)" or
 * "<file>: the reader did not finish within S s ..."; 403 "<file>: dataset
 * 'T' uses external storage (...)" and the like for an HDF5 file whose
 * data would come from other files (hdf5_guard.h); 409 when the file is
 * rewritten while it is being opened; 503 when no reader process can be
 * started or the daemon is out of descriptors or memory. */
int dataset_open_netcdf(const char *abspath, const char *relpath, dataset **out, sp_err *err);

/* Opens a raw brick of nx*ny*nz elements of type "uint8", "uint16", "int16"
 * or "float32" (little-endian, x fastest).  Its one variable is "value".
 * Errors: 400 bad type/dims or size mismatch with the file, 404 missing. */
int dataset_open_raw(const char *abspath, const char *relpath, long nx, long ny, long nz,
                     const char *type, dataset **out, sp_err *err);

/* A dataset is held by its session and, for a while, by background work
 * that reads it (a prefetch of the next time steps: prefetch.h).
 * dataset_ref adds a holder; dataset_close drops one and closes the file
 * (stopping its reader process) when the last holder drops it. */
void dataset_ref(dataset *ds);
void dataset_close(dataset *ds);

int dataset_find_var(const dataset *ds, const char *name);   /* index or -1 */
int dataset_first_renderable(const dataset *ds);             /* index or -1 */

/* Decodes variable var at time index t (reading only that hyperslab),
 * applying CF packing and missing-value rules, through the cache; the
 * format reads it (format.h: a netCDF variable in the dataset's reader
 * process).  On success *out holds one reference (vcache_release it).
 * cache may be NULL, giving a private volume that vcache_release(NULL, v)
 * frees; a variable without the time dimension loads for any t < ds->nt,
 * the same volume each time.  Errors: 400 not renderable / bad t, 413
 * larger than the cache budget, 500 read failure; a reader that crashes
 * is 400 "<file>: damaged netCDF file (the reader crashed reading <var> at
 * time <t>: signal N)", one that runs past its bound 500, a file changed
 * since OPEN 409; the next load starts a new reader. */
int dataset_load(dataset *ds, int var, size_t t, vcache *cache, volume **out, sp_err *err);

/* Which of variable var's axes (x, y, z) its coordinates say run west,
 * south or down: dataset_load reverses those, so that every volume is
 * +x east, +y north, +z up (cf_axes.h).  user (may be NULL): FLIP's
 * per-axis toggles, applied on top (dataset_load_sel). */
void dataset_axis_flips(const dataset *ds, int var, bool flip[3]);

/* The default voxel spacing of variable var (dataset_spacing) and where it
 * comes from: "coordinates" (uniform coordinate steps), "geographic" (a
 * longitude-latitude grid: degrees across, and a vertical scale that makes
 * the box GEO_HEIGHT_FRACTION as high as it is wide), or "index" (1 1 1). */
#define GEO_HEIGHT_FRACTION 0.25
const char *dataset_spacing_why(const dataset *ds, int var, double spacing[3]);
/* What of a variable a session looks at besides its time step: FLIP's
 * per-axis toggles (on top of the file's orientation) and, per dimension
 * position of the variable, the index of each extra dimension (INDEX;
 * positions of time and the spatial axes are ignored). */
typedef struct ds_selection {
    bool flip[3];
    uint64_t extra[16];
    uint32_t stride;        /* a preview: every stride-th sample along each axis (0, 1: all) */
    /* the voxels here even from a dataset whose voxels are remote
     * (dataset_set_remote): what a command that reads them needs */
    bool voxels_here;
} ds_selection;

/* Voxels held elsewhere (docs/parallel.md, "Rank 0 holds only its
 * slabs"): under --mpi, rank 0 loads a variable's header only, and the
 * ranks, which read their home slabs of it, sum its statistics.  stats
 * fills hdr's min, max, nvalid and nmissing (hdr has its dimensions,
 * spacing and origin) and returns 0; or 1: the voxels must be read here
 * after all (a rank cannot read the file, a MINC image); or an error
 * (sp_err).  Called on the loading thread. */
typedef struct ds_remote {
    int (*stats)(void *arg, volume *hdr, sp_err *err);
    void *arg;
} ds_remote;

/* Loads of ds's slab-readable variables (dataset_can_slab) give headers
 * whose statistics remote->stats sums, unless a selection asks for the
 * voxels here (voxels_here); NULL: voxels are read here (the default).
 * remote must outlive ds. */
void dataset_set_remote(dataset *ds, const ds_remote *remote);

/* The smallest stride k (1 = the whole variable) whose preview of var
 * (every k-th sample along each axis, read with nc_get_vars) fits in
 * budget bytes decoded. */
uint32_t dataset_preview_stride(const dataset *ds, int var, size_t budget);

/* A slab of a variable: the samples [lo, hi) (at the load's stride) along
 * volume axis `axis` (0 x, 1 y, 2 z) in the file's order, before any flip;
 * all of the other two axes. */
typedef struct ds_slab {
    int axis;
    size_t lo, hi;
} ds_slab;

/* Whether variable var can be read a slab at a time (dataset_load_slab):
 * every variable but a MINC image, whose per-slice scaling is read with
 * the whole (minc_scale.h). */
bool dataset_can_slab(const dataset *ds, int var);

/* Reads and decodes, without the cache, the slices [lo, hi) along axis
 * (0 x, 1 y, 2 z) of variable var at time t under sel, as they are in the
 * volume dataset_load_sel makes (oriented, strided: its voxel coordinates):
 * a new private volume of the whole's shape but hi - lo slices along axis,
 * its min/max its own (the caller knows the whole's).  *read_bytes: the
 * file's bytes of the elements read (the element size times the voxels).
 * The netCDF hyperslab is read with nc_get_vara (nc_get_vars for a
 * preview) in the dataset's reader process; a raw brick's rows with pread.
 * Errors: dataset_load_sel's; 400 for a range outside the volume or a
 * variable that cannot be read so (dataset_can_slab). */
int dataset_load_slab(dataset *ds, int var, size_t t, const ds_selection *sel, int axis, int lo, int hi,
                      volume **out, size_t *read_bytes, sp_err *err);
/* Bytes of one element of var in its file (1 for byte ... 8 for double). */
size_t dataset_elem_bytes(const dataset *ds, int var);

/* dataset_load for a selection (NULL: none); 400 for an extra index out of
 * its dimension's range. */
int dataset_load_sel(dataset *ds, int var, size_t t, const ds_selection *sel, vcache *cache,
                     volume **out, sp_err *err);
/* dataset_load_sel that also says how long it decoded (*decode_ms: 0 when
 * the volume was in the cache or another loader decoded it meanwhile). */
int dataset_load_timed(dataset *ds, int var, size_t t, const ds_selection *sel, vcache *cache,
                       volume **out, double *decode_ms, sp_err *err);
/* How far a load has come: fn(ctx, done, total) with done of total
 * slices (planes of the outermost axis, z) read, called from the loading
 * thread as the reader reads the step in slabs (at most every 50 ms, and
 * once at done == total), and, for a step another thread is loading (the
 * prefetch: vcache claims), with that load's figures while this one waits
 * for it.  For PROGRESS lines (docs/protocol.md). */
typedef struct ds_progress {
    void (*fn)(void *ctx, uint64_t done, uint64_t total);
    void *ctx;
} ds_progress;
/* dataset_load_timed that reports progress (prog may be NULL). */
int dataset_load_progress(dataset *ds, int var, size_t t, const ds_selection *sel, vcache *cache,
                          volume **out, double *decode_ms, const ds_progress *prog, sp_err *err);
/* How many steps (variable, time, selection) this process has read and
 * decoded from files since it started: the reads the volume cache did not
 * save (STATS steps_decoded). */
unsigned long long dataset_steps_decoded(void);
/* Whether dimension position p of var is an extra one (not time, not x/y/z). */
bool dataset_is_extra(const ds_var *v, int p);

/* Voxel spacing of a variable from uniform 1-D coordinate variables of its
 * x, y, z dims (absolute step); 1 where there is none or it is not uniform. */
void dataset_spacing(const dataset *ds, int var, double spacing[3]);

#endif
