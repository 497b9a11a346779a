/* Fair turns for concurrent frames: a ticket queue (arrival order) with
 * `cap` frames admitted at once.  See fair_gate.h. */
#include "server/fair_gate.h"

#include <errno.h>
#include <time.h>

#include "shared/timing.h"

/* A waiter re-checks its cancel flag this often (a client that leaves while
 * its frame waits is noticed within this). */
#define GATE_POLL_MS 20

int fair_gate_init(fair_gate *g, int cap)
{
    g->cap = cap < 1 ? 1 : cap;
    g->running = g->waiting = 0;
    g->next_ticket = g->admit = 0;
    g->nabandoned = 0;
    if (pthread_mutex_init(&g->lock, NULL) != 0)
        return -1;
    pthread_condattr_t ca;
    pthread_condattr_init(&ca);
    pthread_condattr_setclock(&ca, CLOCK_MONOTONIC);
    int rc = pthread_cond_init(&g->turn, &ca);
    pthread_condattr_destroy(&ca);
    if (rc != 0) {
        pthread_mutex_destroy(&g->lock);
        return -1;
    }
    return 0;
}

void fair_gate_destroy(fair_gate *g)
{
    pthread_cond_destroy(&g->turn);
    pthread_mutex_destroy(&g->lock);
}

static bool is_cancelled(const atomic_bool *cancel)
{
    return cancel && atomic_load_explicit(cancel, memory_order_relaxed);
}

/* Lock held.  Moves admission past tickets whose waiters have left. */
static void skip_abandoned(fair_gate *g)
{
    for (int k = 0; k < g->nabandoned;) {
        if (g->abandoned[k] == g->admit) {
            g->abandoned[k] = g->abandoned[--g->nabandoned];
            g->admit++;
            k = 0; /* the next ticket may have left too */
        } else {
            k++;
        }
    }
}

/* Lock held.  Waits until ticket t is the next to be admitted and a turn is
 * free.  A cancelled waiter leaves the queue at once: its ticket is marked
 * abandoned and admission skips it (if the small table of abandoned
 * tickets is full, it waits for its turn and gives it back at once). */
static bool wait_turn(fair_gate *g, uint64_t t, const atomic_bool *cancel)
{
    g->waiting++;
    bool cancelled = false;
    while (!(g->admit == t && g->running < g->cap)) {
        if (!cancelled && is_cancelled(cancel)) {
            cancelled = true;
            if (g->nabandoned < FAIR_GATE_MAX_ABANDONED) {
                g->abandoned[g->nabandoned++] = t;
                g->waiting--;
                skip_abandoned(g);
                pthread_cond_broadcast(&g->turn);
                return false;
            }
        }
        struct timespec ts;
        clock_gettime(CLOCK_MONOTONIC, &ts);
        ts.tv_nsec += (long)GATE_POLL_MS * 1000000L;
        if (ts.tv_nsec >= 1000000000L) {
            ts.tv_sec++;
            ts.tv_nsec -= 1000000000L;
        }
        pthread_cond_timedwait(&g->turn, &g->lock, &ts);
    }
    g->waiting--;
    g->admit++;
    skip_abandoned(g);
    if (cancelled || is_cancelled(cancel)) {
        pthread_cond_broadcast(&g->turn);
        return false;
    }
    g->running++;
    pthread_cond_broadcast(&g->turn); /* the next ticket may fit too */
    return true;
}

bool fair_gate_enter(fair_gate *g, const atomic_bool *cancel, double *waited_ms)
{
    double t0 = now_ms();
    pthread_mutex_lock(&g->lock);
    uint64_t t = g->next_ticket++;
    bool ok = wait_turn(g, t, cancel);
    pthread_mutex_unlock(&g->lock);
    if (waited_ms)
        *waited_ms += now_ms() - t0;
    return ok;
}

void fair_gate_leave(fair_gate *g)
{
    pthread_mutex_lock(&g->lock);
    g->running--;
    pthread_cond_broadcast(&g->turn);
    pthread_mutex_unlock(&g->lock);
}

bool fair_gate_yield(fair_gate *g, const atomic_bool *cancel, double *waited_ms)
{
    pthread_mutex_lock(&g->lock);
    if (g->waiting == 0) {
        pthread_mutex_unlock(&g->lock);
        return !is_cancelled(cancel);
    }
    double t0 = now_ms();
    g->running--;
    uint64_t t = g->next_ticket++;
    pthread_cond_broadcast(&g->turn);
    bool ok = wait_turn(g, t, cancel);
    pthread_mutex_unlock(&g->lock);
    if (waited_ms)
        *waited_ms += now_ms() - t0;
    return ok;
}

int fair_gate_waiting(fair_gate *g)
{
    pthread_mutex_lock(&g->lock);
    int n = g->waiting;
    pthread_mutex_unlock(&g->lock);
    return n;
}
