/* Reading ahead in time: see prefetch.h. */
#include "server/daemon/prefetch.h"

#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "server/daemon/jobs.h"
#include "server/daemon/server.h"
#include "server/data/vcache.h"

struct prefetch {
    pthread_mutex_t lock;       /* guards stats and the fields below */
    prefetch_stats stats;
    atomic_int refs;            /* the session's, and the running job's */
    atomic_bool cancel;         /* the running job stops after its step */
    /* what the running job reads (to tell whether it still serves the session) */
    dataset *ds;
    int var;
    ds_selection sel;
    size_t ahead_to;            /* the last step it will read */
    int dir;
};

typedef struct prefetch_job {
    job base;
    prefetch *pf;
    vcache *cache;
    dataset *ds;
    int var;
    ds_selection sel;
    size_t from, to;            /* read from .. to, stepping dir (to included) */
    int dir;
} prefetch_job;

prefetch *prefetch_new(void)
{
    prefetch *pf = calloc(1, sizeof *pf);
    if (!pf)
        return NULL;
    pthread_mutex_init(&pf->lock, NULL);
    atomic_init(&pf->refs, 1);
    return pf;
}

static void prefetch_unref(prefetch *pf)
{
    if (atomic_fetch_sub(&pf->refs, 1) == 1) {
        pthread_mutex_destroy(&pf->lock);
        free(pf);
    }
}

void prefetch_free(prefetch *pf)
{
    if (!pf)
        return;
    atomic_store(&pf->cancel, true);
    prefetch_unref(pf);
}

static void prefetch_run(job *j)
{
    prefetch_job *pj = (prefetch_job *)j;
    prefetch *pf = pj->pf;
    for (size_t t = pj->from;; t += (size_t)(ptrdiff_t)pj->dir) {
        if (atomic_load(&pf->cancel))
            break;
        volume *v = NULL;
        sp_err err;
        double ms;
        /* Through the cache: a step already there costs a look-up; one that
         * does not fit (413) ends the prefetch, it is not an error. */
        if (dataset_load_timed(pj->ds, pj->var, t, &pj->sel, pj->cache, &v, &ms, &err) != 0)
            break;
        if (ms > 0) { /* decoded here, not found in the cache */
            pthread_mutex_lock(&pf->lock);
            pf->stats.steps_read++;
            pf->stats.read_ms += ms;
            pf->stats.last_read_ms = ms;
            pthread_mutex_unlock(&pf->lock);
        }
        vcache_release(pj->cache, v); /* the cache keeps it */
        /* The session may have moved on meanwhile (prefetch_follow raised
         * ahead_to): read on to its new target without ending, so that
         * the reader never idles between two frames of an animation. */
        pthread_mutex_lock(&pf->lock);
        size_t to = pf->ahead_to;
        pthread_mutex_unlock(&pf->lock);
        if (t == to || (pj->dir > 0 ? t > to : t < to))
            break;
    }
}

static void prefetch_done(job *j)
{
    prefetch_job *pj = (prefetch_job *)j;
    prefetch *pf = pj->pf;
    pthread_mutex_lock(&pf->lock);
    pf->stats.running = false;
    pthread_mutex_unlock(&pf->lock);
    dataset_close(pj->ds); /* the job's hold (dataset_ref) */
    prefetch_unref(pf);
    free(pj);
}

/* Steps that fit: half of the budget that nothing holds now, at most the
 * maximum. */
static int depth_for(vcache *cache, const dataset *ds, int var, const ds_selection *sel)
{
    const ds_var *v = &ds->vars[var];
    size_t k = sel->stride > 1 ? sel->stride : 1;
    double step = (double)((v->nx + k - 1) / k) * (double)((v->ny + k - 1) / k) *
                  (double)((v->nz + k - 1) / k) * (sizeof(float) + 1);
    /* Held is what eviction cannot free: steps already shown and merely
     * cached do not count against reading ahead (they are evicted for it). */
    size_t budget = vcache_budget(cache), live = vcache_live_bytes(cache);
    size_t evictable = vcache_evictable_bytes(cache);
    size_t held = live > evictable ? live - evictable : 0;
    double room = budget > held ? (double)(budget - held) / 2.0 : 0.0;
    int depth = step > 0 ? (int)(room / step) : 0;
    return depth > PREFETCH_MAX_DEPTH ? PREFETCH_MAX_DEPTH : depth;
}

void prefetch_follow(prefetch *pf, struct server *srv, dataset *ds, int var,
                     const ds_selection *sel, size_t t, int dir)
{
    if (!pf || !ds || var < 0)
        return;
    const ds_var *v = &ds->vars[var];
    if (v->time_pos < 0)
        return; /* the same at every step */
    size_t nt = v->nt;
    dir = dir < 0 ? -1 : 1;
    if ((dir > 0 && t + 1 >= nt) || (dir < 0 && t == 0))
        return;
    pthread_mutex_lock(&pf->lock);
    bool running = pf->stats.running;
    bool same = running && pf->ds == ds && pf->var == var && pf->dir == dir &&
                memcmp(&pf->sel, sel, sizeof *sel) == 0;
    pthread_mutex_unlock(&pf->lock);
    if (same) {
        /* The running one serves: it reads on to the new target. */
        int depth = depth_for(srv->cache, ds, var, sel);
        if (depth > srv->cfg.prefetch_steps)
            depth = srv->cfg.prefetch_steps;
        size_t to = dir > 0 ? (t + (size_t)depth < nt ? t + (size_t)depth : nt - 1)
                            : (t >= (size_t)depth ? t - (size_t)depth : 0);
        pthread_mutex_lock(&pf->lock);
        if (pf->stats.running && (dir > 0 ? to > pf->ahead_to : to < pf->ahead_to))
            pf->ahead_to = to;
        pthread_mutex_unlock(&pf->lock);
        return;
    }
    if (running)
        return; /* it stops at its end; reading two at once would only queue at the reader */
    int depth = depth_for(srv->cache, ds, var, sel);
    if (depth > srv->cfg.prefetch_steps)
        depth = srv->cfg.prefetch_steps; /* --prefetch-steps (0: none) */
    if (depth < 1)
        return;
    size_t from = t + (size_t)(ptrdiff_t)dir;
    size_t to = dir > 0 ? (t + (size_t)depth < nt ? t + (size_t)depth : nt - 1)
                        : (t >= (size_t)depth ? t - (size_t)depth : 0);
    prefetch_job *pj = calloc(1, sizeof *pj);
    if (!pj)
        return;
    pj->base.run = prefetch_run;
    pj->base.done = prefetch_done;
    pj->pf = pf;
    pj->cache = srv->cache;
    pj->ds = ds;
    pj->var = var;
    pj->sel = *sel;
    pj->from = from;
    pj->to = to;
    pj->dir = dir;
    dataset_ref(ds);
    atomic_fetch_add(&pf->refs, 1);
    pthread_mutex_lock(&pf->lock);
    pf->stats.running = true;
    pf->stats.depth = depth;
    pf->ds = ds;
    pf->var = var;
    pf->sel = *sel;
    pf->ahead_to = to;
    pf->dir = dir;
    pthread_mutex_unlock(&pf->lock);
    jobq_submit(srv->jobs, &pj->base);
}

prefetch_stats prefetch_get_stats(prefetch *pf)
{
    prefetch_stats s = {0};
    if (!pf)
        return s;
    pthread_mutex_lock(&pf->lock);
    s = pf->stats;
    pthread_mutex_unlock(&pf->lock);
    return s;
}
