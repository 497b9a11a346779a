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
    const char *what;
    atomic_size_t steps_done;
    size_t steps_total;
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

/* Reads every step; per step either accumulates the range or bins the
 * values.  Returns 0, an error code (sj->err), or -1 when cancelled. */
static int for_each_step(series_job *sj, bool histogram)
{
    vcache *cache = sj->c->srv->cache;
    for (size_t t = 0; t < sj->nt; t++) {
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
            sj->range.nvalid += v->nvalid;
            sj->range.nmissing += v->nmissing;
            sj->range.nt++;
        } else {
            histogram_add(v, sj->range.min, sj->range.max, sj->bins, sj->count);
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
        int rc = for_each_step(sj, false);
        if (rc) {
            sj->rc = rc;
            return;
        }
        series_put_range(sc, sj->key, &sj->range);
    }
    if (sj->bins && sj->range.any) {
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
        conn_line(sj->c, "PROGRESS %zu %zu %s", atomic_load(&sj->steps_done), sj->steps_total,
                  sj->what);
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
    /* Known: answer at once. */
    if (sj->have_range &&
        (!bins || !sj->range.any || series_get_histogram(c->srv->series, sj->key, bins, sj->count))) {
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
    sj->steps_total = (sj->have_range ? 0 : sj->nt) + (bins ? sj->nt : 0);
    conn_begin_job(c, &sj->base);
    return CMD_ASYNC;
}
