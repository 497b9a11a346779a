/* Dataset and metadata commands: LIST, OPEN, INFO, DIMS, VARS, ATTRS, VAR,
 * TIME, RANGE, HISTOGRAM.  LIST, OPEN, VAR and TIME read from disk and
 * HISTOGRAM reads every voxel, so they run as jobs (nothing slow on the
 * event loop); the session changes only when the job succeeded (a failed
 * command changes nothing).  RANGE answers from the volume's precomputed
 * min/max/counts. */
#include <dirent.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>

#include "proto/tokenize.h"
#include "server/daemon/args.h"
#include "server/data/cf_axes.h"
#include "server/daemon/commands.h"
#include "server/data/dataset.h"
#include "server/parallel/mpi_frame.h"
#include "server/data/series.h"
#include "server/daemon/jobs.h"
#include "server/daemon/paths.h"
#include "server/daemon/prefetch.h"
#include "server/data/vcache.h"
#include "shared/growbuf.h"
#include "shared/log.h"
#include "shared/timing.h"

/* ---- LIST: a job ------------------------------------------------------------
 *
 * The walk reads directories, so it runs on a job thread like OPEN.  It does
 * not descend into symlinked directories (a symlink to a regular file inside
 * the root is listed under the link's name), so symlink loops cannot make
 * it revisit a folder; bind mounts are bounded by the depth cap.  Besides
 * the caps on depth and count it stops after a time budget; a listing cut
 * by any cap answers `OK <count> truncated` (docs/protocol.md). */

#define LIST_MAX_FILES 10000
#define LIST_MAX_DEPTH 8
#define LIST_BUDGET_MS 2000.0

static bool is_volume_file(const char *name)
{
    static const char *const exts[] = {".nc", ".nc4", ".cdf", ".netcdf", ".mnc", ".raw", NULL};
    const char *dot = strrchr(name, '.');
    if (!dot)
        return false;
    for (int i = 0; exts[i]; i++)
        if (strcasecmp(dot, exts[i]) == 0)
            return true;
    return false;
}

typedef struct list_entry {
    char *rel;
    long long bytes;
} list_entry;

typedef struct list_job {
    job base;
    conn *c;
    char root[PATH_MAX];
    char arg[1024];           /* the folder asked for, "" = the root */
    double budget_ms;
    /* results */
    list_entry *v;
    size_t n, cap;
    double deadline;
    bool truncated;
    int rc;
    sp_err err;
} list_job;

static bool list_add(list_job *lj, const char *rel, long long bytes)
{
    if (growbuf_reserve(&lj->v, &lj->cap, lj->n + 1, 64) != 0)
        return false;
    lj->v[lj->n].rel = strdup(rel);
    lj->v[lj->n].bytes = bytes;
    if (!lj->v[lj->n].rel)
        return false;
    lj->n++;
    return true;
}

/* abs is the folder's real path (no symlinks: the walk never enters one). */
static void list_walk(list_job *lj, const char *abs, const char *rel, int depth)
{
    if (depth > LIST_MAX_DEPTH) {
        lj->truncated = true;
        return;
    }
    DIR *d = opendir(abs);
    if (!d)
        return;
    struct dirent *de;
    while ((de = readdir(d))) {
        if (lj->n >= LIST_MAX_FILES || now_ms() > lj->deadline) {
            lj->truncated = true;
            break;
        }
        /* Hidden files, ".", "..", and names a reply line cannot carry. */
        if (!path_name_listable(de->d_name))
            continue;
        char childrel[PATH_MAX], childabs[PATH_MAX];
        int n = snprintf(childrel, sizeof childrel, "%s%s%s", rel, rel[0] ? "/" : "", de->d_name);
        int m = snprintf(childabs, sizeof childabs, "%s/%s", abs, de->d_name);
        if (n < 0 || (size_t)n >= 1024 || m < 0 || (size_t)m >= sizeof childabs)
            continue;
        struct stat st;
        if (lstat(childabs, &st) != 0)
            continue;
        if (S_ISLNK(st.st_mode)) {
            /* Same policy as OPEN (inside the root, a listable target);
             * a link to a folder is not followed. */
            char real[PATH_MAX];
            if (path_resolve_under(lj->root, childrel, real, sizeof real, NULL) != 0 ||
                stat(real, &st) != 0 || !S_ISREG(st.st_mode))
                continue;
        }
        if (S_ISDIR(st.st_mode)) {
            list_walk(lj, childabs, childrel, depth + 1);
            if (lj->truncated && (lj->n >= LIST_MAX_FILES || now_ms() > lj->deadline))
                break;
        } else if (S_ISREG(st.st_mode) && is_volume_file(de->d_name)) {
            if (!list_add(lj, childrel, (long long)st.st_size)) {
                lj->truncated = true;
                break;
            }
        }
    }
    closedir(d);
}

static int entry_cmp(const void *a, const void *b)
{
    return strcmp(((const list_entry *)a)->rel, ((const list_entry *)b)->rel);
}

static void list_run(job *j)
{
    list_job *lj = (list_job *)j;
    char start[PATH_MAX];
    if (lj->arg[0]) {
        lj->rc = path_resolve_under(lj->root, lj->arg, start, sizeof start, &lj->err);
        if (lj->rc)
            return;
        struct stat st;
        if (stat(start, &st) != 0 || !S_ISDIR(st.st_mode)) {
            lj->rc = sp_fail(&lj->err, SP_BAD_REQUEST, "LIST: not a directory: %s", lj->arg);
            return;
        }
    } else {
        snprintf(start, sizeof start, "%s", lj->root);
    }
    lj->deadline = now_ms() + lj->budget_ms;
    list_walk(lj, start, lj->arg, 0);
    if (lj->n > 1) /* qsort's base must not be NULL, even for 0 entries */
        qsort(lj->v, lj->n, sizeof *lj->v, entry_cmp);
}

static void list_done(job *j)
{
    list_job *lj = (list_job *)j;
    conn *c = lj->c;
    if (!conn_gone(c) && !atomic_load(&j->cancelled) && j->ran) {
        if (lj->rc) {
            conn_err(c, lj->rc, "%s", lj->err.text);
        } else {
            char word[2 * 1024 + 3];
            for (size_t i = 0; i < lj->n; i++)
                if (proto_quote_word(lj->v[i].rel, word, sizeof word))
                    conn_line(c, "FILE %s %lld", word, lj->v[i].bytes);
            conn_ok(c, "%zu%s", lj->n, lj->truncated ? " truncated" : "");
        }
    }
    for (size_t i = 0; i < lj->n; i++)
        free(lj->v[i].rel);
    free(lj->v);
    free(lj);
    conn_end_job(c);
}

/* SPLATD_LIST_BUDGET_MS overrides the time budget (tests). */
static double list_budget_ms(void)
{
    const char *env = getenv("SPLATD_LIST_BUDGET_MS");
    char *end;
    double v = env ? strtod(env, &end) : 0;
    if (env && *env && *end == '\0' && v >= 0 && v <= 3600e3)
        return v;
    return LIST_BUDGET_MS;
}

int cmd_list(conn *c, int argc, char **argv, sp_err *err)
{
    const char *arg = argc == 2 && strcmp(argv[1], ".") != 0 ? argv[1] : "";
    if (strlen(arg) >= sizeof ((list_job *)0)->arg)
        return sp_fail(err, SP_BAD_REQUEST, "path too long");
    list_job *lj = calloc(1, sizeof *lj);
    if (!lj)
        return sp_fail(err, SP_INTERNAL, "out of memory");
    lj->base.run = list_run;
    lj->base.done = list_done;
    lj->c = c;
    snprintf(lj->root, sizeof lj->root, "%s", c->srv->cfg.data_root);
    /* Keep "dir/" from producing "dir//file". */
    snprintf(lj->arg, sizeof lj->arg, "%s", arg);
    size_t rl = strlen(lj->arg);
    while (rl > 0 && lj->arg[rl - 1] == '/')
        lj->arg[--rl] = '\0';
    lj->budget_ms = list_budget_ms();
    conn_begin_job(c, &lj->base);
    return CMD_ASYNC;
}

/* ---- OPEN / VAR / TIME: load jobs ----------------------------------------- */

enum load_kind { LOAD_OPEN, LOAD_VAR, LOAD_TIME, LOAD_FLIP, LOAD_INDEX };

typedef struct load_job {
    job base;                 /* first: the job queue sees only this */
    conn *c;
    enum load_kind kind;
    char abspath[PATH_MAX];
    char relpath[1024];
    bool raw;
    long nx, ny, nz;
    char rawtype[16];
    dataset *ds;              /* OPEN: the new dataset; VAR/TIME: the session's */
    int var;
    size_t t;
    bool flip[3];             /* FLIP's toggles the volume is loaded with */
    int flip_axis;            /* FLIP: the axis it changed */
    uint64_t extra[16];       /* the extra dimensions' indices, by position of var (INDEX) */
    bool full;                /* VAR ... FULL: no preview, even if it does not fit */
    int index_dim;            /* INDEX: the dataset dimension it sets, and to what */
    uint64_t index_value;
    volume *vol;              /* result */
    double ms;
    int rc;
    sp_err err;
    /* The load's progress (load_progress): planes done of total, and the
     * PROGRESS lines asked for so far (job thread only). */
    _Atomic uint64_t done, total;
    int lines;
    double last_line_ms;
} load_job;

/* A load that has taken this long sends PROGRESS lines, at most every
 * LOAD_PROGRESS_EVERY_MS, the last at its final plane; a faster one answers
 * with its OK alone (docs/protocol.md, OPEN). */
#define LOAD_PROGRESS_AFTER_MS 200.0
#define LOAD_PROGRESS_EVERY_MS 100.0

static void load_progress(void *ctx, uint64_t done, uint64_t total)
{
    load_job *lj = ctx;
    /* Never backwards: a waiter whose loader failed reads the step itself. */
    if (total == atomic_load(&lj->total) && done < atomic_load(&lj->done))
        return;
    atomic_store(&lj->done, done);
    atomic_store(&lj->total, total);
    double now = now_ms();
    if (now - lj->base.started_ms < LOAD_PROGRESS_AFTER_MS)
        return;
    if (done < total ? lj->lines && now - lj->last_line_ms < LOAD_PROGRESS_EVERY_MS : !lj->lines)
        return; /* the OK follows the last plane at once */
    lj->lines++;
    lj->last_line_ms = now;
    jobq_progress(lj->c->srv->jobs, &lj->base);
}

/* Loop thread: `PROGRESS <planes done> <total> read <variable>`. */
static void load_progress_line(job *j)
{
    load_job *lj = (load_job *)j;
    if (conn_gone(lj->c) || !lj->ds || lj->var < 0)
        return;
    char word[2 * sizeof lj->ds->vars[0].name + 3];
    if (proto_quote_word(lj->ds->vars[lj->var].name, word, sizeof word))
        conn_line(lj->c, "PROGRESS %llu %llu read %s", (unsigned long long)atomic_load(&lj->done),
                  (unsigned long long)atomic_load(&lj->total), word);
}

static void load_run(job *j)
{
    load_job *lj = (load_job *)j;
    double t0 = now_ms();
    if (lj->kind == LOAD_OPEN) {
        lj->rc = lj->raw ? dataset_open_raw(lj->abspath, lj->relpath, lj->nx, lj->ny, lj->nz,
                                            lj->rawtype, &lj->ds, &lj->err)
                         : dataset_open_netcdf(lj->abspath, lj->relpath, &lj->ds, &lj->err);
        if (lj->rc)
            return;
        if (lj->c->srv->remote)
            dataset_set_remote(lj->ds, lj->c->srv->remote);
        lj->var = dataset_first_renderable(lj->ds);
        lj->t = 0;
        lj->flip[0] = lj->flip[1] = lj->flip[2] = false; /* a new file: its own orientation */
        lj->full = false;
    }
    if (lj->var >= 0)
    {
        ds_selection sel;
        memset(&sel, 0, sizeof sel);
        memcpy(sel.flip, lj->flip, sizeof sel.flip);
        memcpy(sel.extra, lj->extra, sizeof sel.extra);
        /* Larger than the budget: a strided preview that fits, unless the
         * whole variable was asked for (VAR <name> FULL).  It fits with
         * its classification: the volume takes 5 bytes a voxel and the
         * renderer up to about 12 more (codes, one axis's voxel list), so
         * the preview may take a quarter of the budget. */
        size_t budget = vcache_budget(lj->c->srv->cache);
        const ds_var *dv = &lj->ds->vars[lj->var];
        double whole = (double)dv->nx * (double)dv->ny * (double)dv->nz * (sizeof(float) + 1);
        /* Under --mpi a rank holds its home slab and its slabs, rank 0
         * included (docs/parallel.md, "Rank 0 holds only its slabs"):
         * at most about 4/N of the variable, each in its own budget. */
        const double share = lj->c->srv->remote && dataset_can_slab(lj->ds, lj->var)
                                 ? fmin(1.0, 4.0 / lj->c->srv->ranks)
                                 : 1.0;
        sel.stride = lj->full || whole * share <= (double)budget
                         ? 1
                         : dataset_preview_stride(lj->ds, lj->var,
                                                  (size_t)((double)budget / 4 / share));
        ds_progress prog = {.fn = load_progress, .ctx = lj};
        lj->rc = dataset_load_progress(lj->ds, lj->var, lj->t, &sel, lj->c->srv->cache, &lj->vol,
                                       NULL, &prog, &lj->err);
    }
    lj->ms = now_ms() - t0;
}

/* A volume's min and max as reply words: "-" for both when no voxel is
 * valid (docs/protocol.md, RANGE), so an all-missing step never reads as
 * the range 0..0. */
static void range_words(const volume *v, char lo[32], char hi[32])
{
    if (v->nvalid == 0) {
        strcpy(lo, "-");
        strcpy(hi, "-");
        return;
    }
    snprintf(lo, 32, "%.9g", (double)v->min);
    snprintf(hi, 32, "%.9g", (double)v->max);
}

static void reply_var(conn *c, const char *prefix)
{
    const session *s = &c->sess;
    const ds_var *v = &s->ds->vars[s->var];
    char lo[32], hi[32], preview[32] = "";
    range_words(s->vol, lo, hi);
    if (s->vol->stride > 1)
        snprintf(preview, sizeof preview, " PREVIEW 1/%u", s->vol->stride);
    conn_ok(c, "%s%s %zu %zu %zu %zu %s %s%s", prefix, v->name, v->nx, v->ny, v->nz, v->nt, lo, hi,
            preview);
}

static void load_done(job *j)
{
    load_job *lj = (load_job *)j;
    conn *c = lj->c;
    server *srv = c->srv;
    if (conn_gone(c) || atomic_load(&j->cancelled) || lj->rc) {
        if (lj->rc && !conn_gone(c))
            conn_err(c, lj->rc, "%s", lj->err.text);
        if (lj->vol)
            vcache_release(srv->cache, lj->vol);
        if (lj->kind == LOAD_OPEN && lj->ds)
            dataset_close(lj->ds);
        free(lj);
        conn_end_job(c);
        return;
    }
    session *s = &c->sess;
    if (lj->kind == LOAD_OPEN) {
        session_clear(s, srv);
        s->ds = lj->ds;
        s->t = 0;
        s->flip[0] = s->flip[1] = s->flip[2] = false;
        s->dim_index = calloc((size_t)(s->ds->ndims ? s->ds->ndims : 1), sizeof *s->dim_index);
        log_msg(LOG_INFO, "conn %lu: opened %s (%s, %d vars, %zu steps) in %.1f ms", c->id,
                s->ds->relpath, s->ds->format, s->ds->nvars, s->ds->nt, lj->ms);
    } else if (s->vol) {
        vcache_release(srv->cache, s->vol);
    }
    bool new_var = lj->kind == LOAD_OPEN || lj->kind == LOAD_VAR;
    if (new_var)
        s->full = lj->full;
    if (lj->kind == LOAD_INDEX && s->dim_index)
        s->dim_index[lj->index_dim] = lj->index_value;
    memcpy(s->flip, lj->flip, sizeof s->flip);
    if (lj->kind != LOAD_TIME)
        session_stop_prefetch(s); /* a new file, variable or selection */
    int dir = lj->t < s->t ? -1 : 1;
    s->var = lj->var;
    s->t = lj->t;
    s->vol = lj->vol;
    if (lj->kind == LOAD_TIME) {
        /* Stepping through time: read the next steps in the direction of
         * travel while this one is looked at (prefetch.h). */
        if (!s->prefetch)
            s->prefetch = prefetch_new();
        ds_selection sel;
        session_selection(s, &sel);
        prefetch_follow(s->prefetch, srv, s->ds, s->var, &sel, s->t, dir);
    }
    if (new_var)
        session_reset_classification(s);
    if (lj->kind == LOAD_OPEN) {
        char word[2 * sizeof s->ds->relpath + 3];
        proto_quote_word(s->ds->relpath, word, sizeof word);
        if (s->var < 0)
            conn_ok(c, "%s - 0 0 0 %zu (no renderable variable)", word, s->ds->nt);
        else {
            char prefix[sizeof word + 1];
            snprintf(prefix, sizeof prefix, "%s ", word);
            reply_var(c, prefix);
        }
    } else if (lj->kind == LOAD_VAR) {
        reply_var(c, "");
    } else if (lj->kind == LOAD_INDEX) {
        conn_ok(c, "%s %llu", s->ds->dims[lj->index_dim].name,
                (unsigned long long)lj->index_value);
    } else if (lj->kind == LOAD_FLIP) {
        conn_ok(c, "%c %s", "xyz"[lj->flip_axis], s->flip[lj->flip_axis] ? "ON" : "OFF");
    } else {
        const dataset *ds = s->ds;
        /* A variable without the time dimension in a file whose record
         * dimension is empty has one step and no coordinate. */
        bool step = s->t < ds->nt;
        double tv = step && ds->time_values ? ds->time_values[s->t] : (double)s->t;
        char date[48];
        if (step && ds->time_labels && ds->time_labels[s->t])
            conn_line(c, "LABEL %s", ds->time_labels[s->t]);
        if (step && time_ref_date(&ds->time_ref, tv, date, sizeof date))
            conn_line(c, "DATE %s", date);
        if (step)
            conn_ok(c, "%zu %.17g %s", s->t, tv, ds->time_units[0] ? ds->time_units : "-");
        else
            conn_ok(c, "%zu - -", s->t);
    }
    free(lj);
    conn_end_job(c);
}

/* The session's INDEX selections as the per-position indices of var. */
static void fill_extra(load_job *lj, const session *s)
{
    memset(lj->extra, 0, sizeof lj->extra);
    if (!s->dim_index || lj->var < 0)
        return;
    const ds_var *v = &s->ds->vars[lj->var];
    for (int p = 0; p < v->ndims; p++)
        if (dataset_is_extra(v, p))
            lj->extra[p] = s->dim_index[v->dimids[p]];
}

static load_job *load_job_new(conn *c, enum load_kind kind, sp_err *err);

/* A job that decodes variable var of the open dataset again at step t,
 * with the session's selection (VAR, TIME, FLIP, INDEX adjust it). */
static load_job *reload_job(conn *c, enum load_kind kind, int var, size_t t, sp_err *err)
{
    load_job *lj = load_job_new(c, kind, err);
    if (!lj)
        return NULL;
    lj->ds = c->sess.ds;
    lj->var = var;
    lj->t = t;
    fill_extra(lj, &c->sess);
    return lj;
}

static load_job *load_job_new(conn *c, enum load_kind kind, sp_err *err)
{
    load_job *lj = calloc(1, sizeof *lj);
    if (!lj) {
        sp_fail(err, SP_INTERNAL, "out of memory");
        return NULL;
    }
    lj->base.run = load_run;
    memcpy(lj->flip, c->sess.flip, sizeof lj->flip); /* OPEN clears them in load_done */
    lj->full = c->sess.full;
    lj->base.done = load_done;
    lj->base.progress = load_progress_line;
    lj->c = c;
    lj->kind = kind;
    lj->var = -1;
    return lj;
}

int cmd_open(conn *c, int argc, char **argv, sp_err *err)
{
    if (argc != 2 && argc != 6)
        return sp_fail(err, SP_BAD_REQUEST,
                       "OPEN: usage: OPEN <path> | OPEN <path> <nx> <ny> <nz> <type>");
    long nx = 0, ny = 0, nz = 0;
    if (argc == 6) {
        int rc;
        if ((rc = arg_long("OPEN", "nx", argv[2], 1, VOCAB_RAW_DIM_MAX, &nx, err)) ||
            (rc = arg_long("OPEN", "ny", argv[3], 1, VOCAB_RAW_DIM_MAX, &ny, err)) ||
            (rc = arg_long("OPEN", "nz", argv[4], 1, VOCAB_RAW_DIM_MAX, &nz, err)))
            return rc;
        int ti;
        if ((rc = arg_choice("OPEN", "type", argv[5], vocab_raw_types.names, &ti, err)))
            return rc;
    }
    load_job *lj = load_job_new(c, LOAD_OPEN, err);
    if (!lj)
        return SP_INTERNAL;
    int rc = path_resolve_under(c->srv->cfg.data_root, argv[1], lj->abspath, sizeof lj->abspath,
                                err);
    if (rc) {
        free(lj);
        return rc;
    }
    struct stat st;
    if (stat(lj->abspath, &st) != 0 || !S_ISREG(st.st_mode)) {
        free(lj);
        return sp_fail(err, SP_BAD_REQUEST, "OPEN: not a regular file: %s", argv[1]);
    }
    snprintf(lj->relpath, sizeof lj->relpath, "%s", argv[1]);
    if (argc == 6) {
        lj->raw = true;
        lj->nx = nx;
        lj->ny = ny;
        lj->nz = nz;
        snprintf(lj->rawtype, sizeof lj->rawtype, "%s", argv[5]);
        for (char *p = lj->rawtype; *p; p++)
            *p = (char)((*p >= 'A' && *p <= 'Z') ? *p - 'A' + 'a' : *p);
    }
    conn_begin_job(c, &lj->base);
    return CMD_ASYNC;
}

int cmd_var(conn *c, int argc, char **argv, sp_err *err)
{
    session *s = &c->sess;
    bool full = false;
    if (argc == 3) {
        static const char *const words[] = {"FULL", NULL};
        int w, rc = arg_choice("VAR", "option", argv[2], words, &w, err);
        if (rc)
            return rc;
        full = true;
    }
    int v = dataset_find_var(s->ds, argv[1]);
    if (v < 0)
        return sp_fail(err, SP_NOT_FOUND, "VAR: no variable '%.100s' (VARS lists them)", argv[1]);
    if (!s->ds->vars[v].renderable && s->ds->vars[v].time_pos >= 0 && s->ds->vars[v].nt == 0)
        return sp_fail(err, SP_CONFLICT, "VAR: '%.100s' has no time steps yet (its record "
                       "dimension is empty)", argv[1]);
    if (!s->ds->vars[v].renderable)
        return sp_fail(err, SP_BAD_REQUEST,
                       "VAR: '%.100s' is not renderable (it needs 3 dimensions of size >= 2 "
                       "besides time)",
                       argv[1]);
    load_job *lj = reload_job(c, LOAD_VAR, v, s->t < s->ds->vars[v].nt ? s->t : 0, err);
    if (!lj)
        return SP_INTERNAL;
    lj->full = full;
    conn_begin_job(c, &lj->base);
    return CMD_ASYNC;
}

int cmd_time(conn *c, int argc, char **argv, sp_err *err)
{
    session *s = &c->sess;
    if (s->var < 0)
        return sp_fail(err, SP_CONFLICT, "TIME: no renderable variable selected");
    long t;
    long nt = (long)s->ds->vars[s->var].nt;
    int rc = arg_long("TIME", "index", argv[1], 0, nt - 1, &t, err);
    if (rc)
        return rc;
    load_job *lj = reload_job(c, LOAD_TIME, s->var, (size_t)t, err);
    if (!lj)
        return SP_INTERNAL;
    conn_begin_job(c, &lj->base);
    return CMD_ASYNC;
}

/* FLIP <x|y|z> ON|OFF: reverses an axis on top of what the file's
 * coordinates say (docs/data.md, "Orientation"), for data without
 * orientation metadata; the volume is decoded again (a job). */
int cmd_flip(conn *c, int argc, char **argv, sp_err *err)
{
    session *s = &c->sess;
    if (s->var < 0)
        return sp_fail(err, SP_CONFLICT, "FLIP: no renderable variable selected");
    int axis, on, rc;
    if ((rc = arg_choice("FLIP", "axis", argv[1], vocab_axes.names, &axis, err)) ||
        (rc = arg_choice("FLIP", "state", argv[2], vocab_switch.names, &on, err)))
        return rc;
    load_job *lj = reload_job(c, LOAD_FLIP, s->var, s->t, err);
    if (!lj)
        return SP_INTERNAL;
    lj->flip[axis] = on;
    lj->flip_axis = axis;
    conn_begin_job(c, &lj->base);
    return CMD_ASYNC;
}

/* INDEX <dim> <i>: the index of an extra (non-time, non-spatial) dimension
 * of the selected variable (ERA-Interim's `month`, an ensemble member);
 * kept for every variable with that dimension until the next OPEN. */
int cmd_index(conn *c, int argc, char **argv, sp_err *err)
{
    session *s = &c->sess;
    if (s->var < 0)
        return sp_fail(err, SP_CONFLICT, "INDEX: no renderable variable selected");
    const ds_var *v = &s->ds->vars[s->var];
    int pos = -1;
    for (int p = 0; p < v->ndims; p++)
        if (dataset_is_extra(v, p) && strcmp(s->ds->dims[v->dimids[p]].name, argv[1]) == 0)
            pos = p;
    if (pos < 0)
        return sp_fail(err, SP_BAD_REQUEST,
                       "INDEX: '%.100s' is not an extra dimension of %s (INFO lists them)", argv[1],
                       v->name);
    int d = v->dimids[pos];
    long i;
    long len = (long)s->ds->dims[d].len;
    int rc = arg_long("INDEX", "index", argv[2], 0, len - 1, &i, err);
    if (rc)
        return rc;
    load_job *lj = reload_job(c, LOAD_INDEX, s->var, s->t, err);
    if (!lj)
        return SP_INTERNAL;
    lj->extra[pos] = (uint64_t)i;
    lj->index_dim = d;
    lj->index_value = (uint64_t)i;
    conn_begin_job(c, &lj->base);
    return CMD_ASYNC;
}

/* ---- metadata listings ---------------------------------------------------- */

static void line_dim(conn *c, const ds_dim *d)
{
    conn_line(c, "DIM %s %zu%s", d->name, d->len, d->unlimited ? " UNLIMITED" : "");
}

/* Units go in one word: spaces become '_' ("m s-1" -> "m_s-1"). */
static void one_word(const char *in, char *out, size_t n)
{
    if (!in[0]) {
        snprintf(out, n, "-");
        return;
    }
    size_t i = 0;
    for (; in[i] && i + 1 < n; i++)
        out[i] = (in[i] == ' ' || in[i] == '\t') ? '_' : in[i];
    out[i] = '\0';
}

static void line_var(conn *c, const dataset *ds, const ds_var *v)
{
    char dims[1024] = "", units[160];
    for (int k = 0; k < v->ndims; k++) {
        size_t n = strlen(dims);
        snprintf(dims + n, sizeof dims - n, "%s%s", k ? "," : "", ds->dims[v->dimids[k]].name);
    }
    if (!dims[0])
        strcpy(dims, "-");
    one_word(v->units, units, sizeof units);
    conn_line(c, "VAR %s %s %s %s %s %s", v->name, v->type_name, dims, units,
              v->renderable ? "RENDERABLE" : "-", v->long_name[0] ? v->long_name : "-");
}

static void line_attrs(conn *c, const char *owner, const ds_attr *a, int n)
{
    for (int i = 0; i < n; i++)
        conn_line(c, "ATTR %s %s %s", owner, a[i].name, a[i].value);
}

int cmd_dims(conn *c, int argc, char **argv, sp_err *err)
{
    const dataset *ds = c->sess.ds;
    for (int i = 0; i < ds->ndims; i++)
        line_dim(c, &ds->dims[i]);
    conn_ok(c, "%d", ds->ndims);
    return 0;
}

int cmd_vars(conn *c, int argc, char **argv, sp_err *err)
{
    const dataset *ds = c->sess.ds;
    for (int i = 0; i < ds->nvars; i++)
        line_var(c, ds, &ds->vars[i]);
    conn_ok(c, "%d", ds->nvars);
    return 0;
}

int cmd_attrs(conn *c, int argc, char **argv, sp_err *err)
{
    const dataset *ds = c->sess.ds;
    if (argc == 2 && strcasecmp(argv[1], "GLOBAL") != 0) {
        int v = dataset_find_var(ds, argv[1]);
        if (v < 0)
            return sp_fail(err, SP_NOT_FOUND, "ATTRS: no variable '%.100s'", argv[1]);
        line_attrs(c, ds->vars[v].name, ds->vars[v].attrs, ds->vars[v].nattrs);
        conn_ok(c, "%d", ds->vars[v].nattrs);
        return 0;
    }
    int n = ds->ngattrs;
    line_attrs(c, "GLOBAL", ds->gattrs, ds->ngattrs);
    if (argc == 1)
        for (int i = 0; i < ds->nvars; i++) {
            line_attrs(c, ds->vars[i].name, ds->vars[i].attrs, ds->vars[i].nattrs);
            n += ds->vars[i].nattrs;
        }
    conn_ok(c, "%d", n);
    return 0;
}

/* CALENDAR <calendar|-> <first date|-> <last date|->: the calendar
 * attribute as written ("standard" when the values have "since" units and
 * no calendar attribute, "-" without such units) and the dates of the first
 * and last steps, "-" when there are none (docs/protocol.md); with "since"
 * units that give no dates, a NOTE line saying why. */
static void line_calendar(conn *c, const dataset *ds)
{
    const char *cal = ds->time_calendar[0]         ? ds->time_calendar
                      : time_units_is_since(ds->time_units) ? "standard"
                                                            : "-";
    char first[48] = "-", last[48] = "-";
    if (ds->time_values && ds->nt > 0) {
        if (!time_ref_date(&ds->time_ref, ds->time_values[0], first, sizeof first))
            snprintf(first, sizeof first, "-");
        if (!time_ref_date(&ds->time_ref, ds->time_values[ds->nt - 1], last, sizeof last))
            snprintf(last, sizeof last, "-");
    }
    conn_line(c, "CALENDAR %s %s %s", cal, first, last);
    if (time_units_is_since(ds->time_units) && !ds->time_ref.ok && ds->time_ref.why &&
        ds->time_ref.why[0])
        conn_line(c, "NOTE %s no dates (%s)", ds->time_dim >= 0 ? ds->dims[ds->time_dim].name : "-",
                  ds->time_ref.why);
}

int cmd_info(conn *c, int argc, char **argv, sp_err *err)
{
    const session *s = &c->sess;
    const dataset *ds = s->ds;
    char word[2 * sizeof ds->relpath + 3];
    proto_quote_word(ds->relpath, word, sizeof word);
    conn_line(c, "DATASET %s", word);
    conn_line(c, "FORMAT %s", ds->format);
    for (int i = 0; i < ds->ndims; i++)
        line_dim(c, &ds->dims[i]);
    for (int i = 0; i < ds->nvars; i++)
        line_var(c, ds, &ds->vars[i]);
    line_attrs(c, "GLOBAL", ds->gattrs, ds->ngattrs);
    for (int i = 0; i < ds->nvars; i++)
        line_attrs(c, ds->vars[i].name, ds->vars[i].attrs, ds->vars[i].nattrs);
    conn_line(c, "TIMEAXIS %s %zu %s", ds->time_dim >= 0 ? ds->dims[ds->time_dim].name : "-",
              ds->nt, ds->time_units[0] ? ds->time_units : "-");
    line_calendar(c, ds);
    for (int i = 0; i < ds->nvars; i++) {
        const ds_var *v = &ds->vars[i];
        if (!v->renderable || v->nextra == 0)
            continue;
        char extra[512] = "";
        for (int k = 0; k < v->ndims; k++) {
            if (k == v->time_pos || k == v->axis_pos[0] || k == v->axis_pos[1] ||
                k == v->axis_pos[2])
                continue;
            size_t n = strlen(extra);
            snprintf(extra + n, sizeof extra - n, "%s%s", n ? "," : "", ds->dims[v->dimids[k]].name);
        }
        conn_line(c, "NOTE %s extra dimension(s) %s (INDEX <dim> <i> selects; EXTRA lists the "
                  "selected variable's)", v->name, extra);
    }
    if (s->var >= 0) {
        /* Per axis: its dimension, what its coordinate says, and whether it
         * is shown reversed (the file's orientation, then FLIP). */
        const ds_var *v = &ds->vars[s->var];
        bool file_flip[3];
        dataset_axis_flips(ds, s->var, file_flip);
        static const char *const kinds[] = {"-", "longitude", "latitude", "vertical", "coordinate"};
        for (int k = 0; k < 3; k++) {
            int p = v->axis_pos[k];
            if (p < 0)
                continue;
            int d = v->dimids[p];
            const cf_axis *a = ds->dim_axis ? &ds->dim_axis[d] : NULL;
            char range[96] = "-", units[96];
            if (a && a->kind != CF_AXIS_NONE)
                snprintf(range, sizeof range, "%.9g..%.9g", a->first, a->last);
            one_word(a ? a->units : "", units, sizeof units);
            const char *up = a && a->kind == CF_AXIS_VERTICAL ? (a->up < 0 ? " down" : " up") : "";
            conn_line(c, "AXIS %c %s %s%s %s %s %s", "xyz"[k], ds->dims[d].name,
                      kinds[a ? a->kind : 0], up, range, units,
                      file_flip[k] != s->flip[k] ? "FLIPPED" : "-");
        }
        for (int p = 0; p < v->ndims; p++)
            if (dataset_is_extra(v, p))
                conn_line(c, "EXTRA %s %llu %zu", ds->dims[v->dimids[p]].name,
                          (unsigned long long)(s->dim_index ? s->dim_index[v->dimids[p]] : 0),
                          ds->dims[v->dimids[p]].len);
        if (s->vol && s->vol->stride > 1)
            conn_line(c, "PREVIEW 1/%u %d %d %d of %zu %zu %zu (VAR %s FULL for all of it)",
                      s->vol->stride, s->vol->nx, s->vol->ny, s->vol->nz, v->nx, v->ny, v->nz,
                      v->name);
        double def[3];
        const char *why = dataset_spacing_why(ds, s->var, def);
        conn_line(c, "SPACING %.9g %.9g %.9g %s", s->rp.view.spacing[0], s->rp.view.spacing[1],
                  s->rp.view.spacing[2], s->spacing_user ? "user" : why);
        conn_line(c, "SELECTED %s %zu %zu %zu %zu %zu", v->name, s->t, v->nx, v->ny, v->nz, v->nt);
    } else {
        conn_line(c, "SELECTED - 0");
    }
    conn_ok_plain(c);
    return 0;
}

/* ---- RANGE / HISTOGRAM ------------------------------------------------------ */

static int need_volume(conn *c, const char *cmd, sp_err *err)
{
    if (!c->sess.vol)
        return sp_fail(err, SP_CONFLICT, "%s: no renderable variable selected", cmd);
    return 0;
}

int cmd_range(conn *c, int argc, char **argv, sp_err *err)
{
    if (argc == 2) {
        if (strcasecmp(argv[1], "ALL") != 0)
            return sp_fail(err, SP_BAD_REQUEST, "RANGE: expected ALL or nothing, got '%.40s'",
                           argv[1]);
        return cmd_series(c, "RANGE", 0, err);
    }
    int rc = need_volume(c, "RANGE", err);
    if (rc)
        return rc;
    const volume *v = c->sess.vol;
    char lo[32], hi[32];
    range_words(v, lo, hi);
    conn_ok(c, "%s %s %zu %zu", lo, hi, v->nvalid, v->nmissing);
    return 0;
}

/* HISTOGRAM reads every voxel (~50 ms for 600x600x160), so it is a job.  The
 * session's volume cannot change while the connection waits for it. */
typedef struct hist_job {
    job base;
    conn *c;
    const volume *vol;
    volume *held;              /* the voxels read for it (session_voxels), or NULL */
    int rc;
    sp_err err;
    long bins;
    size_t *count;
} hist_job;

void histogram_add(const volume *v, double lo, double hi, long bins, size_t *count)
{
    double width = (hi - lo) / (double)bins;
    size_t n = (size_t)v->nx * (size_t)v->ny * (size_t)v->nz;
    for (size_t i = 0; i < n; i++) {
        if (!v->valid[i])
            continue;
        count[series_bin((double)v->value[i], lo, width, bins)]++;
    }
}

void reply_bins(conn *c, double lo, double hi, long bins, const size_t *count)
{
    double width = (hi - lo) / (double)bins;
    for (long b = 0; b < bins; b++)
        conn_line(c, "BIN %.9g %.9g %zu", lo + width * (double)b,
                  b == bins - 1 ? hi : lo + width * (double)(b + 1), count[b]);
    conn_ok(c, "%ld", bins);
}

static void hist_run(job *j)
{
    hist_job *hj = (hist_job *)j;
    /* Under --mpi rank 0 may hold the header only: the ranks bin their
     * home slabs (docs/parallel.md, "Rank 0 holds only its slabs"), or,
     * when one cannot, the voxels are read here. */
    if (!volume_has_voxels(hj->vol) && hj->c->srv->remote) {
        int rc = mpi_frame_histogram(hj->vol, hj->vol->min, hj->vol->max, hj->bins, hj->count,
                                     &hj->err);
        if (rc != 1) {
            hj->rc = rc;
            return;
        }
    }
    if ((hj->rc = session_voxels(&hj->c->sess, hj->c->srv->cache, &hj->vol, &hj->held,
                                 &hj->err)))
        return;
    histogram_add(hj->vol, hj->vol->min, hj->vol->max, hj->bins, hj->count);
}

static void hist_done(job *j)
{
    hist_job *hj = (hist_job *)j;
    conn *c = hj->c;
    if (!conn_gone(c) && !atomic_load(&j->cancelled) && j->ran) {
        if (hj->rc)
            conn_err(c, hj->rc, "%s", hj->err.text);
        else
            reply_bins(c, hj->vol->min, hj->vol->max, hj->bins, hj->count);
    }
    if (hj->held)
        vcache_release(c->srv->cache, hj->held);
    free(hj->count);
    free(hj);
    conn_end_job(c);
}

int cmd_histogram(conn *c, int argc, char **argv, sp_err *err)
{
    int rc = need_volume(c, "HISTOGRAM", err);
    if (rc)
        return rc;
    long bins = 64;
    if (argc >= 2 && strcasecmp(argv[1], "ALL") == 0) {
        if (argc == 3 && (rc = arg_long("HISTOGRAM ALL", "bins", argv[2], 1,
                                        VOCAB_HISTOGRAM_MAX_BINS, &bins, err)))
            return rc;
        return cmd_series(c, "HISTOGRAM", (int)bins, err);
    }
    if (argc == 3)
        return sp_fail(err, SP_BAD_REQUEST, "HISTOGRAM: usage: HISTOGRAM [ALL] [bins]");
    if (argc == 2 &&
        (rc = arg_long("HISTOGRAM", "bins", argv[1], 1, VOCAB_HISTOGRAM_MAX_BINS, &bins, err)))
        return rc;
    /* Bins over [min, max] need a range: a step with no valid value has
     * none (RANGE says "- -"), so it is a state error, not empty bins. */
    if (c->sess.vol->nvalid == 0)
        return sp_fail(err, SP_CONFLICT,
                       "HISTOGRAM: no valid values at this time step (all %zu voxels are missing)",
                       c->sess.vol->nmissing);
    hist_job *hj = calloc(1, sizeof *hj);
    size_t *count = calloc((size_t)bins, sizeof *count);
    if (!hj || !count) {
        free(hj);
        free(count);
        return sp_fail(err, SP_INTERNAL, "out of memory");
    }
    hj->base.run = hist_run;
    hj->base.done = hist_done;
    hj->c = c;
    hj->vol = c->sess.vol;
    hj->bins = bins;
    hj->count = count;
    conn_begin_job(c, &hj->base);
    return CMD_ASYNC;
}
