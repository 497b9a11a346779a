/* Session commands: PING, VERSION, AUTH, QUIT, STATS. */
#include <stdio.h>
#include <string.h>

#include "server/daemon/commands.h"
#include "server/daemon/prefetch.h"
#include "server/parallel/render_frame.h"
#include "server/data/vcache.h"
#include "shared/log.h"
#include "shared/timing.h"

int cmd_ping(conn *c, int argc, char **argv, sp_err *err)
{
    conn_ok(c, "PONG");
    return 0;
}

int cmd_version(conn *c, int argc, char **argv, sp_err *err)
{
    conn_ok(c, "splatd %s protocol 1", SPLATD_VERSION);
    return 0;
}

/* Constant-time comparison, so response timing does not leak the token. */
static int token_equal(const char *a, const char *b)
{
    size_t la = strlen(a), lb = strlen(b);
    unsigned diff = (unsigned)(la ^ lb);
    for (size_t i = 0; i < la; i++)
        diff |= (unsigned char)a[i] ^ (unsigned char)b[i % (lb ? lb : 1)];
    return diff == 0;
}

#define AUTH_MAX_FAILURES 3

int cmd_auth(conn *c, int argc, char **argv, sp_err *err)
{
    server *srv = c->srv;
    const char *token = srv->cfg.token;
    if (!token[0]) {
        c->sess.authed = true;
        conn_ok(c, "no authentication required");
        return 0;
    }
    /* Guessing is throttled per address (auth_throttle.h): a blocked
     * address is not even compared, and every refusal comes late. */
    double now = now_ms();
    int wait_s = auth_throttle_wait_s(&srv->auth, c->host, now);
    if (wait_s > 0) {
        char text[160];
        snprintf(text, sizeof text, "too many wrong tokens from %s; try again in %d s", c->host,
                 wait_s);
        conn_err_later(c, AUTH_FAIL_DELAY_MS, SP_BUSY, text, false);
        return 0;
    }
    if (token_equal(argv[1], token)) {
        c->sess.authed = true;
        c->auth_failures = 0;
        log_msg(LOG_INFO, "conn %lu: authenticated", c->id);
        conn_ok(c, "authenticated");
        return 0;
    }
    c->auth_failures++;
    auth_throttle_fail(&srv->auth, c->host, now);
    log_limited(&srv->log_auth, LOG_WARN, "conn %lu: wrong AUTH token from %s (%d)", c->id,
                c->peer, c->auth_failures);
    bool last = c->auth_failures >= AUTH_MAX_FAILURES;
    conn_err_later(c, AUTH_FAIL_DELAY_MS, SP_UNAUTHORIZED,
                   last ? "wrong token; too many failures, closing" : "wrong token", last);
    return 0;
}

int cmd_quit(conn *c, int argc, char **argv, sp_err *err)
{
    conn_ok(c, "BYE");
    conn_close_after_flush(c);
    return 0;
}

/* Under --mpi, the T3D paper's Table 1 per rank and over the ranks that
 * render (all, or 1.. when rank 0 only serves): the slowest and the mean
 * rank for splatting and final compositing, and the imbalance max/mean - 1
 * (docs/protocol.md, STATS). */
static void stats_ranks(conn *c, const render_stats *r)
{
    if (r->ranks <= 0)
        return;
    double smax = 0, ssum = 0, fmax = 0, fsum = 0;
    conn_line(c, "STAT ranks %d", r->ranks);
    conn_line(c, "STAT ranks_first %d", r->rank_first);
    for (int i = 0; i < r->ranks && i < RENDER_MAX_RANKS; i++) {
        conn_line(c, "STAT rank%d_splat_ms %.3f", i, r->rank_splat_ms[i]);
        conn_line(c, "STAT rank%d_splats %llu", i, (unsigned long long)r->rank_splats[i]);
        conn_line(c, "STAT rank%d_final_composite_ms %.3f", i, r->rank_final_ms[i]);
        conn_line(c, "STAT rank%d_communication_ms %.3f", i, r->rank_comm_ms[i]);
        conn_line(c, "STAT rank%d_communication_bytes %llu", i,
                  (unsigned long long)r->rank_comm_bytes[i]);
        conn_line(c, "STAT rank%d_read_bytes %llu", i, (unsigned long long)r->rank_read_bytes[i]);
        conn_line(c, "STAT rank%d_volume_bytes %llu", i,
                  (unsigned long long)r->rank_volume_bytes[i]);
        conn_line(c, "STAT rank%d_slices %d", i, r->rank_slices[i]);
        conn_line(c, "STAT rank%d_slab_runs %d", i, r->rank_slab_runs[i]);
        conn_line(c, "STAT rank%d_home_bytes %llu", i,
                  (unsigned long long)r->rank_home_bytes[i]);
        conn_line(c, "STAT rank%d_count_ms %.3f", i, r->rank_count_ms[i]);
        if (i < r->rank_first)
            continue;
        smax = r->rank_splat_ms[i] > smax ? r->rank_splat_ms[i] : smax;
        fmax = r->rank_final_ms[i] > fmax ? r->rank_final_ms[i] : fmax;
        ssum += r->rank_splat_ms[i];
        fsum += r->rank_final_ms[i];
    }
    const int n = r->ranks - r->rank_first > 0 ? r->ranks - r->rank_first : 1;
    double smean = ssum / n, fmean = fsum / n;
    conn_line(c, "STAT ranks_splat_ms_max %.3f", smax);
    conn_line(c, "STAT ranks_splat_ms_mean %.3f", smean);
    conn_line(c, "STAT ranks_splat_imbalance_pct %.2f", smean > 0 ? 100.0 * (smax / smean - 1) : 0.0);
    conn_line(c, "STAT ranks_final_composite_ms_max %.3f", fmax);
    conn_line(c, "STAT ranks_final_composite_ms_mean %.3f", fmean);
    conn_line(c, "STAT ranks_final_imbalance_pct %.2f", fmean > 0 ? 100.0 * (fmax / fmean - 1) : 0.0);
}

int cmd_stats(conn *c, int argc, char **argv, sp_err *err)
{
    const session *s = &c->sess;
    const render_stats *r = &s->last;
    server *srv = c->srv;
    conn_line(c, "STAT frames %llu", (unsigned long long)s->frames);
    conn_line(c, "STAT frames_skipped %llu", (unsigned long long)s->frames_skipped);
    prefetch_stats pf = prefetch_get_stats(s->prefetch);
    conn_line(c, "STAT prefetch_depth %d", pf.depth);
    conn_line(c, "STAT prefetch_running %d", pf.running ? 1 : 0);
    conn_line(c, "STAT prefetch_steps_read %zu", pf.steps_read);
    conn_line(c, "STAT read_ms %.3f", pf.last_read_ms);
    conn_line(c, "STAT wait_for_data_ms %.3f", s->last_wait_for_data_ms);
    conn_line(c, "STAT read_ms_total %.3f", pf.read_ms);
    conn_line(c, "STAT steps_decoded %llu", dataset_steps_decoded());
    conn_line(c, "STAT last_ms %.3f", s->last_render_ms);
    conn_line(c, "STAT queue_ms %.3f", s->last_queue_ms);
    conn_line(c, "STAT setup_ms %.3f", r->setup_ms);
    conn_line(c, "STAT classify_ms %.3f", r->classify_ms);
    conn_line(c, "STAT splat_ms %.3f", r->splat_ms);
    conn_line(c, "STAT splat_imbalance_pct %.2f", r->splat_imbalance_pct);
    conn_line(c, "STAT splat_count_imbalance_pct %.2f", r->splat_count_imbalance_pct);
    conn_line(c, "STAT local_composite_ms %.3f", r->local_composite_ms);
    conn_line(c, "STAT final_composite_ms %.3f", r->final_composite_ms);
    conn_line(c, "STAT final_imbalance_pct %.2f", r->final_imbalance_pct);
    conn_line(c, "STAT communication_ms %.3f", r->communication_ms);
    conn_line(c, "STAT communication_bytes %llu", (unsigned long long)r->communication_bytes);
    conn_line(c, "STAT encode_ms %.3f", s->last_encode_ms);
    conn_line(c, "STAT splats %llu", (unsigned long long)r->splats);
    conn_line(c, "STAT culled %llu", (unsigned long long)r->culled);
    conn_line(c, "STAT workers %d", r->workers);
    conn_line(c, "STAT threads %d", r->threads);
    conn_line(c, "STAT blocks %d", r->blocks);
    if (r->sheet_axis >= 0) {
        conn_line(c, "STAT sheet_axis %d", r->sheet_axis);
        conn_line(c, "STAT sheared %d", r->sheared);
    }
    for (int i = 0; i < r->workers && i < RENDER_MAX_WORKERS; i++)
        conn_line(c, "STAT worker_splats_%d %llu", i, (unsigned long long)r->worker_splats[i]);
    stats_ranks(c, r);
    conn_line(c, "STAT frame_raw_bytes %zu", s->last_frame_raw);
    conn_line(c, "STAT frame_bytes %zu", s->last_frame_bytes);
    conn_line(c, "STAT compression_ratio %.2f",
              s->last_frame_bytes ? (double)s->last_frame_raw / (double)s->last_frame_bytes : 0.0);
    conn_line(c, "STAT bytes_sent %llu", (unsigned long long)s->bytes_sent);
    conn_line(c, "STAT clients %d", srv->nclients);
    conn_line(c, "STAT uptime_s %.0f", (now_ms() - srv->start_ms) / 1000.0);
    conn_line(c, "STAT cache_bytes %zu", vcache_bytes(srv->cache));
    conn_line(c, "STAT cache_entries %zu", vcache_count(srv->cache));
    conn_line(c, "STAT cache_budget_bytes %zu", vcache_budget(srv->cache));
    conn_line(c, "STAT memory_accounted_bytes %zu", vcache_live_bytes(srv->cache));
    conn_line(c, "STAT frames_running %d", render_frames_running(srv->render));
    conn_line(c, "STAT frame_workspaces %d", render_workspaces(srv->render));
    conn_line(c, "STAT classification_bytes %zu", vcache_charged_bytes(srv->cache));
    conn_line(c, "STAT timeouts_idle %llu", (unsigned long long)srv->timeouts_idle);
    conn_line(c, "STAT timeouts_line %llu", (unsigned long long)srv->timeouts_line);
    conn_line(c, "STAT evicted_idle %llu", (unsigned long long)srv->evicted_idle);
    conn_line(c, "STAT accept_pauses %llu", (unsigned long long)srv->accept_pauses);
    conn_line(c, "STAT total_frames %llu", (unsigned long long)srv->total_frames);
    size_t queued = 0;
    for (conn *o = srv->conns; o; o = o->next)
        queued += conn_output_pending(o);
    conn_line(c, "STAT output_queued_bytes %zu", queued);
    conn_line(c, "STAT total_connections %llu", (unsigned long long)srv->total_connections);
    conn_ok_plain(c);
    return 0;
}
