/* The job queue: work that may block (disk reads, rendering, encoding) runs
 * on job threads so that the event loop never waits (docs/design.md, "One
 * frame", step 2).  A job's run() executes on a job thread; its done() runs later
 * on the event-loop thread, where it may touch connections and sessions.
 *
 * Jobs are served in FIFO order; a connection has at most one job in flight
 * (it stops reading commands until done).  The queue starts threads on
 * demand so that every job in flight has one (up to max_threads, the
 * client cap): a job never waits for another client's job to end; frames
 * share the cores through the renderer's fair gate (fair_gate.h).
 * Embed `job` as the first member of a larger struct to carry a payload. */
#ifndef SPLATD_JOBS_H
#define SPLATD_JOBS_H

#include <stdatomic.h>
#include <stdbool.h>

struct event_base;
typedef struct job job;
typedef struct jobq jobq;

struct job {
    void (*run)(job *j);      /* job thread; skipped when cancelled before start */
    void (*done)(job *j);     /* loop thread; always called once (frees the job) */
    atomic_bool cancelled;    /* set by the loop when the client went away */
    bool ran;                 /* run() was executed */
    double submitted_ms, started_ms; /* now_ms() at jobq_submit and when run() began */
    /* Progress (optional): run() calls jobq_progress(q, j) after updating
     * its own progress fields; progress(j) then runs on the loop thread,
     * always before done(j), at most once per jobq_progress (calls that come
     * faster than the loop drains them are merged into one). */
    void (*progress)(job *j);
    atomic_bool progress_posted;
    job *next, *progress_next;
};

/* evthread_use_pthreads() must have been called before base was created. */
jobq *jobq_new(struct event_base *base, int nthreads, int max_threads);
void jobq_submit(jobq *q, job *j);
int jobq_pending(jobq *q);    /* queued, not yet started */
/* From run(): asks for j->progress(j) on the loop thread. */
void jobq_progress(jobq *q, job *j);
/* Stops the threads after their current job, then calls done() on the loop
 * thread's behalf for every finished or never-started job. */
void jobq_free(jobq *q);

#endif
