/* Connections: the libevent listener and bufferevents (the one file that
 * knows libevent's connection API), line framing with the 8192-byte limit,
 * ordered replies, per-client output caps, and the hand-off of blocking
 * work to the job queue. */
#ifndef SPLATD_NET_H
#define SPLATD_NET_H

#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>

#include "server/daemon/server.h"
#include "server/daemon/session.h"
#include "shared/error.h"

struct bufferevent;

/* A connection's state: one value, moved only through net.c's set_state,
 * which checks that the move is legal (memcached's conn_states and
 * drive_machine; docs/daemon.md, "Connections (net.c)").  "Busy" means work is in flight for the
 * connection: a job, a held-back reply (AUTH) or an animation between two
 * frames; no command line is read meanwhile.
 *
 *   READING --work starts--> BUSY --work ends--> READING (reads the next line)
 *     |  \                    |  \
 *     |   peer half-closes   |   peer half-closes
 *     |     v                |     v
 *     |   DRAINING <--ends-- BUSY_DRAINING   (answers the lines sent, then closes)
 *     v     v                v     v
 *   CLOSING <--work ends-- BUSY_CLOSING --socket dropped--> GONE --work ends--> freed
 *     |
 *     +--output written--> freed
 *
 * (close after flush: READING, DRAINING -> CLOSING; BUSY, BUSY_DRAINING ->
 * BUSY_CLOSING; a DRAINING connection with nothing left to answer, and a
 * socket error or shutdown in a state that is not busy, free it at once.) */
typedef enum conn_state {
    CONN_READING,       /* reads and dispatches command lines */
    CONN_DRAINING,      /* the peer half-closed: dispatches the lines it sent, then closes */
    CONN_BUSY,          /* work in flight: no line is read */
    CONN_BUSY_DRAINING, /* work in flight, and the peer has half-closed */
    CONN_CLOSING,       /* writes what is queued, then is freed; queues and reads nothing */
    CONN_BUSY_CLOSING,  /* closing with work in flight: freed once both are done */
    CONN_GONE,          /* socket closed with work in flight: freed when the work ends */
    CONN_NSTATES
} conn_state;

typedef struct conn {
    server *srv;
    struct bufferevent *bev;
    struct conn *prev, *next;
    unsigned long id;
    char peer[64];            /* host:port */
    char host[64];            /* the address alone (AUTH throttling) */
    session sess;
    conn_state state;         /* moved only by net.c's set_state */
    struct job *job;          /* the job in flight, if busy */
    int auth_failures;
    double opened_ms;
    double active_ms;         /* last time a byte was read or written */
    double partial_ms;        /* when the unfinished line in the input began; 0 = none */
    struct event *delay_ev;   /* a reply held back (AUTH failures) */
    int delay_code;
    char delay_text[256];
    bool delay_close;         /* close after the held-back reply */
    /* Called (loop thread) when output was written to the peer, while set:
     * an animation waiting for a slow reader (cmd_animate.c). */
    void (*drain_hook)(struct conn *c);
    unsigned long commands;
    log_limit log_errors;     /* its ERR lines in the log: a flood of bad input is not a flood of lines */
} conn;

int net_listen(server *srv, sp_err *err);
/* A connection served like an accepted one, on bev (one end of a
 * bufferevent pair: a web session, http.c), counted against the client
 * cap.  NULL (bev freed) when the cap refuses it or the daemon stops. */
conn *net_adopt(server *srv, struct bufferevent *bev, const char *peer, const char *host);
/* Stops accepting and closes every connection (jobs in flight are cancelled). */
void net_shutdown(server *srv);

/* Output helpers: one data line, the status lines, raw bytes. */
void conn_line(conn *c, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
void conn_ok(conn *c, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
void conn_ok_plain(conn *c); /* "OK" alone */
void conn_err(conn *c, int code, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
/* Answers `ERR code text` only after ms milliseconds, reading no command
 * meanwhile (a wrong AUTH token); then closes if close_after. */
void conn_err_later(conn *c, double ms, int code, const char *text, bool close_after);
void conn_write(conn *c, const void *data, size_t len);
/* Queues malloc'ed data without a copy; it is freed once written (or at
 * once if the connection is gone). */
void conn_write_owned(conn *c, void *data, size_t len);
/* True when a complete line that starts with the word RENDER (any case;
 * not RENDERER) already waits in the connection's input, unread: what
 * `RENDER LATEST` checks to drop a frame a later one supersedes. */
bool conn_render_waiting(conn *c);
/* True when any complete line waits in the connection's input, unread
 * (ANIMATE stops after its current frame when the client sends a line). */
bool conn_line_waiting(conn *c);
/* Bytes queued for the peer, not yet written. */
size_t conn_output_pending(conn *c);

/* Close after the pending output has been written. */
void conn_close_after_flush(conn *c);

/* Work in flight: a job, a held-back reply or an animation (conn_state). */
bool conn_busy(const conn *c);
/* Closing (CLOSING, BUSY_CLOSING or GONE): nothing more is read or queued. */
bool conn_closing(const conn *c);
/* The socket is gone while work was in flight: the work's done() writes
 * nothing, and its conn_end_job frees the connection. */
bool conn_gone(const conn *c);
/* Holds the connection busy without a job (an animation between frames):
 * no command is read until conn_end_job or conn_release. */
void conn_hold(conn *c);
/* Ends a hold without reading commands (the connection is being freed). */
void conn_release(conn *c);

/* A command handler that submitted a job calls conn_begin_job; the job's
 * done() (on the loop) writes the reply and calls conn_end_job, which
 * resumes reading commands (or frees the connection if the peer left).
 * Returns false from conn_end_job if the connection was freed. */
struct job;
void conn_begin_job(conn *c, struct job *j);
bool conn_end_job(conn *c);

#endif
