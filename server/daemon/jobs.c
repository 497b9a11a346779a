#include "server/daemon/jobs.h"

#include <event2/event.h>
#include <pthread.h>
#include <stdlib.h>

#include "server/parallel/workers.h"
#include "shared/log.h"
#include "shared/timing.h"

struct jobq {
    pthread_mutex_t lock;
    pthread_cond_t wake;
    job *head, *tail;         /* waiting to run */
    job *done_head, *done_tail; /* finished, waiting for done() on the loop */
    job *progress_head, *progress_tail; /* progress to report, via progress_next */
    int pending;
    bool stop;
    int nthreads, max_threads;
    int idle;                 /* threads waiting for a job */
    pthread_t *threads;       /* max_threads of them at most */
    struct event *done_ev;    /* activated from job threads (evthread-safe) */
};

static void push(job **head, job **tail, job *j)
{
    j->next = NULL;
    if (*tail)
        (*tail)->next = j;
    else
        *head = j;
    *tail = j;
}

static void *job_thread(void *arg)
{
    jobq *q = arg;
    /* Job threads (reading, rendering, encoding) yield to the event loop,
     * so PING stays fast while frames are made (docs/design.md, "What done means": 5 ms). */
    render_thread_lower_priority();
    pthread_mutex_lock(&q->lock);
    for (;;) {
        q->idle++;
        while (!q->head && !q->stop)
            pthread_cond_wait(&q->wake, &q->lock);
        q->idle--;
        if (q->stop)
            break;
        job *j = q->head;
        q->head = j->next;
        if (!q->head)
            q->tail = NULL;
        q->pending--;
        pthread_mutex_unlock(&q->lock);
        if (!atomic_load(&j->cancelled)) {
            j->started_ms = now_ms();
            j->run(j);
            j->ran = true;
        }
        pthread_mutex_lock(&q->lock);
        push(&q->done_head, &q->done_tail, j);
        event_active(q->done_ev, EV_READ, 0);
    }
    pthread_mutex_unlock(&q->lock);
    return NULL;
}

void jobq_progress(jobq *q, job *j)
{
    if (!j->progress || atomic_exchange(&j->progress_posted, true))
        return; /* not wanted, or already waiting for the loop */
    pthread_mutex_lock(&q->lock);
    j->progress_next = NULL;
    if (q->progress_tail)
        q->progress_tail->progress_next = j;
    else
        q->progress_head = j;
    q->progress_tail = j;
    event_active(q->done_ev, EV_READ, 0);
    pthread_mutex_unlock(&q->lock);
}

static void drain_done(jobq *q)
{
    pthread_mutex_lock(&q->lock);
    job *p = q->progress_head;
    q->progress_head = q->progress_tail = NULL;
    job *j = q->done_head;
    q->done_head = q->done_tail = NULL;
    pthread_mutex_unlock(&q->lock);
    /* Progress first: a job's progress is never reported after its done(),
     * which may free it (it was posted before run() returned). */
    while (p) {
        job *next = p->progress_next;
        atomic_store(&p->progress_posted, false);
        p->progress(p);
        p = next;
    }
    while (j) {
        job *next = j->next;
        j->done(j);
        j = next;
    }
}

static void on_done(evutil_socket_t fd, short what, void *arg)
{
    drain_done(arg);
}

/* Lock held.  Starts one more thread; false if none can be had. */
static bool add_thread(jobq *q)
{
    if (q->nthreads >= q->max_threads)
        return false;
    if (pthread_create(&q->threads[q->nthreads], NULL, job_thread, q) != 0) {
        log_msg(LOG_ERROR, "cannot start job thread %d", q->nthreads);
        return false;
    }
    q->nthreads++;
    return true;
}

jobq *jobq_new(struct event_base *base, int nthreads, int max_threads)
{
    jobq *q = calloc(1, sizeof *q);
    if (!q)
        return NULL;
    pthread_mutex_init(&q->lock, NULL);
    pthread_cond_init(&q->wake, NULL);
    q->done_ev = event_new(base, -1, 0, on_done, q);
    q->max_threads = max_threads > nthreads ? max_threads : nthreads;
    q->threads = calloc((size_t)q->max_threads, sizeof *q->threads);
    if (!q->done_ev || !q->threads) {
        free(q->threads);
        if (q->done_ev)
            event_free(q->done_ev);
        free(q);
        return NULL;
    }
    pthread_mutex_lock(&q->lock);
    for (int i = 0; i < nthreads && add_thread(q); i++)
        ;
    pthread_mutex_unlock(&q->lock);
    if (q->nthreads == 0) {
        jobq_free(q);
        return NULL;
    }
    return q;
}

void jobq_submit(jobq *q, job *j)
{
    atomic_init(&j->cancelled, false);
    atomic_init(&j->progress_posted, false);
    j->ran = false;
    j->submitted_ms = now_ms();
    pthread_mutex_lock(&q->lock);
    push(&q->head, &q->tail, j);
    q->pending++;
    /* Every job gets a thread at once (up to max_threads): a long render
     * must not hold up another client's job; the render threads take turns
     * (fair_gate.h). */
    if (q->idle < q->pending)
        add_thread(q);
    pthread_cond_signal(&q->wake);
    pthread_mutex_unlock(&q->lock);
}

int jobq_pending(jobq *q)
{
    pthread_mutex_lock(&q->lock);
    int n = q->pending;
    pthread_mutex_unlock(&q->lock);
    return n;
}

void jobq_free(jobq *q)
{
    if (!q)
        return;
    pthread_mutex_lock(&q->lock);
    q->stop = true;
    pthread_cond_broadcast(&q->wake);
    pthread_mutex_unlock(&q->lock);
    for (int i = 0; i < q->nthreads; i++)
        pthread_join(q->threads[i], NULL);
    /* Never-started jobs are finished as cancelled. */
    job *j = q->head;
    q->head = q->tail = NULL;
    while (j) {
        job *next = j->next;
        atomic_store(&j->cancelled, true);
        push(&q->done_head, &q->done_tail, j);
        j = next;
    }
    drain_done(q);
    event_free(q->done_ev);
    pthread_mutex_destroy(&q->lock);
    pthread_cond_destroy(&q->wake);
    free(q->threads);
    free(q);
}
