/* The server struct's defaults, start-up and teardown (everything but the
 * flags and the listener), shared by main.c and the fuzz harness
 * (tests/fuzz/fuzz_commands.c) so that both run the daemon as configured. */
#include "server/daemon/server.h"

#include <event2/event.h>
#include <malloc.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "server/daemon/jobs.h"
#include "server/daemon/prefetch.h"
#include "server/parallel/render_frame.h"
#include "server/render/render.h"
#include "server/data/series.h"
#include "server/data/vcache.h"
#include "shared/timing.h"

#define JOB_THREADS 2  /* started at once; more on demand, one per job in flight */

void server_config_defaults(server_config *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    snprintf(cfg->bind, sizeof cfg->bind, "127.0.0.1");
    cfg->port = 7528;
    cfg->max_clients = 64;
    cfg->cache_bytes = (size_t)DEFAULT_CACHE_MB << 20;
    cfg->frame_bytes = (size_t)RENDER_DEFAULT_FRAME_MB << 20;
    cfg->prefetch_steps = PREFETCH_MAX_DEPTH;
    long ncores = sysconf(_SC_NPROCESSORS_ONLN);
    cfg->threads = ncores > 0 ? (int)(ncores < RENDER_MAX_WORKERS ? ncores : RENDER_MAX_WORKERS) : 1;
    cfg->max_frame_work = RENDER_DEFAULT_MAX_WORK;
    cfg->output_limit = (size_t)DEFAULT_OUTPUT_MB << 20;
    cfg->idle_timeout_s = DEFAULT_IDLE_TIMEOUT_S;
    cfg->line_timeout_s = DEFAULT_LINE_TIMEOUT_S;
    cfg->file_mode = 0644;
    cfg->http_port = -1;
}

size_t server_memory_bound_mb(const server_config *cfg)
{
    return (cfg->cache_bytes >> 20) + (cfg->frame_bytes >> 20) +
           (size_t)cfg->max_clients * ((cfg->output_limit >> 20) + NET_MAX_FRAME_MB + 1);
}

int server_start(server *srv)
{
    /* Frames are large, short-lived buffers made on many job threads (up to
     * one per client).  With an arena per thread each would keep its own
     * free memory, and with glibc's automatic trimming a buffer freed at the
     * top of a heap is given back and faulted in again by the next frame
     * (page faults measured at ~25 us each on a virtual machine: a 512 x 512 frame's
     * buffers, ~0.5 ms).  So: a few shared arenas, buffers up to 32 MiB from
     * the heap, no automatic trim; net.c's sweep trims when no frame runs
     * (docs/daemon.md, "Memory bounded by the flags"). */
    mallopt(M_ARENA_MAX, 4);
    mallopt(M_MMAP_THRESHOLD, 32 << 20);
    mallopt(M_TRIM_THRESHOLD, 512 << 20);
    const server_config *cfg = &srv->cfg;
    srv->base = event_base_new();
    srv->cache = vcache_new(cfg->cache_bytes);
    srv->render = render_context_new(cfg->threads);
    srv->series = series_cache_new();
    /* Two job threads per client at most: its command's job and its
     * prefetch (prefetch.h), +1 for a refused client's close. */
    srv->jobs = srv->base ? jobq_new(srv->base, JOB_THREADS, 2 * cfg->max_clients + 1) : NULL;
    srv->start_ms = now_ms();
    srv->log_conns.max_lines = 1000; /* connections opened and closed: 1000 lines per 10 s */
    if (!srv->base || !srv->cache || !srv->render || !srv->jobs || !srv->series) {
        server_stop(srv);
        return -1;
    }
    render_context_set_budget(srv->render, srv->cache, cfg->max_frame_work);
    render_context_set_frame_mb(srv->render, cfg->frame_bytes >> 20);
    return 0;
}

void server_stop(server *srv)
{
    /* Finish jobs in flight (their connections are already closed), then free. */
    jobq_free(srv->jobs);
    render_context_free(srv->render);
    series_cache_free(srv->series);
    srv->series = NULL;
    vcache_free(srv->cache);
    if (srv->base)
        event_base_free(srv->base);
    srv->jobs = NULL;
    srv->render = NULL;
    srv->cache = NULL;
    srv->base = NULL;
}
