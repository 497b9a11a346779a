/* ANIMATE <t0> <t1> [step] [fps] and STOP: a time series played as frames
 * (TRex; docs/protocol.md, docs/daemon.md "Time series").
 *
 * One job per frame: it takes step t's volume from the cache (read ahead
 * by the session's prefetch, prefetch.h, while the frame before rendered),
 * renders it with the camera and classification fixed at ANIMATE, and
 * encodes it in the session's FORMAT (a delta frame carries only the tiles
 * that changed since the step before).  Between frames the connection
 * stays busy (it reads no command) but keeps reading its input: any
 * complete line ends the animation after the current frame (STOP is such a
 * line, and answers OK after the animation's OK).
 *
 * Pacing: with fps, frame i starts no earlier than i / fps after the first.
 * A client that does not read is paced too: the next frame starts only
 * when what is queued for the peer is at most the frame just sent, so the
 * server holds at most two frames for it (one queued, one being made). */
#include <event2/event.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "proto/frame.h"
#include "server/daemon/args.h"
#include "server/daemon/commands.h"
#include "server/daemon/encode.h"
#include "server/daemon/jobs.h"
#include "server/daemon/prefetch.h"
#include "server/data/time_axis.h"
#include "server/data/vcache.h"
#include "shared/timing.h"

/* How often a paced wait looks again when nothing else wakes it (the
 * client may have gone away without a write completing). */
#define WATCHDOG_MS 50.0

typedef struct animation {
    conn *c;
    size_t t0, t1, step;       /* steps t0, t0 +- step, ... up to t1 */
    int dir;                   /* +1 or -1 */
    double fps;                /* 0: as fast as it can */
    render_params rp;          /* fixed at ANIMATE */
    ds_selection sel;
    size_t next_t;             /* the step of the next frame */
    unsigned long frames;
    double start_ms;
    size_t last_frame_bytes;   /* of the frame just queued */
    struct event *timer;       /* pacing and the watchdog */
    bool waiting;              /* between frames, for the timer or the peer */
} animation;

typedef struct anim_job {
    job base;
    animation *a;
    size_t t;
    render_params rp;
    frame_format fmt;
    /* results */
    volume *vol;
    double wait_ms;            /* reading the step (0: it was read ahead) */
    int rc;
    sp_err err;
    render_stats st;
    double render_ms;
    encoded_frame ef;          /* frame_render_encoded's, as it gave it */
} anim_job;

static void anim_next(animation *a);

static void anim_run(job *j)
{
    anim_job *aj = (anim_job *)j;
    conn *c = aj->a->c;
    server *srv = c->srv;
    session *s = &c->sess;
    double decode_ms = 0, t0 = now_ms();
    aj->rc = dataset_load_timed(s->ds, s->var, aj->t, &aj->a->sel, srv->cache, &aj->vol,
                                &decode_ms, &aj->err);
    /* Waited for: decoding it here, or the prefetch that was decoding it. */
    aj->wait_ms = now_ms() - t0;
    if (aj->rc)
        return;
    int w = aj->rp.view.width, h = aj->rp.view.height;
    uint8_t *rgba = malloc((size_t)w * (size_t)h * 4);
    if (!rgba) {
        aj->rc = sp_fail(&aj->err, SP_TOO_LARGE, "out of memory for a %dx%d image", w, h);
        return;
    }
    aj->rc = frame_render_encoded(srv->render, aj->vol, &aj->rp, rgba, &aj->fmt, &aj->st, &aj->ef,
                                  &aj->err);
    aj->render_ms = aj->st.total_ms;
    free(rgba);
}

static void anim_free(animation *a)
{
    if (a->timer)
        event_free(a->timer);
    a->c->drain_hook = NULL;
    a->c->sess.anim = NULL;
    free(a);
}

/* The animation is over (all steps, a line from the client, an error, or
 * the client left): the reply's status line, then commands again. */
static void anim_finish(animation *a, int code, const char *text)
{
    conn *c = a->c;
    if (!conn_gone(c)) {
        if (code)
            conn_err(c, code, "%s", text);
        else
            conn_ok(c, "%lu %.1f", a->frames, now_ms() - a->start_ms);
    }
    anim_free(a);
    conn_end_job(c);
}

/* `STEP <t> <date, label or value>` before each frame. */
static void step_line(conn *c, size_t t)
{
    const dataset *ds = c->sess.ds;
    char date[48];
    bool has = t < ds->nt;
    double tv = has && ds->time_values ? ds->time_values[t] : (double)t;
    if (has && time_ref_date(&ds->time_ref, tv, date, sizeof date))
        conn_line(c, "STEP %zu %s", t, date);
    else if (has && ds->time_labels && ds->time_labels[t])
        conn_line(c, "STEP %zu %s", t, ds->time_labels[t]);
    else if (has)
        conn_line(c, "STEP %zu %.17g", t, tv);
    else
        conn_line(c, "STEP %zu -", t);
}

static bool anim_more(const animation *a)
{
    return a->dir > 0 ? a->next_t <= a->t1 : a->next_t >= a->t1 && a->next_t != (size_t)-1;
}

static void anim_done(job *j)
{
    anim_job *aj = (anim_job *)j;
    animation *a = aj->a;
    conn *c = a->c;
    session *s = &c->sess;
    c->job = NULL;
    if (conn_gone(c) || atomic_load(&j->cancelled) || aj->rc == RENDER_CANCELLED) {
        vcache_release(c->srv->cache, aj->vol);
        free(aj->ef.payload);
        free(aj);
        anim_finish(a, 0, NULL);
        return;
    }
    if (aj->rc) {
        vcache_release(c->srv->cache, aj->vol);
        int rc = aj->rc;
        sp_err err = aj->err;
        free(aj->ef.payload);
        free(aj);
        anim_finish(a, rc, err.text);
        return;
    }
    /* The session shows this step now (a RENDER after the animation draws it). */
    vcache_release(c->srv->cache, s->vol);
    s->vol = aj->vol;
    s->t = aj->t;
    count_frame(c, j, &aj->st, aj->render_ms, aj->ef.encode_ms, aj->ef.raw_len);
    s->last_wait_for_data_ms = aj->wait_ms;
    step_line(c, aj->t);
    send_frame(c, aj->rp.view.width, aj->rp.view.height, aj->fmt.pixfmt, aj->ef.enc_out,
               aj->ef.payload, aj->ef.len, &a->last_frame_bytes);
    s->last_frame_bytes = aj->ef.len;
    a->frames++;
    free(aj);
    a->next_t = a->dir > 0 ? a->next_t + a->step
                           : (a->next_t >= a->step ? a->next_t - a->step : (size_t)-1);
    if (!anim_more(a) || conn_line_waiting(c)) {
        anim_finish(a, 0, NULL);
        return;
    }
    anim_next(a);
}

static void anim_start_frame(animation *a)
{
    conn *c = a->c;
    session *s = &c->sess;
    a->waiting = false;
    anim_job *aj = calloc(1, sizeof *aj);
    if (!aj) {
        anim_finish(a, SP_INTERNAL, "out of memory");
        return;
    }
    aj->base.run = anim_run;
    aj->base.done = anim_done;
    aj->a = a;
    aj->t = a->next_t;
    aj->rp = a->rp;
    aj->rp.cancel = &aj->base.cancelled;
    aj->fmt = session_frame_format(s);
    /* Read ahead of this frame while it renders. */
    if (!s->prefetch)
        s->prefetch = prefetch_new();
    prefetch_follow(s->prefetch, c->srv, s->ds, s->var, &a->sel, aj->t, a->dir);
    c->job = &aj->base;
    jobq_submit(c->srv->jobs, &aj->base);
}

/* Starts the next frame now, or waits for its time (fps) or for the peer
 * to take what is queued (at most the frame just sent may be).  The wait
 * ends at the timer, or sooner when output drains (anim_drained); the
 * timer never waits longer than the watchdog, which notices a client that
 * left. */
static void anim_next(animation *a)
{
    conn *c = a->c;
    if (conn_gone(c) || conn_line_waiting(c)) {
        anim_finish(a, 0, NULL);
        return;
    }
    double wait = 0;
    if (a->fps > 0)
        wait = a->start_ms + (double)a->frames * 1000.0 / a->fps - now_ms();
    bool backlog = conn_output_pending(c) > a->last_frame_bytes;
    if (wait <= 0 && !backlog) {
        anim_start_frame(a);
        return;
    }
    a->waiting = true;
    double ms = wait > 0 && wait < WATCHDOG_MS ? wait : WATCHDOG_MS;
    struct timeval tv = {(time_t)(ms / 1000.0), (suseconds_t)(fmod(ms, 1000.0) * 1000.0)};
    evtimer_add(a->timer, &tv);
}

static void anim_timer(evutil_socket_t fd, short what, void *arg)
{
    animation *a = arg;
    if (a->waiting)
        anim_next(a);
}

static void anim_drained(conn *c)
{
    animation *a = c->sess.anim;
    if (a && a->waiting && conn_output_pending(c) <= a->last_frame_bytes) {
        evtimer_del(a->timer);
        anim_next(a);
    }
}

int cmd_animate(conn *c, int argc, char **argv, sp_err *err)
{
    session *s = &c->sess;
    if (!s->vol)
        return sp_fail(err, SP_CONFLICT, "ANIMATE: no renderable variable selected");
    const ds_var *v = &s->ds->vars[s->var];
    size_t nt = v->time_pos >= 0 ? v->nt : 1;
    if (nt == 0)
        return sp_fail(err, SP_CONFLICT, "ANIMATE: '%s' has no time steps yet", v->name);
    long t0, t1, step = 1;
    double fps = 0;
    int rc;
    if ((rc = arg_long("ANIMATE", "t0", argv[1], 0, (long)nt - 1, &t0, err)) ||
        (rc = arg_long("ANIMATE", "t1", argv[2], 0, (long)nt - 1, &t1, err)))
        return rc;
    if (argc > 3 && (rc = arg_long("ANIMATE", "step", argv[3], 1, (long)nt, &step, err)))
        return rc;
    if (argc > 4 &&
        (rc = arg_double("ANIMATE", "fps", argv[4], VOCAB_FPS_MIN, VOCAB_FPS_MAX, &fps, err)))
        return rc;
    animation *a = calloc(1, sizeof *a);
    if (!a)
        return sp_fail(err, SP_INTERNAL, "out of memory");
    a->timer = evtimer_new(c->srv->base, anim_timer, a);
    if (!a->timer) {
        free(a);
        return sp_fail(err, SP_INTERNAL, "out of memory");
    }
    a->c = c;
    a->t0 = (size_t)t0;
    a->t1 = (size_t)t1;
    a->dir = t1 >= t0 ? 1 : -1;
    a->step = (size_t)step;
    a->fps = fps;
    a->rp = s->rp;
    session_selection(s, &a->sel);
    /* frames the MPI ranks cannot render from their slabs read each step
     * whole here (render_needs_voxels) */
    a->sel.voxels_here = render_needs_voxels(&s->rp);
    a->next_t = a->t0;
    a->start_ms = now_ms();
    s->anim = a;
    conn_hold(c);
    c->drain_hook = anim_drained;
    anim_start_frame(a);
    return CMD_ASYNC;
}

void animate_abort(conn *c)
{
    if (c->sess.anim && !c->job) {
        anim_free(c->sess.anim);
        conn_release(c);
    }
}

int cmd_stop(conn *c, int argc, char **argv, sp_err *err)
{
    /* An animation in flight has already ended at this line (it stops
     * when a line arrives); here there is nothing left to stop. */
    conn_ok_plain(c);
    return 0;
}
