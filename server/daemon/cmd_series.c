/* RANGE ALL and HISTOGRAM ALL [bins]: over every time step of the selected
 * variable (with the session's extra indices and preview stride), so that a
 * transfer function fits the whole series (TRex; docs/protocol.md).  A job
 * reads the steps one at a time through the volume cache, answering
 * `PROGRESS <done> <total> <what>` lines as it goes; results are kept in
 * the daemon's series cache (series.h), so asking again, from any session,
 * answers at once. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "server/daemon/args.h"
#include "server/daemon/commands.h"
#include "server/daemon/jobs.h"
#include "server/data/series.h"
#include "server/parallel/mpi_frame.h"
#include "shared/timing.h"

/* The series cache keeps as many bins as HISTOGRAM ALL may ask for. */
_Static_assert(SERIES_MAX_BINS >= VOCAB_HISTOGRAM_MAX_BINS, "series bins hold HISTOGRAM's");

/* At most this often a PROGRESS line (plus one when the work starts). */
#define PROGRESS_EVERY_MS 100.0

typedef struct series_job {
    job base;
    conn *c;
    dataset *ds;
    int var;
    size_t nt;
    ds_selection sel;
    char key[4600];
    int bins;                  /* 0: RANGE ALL */
    bool have_range;           /* the range came from the cache */
    series_range range;
    size_t *count;             /* bins counts */
    /* The range pass's table of distinct values (value_add): open
     * addressing on the float's bits, VALUE_SLOTS slots; NULL when it
     * could not be made or the series has more than SERIES_MAX_VALUES. */
    uint32_t *vkey;
    size_t *vcount;
    bool *vused;
    size_t nvalues;
    const char *what;
    atomic_size_t steps_done;
    atomic_size_t steps_total; /* grows by nt when the binning pass must read */
    double last_progress_ms;
    int rc;
    sp_err err;
} series_job;

static void series_key(const session *s, const ds_selection *sel, char *out, size_t n)
{
    const ds_var *v = &s->ds->vars[s->var];
    int len = snprintf(out, n, "%s|%s|%u", s->ds->cache_id, v->name, sel->stride);
    for (int p = 0; p < v->ndims && len > 0 && (size_t)len < n; p++)
        len += snprintf(out + len, n - (size_t)len, "|%llu", (unsigned long long)sel->extra[p]);
}

static void report(series_job *sj, bool force)
{
    double now = now_ms();
    if (!force && now - sj->last_progress_ms < PROGRESS_EVERY_MS)
        return;
    sj->last_progress_ms = now;
    jobq_progress(sj->c->srv->jobs, &sj->base);
}

/* Twice the values kept: the table stays at most half full. */
#define VALUE_SLOTS (2 * SERIES_MAX_VALUES)

static void values_drop(series_job *sj)
{
    free(sj->vkey);
    free(sj->vcount);
    free(sj->vused);
    sj->vkey = NULL;
    sj->vcount = NULL;
    sj->vused = NULL;
}

/* Counts step v's valid values in the table; drops the table once the
 * series has more distinct values than it keeps. */
static void values_add(series_job *sj, const volume *v)
{
    if (!volume_has_voxels(v)) {
        values_drop(sj); /* a header: the binning pass asks the ranks */
        return;
    }
    size_t n = (size_t)v->nx * (size_t)v->ny * (size_t)v->nz;
    for (size_t i = 0; i < n && sj->vkey; i++) {
        if (!v->valid[i])
            continue;
        uint32_t bits;
        memcpy(&bits, &v->value[i], sizeof bits);
        /* Fibonacci hashing (Knuth, TAOCP 6.4): neighbouring floats spread. */
        size_t h = (size_t)((bits * 2654435769u) >> 15) & (VALUE_SLOTS - 1);
        while (sj->vused[h] && sj->vkey[h] != bits)
            h = (h + 1) & (VALUE_SLOTS - 1);
        if (!sj->vused[h]) {
            if (sj->nvalues == SERIES_MAX_VALUES) {
                values_drop(sj);
                return;
            }
            sj->vused[h] = true;
            sj->vkey[h] = bits;
            sj->nvalues++;
        }
        sj->vcount[h]++;
    }
}

/* The table, packed, into the series cache. */
static void values_put(series_job *sj, series_cache *sc)
{
    if (!sj->vkey)
        return;
    size_t n = 0;
    for (size_t h = 0; h < VALUE_SLOTS; h++)
        if (sj->vused[h]) {
            sj->vkey[n] = sj->vkey[h];
            sj->vcount[n] = sj->vcount[h];
            n++;
        }
    series_put_values(sc, sj->key, sj->vkey, sj->vcount, n);
}

/* A header's bins (under --mpi): the ranks', added to the series' counts;
 * when a rank cannot, step t's voxels read here. */
static int step_bins_remote(series_job *sj, const volume *hdr, size_t t)
{
    int rc = mpi_frame_histogram(hdr, sj->range.min, sj->range.max, sj->bins, sj->count, &sj->err);
    if (rc != 1)
        return rc;
    ds_selection here = sj->sel;
    here.voxels_here = true;
    volume *v = NULL;
    vcache *cache = sj->c->srv->cache;
    if ((rc = dataset_load_sel(sj->ds, sj->var, t, &here, cache, &v, &sj->err)))
        return rc;
    histogram_add(v, sj->range.min, sj->range.max, sj->bins, sj->count);
    vcache_release(cache, v);
    return 0;
}

/* Reads every step; per step either accumulates the range (and the table
 * of values) or bins the values.  The binning pass goes backwards: the
 * steps the range pass read last are the ones still in the cache.
 * Returns 0, an error code (sj->err), or -1 when cancelled. */
static int for_each_step(series_job *sj, bool histogram)
{
    vcache *cache = sj->c->srv->cache;
    for (size_t i = 0; i < sj->nt; i++) {
        size_t t = histogram ? sj->nt - 1 - i : i;
        if (atomic_load(&sj->base.cancelled))
            return -1;
        volume *v = NULL;
        int rc = dataset_load_sel(sj->ds, sj->var, t, &sj->sel, cache, &v, &sj->err);
        if (rc)
            return rc;
        if (!histogram) {
            if (v->nvalid) {
                if (!sj->range.any || v->min < sj->range.min)
                    sj->range.min = v->min;
                if (!sj->range.any || v->max > sj->range.max)
                    sj->range.max = v->max;
                sj->range.any = true;
            }
            values_add(sj, v);
            sj->range.nvalid += v->nvalid;
            sj->range.nmissing += v->nmissing;
            sj->range.nt++;
        } else if (volume_has_voxels(v)) {
            histogram_add(v, sj->range.min, sj->range.max, sj->bins, sj->count);
        } else if ((rc = step_bins_remote(sj, v, t))) {
            vcache_release(cache, v);
            return rc;
        }
        vcache_release(cache, v);
        atomic_fetch_add(&sj->steps_done, 1);
        report(sj, false);
    }
    return 0;
}

static void series_run(job *j)
{
    series_job *sj = (series_job *)j;
    series_cache *sc = sj->c->srv->series;
    report(sj, true);
    if (!sj->have_range) {
        sj->vkey = malloc(sizeof *sj->vkey * VALUE_SLOTS);
        sj->vcount = calloc(VALUE_SLOTS, sizeof *sj->vcount);
        sj->vused = calloc(VALUE_SLOTS, sizeof *sj->vused);
        if (!sj->vkey || !sj->vcount || !sj->vused)
            values_drop(sj); /* HISTOGRAM ALL then reads the steps again */
        int rc = for_each_step(sj, false);
        if (rc) {
            values_drop(sj);
            sj->rc = rc;
            return;
        }
        series_put_range(sc, sj->key, &sj->range);
        values_put(sj, sc);
        values_drop(sj);
    }
    /* From the range pass's table when it kept one: no step read again. */
    if (sj->bins && sj->range.any &&
        series_histogram_from_values(sc, sj->key, sj->range.min, sj->range.max, sj->bins,
                                     sj->count)) {
        series_put_histogram(sc, sj->key, sj->bins, sj->count);
        return;
    }
    if (sj->bins && sj->range.any) {
        if (!sj->have_range)
            atomic_fetch_add(&sj->steps_total, sj->nt);
        int rc = for_each_step(sj, true);
        if (rc) {
            sj->rc = rc;
            return;
        }
        series_put_histogram(sc, sj->key, sj->bins, sj->count);
    }
}

static void series_progress(job *j)
{
    series_job *sj = (series_job *)j;
    if (!conn_gone(sj->c))
        conn_line(sj->c, "PROGRESS %zu %zu %s", atomic_load(&sj->steps_done),
                  atomic_load(&sj->steps_total), sj->what);
}

static void reply_range(conn *c, const series_range *r)
{
    if (r->any)
        conn_ok(c, "%.9g %.9g %zu %zu %zu", r->min, r->max, r->nvalid, r->nmissing, r->nt);
    else
        conn_ok(c, "- - %zu %zu %zu", r->nvalid, r->nmissing, r->nt);
}

/* HISTOGRAM ALL's answer: BIN lines as HISTOGRAM's, over the series range. */
static int reply_histogram(conn *c, const series_range *r, int bins, const size_t *count,
                           sp_err *err)
{
    if (!r->any)
        return sp_fail(err, SP_CONFLICT,
                       "HISTOGRAM ALL: no valid values at any of the %zu time steps", r->nt);
    reply_bins(c, r->min, r->max, bins, count);
    return 0;
}

static void series_done(job *j)
{
    series_job *sj = (series_job *)j;
    conn *c = sj->c;
    if (!conn_gone(c) && !atomic_load(&j->cancelled) && j->ran) {
        if (sj->rc > 0)
            conn_err(c, sj->rc, "%s", sj->err.text);
        else if (sj->rc == 0 && !sj->bins)
            reply_range(c, &sj->range);
        else if (sj->rc == 0) {
            sp_err err = {0};
            int rc = reply_histogram(c, &sj->range, sj->bins, sj->count, &err);
            if (rc)
                conn_err(c, rc, "%s", err.text);
        }
    }
    free(sj->count);
    free(sj);
    conn_end_job(c);
}

int cmd_series(conn *c, const char *cmd, int bins, sp_err *err)
{
    session *s = &c->sess;
    if (!s->vol)
        return sp_fail(err, SP_CONFLICT, "%s ALL: no renderable variable selected", cmd);
    const ds_var *v = &s->ds->vars[s->var];
    series_job *sj = calloc(1, sizeof *sj);
    if (!sj)
        return sp_fail(err, SP_INTERNAL, "out of memory");
    sj->nt = v->time_pos >= 0 ? s->ds->nt : 1;
    session_selection(s, &sj->sel);
    /* Under --mpi (docs/parallel.md, "Rank 0 holds only its slabs") each
     * step is a header whose statistics the ranks sum, and its bins are
     * the ranks' (mpi_frame_histogram); there is no table of values then. */
    series_key(s, &sj->sel, sj->key, sizeof sj->key);
    sj->bins = bins;
    sj->have_range = series_get_range(c->srv->series, sj->key, &sj->range);
    if (bins) {
        sj->count = calloc((size_t)bins, sizeof *sj->count);
        if (!sj->count) {
            free(sj);
            return sp_fail(err, SP_INTERNAL, "out of memory");
        }
    }
    /* Known, or binned from RANGE ALL's table of values: answer at once. */
    if (sj->have_range &&
        (!bins || !sj->range.any || series_get_histogram(c->srv->series, sj->key, bins, sj->count) ||
         series_histogram_from_values(c->srv->series, sj->key, sj->range.min, sj->range.max, bins,
                                      sj->count))) {
        int rc = 0;
        if (!bins)
            reply_range(c, &sj->range);
        else
            rc = reply_histogram(c, &sj->range, bins, sj->count, err);
        free(sj->count);
        free(sj);
        return rc;
    }
    sj->base.run = series_run;
    sj->base.done = series_done;
    sj->base.progress = series_progress;
    sj->c = c;
    sj->ds = s->ds;
    sj->var = s->var;
    sj->what = bins ? "HISTOGRAM_ALL" : "RANGE_ALL";
    /* One pass (the range's, or the binning's when the range is known); a
     * binning pass after the range's adds its steps (series_run). */
    atomic_store(&sj->steps_total, sj->nt);
    conn_begin_job(c, &sj->base);
    return CMD_ASYNC;
}
