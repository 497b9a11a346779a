/* Datasets: the one open of a file, the format table's dispatch
 * (format.h: netCDF in format_netcdf.c, raw bricks in raw_brick.c), and
 * decoding one variable at one time step into a volume through the cache. */
/* O_PATH */
#define _GNU_SOURCE
#include "server/data/dataset.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "server/data/cf_axes.h"
#include "server/data/dataset_internal.h"
#include "server/data/nc_attr_text.h"
#include "server/data/format.h"
#include "server/data/raw_brick.h"
#include "shared/timing.h"

/* Copies src into dst[cap], truncating (netCDF names may be 256 bytes). */
void ds_copy_text(char *dst, size_t cap, const char *src)
{
    size_t n = strlen(src);
    if (n >= cap)
        n = cap - 1;
    memcpy(dst, src, n);
    dst[n] = '\0';
}

/* open(2)'s failure on relpath as a protocol error. */
static int open_failure(int e, const char *relpath, sp_err *err)
{
    if (e == ENOENT || e == ENOTDIR)
        return sp_fail(err, SP_NOT_FOUND, "no such file: %s", relpath);
    if (e == EACCES || e == EPERM)
        return sp_fail(err, SP_FORBIDDEN, "permission denied: %s", relpath);
    if (e == EMFILE || e == ENFILE || e == ENOMEM)
        return sp_fail(err, SP_BUSY, "cannot open %s now: %s; try again later", relpath, strerror(e));
    return sp_fail(err, SP_BAD_REQUEST, "cannot open %s: %s", relpath, strerror(e));
}

/* 403 when name in dir is a symbolic link: one made on the checked path
 * after the check. */
static bool is_symlink_at(int dir, const char *name)
{
    struct stat lst;
    return fstatat(dir, name, &lst, AT_SYMLINK_NOFOLLOW) == 0 && S_ISLNK(lst.st_mode);
}

int ds_open_file(const char *abspath, const char *relpath, int *out_fd, struct stat *st, sp_err *err)
{
    *out_fd = -1;
    memset(st, 0, sizeof *st);
    char path[sizeof ((dataset *)0)->abspath];
    if (strlen(abspath) >= sizeof path || strlen(relpath) >= sizeof ((dataset *)0)->relpath)
        return sp_fail(err, SP_BAD_REQUEST, "path too long");
    memcpy(path, abspath, strlen(abspath) + 1);
    /* Component by component, none of them followed if it is a symbolic
     * link (O_PATH: a directory one may only search is walked as well):
     * the file opened is the one at the path as it was resolved, which
     * has none (realpath, path_resolve_under), whatever is renamed or
     * linked on it meanwhile. */
    int dir = path[0] == '/' ? open("/", O_PATH | O_DIRECTORY | O_CLOEXEC) : AT_FDCWD;
    if (dir == -1)
        return open_failure(errno, relpath, err);
    char *name = path, *slash;
    int rc = 0;
    while (!rc && (slash = strchr(name, '/'))) {
        *slash = '\0';
        if (name[0] && strcmp(name, ".") != 0) {
            int next = openat(dir, name, O_PATH | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
            int e = errno;
            if (next < 0)
                rc = is_symlink_at(dir, name)
                         ? sp_fail(err, SP_FORBIDDEN, "%s: a symbolic link was made on its path", relpath)
                         : open_failure(e, relpath, err);
            if (dir != AT_FDCWD)
                close(dir);
            dir = next;
        }
        name = slash + 1;
    }
    /* Looked at before it is opened: a device, FIFO or directory is never
     * opened at all (O_NONBLOCK covers one put there in between). */
    struct stat lst;
    if (!rc && fstatat(dir, name, &lst, AT_SYMLINK_NOFOLLOW) != 0)
        rc = open_failure(errno, relpath, err);
    else if (!rc && S_ISLNK(lst.st_mode))
        rc = sp_fail(err, SP_FORBIDDEN, "%s: a symbolic link was made on its path", relpath);
    else if (!rc && !S_ISREG(lst.st_mode))
        rc = sp_fail(err, SP_BAD_REQUEST, "not a regular file: %s", relpath);
    int fd = -1;
    if (!rc) {
        fd = openat(dir, name, O_RDONLY | O_NONBLOCK | O_NOCTTY | O_NOFOLLOW | O_CLOEXEC);
        if (fd < 0)
            rc = errno == ELOOP ? sp_fail(err, SP_FORBIDDEN, "%s: a symbolic link was made on its path", relpath)
                                : open_failure(errno, relpath, err);
    }
    if (dir != AT_FDCWD && dir >= 0)
        close(dir);
    if (!rc && (fstat(fd, st) != 0 || !S_ISREG(st->st_mode)))
        rc = sp_fail(err, SP_BAD_REQUEST, "not a regular file: %s", relpath);
    if (rc) {
        if (fd >= 0)
            close(fd);
        return rc;
    }
    *out_fd = fd;
    return 0;
}

int ds_new(const char *relpath, const char *resolved, const struct stat *st, dataset **out, sp_err *err)
{
    dataset *ds = calloc(1, sizeof *ds);
    if (!ds)
        return sp_fail(err, SP_INTERNAL, "out of memory");
    ds->ncid = -1;
    ds->fd = -1;
    ds->time_dim = -1;
    ds->nt = 1;
    snprintf(ds->relpath, sizeof ds->relpath, "%s", relpath);
    snprintf(ds->abspath, sizeof ds->abspath, "%s", resolved);
    /* A rewritten file gets a new key, so the cache never serves it stale. */
    snprintf(ds->cache_id, sizeof ds->cache_id, "%s|%lld|%lld.%09ld", ds->abspath, (long long)st->st_size,
             (long long)st->st_mtim.tv_sec, (long)st->st_mtim.tv_nsec);
    *out = ds;
    return 0;
}

/* Frees what a dataset holds in memory; its file is already closed. */
static void free_dataset(dataset *ds)
{
    for (int i = 0; i < ds->nvars; i++)
        ds_attrs_free(ds->vars[i].attrs, ds->vars[i].nattrs);
    free(ds->vars);
    free(ds->dims);
    ds_attrs_free(ds->gattrs, ds->ngattrs);
    if (ds->time_labels)
        for (size_t i = 0; i < ds->nt; i++)
            free(ds->time_labels[i]);
    free(ds->time_labels);
    free(ds->time_values);
    free(ds->dim_step);
    for (int i = 0; ds->dim_axis && i < ds->ndims; i++)
        cf_axis_free(&ds->dim_axis[i]);
    free(ds->dim_axis);
    free(ds);
}

void dataset_ref(dataset *ds)
{
    atomic_fetch_add(&ds->extra_holders, 1);
}

void dataset_close(dataset *ds)
{
    if (!ds)
        return;
    if (atomic_fetch_sub(&ds->extra_holders, 1) > 0)
        return; /* another holder still reads it */
    if (ds->fmt)
        ds->fmt->close(ds);
    free_dataset(ds);
}

/* The formats a file may be, in the order they are asked (format.h). */
static const format_ops *const formats[] = {&format_raw, &format_netcdf};

static int dataset_open_file(const char *abspath, const char *relpath, const format_args *a, dataset **out,
                             sp_err *err)
{
    *out = NULL;
    int fd;
    struct stat st;
    int rc = ds_open_file(abspath, relpath, &fd, &st, err);
    if (rc)
        return rc;
    const format_ops *best = NULL;
    int best_score = 0;
    for (size_t i = 0; i < sizeof formats / sizeof formats[0]; i++) {
        int score = formats[i]->probe(fd, &st, a);
        if (score > best_score) {
            best = formats[i];
            best_score = score;
        }
    }
    dataset *ds = NULL;
    if (!best)
        rc = sp_fail(err, SP_BAD_REQUEST, "%s is in no format splatd reads", relpath);
    else
        rc = ds_new(relpath, abspath, &st, &ds, err);
    if (rc) {
        close(fd);
        return rc;
    }
    ds->fmt = best;
    if ((rc = best->open(ds, fd, &st, a, err))) {
        dataset_close(ds);
        return rc;
    }
    *out = ds;
    return 0;
}

int dataset_open_netcdf(const char *abspath, const char *relpath, dataset **out, sp_err *err)
{
    const format_args a = {.raw = false};
    return dataset_open_file(abspath, relpath, &a, out, err);
}

int dataset_open_raw(const char *abspath, const char *relpath, long nx, long ny, long nz, const char *type,
                     dataset **out, sp_err *err)
{
    const format_args a = {.raw = true, .nx = nx, .ny = ny, .nz = nz, .type = type};
    return dataset_open_file(abspath, relpath, &a, out, err);
}

int dataset_find_var(const dataset *ds, const char *name)
{
    for (int i = 0; i < ds->nvars; i++)
        if (strcmp(ds->vars[i].name, name) == 0)
            return i;
    return -1;
}

int dataset_first_renderable(const dataset *ds)
{
    for (int i = 0; i < ds->nvars; i++)
        if (ds->vars[i].renderable)
            return i;
    return -1;
}

const char *dataset_spacing_why(const dataset *ds, int var, double spacing[3])
{
    spacing[0] = spacing[1] = spacing[2] = 1.0;
    if (!ds || var < 0 || var >= ds->nvars || !ds->dim_step)
        return "index";
    const ds_var *v = &ds->vars[var];
    const char *why = "index";
    for (int k = 0; k < 3; k++) {
        int p = v->axis_pos[k];
        if (p >= 0 && ds->dim_step[v->dimids[p]] > 0) {
            spacing[k] = ds->dim_step[v->dimids[p]];
            why = "coordinates";
        }
    }
    /* A longitude-latitude grid: degrees across, levels (pressure, model
     * levels, metres) up.  The two do not share a unit, so the vertical
     * scale is chosen: the box's height is GEO_HEIGHT_FRACTION of its
     * width (an exaggeration, as every atmosphere or ocean picture makes;
     * SPACING sets another). */
    if (ds->dim_axis && v->axis_pos[0] >= 0 && v->axis_pos[1] >= 0 && v->axis_pos[2] >= 0 &&
        ds->dim_axis[v->dimids[v->axis_pos[0]]].kind == CF_AXIS_LON &&
        ds->dim_axis[v->dimids[v->axis_pos[1]]].kind == CF_AXIS_LAT && v->nz >= 2) {
        double wx = spacing[0] * (double)(v->nx - 1), wy = spacing[1] * (double)(v->ny - 1);
        spacing[2] = GEO_HEIGHT_FRACTION * (wx > wy ? wx : wy) / (double)(v->nz - 1);
        why = "geographic";
    }
    return why;
}

void dataset_spacing(const dataset *ds, int var, double spacing[3])
{
    dataset_spacing_why(ds, var, spacing);
}

bool dataset_is_extra(const ds_var *v, int p)
{
    return p != v->time_pos && p != v->axis_pos[0] && p != v->axis_pos[1] && p != v->axis_pos[2];
}

size_t ds_strided(size_t n, uint32_t k)
{
    return k > 1 ? (n + k - 1) / k : n;
}

uint32_t dataset_preview_stride(const dataset *ds, int var, size_t budget)
{
    const ds_var *v = &ds->vars[var];
    for (uint32_t k = 1; k < 1u << 16; k++) {
        double bytes = (double)ds_strided(v->nx, k) * (double)ds_strided(v->ny, k) *
                       (double)ds_strided(v->nz, k) * (sizeof(float) + 1);
        if (bytes <= (double)budget)
            return k;
    }
    return 1u << 16;
}

void dataset_axis_flips(const dataset *ds, int var, bool flip[3])
{
    flip[0] = flip[1] = flip[2] = false;
    if (!ds || var < 0 || var >= ds->nvars || !ds->dim_axis)
        return;
    const ds_var *v = &ds->vars[var];
    for (int k = 0; k < 3; k++)
        if (v->axis_pos[k] >= 0)
            flip[k] = cf_axis_flip(&ds->dim_axis[v->dimids[v->axis_pos[k]]], k);
}

int dataset_load(dataset *ds, int var, size_t t, vcache *cache, volume **out, sp_err *err)
{
    return dataset_load_sel(ds, var, t, NULL, cache, out, err);
}

static int load_uncached_or_put(dataset *ds, int var, size_t tv, const ds_selection *sel,
                                uint32_t k, const bool flip[3], const char *key, vcache *cache,
                                const ds_progress *prog, volume **out, sp_err *err);

void dataset_set_remote(dataset *ds, const ds_remote *remote)
{
    ds->remote = remote;
}

/* Whether a load of var with sel gives a header only (dataset_set_remote). */
static bool loads_header(const dataset *ds, int var, const ds_selection *sel)
{
    return ds->remote && !sel->voxels_here && dataset_can_slab(ds, var);
}

int dataset_load_sel(dataset *ds, int var, size_t t, const ds_selection *sel, vcache *cache,
                     volume **out, sp_err *err)
{
    return dataset_load_timed(ds, var, t, sel, cache, out, NULL, err);
}

int dataset_load_timed(dataset *ds, int var, size_t t, const ds_selection *sel, vcache *cache,
                       volume **out, double *decode_ms, sp_err *err)
{
    return dataset_load_progress(ds, var, t, sel, cache, out, decode_ms, NULL, err);
}

/* A load's progress goes to its caller and to the step's claim in the
 * cache, where a loader waiting for the same step reads it. */
typedef struct claim_progress {
    const ds_progress *caller;
    vcache *cache;
    const char *key;
} claim_progress;

static void tell_claim(void *ctx, uint64_t done, uint64_t total)
{
    claim_progress *cp = ctx;
    vcache_claim_progress(cp->cache, cp->key, done, total);
    if (cp->caller && cp->caller->fn)
        cp->caller->fn(cp->caller->ctx, done, total);
}

static void tell_waiter(void *ctx, uint64_t done, uint64_t total)
{
    const ds_progress *caller = ctx;
    caller->fn(caller->ctx, done, total);
}

int dataset_load_progress(dataset *ds, int var, size_t t, const ds_selection *sel, vcache *cache,
                          volume **out, double *decode_ms, const ds_progress *prog, sp_err *err)
{
    if (decode_ms)
        *decode_ms = 0;
    static const ds_selection none;
    if (!sel)
        sel = &none;
    const bool *user_flip = sel->flip;
    *out = NULL;
    if (!ds || var < 0 || var >= ds->nvars)
        return sp_fail(err, SP_BAD_REQUEST, "no such variable");
    const ds_var *dv = &ds->vars[var];
    if (!dv->renderable)
        return sp_fail(err, SP_BAD_REQUEST,
                       "variable %s is not renderable: it needs three dimensions of size >= 2 besides "
                       "time, and a numeric type",
                       dv->name);
    /* A variable without a time dimension is the same at every step. */
    size_t nt = dv->time_pos >= 0 ? dv->nt : (ds->nt ? ds->nt : 1); /* also with 0 records */
    if (t >= nt)
        return sp_fail(err, SP_BAD_REQUEST, "time index %zu out of range 0..%zu", t, nt ? nt - 1 : 0);
    size_t tv = dv->time_pos >= 0 ? t : 0;

    /* The orientation (cf_axes.h): the file's own, then the user's FLIPs. */
    bool flip[3];
    dataset_axis_flips(ds, var, flip);
    for (int k = 0; k < 3; k++)
        flip[k] ^= user_flip[k];
    /* INDEX: the extra dimensions' indices, checked and in the key. */
    char key[sizeof ds->cache_id + 600];
    int kn = snprintf(key, sizeof key, "%s|%s|%zu|%d%d%d", ds->cache_id, dv->name, tv, flip[0],
                      flip[1], flip[2]);
    for (int p = 0; p < dv->ndims; p++) {
        if (!dataset_is_extra(dv, p))
            continue;
        const ds_dim *d = &ds->dims[dv->dimids[p]];
        if (sel->extra[p] >= d->len)
            return sp_fail(err, SP_BAD_REQUEST, "index %llu of %s out of range 0..%zu",
                           (unsigned long long)sel->extra[p], d->name, d->len ? d->len - 1 : 0);
        if (kn > 0 && (size_t)kn < sizeof key)
            kn += snprintf(key + kn, sizeof key - (size_t)kn, "|%d=%llu", p,
                           (unsigned long long)sel->extra[p]);
    }
    const uint32_t k = sel->stride > 1 ? sel->stride : 1;
    if (k > 1 && kn > 0 && (size_t)kn < sizeof key)
        kn += snprintf(key + kn, sizeof key - (size_t)kn, "|s%u", k);
    /* a header whose voxels the MPI ranks hold: its own entry */
    if (loads_header(ds, var, sel) && kn > 0 && (size_t)kn < sizeof key)
        snprintf(key + kn, sizeof key - (size_t)kn, "|header");
    if (!cache)
        return load_uncached_or_put(ds, var, tv, sel, k, flip, key, NULL, prog, out, err);
    /* One decode per key at a time: a prefetch and the frame that wants the
     * same step wait for each other instead of both reading it. */
    bool claimed;
    bool tell = prog && prog->fn;
    if ((*out = vcache_get_or_claim_watch(cache, key, &claimed, NULL, tell ? tell_waiter : NULL,
                                          (void *)prog)))
        return 0;
    double t0 = now_ms();
    claim_progress cp = {.caller = prog, .cache = cache, .key = key};
    ds_progress mine = {.fn = tell_claim, .ctx = &cp};
    int rc = load_uncached_or_put(ds, var, tv, sel, k, flip, key, cache, &mine, out, err);
    vcache_unclaim(cache, key);
    if (decode_ms)
        *decode_ms = now_ms() - t0;
    return rc;
}

/* For tests: SPLATD_TEST_READ_DELAY_MS (milliseconds) added to every step
 * decoded from a file, to make reading slower than rendering (the time-series
 * pipeline's tests and bench_animate.py).  Its two statics are the
 * process's on purpose: the variable is read once, and the delay models
 * one disk that every reader of the process waits on. */
static void test_read_delay(void)
{
    static atomic_int delay_ms = -1;
    int ms = atomic_load(&delay_ms);
    if (ms < 0) {
        const char *env = getenv("SPLATD_TEST_READ_DELAY_MS");
        ms = env && *env ? atoi(env) : 0;
        ms = ms < 0 ? 0 : ms > 10000 ? 10000 : ms;
        atomic_store(&delay_ms, ms);
    }
    if (ms > 0) {
        /* One slow disk: reads wait for each other as on one device. */
        static pthread_mutex_t disk = PTHREAD_MUTEX_INITIALIZER;
        struct timespec ts = {ms / 1000, (long)(ms % 1000) * 1000000L};
        pthread_mutex_lock(&disk);
        nanosleep(&ts, NULL);
        pthread_mutex_unlock(&disk);
    }
}

/* Steps read from files by this process (STATS steps_decoded). */
static atomic_ullong steps_decoded;

unsigned long long dataset_steps_decoded(void)
{
    return atomic_load(&steps_decoded);
}

size_t dataset_elem_bytes(const dataset *ds, int var)
{
    static const struct {
        const char *name;
        size_t bytes;
    } sizes[] = {{"byte", 1}, {"ubyte", 1}, {"char", 1}, {"short", 2}, {"ushort", 2}, {"int", 4},
                 {"uint", 4}, {"float", 4}, {"int64", 8}, {"uint64", 8}, {"double", 8}};
    for (size_t i = 0; i < sizeof sizes / sizeof sizes[0]; i++)
        if (strcmp(ds->vars[var].type_name, sizes[i].name) == 0)
            return sizes[i].bytes;
    return 4;
}

bool dataset_can_slab(const dataset *ds, int var)
{
    return !(strcmp(ds->vars[var].name, "image") == 0 && dataset_find_var(ds, "image-max") >= 0);
}

/* What another process needs to read the same voxels from the same file
 * (volume.h, volume_origin); left NULL when out of memory (the volume is
 * then only ever sent whole). */
static void set_origin(const dataset *ds, int var, size_t tv, const ds_selection *sel, uint32_t k,
                       const bool flip[3], volume *v)
{
    volume_origin *o = calloc(1, sizeof *o);
    if (!o)
        return;
    const ds_var *dv = &ds->vars[var];
    o->ok = true;
    o->raw = ds->fmt == &format_raw;
    if (o->raw) {
        o->raw_n[0] = (long)dv->nx;
        o->raw_n[1] = (long)dv->ny;
        o->raw_n[2] = (long)dv->nz;
        ds_copy_text(o->raw_type, sizeof o->raw_type, raw_type_name(ds->raw_type));
    }
    ds_copy_text(o->abspath, sizeof o->abspath, ds->abspath);
    ds_copy_text(o->relpath, sizeof o->relpath, ds->relpath);
    ds_copy_text(o->cache_id, sizeof o->cache_id, ds->cache_id);
    ds_copy_text(o->var, sizeof o->var, dv->name);
    o->t = tv;
    memcpy(o->flip, flip, sizeof o->flip);
    memcpy(o->extra, sel->extra, sizeof o->extra);
    o->stride = k;
    o->elem_bytes = dataset_elem_bytes(ds, var);
    free(v->origin);
    v->origin = o;
}

int dataset_load_slab(dataset *ds, int var, size_t t, const ds_selection *sel, int axis, int lo, int hi,
                      volume **out, size_t *read_bytes, sp_err *err)
{
    *out = NULL;
    *read_bytes = 0;
    static const ds_selection none;
    if (!sel)
        sel = &none;
    if (!ds || var < 0 || var >= ds->nvars || !ds->vars[var].renderable)
        return sp_fail(err, SP_BAD_REQUEST, "no such renderable variable");
    const ds_var *dv = &ds->vars[var];
    if (!dataset_can_slab(ds, var))
        return sp_fail(err, SP_BAD_REQUEST, "%s is read whole (a MINC image: per-slice scaling)",
                       dv->name);
    size_t nt = dv->time_pos >= 0 ? dv->nt : (ds->nt ? ds->nt : 1);
    if (t >= nt)
        return sp_fail(err, SP_BAD_REQUEST, "time index %zu out of range", t);
    for (int p = 0; p < dv->ndims; p++)
        if (dataset_is_extra(dv, p) && sel->extra[p] >= ds->dims[dv->dimids[p]].len)
            return sp_fail(err, SP_BAD_REQUEST, "index %llu out of range",
                           (unsigned long long)sel->extra[p]);
    const uint32_t k = sel->stride > 1 ? sel->stride : 1;
    const size_t n[3] = {ds_strided(dv->nx, k), ds_strided(dv->ny, k), ds_strided(dv->nz, k)};
    if (axis < 0 || axis > 2 || lo < 0 || hi <= lo || (size_t)hi > n[axis] || n[0] > INT_MAX ||
        n[1] > INT_MAX || n[2] > INT_MAX)
        return sp_fail(err, SP_BAD_REQUEST, "slab %d..%d of axis %d outside the volume", lo, hi, axis);
    bool flip[3];
    dataset_axis_flips(ds, var, flip);
    for (int a = 0; a < 3; a++)
        flip[a] ^= sel->flip[a];
    /* The volume's slices [lo, hi) are the file's [n - hi, n - lo) along a
     * reversed axis; the slab is read in file order and reversed as the
     * whole is. */
    ds_slab slab = {axis, (size_t)lo, (size_t)hi};
    if (flip[axis]) {
        slab.lo = n[axis] - (size_t)hi;
        slab.hi = n[axis] - (size_t)lo;
    }
    int m[3] = {(int)n[0], (int)n[1], (int)n[2]};
    m[axis] = hi - lo;
    volume *v = volume_alloc(m[0], m[1], m[2]);
    if (!v)
        return sp_fail(err, SP_INTERNAL, "out of memory for a slab of %s", dv->name);
    size_t tv = dv->time_pos >= 0 ? t : 0;
    test_read_delay();
    int rc = ds->fmt->load(ds, var, tv, sel->extra, k, &slab, v, NULL, err);
    if (rc) {
        volume_free(v);
        return rc;
    }
    volume_flip(v, flip);
    dataset_spacing(ds, var, v->spacing);
    for (int a = 0; a < 3; a++)
        v->spacing[a] *= (double)k;
    v->stride = k;
    ds_copy_text(v->var, sizeof v->var, dv->name);
    v->t = tv;
    volume_finish_stats(v);
    *read_bytes = (size_t)m[0] * (size_t)m[1] * (size_t)m[2] * dataset_elem_bytes(ds, var);
    v->refs = 1;
    *out = v;
    return 0;
}

/* A loaded volume's (or header's) spacing (a preview's samples are k
 * voxels apart), stride, name, step and origin. */
static void describe(const dataset *ds, int var, size_t tv, const ds_selection *sel, uint32_t k,
                     const bool flip[3], volume *v)
{
    dataset_spacing(ds, var, v->spacing);
    for (int a = 0; a < 3; a++)
        v->spacing[a] *= (double)k;
    v->stride = k;
    ds_copy_text(v->var, sizeof v->var, ds->vars[var].name);
    v->t = tv;
    set_origin(ds, var, tv, sel, k, flip, v);
}

/* v to the caller, through the cache under key when there is one. */
static int hand_over(vcache *cache, const char *key, volume *v, volume **out, sp_err *err)
{
    if (!cache) {
        v->refs = 1;
        *out = v;
        return 0;
    }
    int rc = vcache_put(cache, key, &v, err);
    if (rc)
        return rc;
    *out = v;
    return 0;
}

/* dataset_load_sel's decode: reads and decodes step tv of var at stride k,
 * orients it, and (cache != NULL) puts it in the cache under key. */
static int load_uncached_or_put(dataset *ds, int var, size_t tv, const ds_selection *sel,
                                uint32_t k, const bool flip[3], const char *key, vcache *cache,
                                const ds_progress *prog, volume **out, sp_err *err)
{
    const ds_var *dv = &ds->vars[var];
    const size_t vnx = ds_strided(dv->nx, k), vny = ds_strided(dv->ny, k), vnz = ds_strided(dv->nz, k);
    size_t n, bytes;
    if (vnx > INT_MAX || vny > INT_MAX || vnz > INT_MAX ||
        __builtin_mul_overflow(vnx, vny, &n) || __builtin_mul_overflow(n, vnz, &n) ||
        __builtin_mul_overflow(n, sizeof(float) + 1, &bytes))
        return sp_fail(err, SP_TOO_LARGE, "variable %s is too large (%zu x %zu x %zu)", dv->name, dv->nx,
                       dv->ny, dv->nz);
    if (loads_header(ds, var, sel)) {
        /* The ranks read the voxels and sum the statistics (ds_remote);
         * when they cannot, the voxels are read here after all. */
        volume *h = volume_header((int)vnx, (int)vny, (int)vnz);
        if (!h)
            return sp_fail(err, SP_INTERNAL, "out of memory for %s's header", dv->name);
        describe(ds, var, tv, sel, k, flip, h);
        int rc = h->origin ? ds->remote->stats(ds->remote->arg, h, err) : 1;
        if (rc == 0)
            return hand_over(cache, key, h, out, err);
        volume_free(h);
        if (rc != 1)
            return rc;
    }
    if (cache) {
        int rc = vcache_admit(cache, bytes, err);
        if (rc)
            return rc;
    }
    volume *v = volume_alloc((int)vnx, (int)vny, (int)vnz);
    if (!v)
        return sp_fail(err, SP_INTERNAL, "out of memory for %s (%zu bytes)", dv->name, bytes);

    int rc;
    test_read_delay(); /* tests: a slow file system */
    rc = ds->fmt->load(ds, var, tv, sel->extra, k, NULL, v, prog, err);
    if (rc) {
        volume_free(v);
        return rc;
    }
    atomic_fetch_add(&steps_decoded, 1);
    volume_flip(v, flip);
    volume_finish_stats(v);
    describe(ds, var, tv, sel, k, flip, v);
    return hand_over(cache, key, v, out, err);
}
