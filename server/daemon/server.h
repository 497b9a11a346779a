/* The daemon's process-wide state: configuration, the listener, the volume
 * cache, the render context, the job queue and counters that STATS reports.
 * One instance, created in main.c and passed explicitly (no hidden globals). */
#ifndef SPLATD_SERVER_H
#define SPLATD_SERVER_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "server/daemon/auth_throttle.h"
#include "shared/log.h"

#define DEFAULT_CACHE_MB 1024
#define DEFAULT_OUTPUT_MB 8         /* a few 512x512 frames, one 1024x1024 raw one */
#define DEFAULT_IDLE_TIMEOUT_S 300
#define DEFAULT_LINE_TIMEOUT_S 10
/* The largest frame a reply carries: 4096 x 4096 x 4 bytes (rgba8 raw). */
#define NET_MAX_FRAME_MB 64

struct event_base;
struct evconnlistener;
struct event;
struct jobq;
struct conn;

typedef struct server_config {
    char bind[256];
    int port;
    char data_root[4096];     /* realpath of --data-root */
    char out_dir[4096];       /* realpath of --out-dir */
    char token[256];          /* "" = no AUTH required */
    int max_clients;
    size_t cache_bytes;       /* --cache-mb */
    size_t frame_bytes;       /* --frame-mb */
    int prefetch_steps;       /* --prefetch-steps: time steps read ahead (0: none) */
    int threads;              /* render workers (--threads), default = cores */
    bool insecure;
    double max_frame_work;    /* --max-frame-work: pixel samples per frame */
    size_t output_limit;      /* --output-mb: queued output that pauses a client */
    int idle_timeout_s;       /* --idle-timeout, 0 = never */
    int line_timeout_s;       /* --line-timeout: mid-line */
    unsigned file_mode;       /* mode of files SAVE writes: 0666 & ~umask */
    int http_port;            /* --http-port: the web front end (http.h); -1 = off */
    char web_root[4096];      /* --web-root: the page's files */
} server_config;

typedef struct server {
    server_config cfg;
    struct event_base *base;
    struct evconnlistener *listener;
    struct event *sigint_ev, *sigterm_ev;
    struct vcache *cache;
    struct render_context *render;
    struct series_cache *series;   /* RANGE ALL / HISTOGRAM ALL results (series.h) */
    struct jobq *jobs;
    struct http_front *http;  /* the web front end, NULL when off (http.h) */
    /* under --mpi: the ranks hold the voxels of what this daemon opens
     * (dataset_set_remote; docs/parallel.md, "Rank 0 holds only its
     * slabs"); NULL: they are read here */
    const struct ds_remote *remote;
    int ranks;                /* the MPI processes (1 without --mpi) */
    int nclients;
    struct conn *conns;       /* doubly linked list of open connections */
    double start_ms;
    uint64_t total_connections, total_frames, total_bytes_sent;
    bool stopping;
    /* hostile-client defences (net.c) */
    struct event *sweep_ev;        /* once a second: idle and half-line timeouts */
    struct event *accept_resume_ev; /* re-enables accepting after descriptors ran out */
    bool accept_paused;
    uint64_t accept_pauses;
    auth_throttle auth;
    log_limit log_accept, log_auth, log_refused;
    log_limit log_conns;           /* connections opened and closed: 1000 lines per window */
    uint64_t timeouts_idle, timeouts_line, evicted_idle;
    bool trim_in_flight;            /* a malloc_trim job runs (net.c) */
    uint64_t frames_at_last_trim;
} server;

/* The defaults of every flag (main.c parses the flags over them). */
void server_config_defaults(server_config *cfg);
/* The resident-size bound the flags set, MiB (docs/splatd.1, MEMORY). */
size_t server_memory_bound_mb(const server_config *cfg);
/* Creates the loop, the volume cache, the render context and the job
 * queue from srv->cfg (evthread_use_pthreads() first); -1 when out of
 * memory.  server_stop finishes the jobs and frees them. */
int server_start(server *srv);
void server_stop(server *srv);

#endif
