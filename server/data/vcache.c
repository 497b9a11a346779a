/* The volume cache: a doubly linked LRU list under one mutex.
 *
 * A volume's refs counts its holders, the cache itself being one while the
 * volume is an entry.  Eviction drops the cache's reference only, so a
 * render still using an evicted volume keeps it alive; the last
 * vcache_release frees it.
 *
 * The budget bounds everything the cache has handed out, not only its
 * entries (docs/daemon.md, "Memory bounded by the flags"): `live` counts the bytes of every
 * volume that passed through vcache_put and is not yet freed (cached,
 * held by a session, or both) plus what other holders charged
 * (vcache_charge: the renderer's classification arrays).  Only entries
 * that nobody but the cache holds are evicted to make room, since
 * evicting a held one frees nothing; when that is not enough, the new
 * volume or charge is refused with 413.
 *
 * Lookups walk the list: entries are whole decoded volumes, so a budget of
 * a few GB holds tens to hundreds of them, and a walk of that length is
 * nothing next to decoding or rendering one. */
#include "server/data/vcache.h"

#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "shared/timing.h"

typedef struct vc_entry {
    volume *v;
    struct vc_entry *prev, *next;   /* prev = more recently used */
} vc_entry;

struct vcache {
    pthread_mutex_t lock;
    size_t budget;
    size_t bytes;                   /* bytes of entries */
    size_t live;                    /* bytes of every accounted volume alive, plus charges */
    size_t charged;                 /* of which vcache_charge */
    size_t count;
    vc_entry *head, *tail;          /* head = most recently used */
    void (*reclaim)(void *arg);     /* drops charges nobody uses (vcache_set_reclaim) */
    void *reclaim_arg;
    /* Keys being loaded now (vcache_get_or_claim), and the signal of one
     * finishing.  A handful at most: one per job thread. */
    struct vc_claim {
        char *key;
        uint64_t done, total;       /* vcache_claim_progress (total 0: none yet) */
        struct vc_claim *next;
    } *claims;
    pthread_cond_t claim_done;
};

void vcache_set_reclaim(vcache *c, void (*reclaim)(void *arg), void *arg)
{
    c->reclaim = reclaim;
    c->reclaim_arg = arg;
}

/* Lock held: make_room, and if that is not enough, asks the charging
 * holder to drop what no frame uses (with the lock released: the holder
 * uncharges), then tries again. */
static int make_room(vcache *c, size_t need);
static int make_room_reclaiming(vcache *c, size_t need)
{
    if (make_room(c, need))
        return 1;
    if (!c->reclaim)
        return 0;
    pthread_mutex_unlock(&c->lock);
    c->reclaim(c->reclaim_arg);
    pthread_mutex_lock(&c->lock);
    return make_room(c, need);
}

vcache *vcache_new(size_t budget_bytes)
{
    vcache *c = calloc(1, sizeof *c);
    if (!c)
        return NULL;
    if (pthread_mutex_init(&c->lock, NULL) != 0) {
        free(c);
        return NULL;
    }
    if (pthread_cond_init(&c->claim_done, NULL) != 0) {
        pthread_mutex_destroy(&c->lock);
        free(c);
        return NULL;
    }
    c->budget = budget_bytes;
    return c;
}

static void unlink_entry(vcache *c, vc_entry *e)
{
    if (e->prev)
        e->prev->next = e->next;
    else
        c->head = e->next;
    if (e->next)
        e->next->prev = e->prev;
    else
        c->tail = e->prev;
    e->prev = e->next = NULL;
}

static void push_front(vcache *c, vc_entry *e)
{
    e->prev = NULL;
    e->next = c->head;
    if (c->head)
        c->head->prev = e;
    c->head = e;
    if (!c->tail)
        c->tail = e;
}

static vc_entry *find(vcache *c, const char *key)
{
    for (vc_entry *e = c->head; e; e = e->next)
        if (strcmp(e->v->key, key) == 0)
            return e;
    return NULL;
}

/* Drops the cache's reference of an entry (lock held). */
static void remove_entry(vcache *c, vc_entry *e)
{
    unlink_entry(c, e);
    c->bytes -= e->v->bytes;
    c->count--;
    if (--e->v->refs == 0) {
        c->live -= e->v->bytes;
        volume_free(e->v);
    }
    free(e);
}

/* Evicts least recently used entries that only the cache holds until
 * `need` more bytes fit under the budget (lock held).  Returns whether
 * they fit. */
static int make_room(vcache *c, size_t need)
{
    vc_entry *e = c->tail;
    while (e && c->live + need > c->budget) {
        vc_entry *prev = e->prev;
        if (e->v->refs == 1)
            remove_entry(c, e);
        e = prev;
    }
    return c->live + need <= c->budget;
}

static int over_budget(const vcache *c, size_t need, const char *what, sp_err *err)
{
    const double mb = 1024.0 * 1024.0;
    return sp_fail(err, SP_TOO_LARGE,
                   "%s needs %.1f MB; the memory budget (--cache-mb) is %.1f MB and %.1f MB "
                   "of it is in use by open sessions and renders",
                   what, (double)need / mb, (double)c->budget / mb, (double)c->live / mb);
}

void vcache_free(vcache *c)
{
    if (!c)
        return;
    /* Callers have released everything by now; an entry still referenced
     * is left to its holder rather than freed under it. */
    while (c->head)
        remove_entry(c, c->head);
    while (c->claims) {
        struct vc_claim *next = c->claims->next;
        free(c->claims->key);
        free(c->claims);
        c->claims = next;
    }
    pthread_cond_destroy(&c->claim_done);
    pthread_mutex_destroy(&c->lock);
    free(c);
}

volume *vcache_get(vcache *c, const char *key)
{
    pthread_mutex_lock(&c->lock);
    vc_entry *e = find(c, key);
    volume *v = NULL;
    if (e) {
        unlink_entry(c, e);
        push_front(c, e);
        e->v->refs++;
        v = e->v;
    }
    pthread_mutex_unlock(&c->lock);
    return v;
}

static struct vc_claim **find_claim(vcache *c, const char *key)
{
    struct vc_claim **p = &c->claims;
    while (*p && strcmp((*p)->key, key) != 0)
        p = &(*p)->next;
    return p;
}

void vcache_claim_progress(vcache *c, const char *key, uint64_t done, uint64_t total)
{
    pthread_mutex_lock(&c->lock);
    struct vc_claim *cl = *find_claim(c, key);
    if (cl) {
        cl->done = done;
        cl->total = total;
    }
    pthread_mutex_unlock(&c->lock);
}

volume *vcache_get_or_claim(vcache *c, const char *key, bool *claimed, double *waited_ms)
{
    return vcache_get_or_claim_watch(c, key, claimed, waited_ms, NULL, NULL);
}

volume *vcache_get_or_claim_watch(vcache *c, const char *key, bool *claimed, double *waited_ms,
                                  void (*watch)(void *ctx, uint64_t done, uint64_t total), void *ctx)
{
    *claimed = false;
    if (waited_ms)
        *waited_ms = 0;
    pthread_mutex_lock(&c->lock);
    struct timespec t0 = {0, 0};
    bool waited = false;
    uint64_t seen_total = 0; /* the other loader's, once it said any */
    for (;;) {
        vc_entry *e = find(c, key);
        if (e) {
            unlink_entry(c, e);
            push_front(c, e);
            e->v->refs++;
            volume *v = e->v;
            pthread_mutex_unlock(&c->lock);
            if (watch && seen_total)
                watch(ctx, seen_total, seen_total); /* the other load's last plane */
            if (waited && waited_ms) {
                struct timespec t1;
                clock_gettime(CLOCK_MONOTONIC, &t1);
                *waited_ms = (double)(t1.tv_sec - t0.tv_sec) * 1e3 +
                             (double)(t1.tv_nsec - t0.tv_nsec) / 1e6;
            }
            return v;
        }
        struct vc_claim *other = *find_claim(c, key);
        if (!other)
            break;
        if (!waited) {
            clock_gettime(CLOCK_MONOTONIC, &t0);
            waited = true;
        }
        if (!watch) {
            pthread_cond_wait(&c->claim_done, &c->lock);
            continue;
        }
        if (other->total) {
            uint64_t done = other->done, total = other->total;
            seen_total = total;
            pthread_mutex_unlock(&c->lock);
            watch(ctx, done, total);
            pthread_mutex_lock(&c->lock);
        }
        /* claim_done's clock is the default one, CLOCK_REALTIME. */
        struct timespec until = deadline_after_ms(CLOCK_REALTIME, 50);
        pthread_cond_timedwait(&c->claim_done, &c->lock, &until);
    }
    /* Not cached, nobody loading: claim it (without memory for the claim
     * the caller simply loads unclaimed, as before claims existed). */
    struct vc_claim *cl = malloc(sizeof *cl);
    char *k = cl ? strdup(key) : NULL;
    if (cl && k) {
        cl->key = k;
        cl->done = cl->total = 0;
        cl->next = c->claims;
        c->claims = cl;
    } else {
        free(cl);
    }
    pthread_mutex_unlock(&c->lock);
    *claimed = true;
    return NULL;
}

void vcache_unclaim(vcache *c, const char *key)
{
    pthread_mutex_lock(&c->lock);
    struct vc_claim **p = find_claim(c, key);
    if (*p) {
        struct vc_claim *cl = *p;
        *p = cl->next;
        free(cl->key);
        free(cl);
    }
    pthread_cond_broadcast(&c->claim_done);
    pthread_mutex_unlock(&c->lock);
}

int vcache_admit(vcache *c, size_t bytes, sp_err *err)
{
    if (bytes > c->budget)
        return sp_fail(err, SP_TOO_LARGE, "volume needs %.1f MB, more than the cache budget of %.1f MB",
                       (double)bytes / (1024.0 * 1024.0), (double)c->budget / (1024.0 * 1024.0));
    /* What could be freed: entries only the cache holds, and unused
     * classification. */
    if (c->reclaim)
        c->reclaim(c->reclaim_arg);
    pthread_mutex_lock(&c->lock);
    size_t evictable = 0;
    for (vc_entry *e = c->head; e; e = e->next)
        if (e->v->refs == 1)
            evictable += e->v->bytes;
    int rc = c->live - evictable + bytes > c->budget ? over_budget(c, bytes, "volume", err) : 0;
    pthread_mutex_unlock(&c->lock);
    return rc;
}

int vcache_charge(vcache *c, size_t bytes, sp_err *err)
{
    pthread_mutex_lock(&c->lock);
    int rc = 0;
    if (!make_room_reclaiming(c, bytes))
        rc = over_budget(c, bytes, "classification", err);
    else {
        c->live += bytes;
        c->charged += bytes;
    }
    pthread_mutex_unlock(&c->lock);
    return rc;
}

void vcache_uncharge(vcache *c, size_t bytes)
{
    pthread_mutex_lock(&c->lock);
    c->live -= bytes;
    c->charged -= bytes;
    pthread_mutex_unlock(&c->lock);
}

int vcache_put(vcache *c, const char *key, volume **v, sp_err *err)
{
    volume *nv = *v;
    int rc = vcache_admit(c, nv->bytes, err);
    if (rc) {
        volume_free(nv);
        *v = NULL;
        return rc;
    }
    pthread_mutex_lock(&c->lock);
    vc_entry *e = find(c, key);
    if (e) {
        /* Another thread decoded the same volume meanwhile: keep one. */
        unlink_entry(c, e);
        push_front(c, e);
        e->v->refs++;
        *v = e->v;
        pthread_mutex_unlock(&c->lock);
        volume_free(nv);
        return 0;
    }
    e = calloc(1, sizeof *e);
    char *k = strdup(key);
    if (!e || !k) {
        pthread_mutex_unlock(&c->lock);
        free(e);
        free(k);
        volume_free(nv);
        *v = NULL;
        return sp_fail(err, SP_INTERNAL, "out of memory");
    }
    if (!make_room_reclaiming(c, nv->bytes)) {
        rc = over_budget(c, nv->bytes, "volume", err);
        pthread_mutex_unlock(&c->lock);
        free(e);
        free(k);
        volume_free(nv);
        *v = NULL;
        return rc;
    }
    c->live += nv->bytes;
    free(nv->key);
    nv->key = k;
    nv->refs = 2; /* the cache's and the caller's */
    e->v = nv;
    push_front(c, e);
    c->bytes += nv->bytes;
    c->count++;
    pthread_mutex_unlock(&c->lock);
    return 0;
}

void vcache_release(vcache *c, volume *v)
{
    if (!v)
        return;
    if (!c) {
        /* An uncached volume (dataset_load without a cache) has one holder. */
        if (--v->refs <= 0)
            volume_free(v);
        return;
    }
    pthread_mutex_lock(&c->lock);
    int left = --v->refs;
    if (left == 0)
        c->live -= v->bytes; /* an evicted volume's last holder */
    pthread_mutex_unlock(&c->lock);
    if (left == 0)
        volume_free(v);
}

/* One of the cache's counts (bytes, entries), read under its lock: they
 * change under it, on any thread. */
static size_t count_locked(vcache *c, const size_t *count)
{
    pthread_mutex_lock(&c->lock);
    size_t b = *count;
    pthread_mutex_unlock(&c->lock);
    return b;
}

size_t vcache_live_bytes(vcache *c)
{
    return count_locked(c, &c->live);
}

size_t vcache_charged_bytes(vcache *c)
{
    return count_locked(c, &c->charged);
}

size_t vcache_bytes(vcache *c)
{
    return count_locked(c, &c->bytes);
}

size_t vcache_evictable_bytes(vcache *c)
{
    pthread_mutex_lock(&c->lock);
    size_t b = 0;
    for (vc_entry *e = c->head; e; e = e->next)
        if (e->v->refs == 1)
            b += e->v->bytes;
    pthread_mutex_unlock(&c->lock);
    return b;
}

size_t vcache_count(vcache *c)
{
    return count_locked(c, &c->count);
}

size_t vcache_budget(const vcache *c)
{
    return c->budget;
}
