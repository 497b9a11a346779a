#include "server/parallel/workers.h"

#include <errno.h>
#include <sched.h>
#include <stdbool.h>
#include <stdlib.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include "server/render/params.h"
#include "shared/log.h"
#include "shared/timing.h"

/* How long a waiter spins before it blocks: the gap between back-to-back
 * frames and a barrier's usual skew, at no cost to an idle server.  The
 * spin yields now and then, so that on an oversubscribed machine (more
 * runnable threads than cores) it does not take the core from the thread
 * it waits for. */
#define SPIN_MS 0.1
#define SPIN_YIELD_EVERY 16

typedef struct thread_start {
    struct worker_pool *pool;
    int index;                    /* 1.. (0 is the caller) */
    unsigned gen0;                /* the generation when it was created: a
                                     frame started before it runs is its first */
} thread_start;

int render_thread_lower_priority(void)
{
#ifdef __linux__
    /* Linux: PRIO_PROCESS with a thread id sets that thread's nice only.
     * `lowered` is per thread, like the nice it records, not process-wide:
     * a thread lowers its own priority once however often it asks. */
    static _Thread_local int lowered;
    if (lowered)
        return 0;
    lowered = 1;
    pid_t tid = (pid_t)syscall(SYS_gettid);
    errno = 0;
    int now = getpriority(PRIO_PROCESS, (id_t)tid);
    if (errno == 0 && now < RENDER_THREAD_NICE)
        return setpriority(PRIO_PROCESS, (id_t)tid, RENDER_THREAD_NICE);
    return 0;
#else
    return -1;
#endif
}

struct worker_pool {
    pthread_mutex_t lock;
    pthread_cond_t go, done;
    int max_threads;
    int created;                  /* pool threads, the caller not counted */
    pthread_t thread[RENDER_MAX_WORKERS];
    thread_start start[RENDER_MAX_WORKERS];
    /* the current frame: written before generation is bumped */
    worker_task task;
    void *arg;
    int active;
    atomic_uint generation;
    atomic_int remaining;         /* pool threads still inside the task */
    unsigned nudges;              /* worker_pool_prewake calls (under lock) */
    bool stop;
};

/* Spins until *word != seen or SPIN_MS passes; returns the last value. */
static unsigned spin_while_equal(atomic_uint *word, unsigned seen)
{
    double t0 = 0;
    for (unsigned k = 0;; k++) {
        unsigned v = atomic_load_explicit(word, memory_order_acquire);
        if (v != seen)
            return v;
        if (k % SPIN_YIELD_EVERY == SPIN_YIELD_EVERY - 1) {
            sched_yield();
            double t = now_ms();
            if (t0 == 0)
                t0 = t;
            else if (t - t0 > SPIN_MS)
                return v;
        }
    }
}

static void *pool_thread(void *argp)
{
    const thread_start *ts = argp;
    worker_pool *p = ts->pool;
    const int me = ts->index;
    unsigned seen = ts->gen0;
    render_thread_lower_priority();
    for (;;) {
        while (spin_while_equal(&p->generation, seen) == seen) {
            pthread_mutex_lock(&p->lock);
            unsigned nudge = p->nudges;
            while (atomic_load_explicit(&p->generation, memory_order_acquire) == seen && !p->stop &&
                   p->nudges == nudge)
                pthread_cond_wait(&p->go, &p->lock);
            bool again = atomic_load_explicit(&p->generation, memory_order_acquire) == seen &&
                         !p->stop;
            pthread_mutex_unlock(&p->lock);
            if (!again)
                break;
            /* nudged (worker_pool_prewake): spin again for the frame */
        }
        /* The generation and its frame are read together: a thread that
         * sat out a frame may find the next one already posted. */
        pthread_mutex_lock(&p->lock);
        seen = atomic_load_explicit(&p->generation, memory_order_acquire);
        bool stop = p->stop;
        int active = p->active;
        worker_task task = p->task;
        void *arg = p->arg;
        pthread_mutex_unlock(&p->lock);
        if (stop)
            return NULL;
        if (me >= active)
            continue;
        task(arg, me, active);
        if (atomic_fetch_sub_explicit(&p->remaining, 1, memory_order_acq_rel) == 1) {
            pthread_mutex_lock(&p->lock);
            pthread_cond_broadcast(&p->done);
            pthread_mutex_unlock(&p->lock);
        }
    }
}

worker_pool *worker_pool_new(int max_threads)
{
    worker_pool *p = calloc(1, sizeof *p);
    if (!p)
        return NULL;
    if (pthread_mutex_init(&p->lock, NULL) != 0) {
        free(p);
        return NULL;
    }
    pthread_cond_init(&p->go, NULL);
    pthread_cond_init(&p->done, NULL);
    p->max_threads = max_threads < 1 ? 1 : max_threads > RENDER_MAX_WORKERS ? RENDER_MAX_WORKERS
                                                                           : max_threads;
    atomic_init(&p->generation, 0);
    atomic_init(&p->remaining, 0);
    for (int i = 0; i < RENDER_MAX_WORKERS; i++)
        p->start[i] = (thread_start){p, i + 1, 0};
    return p;
}

void worker_pool_free(worker_pool *p)
{
    if (!p)
        return;
    pthread_mutex_lock(&p->lock);
    p->stop = true;
    atomic_fetch_add_explicit(&p->generation, 1, memory_order_release);
    pthread_cond_broadcast(&p->go);
    pthread_mutex_unlock(&p->lock);
    for (int i = 0; i < p->created; i++)
        pthread_join(p->thread[i], NULL);
    pthread_cond_destroy(&p->go);
    pthread_cond_destroy(&p->done);
    pthread_mutex_destroy(&p->lock);
    free(p);
}

int worker_pool_reserve(worker_pool *p, int n)
{
    if (n > p->max_threads)
        n = p->max_threads;
    if (n < 1)
        n = 1;
    /* Threads are only created here, between frames, by the one thread
     * that runs frames; a new thread starts at the current generation. */
    while (p->created < n - 1) {
        int k = p->created;
        p->start[k].gen0 = atomic_load_explicit(&p->generation, memory_order_acquire);
        if (pthread_create(&p->thread[k], NULL, pool_thread, &p->start[k]) != 0) {
            log_msg(LOG_WARN, "render pool: cannot start thread %d; using %d", k + 1, k + 1);
            break;
        }
        p->created++;
    }
    return n < p->created + 1 ? n : p->created + 1;
}

void worker_pool_prewake(worker_pool *p)
{
    if (p->created == 0)
        return;
    pthread_mutex_lock(&p->lock);
    p->nudges++;
    pthread_cond_broadcast(&p->go);
    pthread_mutex_unlock(&p->lock);
}

void worker_pool_run(worker_pool *p, int n, worker_task task, void *arg)
{
    if (n > p->created + 1)
        n = p->created + 1;
    render_thread_lower_priority(); /* the caller splats too */
    if (n <= 1) {
        task(arg, 0, 1);
        return;
    }
    pthread_mutex_lock(&p->lock);
    p->task = task;
    p->arg = arg;
    p->active = n;
    atomic_store_explicit(&p->remaining, n - 1, memory_order_relaxed);
    atomic_fetch_add_explicit(&p->generation, 1, memory_order_release);
    pthread_cond_broadcast(&p->go);
    pthread_mutex_unlock(&p->lock);

    task(arg, 0, n);

    double t0 = now_ms();
    while (atomic_load_explicit(&p->remaining, memory_order_acquire) != 0 &&
           now_ms() - t0 < SPIN_MS)
        sched_yield();
    pthread_mutex_lock(&p->lock);
    while (atomic_load_explicit(&p->remaining, memory_order_acquire) != 0)
        pthread_cond_wait(&p->done, &p->lock);
    pthread_mutex_unlock(&p->lock);
}

/* ---- barrier ------------------------------------------------------------- */

int pool_barrier_init(pool_barrier *b)
{
    atomic_init(&b->arrived, 0);
    atomic_init(&b->generation, 0);
    if (pthread_mutex_init(&b->lock, NULL) != 0)
        return -1;
    if (pthread_cond_init(&b->wake, NULL) != 0) {
        pthread_mutex_destroy(&b->lock);
        return -1;
    }
    return 0;
}

void pool_barrier_destroy(pool_barrier *b)
{
    pthread_cond_destroy(&b->wake);
    pthread_mutex_destroy(&b->lock);
}

void pool_barrier_wait(pool_barrier *b, int n)
{
    if (n <= 1)
        return;
    unsigned gen = atomic_load_explicit(&b->generation, memory_order_acquire);
    if (atomic_fetch_add_explicit(&b->arrived, 1, memory_order_acq_rel) + 1 == n) {
        /* The last one in: reset for the next use, then release the rest. */
        atomic_store_explicit(&b->arrived, 0, memory_order_relaxed);
        pthread_mutex_lock(&b->lock);
        atomic_fetch_add_explicit(&b->generation, 1, memory_order_release);
        pthread_cond_broadcast(&b->wake);
        pthread_mutex_unlock(&b->lock);
        return;
    }
    if (spin_while_equal(&b->generation, gen) != gen)
        return;
    pthread_mutex_lock(&b->lock);
    while (atomic_load_explicit(&b->generation, memory_order_acquire) == gen)
        pthread_cond_wait(&b->wake, &b->lock);
    pthread_mutex_unlock(&b->lock);
}

static void barrier_wait_any(void *b, int n)
{
    pool_barrier_wait(b, n);
}

render_barrier pool_barrier_for_render(pool_barrier *b)
{
    return (render_barrier){barrier_wait_any, b};
}
