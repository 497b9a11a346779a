/* Connections over libevent (memcached's model: one struct per connection,
 * partial lines stay in the input buffer until their newline arrives, a
 * line that is too long is an error, not a crash). */
#include "server/daemon/net.h"

#include <arpa/inet.h>
#include <assert.h>
#include <event2/buffer.h>
#include <event2/bufferevent.h>
#include <event2/event.h>
#include <event2/listener.h>
#include <errno.h>
#include <malloc.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/socket.h>

#include "proto/tokenize.h"
#include "server/daemon/commands.h"
#include "server/daemon/jobs.h"
#include "server/parallel/render_frame.h"
#include "shared/log.h"
#include "shared/timing.h"

/* Commands are not read while more than --output-mb of output waits for a
 * slow reader; one reply may exceed it (a large frame), the next waits.
 * Stop reading from the socket while this much unprocessed input is queued
 * (a client pipelining faster than we answer). */
#define INPUT_HIGH_WATER (1u << 20)
/* At the client cap, a connection silent this long gives way to a new one. */
#define EVICT_IDLE_S 10
/* After accept fails for want of descriptors, accepting pauses this long. */
#define ACCEPT_PAUSE_MS 200

static void conn_free(conn *c);
static void conn_destroy(conn *c);
static void process_input(conn *c);
static void on_delay(evutil_socket_t fd, short what, void *arg);

/* ---- the state machine (net.h, conn_state) ------------------------------- */

#define TO(s) (1u << (s))
/* The moves each state may make (staying put is always legal: closing
 * twice, a second EOF, a shutdown of a connection already gone). */
static const unsigned legal_moves[CONN_NSTATES] = {
    [CONN_READING] = TO(CONN_BUSY) | TO(CONN_DRAINING) | TO(CONN_CLOSING),
    [CONN_DRAINING] = TO(CONN_BUSY_DRAINING) | TO(CONN_CLOSING),
    [CONN_BUSY] = TO(CONN_READING) | TO(CONN_BUSY_DRAINING) | TO(CONN_BUSY_CLOSING) |
                  TO(CONN_GONE),
    [CONN_BUSY_DRAINING] = TO(CONN_DRAINING) | TO(CONN_BUSY_CLOSING) | TO(CONN_GONE),
    [CONN_CLOSING] = TO(CONN_BUSY_CLOSING),
    [CONN_BUSY_CLOSING] = TO(CONN_CLOSING) | TO(CONN_GONE),
    [CONN_GONE] = 0,
};
#undef TO

static void set_state(conn *c, conn_state to)
{
    assert(to == c->state || (legal_moves[c->state] & (1u << to)));
    c->state = to;
}

bool conn_busy(const conn *c)
{
    return c->state == CONN_BUSY || c->state == CONN_BUSY_DRAINING ||
           c->state == CONN_BUSY_CLOSING || c->state == CONN_GONE;
}

bool conn_closing(const conn *c)
{
    return c->state == CONN_CLOSING || c->state == CONN_BUSY_CLOSING || c->state == CONN_GONE;
}

bool conn_gone(const conn *c)
{
    return c->state == CONN_GONE;
}

/* Work starts: the busy twin of the state. */
static void work_begins(conn *c)
{
    switch (c->state) {
    case CONN_READING: set_state(c, CONN_BUSY); break;
    case CONN_DRAINING: set_state(c, CONN_BUSY_DRAINING); break;
    case CONN_CLOSING: set_state(c, CONN_BUSY_CLOSING); break;
    default: break; /* already busy */
    }
}

/* Work ends: the state without it (GONE stays: the caller frees it). */
static void work_ends(conn *c)
{
    switch (c->state) {
    case CONN_BUSY: set_state(c, CONN_READING); break;
    case CONN_BUSY_DRAINING: set_state(c, CONN_DRAINING); break;
    case CONN_BUSY_CLOSING: set_state(c, CONN_CLOSING); break;
    default: break;
    }
}

/* Close after flush: nothing more is read or queued. */
static void closing_begins(conn *c)
{
    switch (c->state) {
    case CONN_READING:
    case CONN_DRAINING: set_state(c, CONN_CLOSING); break;
    case CONN_BUSY:
    case CONN_BUSY_DRAINING: set_state(c, CONN_BUSY_CLOSING); break;
    default: break; /* closing already */
    }
}

/* The peer half-closed: what it sent is answered, then it closes. */
static void peer_half_closed(conn *c)
{
    switch (c->state) {
    case CONN_READING: set_state(c, CONN_DRAINING); break;
    case CONN_BUSY: set_state(c, CONN_BUSY_DRAINING); break;
    default: break; /* draining or closing already */
    }
}

void conn_hold(conn *c)
{
    work_begins(c);
}

void conn_release(conn *c)
{
    work_ends(c);
}

/* ---- output ---------------------------------------------------------------- */

/* Appends text to out with every control byte (below 0x20, and 0x7f)
 * written as \xNN: a reply line can never be split or forged by what it
 * echoes (a file name, an attribute value, an error detail). */
static void add_escaped(struct evbuffer *out, const char *text, size_t len)
{
    size_t run = 0;
    for (size_t i = 0; i < len; i++) {
        unsigned char ch = (unsigned char)text[i];
        if (ch >= 0x20 && ch != 0x7f)
            continue;
        evbuffer_add(out, text + run, i - run);
        char esc[5];
        snprintf(esc, sizeof esc, "\\x%02x", ch);
        evbuffer_add(out, esc, 4);
        run = i + 1;
    }
    evbuffer_add(out, text + run, len - run);
}

static void conn_vprintf(conn *c, const char *prefix, const char *fmt, va_list ap)
{
    if (!c->bev || conn_closing(c))
        return;
    char small[1024], *text = small;
    va_list ap2;
    va_copy(ap2, ap);
    int n = vsnprintf(small, sizeof small, fmt, ap);
    if (n < 0) {
        va_end(ap2);
        return;
    }
    if ((size_t)n >= sizeof small) {
        text = malloc((size_t)n + 1);
        if (!text) {
            va_end(ap2);
            return;
        }
        vsnprintf(text, (size_t)n + 1, fmt, ap2);
    }
    va_end(ap2);
    struct evbuffer *out = bufferevent_get_output(c->bev);
    if (prefix)
        evbuffer_add(out, prefix, strlen(prefix));
    add_escaped(out, text, (size_t)n);
    evbuffer_add(out, "\n", 1);
    if (text != small)
        free(text);
}

void conn_line(conn *c, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    conn_vprintf(c, NULL, fmt, ap);
    va_end(ap);
}

void conn_ok(conn *c, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    conn_vprintf(c, "OK ", fmt, ap);
    va_end(ap);
}

void conn_ok_plain(conn *c)
{
    conn_write(c, "OK\n", 3);
}

void conn_err(conn *c, int code, const char *fmt, ...)
{
    char text[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    for (char *p = text; *p; p++)
        if ((unsigned char)*p < 0x20 || *p == 0x7f)
            *p = ' '; /* the log line stays one line too */
    log_limited(&c->log_errors, LOG_INFO, "conn %lu: ERR %d %s", c->id, code, text);
    if (!c->bev || conn_closing(c))
        return;
    evbuffer_add_printf(bufferevent_get_output(c->bev), "ERR %d %s\n", code, text);
}

static void on_delay(evutil_socket_t fd, short what, void *arg)
{
    conn *c = arg;
    event_free(c->delay_ev);
    c->delay_ev = NULL;
    work_ends(c);
    conn_err(c, c->delay_code, "%s", c->delay_text);
    if (c->delay_close) {
        conn_close_after_flush(c);
        return;
    }
    process_input(c);
}

void conn_err_later(conn *c, double ms, int code, const char *text, bool close_after)
{
    c->delay_ev = evtimer_new(c->srv->base, on_delay, c);
    if (!c->delay_ev) {
        conn_err(c, code, "%s", text);
        if (close_after)
            conn_close_after_flush(c);
        return;
    }
    work_begins(c); /* no further command until the reply is out */
    c->delay_code = code;
    c->delay_close = close_after;
    snprintf(c->delay_text, sizeof c->delay_text, "%s", text);
    struct timeval tv = {(time_t)(ms / 1000), (suseconds_t)((long)ms % 1000 * 1000)};
    evtimer_add(c->delay_ev, &tv);
}

void conn_write(conn *c, const void *data, size_t len)
{
    if (!c->bev || conn_closing(c))
        return;
    evbuffer_add(bufferevent_get_output(c->bev), data, len);
}

static void free_owned(const void *data, size_t len, void *arg)
{
    free((void *)data);
}

void conn_write_owned(conn *c, void *data, size_t len)
{
    if (!c->bev || conn_closing(c) ||
        evbuffer_add_reference(bufferevent_get_output(c->bev), data, len, free_owned, NULL) != 0)
        free(data);
}

bool conn_render_waiting(conn *c)
{
    if (!c->bev)
        return false;
    struct evbuffer *in = bufferevent_get_input(c->bev);
    struct evbuffer_ptr pos;
    evbuffer_ptr_set(in, &pos, 0, EVBUFFER_PTR_SET);
    for (;;) {
        struct evbuffer_ptr nl = evbuffer_search(in, "\n", 1, &pos);
        if (nl.pos < 0)
            return false; /* only complete lines count */
        char head[40];
        size_t want = (size_t)(nl.pos - pos.pos);
        if (want > sizeof head - 1)
            want = sizeof head - 1;
        ev_ssize_t got = evbuffer_copyout_from(in, &pos, head, want);
        if (got < 0)
            return false;
        head[got] = '\0';
        const char *w = head + strspn(head, " \t");
        if (strncasecmp(w, "RENDER", 6) == 0 &&
            (w[6] == '\0' || w[6] == ' ' || w[6] == '\t' || w[6] == '\r'))
            return true;
        if (evbuffer_ptr_set(in, &nl, 1, EVBUFFER_PTR_ADD) != 0)
            return false;
        pos = nl;
    }
}

bool conn_line_waiting(conn *c)
{
    if (!c->bev)
        return false;
    return evbuffer_search(bufferevent_get_input(c->bev), "\n", 1, NULL).pos >= 0;
}

size_t conn_output_pending(conn *c)
{
    return c->bev ? evbuffer_get_length(bufferevent_get_output(c->bev)) : 0;
}

void conn_close_after_flush(conn *c)
{
    closing_begins(c);
    if (!c->bev)
        return;
    bufferevent_disable(c->bev, EV_READ);
    /* Freed from on_write, on the loop, never here: the caller (a command
     * handler inside process_input) still holds c.  A socket's output is
     * rarely empty at this point, a bufferevent pair's always is (its bytes
     * move to the partner at once), so on_write is triggered, deferred. */
    if (evbuffer_get_length(bufferevent_get_output(c->bev)) == 0 && !conn_busy(c))
        bufferevent_trigger(c->bev, EV_WRITE, BEV_TRIG_IGNORE_WATERMARKS | BEV_TRIG_DEFER_CALLBACKS);
}

void conn_begin_job(conn *c, struct job *j)
{
    work_begins(c);
    c->job = j;
    jobq_submit(c->srv->jobs, j);
}

bool conn_end_job(conn *c)
{
    c->job = NULL;
    if (c->state == CONN_GONE) {
        animate_abort(c); /* an animation that has not ended itself */
        conn_destroy(c);
        return false;
    }
    work_ends(c);
    if (c->state == CONN_CLOSING) {
        if (evbuffer_get_length(bufferevent_get_output(c->bev)) == 0) {
            conn_free(c);
            return false;
        }
        return true;
    }
    process_input(c);
    return true;
}

/* A socket closes by itself; a bufferevent pair's partner (a web session,
 * http.c) learns of the end only through an explicit EOF, sent here. */
static void conn_bev_free(struct bufferevent *bev)
{
    bufferevent_flush(bev, EV_WRITE, BEV_FINISHED);
    bufferevent_free(bev);
}

/* Closes the socket now: frees the connection, or, while a job still reads
 * its session, leaves it GONE for the job's done() to free. */
static void conn_free(conn *c)
{
    server *srv = c->srv;
    if (c->delay_ev) {
        /* A held-back reply: nobody is left to read it. */
        event_free(c->delay_ev);
        c->delay_ev = NULL;
        work_ends(c);
    }
    animate_abort(c); /* between two ANIMATE frames: nothing runs for it */
    if (conn_busy(c)) {
        /* A job still reads the session: free when its done() runs. */
        set_state(c, CONN_GONE);
        if (c->job) {
            atomic_store(&c->job->cancelled, true);
            render_wake_waiters(srv->render); /* if its frame waits, it stops waiting */
        }
        if (c->bev) {
            conn_bev_free(c->bev);
            c->bev = NULL;
        }
        return;
    }
    conn_destroy(c);
}

/* Unlinks and frees a connection nothing runs for any more. */
static void conn_destroy(conn *c)
{
    server *srv = c->srv;
    if (c->prev)
        c->prev->next = c->next;
    else
        srv->conns = c->next;
    if (c->next)
        c->next->prev = c->prev;
    srv->nclients--;
    log_limited(&srv->log_conns, LOG_INFO, "conn %lu: closed %s after %lu commands, %.1f s",
                c->id, c->peer,
            c->commands, (now_ms() - c->opened_ms) / 1000.0);
    session_clear(&c->sess, srv);
    if (c->bev)
        conn_bev_free(c->bev);
    free(c);
}

/* Reads and dispatches complete lines until a job starts, the connection
 * closes, or the output queue is too full (resumed by on_write). */
static void process_input(conn *c)
{
    if (!c->bev)
        return;
    struct evbuffer *in = bufferevent_get_input(c->bev);
    struct evbuffer *out = bufferevent_get_output(c->bev);
    while ((c->state == CONN_READING || c->state == CONN_DRAINING) && c->bev) {
        if (evbuffer_get_length(out) > c->srv->cfg.output_limit)
            break;
        size_t len;
        char *line = evbuffer_readln(in, &len, EVBUFFER_EOL_LF);
        if (!line) {
            if (evbuffer_get_length(in) > PROTO_MAX_LINE + 1) {
                conn_err(c, SP_BAD_REQUEST, "line too long (over %d bytes)", PROTO_MAX_LINE);
                evbuffer_drain(in, evbuffer_get_length(in));
                conn_close_after_flush(c);
                return;
            }
            if (c->state == CONN_DRAINING) {
                /* The peer finished sending; a partial last line is dropped. */
                conn_close_after_flush(c);
                return;
            }
            break;
        }
        if (len > 0 && line[len - 1] == '\r')
            line[--len] = '\0';
        if (len > PROTO_MAX_LINE) {
            free(line);
            conn_err(c, SP_BAD_REQUEST, "line too long (over %d bytes)", PROTO_MAX_LINE);
            evbuffer_drain(in, evbuffer_get_length(in));
            conn_close_after_flush(c);
            return;
        }
        c->commands++;
        commands_dispatch(c, line);
        free(line);
    }
    /* An unfinished line starts the half-line clock (the sweep closes a
     * connection that stays mid-line for --line-timeout). */
    if (c->bev && !conn_closing(c)) {
        bool partial = evbuffer_get_length(in) > 0 && evbuffer_search(in, "\n", 1, NULL).pos < 0;
        if (!partial)
            c->partial_ms = 0;
        else if (c->partial_ms == 0)
            c->partial_ms = now_ms();
    }
    /* Backpressure on input: read more only while little is queued.  Reads
     * go on while a job runs, so that a client that resets its connection
     * is noticed (and its frame cancelled) at once. */
    if (c->bev && !conn_closing(c)) {
        if (evbuffer_get_length(in) > INPUT_HIGH_WATER)
            bufferevent_disable(c->bev, EV_READ);
        else if (c->state != CONN_DRAINING && c->state != CONN_BUSY_DRAINING)
            bufferevent_enable(c->bev, EV_READ);
    }
}

static void on_read(struct bufferevent *bev, void *arg)
{
    conn *c = arg;
    c->active_ms = now_ms();
    process_input(c);
}

/* Output progress counts as activity: a client that reads its frames,
 * however slowly, is not idle. */
static void on_output_drained(struct evbuffer *buf, const struct evbuffer_cb_info *info, void *arg)
{
    conn *c = arg;
    if (info->n_deleted > 0) {
        c->active_ms = now_ms();
        if (c->drain_hook)
            c->drain_hook(c);
    }
}

static void on_write(struct bufferevent *bev, void *arg)
{
    conn *c = arg;
    /* Called when the output buffer has drained completely. */
    if (conn_closing(c)) {
        if (!conn_busy(c))
            conn_free(c);
        return;
    }
    process_input(c);
}

static void on_event(struct bufferevent *bev, short what, void *arg)
{
    conn *c = arg;
    if (what & BEV_EVENT_EOF) {
        /* Half-close (e.g. `printf ... | nc`): answer what was sent, then close. */
        peer_half_closed(c);
        if (evbuffer_get_length(bufferevent_get_input(bev)) == 0 && !conn_busy(c)) {
            conn_free(c);
            return;
        }
        process_input(c);
        return;
    }
    if (what & BEV_EVENT_ERROR) {
        log_msg(LOG_DEBUG, "conn %lu: socket error", c->id);
        closing_begins(c);
        conn_free(c);
    }
}

/* At the client cap: the connection that has been silent longest (and at
 * least EVICT_IDLE_S or half --idle-timeout, whichever is shorter, with no
 * job and nothing queued) is closed to make
 * room, so sockets that never send cannot lock everyone out.  Returns
 * whether one was. */
static bool evict_idle(server *srv, conn *newc)
{
    conn *victim = NULL;
    double now = now_ms();
    double min_idle_ms = EVICT_IDLE_S * 1000.0;
    if (srv->cfg.idle_timeout_s > 0 && srv->cfg.idle_timeout_s * 500.0 < min_idle_ms)
        min_idle_ms = srv->cfg.idle_timeout_s * 500.0; /* half the idle timeout */
    for (conn *c = srv->conns; c; c = c->next) {
        if (c == newc || (c->state != CONN_READING && c->state != CONN_DRAINING) || !c->bev)
            continue;
        if (evbuffer_get_length(bufferevent_get_output(c->bev)) > 0)
            continue;
        if (now - c->active_ms < min_idle_ms)
            continue;
        if (!victim || c->active_ms < victim->active_ms)
            victim = c;
    }
    if (!victim)
        return false;
    log_limited(&srv->log_refused, LOG_INFO,
                "conn %lu: closed %s, silent for %.0f s, to make room for a new client",
                victim->id, victim->peer, (now - victim->active_ms) / 1000.0);
    srv->evicted_idle++;
    conn_err(victim, SP_BUSY, "closed: silent for %.0f s while the server is full",
             (now - victim->active_ms) / 1000.0);
    conn_close_after_flush(victim);
    return true;
}

/* Giving free heap memory back to the system: glibc's automatic trim is
 * off (server.c: it gave a frame's buffers back at every free, and the
 * next frame faulted them in again), so the sweep does it once a second on
 * a job thread when frames ended since the last trim (200 clients: RSS
 * 144 -> 134 MB over a soak, against 164 -> 167 MB trimming only when no
 * frame runs, at the same throughput). */
typedef struct trim_job {
    job base;
    server *srv;
} trim_job;

static void trim_run(job *j)
{
    malloc_trim(0);
}

static void trim_done(job *j)
{
    ((trim_job *)j)->srv->trim_in_flight = false;
    free(j);
}

static void maybe_trim(server *srv)
{
    if (srv->trim_in_flight || srv->total_frames == srv->frames_at_last_trim)
        return;
    trim_job *t = calloc(1, sizeof *t);
    if (!t)
        return;
    t->base.run = trim_run;
    t->base.done = trim_done;
    t->srv = srv;
    srv->trim_in_flight = true;
    srv->frames_at_last_trim = srv->total_frames;
    jobq_submit(srv->jobs, &t->base);
}

/* Once a second: connections silent for --idle-timeout, or mid-line for
 * --line-timeout (a slow-loris client), are closed; free heap memory goes
 * back to the system. */
static void on_sweep(evutil_socket_t fd, short what, void *arg)
{
    server *srv = arg;
    double now = now_ms();
    maybe_trim(srv);
    conn *c = srv->conns;
    while (c) {
        conn *next = c->next;
        if ((c->state == CONN_READING || c->state == CONN_DRAINING) && c->bev) {
            bool queued = evbuffer_get_length(bufferevent_get_output(c->bev)) > 0;
            if (c->partial_ms > 0 && now - c->partial_ms > srv->cfg.line_timeout_s * 1000.0) {
                srv->timeouts_line++;
                log_limited(&srv->log_refused, LOG_INFO,
                            "conn %lu: closed %s: mid-line for over %d s", c->id, c->peer,
                            srv->cfg.line_timeout_s);
                conn_err(c, SP_BAD_REQUEST, "line not finished within %d s; closing",
                         srv->cfg.line_timeout_s);
                evbuffer_drain(bufferevent_get_input(c->bev),
                               evbuffer_get_length(bufferevent_get_input(c->bev)));
                conn_close_after_flush(c);
            } else if (srv->cfg.idle_timeout_s > 0 &&
                       now - c->active_ms > srv->cfg.idle_timeout_s * 1000.0) {
                srv->timeouts_idle++;
                log_limited(&srv->log_refused, LOG_INFO, "conn %lu: closed %s: idle for %d s",
                            c->id, c->peer, srv->cfg.idle_timeout_s);
                if (queued) {
                    /* A reader that stopped reading: drop what it never took. */
                    closing_begins(c);
                    conn_free(c);
                } else {
                    conn_err(c, SP_BUSY, "idle for %d s; closing", srv->cfg.idle_timeout_s);
                    conn_close_after_flush(c);
                }
            }
        }
        c = next;
    }
}

static void on_accept_resume(evutil_socket_t fd, short what, void *arg)
{
    server *srv = arg;
    if (srv->listener && !srv->stopping) {
        srv->accept_paused = false;
        evconnlistener_enable(srv->listener);
    }
}

/* A new connection on bev (a socket's, or one end of a pair for a web
 * session): the session, the list, the callbacks and the client cap.
 * NULL when refused at the cap (the caller has told the peer) or out of
 * memory; bev is then freed. */
static conn *conn_open(server *srv, struct bufferevent *bev, const char *peer, const char *host,
                       bool tell_refusal)
{
    conn *c = calloc(1, sizeof *c);
    if (!c) {
        bufferevent_free(bev);
        log_msg(LOG_ERROR, "out of memory accepting a connection");
        return NULL;
    }
    c->srv = srv;
    c->bev = bev;
    c->id = ++srv->total_connections;
    c->opened_ms = now_ms();
    snprintf(c->peer, sizeof c->peer, "%s", peer);
    snprintf(c->host, sizeof c->host, "%s", host);
    c->active_ms = c->opened_ms;
    session_init(&c->sess, srv);
    c->next = srv->conns;
    if (srv->conns)
        srv->conns->prev = c;
    srv->conns = c;
    srv->nclients++;
    bufferevent_setcb(bev, on_read, on_write, on_event, c);
    bufferevent_setwatermark(bev, EV_READ, 0, INPUT_HIGH_WATER);
    evbuffer_add_cb(bufferevent_get_output(bev), on_output_drained, c);
    bufferevent_enable(bev, EV_READ | EV_WRITE);
    if (srv->nclients > srv->cfg.max_clients && !evict_idle(srv, c)) {
        log_limited(&srv->log_refused, LOG_WARN, "conn %lu: refused %s: %d clients is the limit",
                    c->id, c->peer, srv->cfg.max_clients);
        if (tell_refusal) {
            conn_err(c, SP_BUSY, "too many clients (limit %d)", srv->cfg.max_clients);
            conn_close_after_flush(c);
        } else {
            conn_free(c);
        }
        return NULL;
    }
    log_limited(&srv->log_conns, LOG_INFO, "conn %lu: open from %s (%d clients)", c->id, c->peer,
                srv->nclients);
    return c;
}

conn *net_adopt(server *srv, struct bufferevent *bev, const char *peer, const char *host)
{
    if (srv->stopping) {
        bufferevent_free(bev);
        return NULL;
    }
    return conn_open(srv, bev, peer, host, false);
}

static void on_accept(struct evconnlistener *lis, evutil_socket_t fd, struct sockaddr *sa,
                      int salen, void *arg)
{
    server *srv = arg;
    if (srv->stopping) {
        evutil_closesocket(fd);
        return;
    }
    struct bufferevent *bev = bufferevent_socket_new(srv->base, fd, BEV_OPT_CLOSE_ON_FREE);
    if (!bev) {
        evutil_closesocket(fd);
        log_msg(LOG_ERROR, "out of memory accepting a connection");
        return;
    }
    /* Replies are small lines after a large FRAME unit: with Nagle on, the
     * kernel holds the OK until the client's delayed ACK, ~40 ms a frame
     * (docs/daemon.md "The remote path").  memcached and Redis do the same. */
    int nodelay = 1;
    if (setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &nodelay, sizeof nodelay) != 0 &&
        sa->sa_family != AF_UNIX)
        log_limited(&srv->log_conns, LOG_WARN, "TCP_NODELAY: %s", strerror(errno));
    char host[INET6_ADDRSTRLEN] = "?", peer[64];
    int port = 0;
    if (sa->sa_family == AF_INET) {
        struct sockaddr_in *in = (struct sockaddr_in *)sa;
        inet_ntop(AF_INET, &in->sin_addr, host, sizeof host);
        port = ntohs(in->sin_port);
    } else if (sa->sa_family == AF_INET6) {
        struct sockaddr_in6 *in6 = (struct sockaddr_in6 *)sa;
        inet_ntop(AF_INET6, &in6->sin6_addr, host, sizeof host);
        port = ntohs(in6->sin6_port);
    }
    snprintf(peer, sizeof peer, "%s:%d", host, port);
    conn_open(srv, bev, peer, host, true);
}

/* accept(2) failed.  Out of descriptors (or kernel memory), the pending
 * connection stays queued and the listener would be woken again at once,
 * spinning at 100% CPU: so accepting pauses for ACCEPT_PAUSE_MS, with
 * rate-limited log lines, and resumes by itself. */
static void on_accept_error(struct evconnlistener *lis, void *arg)
{
    server *srv = arg;
    int e = EVUTIL_SOCKET_ERROR();
    bool resources = e == EMFILE || e == ENFILE || e == ENOBUFS || e == ENOMEM;
    log_limited(&srv->log_accept, LOG_WARN, "accept failed: %s%s",
                evutil_socket_error_to_string(e),
                resources ? "; not accepting for a moment" : "");
    if (resources && srv->accept_resume_ev) {
        evconnlistener_disable(lis);
        srv->accept_paused = true;
        srv->accept_pauses++;
        struct timeval tv = {0, ACCEPT_PAUSE_MS * 1000};
        evtimer_add(srv->accept_resume_ev, &tv);
    }
}

int net_listen(server *srv, sp_err *err)
{
    struct addrinfo hints = {0}, *res = NULL;
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_STREAM;
    hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
    char port[16];
    snprintf(port, sizeof port, "%d", srv->cfg.port);
    int rc = getaddrinfo(srv->cfg.bind, port, &hints, &res);
    if (rc != 0)
        return sp_fail(err, SP_BAD_REQUEST, "cannot resolve --bind %s: %s", srv->cfg.bind,
                       gai_strerror(rc));
    srv->listener = evconnlistener_new_bind(srv->base, on_accept, srv,
                                            LEV_OPT_REUSEABLE | LEV_OPT_CLOSE_ON_FREE, 128,
                                            res->ai_addr, (int)res->ai_addrlen);
    freeaddrinfo(res);
    if (!srv->listener)
        return sp_fail(err, SP_INTERNAL, "cannot listen on %s port %d: %s", srv->cfg.bind,
                       srv->cfg.port, evutil_socket_error_to_string(EVUTIL_SOCKET_ERROR()));
    evconnlistener_set_error_cb(srv->listener, on_accept_error);
    srv->accept_resume_ev = evtimer_new(srv->base, on_accept_resume, srv);
    srv->sweep_ev = event_new(srv->base, -1, EV_PERSIST, on_sweep, srv);
    if (!srv->accept_resume_ev || !srv->sweep_ev)
        return sp_fail(err, SP_INTERNAL, "out of memory for timers");
    struct timeval second = {1, 0};
    event_add(srv->sweep_ev, &second);
    return 0;
}

void net_shutdown(server *srv)
{
    if (srv->sweep_ev) {
        event_free(srv->sweep_ev);
        srv->sweep_ev = NULL;
    }
    if (srv->accept_resume_ev) {
        event_free(srv->accept_resume_ev);
        srv->accept_resume_ev = NULL;
    }
    if (srv->listener) {
        evconnlistener_free(srv->listener);
        srv->listener = NULL;
    }
    conn *c = srv->conns;
    while (c) {
        conn *next = c->next;
        closing_begins(c);
        conn_free(c);
        c = next;
    }
}
