/* The command table: a handler per command of the protocol's vocabulary
 * (proto/vocab.h holds the names, arities, flags and usage), and the one
 * dispatch function.  Handlers live in the cmd_*.c file of their concern. */
#ifndef SPLATD_COMMANDS_H
#define SPLATD_COMMANDS_H

#include "proto/vocab.h"
#include "server/daemon/jobs.h"
#include "server/daemon/net.h"

/* A handler either replies (data lines, then exactly one OK or ERR) and
 * returns 0, returns an error code with err filled (the dispatcher sends
 * it; nothing must have been written or changed), or submits a job with
 * conn_begin_job and returns CMD_ASYNC. */
#define CMD_ASYNC (-1)

typedef int (*cmd_handler)(conn *c, int argc, char **argv, sp_err *err);

/* Parses a request line (modified in place) through the vocabulary
 * (proto/vocab.h: the command, its arity and flags) and runs its handler. */
void commands_dispatch(conn *c, char *line);
/* The handler of a vocabulary command (every one has one). */
cmd_handler commands_handler(int vocab_cmd_id);

/* Handlers (one per command). */
int cmd_help(conn *, int, char **, sp_err *);
int cmd_ping(conn *, int, char **, sp_err *);
int cmd_version(conn *, int, char **, sp_err *);
int cmd_auth(conn *, int, char **, sp_err *);
int cmd_quit(conn *, int, char **, sp_err *);
int cmd_stats(conn *, int, char **, sp_err *);
int cmd_state(conn *, int, char **, sp_err *);
int cmd_list(conn *, int, char **, sp_err *);
int cmd_open(conn *, int, char **, sp_err *);
int cmd_info(conn *, int, char **, sp_err *);
int cmd_dims(conn *, int, char **, sp_err *);
int cmd_vars(conn *, int, char **, sp_err *);
int cmd_attrs(conn *, int, char **, sp_err *);
int cmd_var(conn *, int, char **, sp_err *);
int cmd_time(conn *, int, char **, sp_err *);
int cmd_flip(conn *, int, char **, sp_err *);
int cmd_index(conn *, int, char **, sp_err *);
int cmd_range(conn *, int, char **, sp_err *);
int cmd_histogram(conn *, int, char **, sp_err *);
/* HISTOGRAM's binning (cmd_data.c): the valid values of v counted into
 * bins over [lo, hi], bin floor((v - lo) / width), the maximum in the
 * last; and its reply, a BIN line per bin then OK <bins>. */
void histogram_add(const volume *v, double lo, double hi, long bins, size_t *count);
void reply_bins(conn *c, double lo, double hi, long bins, const size_t *count);
/* RANGE ALL (bins 0) and HISTOGRAM ALL <bins>: cmd_series.c */
int cmd_series(conn *c, const char *cmd, int bins, sp_err *err);
int cmd_size(conn *, int, char **, sp_err *);
int cmd_view(conn *, int, char **, sp_err *);
int cmd_zoom(conn *, int, char **, sp_err *);
int cmd_pan(conn *, int, char **, sp_err *);
int cmd_reset(conn *, int, char **, sp_err *);
int cmd_spacing(conn *, int, char **, sp_err *);
int cmd_colormap(conn *, int, char **, sp_err *);
int cmd_opacity(conn *, int, char **, sp_err *);
int cmd_stereo(conn *, int, char **, sp_err *);
int cmd_animate(conn *, int, char **, sp_err *); /* cmd_animate.c */
int cmd_stop(conn *, int, char **, sp_err *);
/* The connection goes away between two ANIMATE frames (no job in flight):
 * the animation is dropped at once, and the connection is no longer busy. */
void animate_abort(conn *c);
int cmd_opacity_auto(conn *, int, char **, sp_err *); /* cmd_boundary.c */
int cmd_iso(conn *, int, char **, sp_err *);
int cmd_shade(conn *, int, char **, sp_err *);
int cmd_light(conn *, int, char **, sp_err *);
int cmd_clip(conn *, int, char **, sp_err *);
int cmd_background(conn *, int, char **, sp_err *);
int cmd_quality(conn *, int, char **, sp_err *);
int cmd_kernel(conn *, int, char **, sp_err *);
int cmd_renderer(conn *, int, char **, sp_err *);
int cmd_workers(conn *, int, char **, sp_err *);
int cmd_format(conn *, int, char **, sp_err *);
int cmd_render(conn *, int, char **, sp_err *);
/* A finished frame of RENDER, SAVE or ANIMATE (cmd_render.c), in STATS:
 * counted in the session and the server, its job's stats, render and
 * encode times, time queued (for a thread, then for turns) and raw size. */
void count_frame(conn *c, const job *j, const render_stats *st, double render_ms,
                 double encode_ms, size_t raw_len);
/* The frame hand-over of RENDER and ANIMATE (cmd_render.c): the next frame
 * id's FRAME line, then the malloc'ed payload, handed over (freed once
 * written), both counted in the session's and the server's bytes sent.
 * Returns the id; *sent, if not NULL, the bytes queued (header included). */
unsigned long send_frame(conn *c, int w, int h, int pixfmt, int enc, uint8_t *payload,
                         size_t len, size_t *sent);
int cmd_save(conn *, int, char **, sp_err *);
int cmd_probe(conn *, int, char **, sp_err *);

#endif
