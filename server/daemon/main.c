/* splatd: flags, start-up and shutdown.  Everything else is reached from
 * the server struct built here. */
#include <errno.h>
#include <event2/event.h>
#include <event2/thread.h>
#include <getopt.h>
#include <limits.h>
#include <malloc.h>
#include <netdb.h>
#include <netinet/in.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include "server/daemon/jobs.h"
#include "server/data/nc_reader.h"
#include "server/daemon/http.h"
#include "server/daemon/net.h"
#include "server/daemon/prefetch.h"
#include "server/parallel/render_frame.h"
#include "server/render/render.h"
#include "server/daemon/server.h"
#include "server/data/dataset.h"
#include "server/parallel/mpi_frame.h"
#include "server/parallel/transport_mpi.h"
#include "server/data/vcache.h"
#include "shared/log.h"
#include "shared/timing.h"

#ifndef SPLATD_DEFAULT_DATA_ROOT
#define SPLATD_DEFAULT_DATA_ROOT "build/demo"
#endif
#ifndef SPLATD_DEFAULT_WEB_ROOT
#define SPLATD_DEFAULT_WEB_ROOT "web"
#endif


static void usage(FILE *f)
{
    fprintf(f,
            "usage: splatd [options]\n"
            "  --bind ADDR        listen address (default 127.0.0.1)\n"
            "  --port N           TCP port (default 7528)\n"
            "  --data-root DIR    datasets are read from under DIR only (default %s)\n"
            "  --out-dir DIR      SAVE writes only into DIR (default ./out)\n"
            "  --token-file F     require AUTH with the token in F\n"
            "  --max-clients N    concurrent clients (default 64)\n"
            "  --cache-mb N       memory budget for data (volumes, classification), MiB (default 1024)\n"
            "  --threads N        render worker threads (default: number of cores)\n"
            "  --max-frame-work N pixel samples one frame may cost (default %.0e)\n"
            "  --frame-mb N       workspace of all frames in flight, MiB (default %d)\n"
            "  --prefetch-steps N time steps read ahead after TIME/ANIMATE (default %d; 0 = none)\n"
            "  --output-mb N      queued output per client before it is paused (default %d)\n"
            "  --idle-timeout S   close a connection silent for S seconds (default %d; 0 = never)\n"
            "  --line-timeout S   close a connection mid-line for S seconds (default %d)\n"
            "  --log-level L      error|warn|info|debug (default info)\n"
            "  --insecure         allow a non-loopback --bind without a token\n"
            "  --http-port N      also serve the web page and its API on port N (off unless given)\n"
            "  --web-root DIR     the page's files (default %s)\n"
            "  --mpi              under mpirun: rank 0 serves, every rank renders (docs/parallel.md)\n"
            "  --mpi-timeout S    a rank silent for S seconds is lost (default 5; docs/splatd.1)\n"
            "  --mpi-rank0 M      render (default: rank 0 renders too) or serve (it only serves)\n"
            "  --help, --version\n",
            SPLATD_DEFAULT_DATA_ROOT, RENDER_DEFAULT_MAX_WORK, RENDER_DEFAULT_FRAME_MB,
            PREFETCH_MAX_DEPTH,
            DEFAULT_OUTPUT_MB,
            DEFAULT_IDLE_TIMEOUT_S, DEFAULT_LINE_TIMEOUT_S, SPLATD_DEFAULT_WEB_ROOT);
}

static int parse_seconds(const char *flag, const char *s, double lo, double hi, double *out)
{
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (*s == '\0' || *end != '\0' || errno || !(v >= lo && v <= hi)) {
        fprintf(stderr, "splatd: %s must be seconds in %g..%g, got '%s'\n", flag, lo, hi, s);
        return -1;
    }
    *out = v;
    return 0;
}

static int parse_int(const char *flag, const char *s, long lo, long hi, long *out)
{
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (*s == '\0' || *end != '\0' || errno || v < lo || v > hi) {
        fprintf(stderr, "splatd: %s must be an integer in %ld..%ld, got '%s'\n", flag, lo, hi, s);
        return -1;
    }
    *out = v;
    return 0;
}

static int read_token_file(const char *path, char *token, size_t n)
{
    FILE *f = fopen(path, "r");
    if (!f) {
        fprintf(stderr, "splatd: cannot read --token-file %s: %s\n", path, strerror(errno));
        return -1;
    }
    struct stat st;
    if (fstat(fileno(f), &st) == 0 && (st.st_mode & 0077))
        log_msg(LOG_WARN, "token file %s is readable by others (chmod 600 it)", path);
    if (!fgets(token, (int)n, f))
        token[0] = '\0';
    fclose(f);
    token[strcspn(token, "\r\n")] = '\0';
    if (strlen(token) < 8 || strchr(token, ' ') || strchr(token, '\t')) {
        fprintf(stderr, "splatd: the token in %s must be one word of at least 8 characters\n",
                path);
        return -1;
    }
    return 0;
}

/* True when every address ADDR resolves to is a loopback address. */
static int bind_is_loopback(const char *addr)
{
    struct addrinfo hints = {0}, *res = NULL;
    hints.ai_socktype = SOCK_STREAM;
    hints.ai_flags = AI_PASSIVE;
    if (getaddrinfo(addr, NULL, &hints, &res) != 0)
        return 0;
    int loop = 1;
    for (struct addrinfo *a = res; a; a = a->ai_next) {
        if (a->ai_family == AF_INET) {
            uint32_t ip = ntohl(((struct sockaddr_in *)a->ai_addr)->sin_addr.s_addr);
            loop &= (ip >> 24) == 127;
        } else if (a->ai_family == AF_INET6) {
            loop &= IN6_IS_ADDR_LOOPBACK(&((struct sockaddr_in6 *)a->ai_addr)->sin6_addr);
        } else {
            loop = 0;
        }
    }
    freeaddrinfo(res);
    return loop;
}

static int resolve_dir(const char *flag, const char *path, int create, char *out)
{
    if (create && mkdir(path, 0755) != 0 && errno != EEXIST) {
        fprintf(stderr, "splatd: cannot create %s %s: %s\n", flag, path, strerror(errno));
        return -1;
    }
    struct stat st;
    if (!realpath(path, out) || stat(out, &st) != 0 || !S_ISDIR(st.st_mode)) {
        fprintf(stderr, "splatd: %s %s is not a directory\n", flag, path);
        return -1;
    }
    return 0;
}

static void on_signal(evutil_socket_t sig, short what, void *arg)
{
    server *srv = arg;
    if (srv->stopping)
        return;
    srv->stopping = true;
    log_msg(LOG_INFO, "signal %d: closing %d clients and stopping", (int)sig, srv->nclients);
    http_stop(srv);
    net_shutdown(srv);
    event_base_loopexit(srv->base, NULL);
}

/* A rank > 0 under --mpi: no listener, no clients; it renders its part
 * of each frame rank 0 orders, until rank 0 stops.  Signals are rank 0's
 * to act on (mpirun passes SIGTERM and SIGINT to every rank): this rank
 * ends when rank 0 says so at its own shutdown. */
static int mpi_rank_main(const server_config *cfg)
{
    signal(SIGTERM, SIG_IGN);
    signal(SIGINT, SIG_IGN);
    signal(SIGPIPE, SIG_IGN);
    render_context *ctx = render_context_new(cfg->threads);
    vcache *budget = vcache_new(cfg->cache_bytes);
    int rc = 1;
    if (ctx && budget) {
        /* rank 0 checked the frame's cost and workspace already */
        render_context_set_budget(ctx, budget, 1e300);
        render_context_set_frame_mb(ctx, (size_t)1 << 30);
        rc = mpi_frame_serve(ctx, cfg->data_root) ? 1 : 0;
    }
    int lost = mpi_frame_stop();
    render_context_free(ctx);
    vcache_free(budget);
    if (lost)
        return lost;
    transport_mpi_finalize();
    return rc;
}

int main(int argc, char **argv)
{
    /* A netCDF reader process is this program started again: it never
     * returns from here (server/data/nc_reader.h). */
    nc_reader_entry(argc, argv);
    server srv;
    memset(&srv, 0, sizeof srv);
    server_config *cfg = &srv.cfg;
    server_config_defaults(cfg);
    const char *data_root = SPLATD_DEFAULT_DATA_ROOT, *out_dir = "out", *token_file = NULL;
    const char *web_root = SPLATD_DEFAULT_WEB_ROOT;
    enum { OPT_BIND = 256, OPT_PORT, OPT_DATA, OPT_OUT, OPT_TOKEN, OPT_MAXC, OPT_CACHE,
           OPT_THREADS, OPT_LOG, OPT_INSECURE, OPT_HELP, OPT_VERSION, OPT_WORK, OPT_OUTPUT,
           OPT_IDLE, OPT_LINE, OPT_FRAME_MB, OPT_PREFETCH, OPT_HTTP, OPT_WEB, OPT_MPI,
           OPT_MPI_TIMEOUT, OPT_MPI_RANK0 };
    static const struct option opts[] = {
        {"bind", required_argument, NULL, OPT_BIND},
        {"port", required_argument, NULL, OPT_PORT},
        {"data-root", required_argument, NULL, OPT_DATA},
        {"out-dir", required_argument, NULL, OPT_OUT},
        {"token-file", required_argument, NULL, OPT_TOKEN},
        {"max-clients", required_argument, NULL, OPT_MAXC},
        {"cache-mb", required_argument, NULL, OPT_CACHE},
        {"threads", required_argument, NULL, OPT_THREADS},
        {"log-level", required_argument, NULL, OPT_LOG},
        {"max-frame-work", required_argument, NULL, OPT_WORK},
        {"output-mb", required_argument, NULL, OPT_OUTPUT},
        {"frame-mb", required_argument, NULL, OPT_FRAME_MB},
        {"prefetch-steps", required_argument, NULL, OPT_PREFETCH},
        {"idle-timeout", required_argument, NULL, OPT_IDLE},
        {"line-timeout", required_argument, NULL, OPT_LINE},
        {"insecure", no_argument, NULL, OPT_INSECURE},
        {"http-port", required_argument, NULL, OPT_HTTP},
        {"web-root", required_argument, NULL, OPT_WEB},
        {"mpi", no_argument, NULL, OPT_MPI},
        {"mpi-timeout", required_argument, NULL, OPT_MPI_TIMEOUT},
        {"mpi-rank0", required_argument, NULL, OPT_MPI_RANK0},
        {"help", no_argument, NULL, OPT_HELP},
        {"version", no_argument, NULL, OPT_VERSION},
        {NULL, 0, NULL, 0},
    };
    int opt, use_mpi = 0, rank0_given = 0;
    bool rank0_serves = false; /* --mpi-rank0: docs/parallel.md, "Rank 0 only serving" */
    double mpi_timeout = 5; /* --mpi-timeout: docs/splatd.1 */
    long v;
    while ((opt = getopt_long(argc, argv, "h", opts, NULL)) != -1) {
        switch (opt) {
        case OPT_BIND:
            snprintf(cfg->bind, sizeof cfg->bind, "%s", optarg);
            break;
        case OPT_PORT:
            if (parse_int("--port", optarg, 0, 65535, &v))
                return 2;
            cfg->port = (int)v;
            break;
        case OPT_DATA: data_root = optarg; break;
        case OPT_OUT: out_dir = optarg; break;
        case OPT_TOKEN: token_file = optarg; break;
        case OPT_MAXC:
            if (parse_int("--max-clients", optarg, 1, 10000, &v))
                return 2;
            cfg->max_clients = (int)v;
            break;
        case OPT_CACHE:
            if (parse_int("--cache-mb", optarg, 1, 1L << 22, &v))
                return 2;
            cfg->cache_bytes = (size_t)v << 20;
            break;
        case OPT_THREADS:
            if (parse_int("--threads", optarg, 1, RENDER_MAX_WORKERS, &v))
                return 2;
            cfg->threads = (int)v;
            break;
        case OPT_WORK: {
            char *end;
            errno = 0;
            double w = strtod(optarg, &end);
            if (*optarg == '\0' || *end != '\0' || errno || !(w >= 1e6 && w <= 1e15)) {
                fprintf(stderr, "splatd: --max-frame-work must be a number in 1e6..1e15, got '%s'\n",
                        optarg);
                return 2;
            }
            cfg->max_frame_work = w;
            break;
        }
        case OPT_FRAME_MB:
            if (parse_int("--frame-mb", optarg, 16, 1L << 22, &v))
                return 2;
            cfg->frame_bytes = (size_t)v << 20;
            break;
        case OPT_PREFETCH:
            if (parse_int("--prefetch-steps", optarg, 0, PREFETCH_MAX_DEPTH, &v))
                return 2;
            cfg->prefetch_steps = (int)v;
            break;
        case OPT_OUTPUT:
            if (parse_int("--output-mb", optarg, 1, 4096, &v))
                return 2;
            cfg->output_limit = (size_t)v << 20;
            break;
        case OPT_IDLE:
            if (parse_int("--idle-timeout", optarg, 0, 7 * 86400, &v))
                return 2;
            cfg->idle_timeout_s = (int)v;
            break;
        case OPT_LINE:
            if (parse_int("--line-timeout", optarg, 1, 3600, &v))
                return 2;
            cfg->line_timeout_s = (int)v;
            break;
        case OPT_LOG: {
            int level = log_level_parse(optarg);
            if (level < 0) {
                fprintf(stderr, "splatd: --log-level must be error, warn, info or debug\n");
                return 2;
            }
            log_set_level((enum log_level)level);
            break;
        }
        case OPT_INSECURE: cfg->insecure = true; break;
        case OPT_HTTP:
            if (parse_int("--http-port", optarg, 0, 65535, &v))
                return 2;
            cfg->http_port = (int)v;
            break;
        case OPT_WEB: web_root = optarg; break;
        case OPT_MPI: use_mpi = 1; break;
        case OPT_MPI_RANK0:
            if (strcmp(optarg, "render") != 0 && strcmp(optarg, "serve") != 0) {
                fprintf(stderr, "splatd: --mpi-rank0: '%s' is neither render nor serve\n", optarg);
                return 2;
            }
            rank0_serves = strcmp(optarg, "serve") == 0;
            rank0_given = 1;
            break;
        case OPT_MPI_TIMEOUT:
            if (parse_seconds("--mpi-timeout", optarg, 0.1, 3600, &mpi_timeout))
                return 2;
            break;
        case 'h':
        case OPT_HELP: usage(stdout); return 0;
        case OPT_VERSION: printf("splatd %s protocol 1\n", SPLATD_VERSION); return 0;
        default: usage(stderr); return 2;
        }
    }
    if (optind < argc) {
        fprintf(stderr, "splatd: unexpected argument '%s'\n", argv[optind]);
        usage(stderr);
        return 2;
    }
    /* --mpi: every rank parses the same flags; rank 0 goes on as the
     * daemon, the others only render the frames it orders (mpi_frame.h). */
    int mpi_rank = 0, mpi_size = 1;
    if (rank0_given && !use_mpi) {
        fprintf(stderr, "splatd: --mpi-rank0 needs --mpi\n");
        return 2;
    }
    if (use_mpi) {
        sp_err merr = {0};
        if (!transport_mpi_available()) {
            fprintf(stderr, "splatd: --mpi is not available: splatd was built without MPI\n");
            return 2;
        }
        if (transport_mpi_init(&argc, &argv, &mpi_rank, &mpi_size, &merr) ||
            mpi_frame_start(mpi_rank, mpi_size, mpi_timeout, rank0_serves, &merr)) {
            fprintf(stderr, "splatd: --mpi: %s\n", merr.text);
            transport_mpi_finalize();
            return 2;
        }
        if (mpi_rank > 0) {
            /* The same --data-root on every node lets each rank read its
             * own slabs (docs/parallel.md, "Each rank reads its blocks");
             * where it is missing the rank gets the volumes from rank 0. */
            struct stat st;
            if (!realpath(data_root, cfg->data_root) || stat(cfg->data_root, &st) != 0 ||
                !S_ISDIR(st.st_mode))
                cfg->data_root[0] = '\0';
            return mpi_rank_main(cfg);
        }
        if (mpi_size > 1)
            log_msg(LOG_INFO, "MPI: rank 0 of %d; SPLAT frames render on %s", mpi_size,
                    rank0_serves ? "ranks 1 and up (rank 0 only serves)" : "every rank");
    }

    if (resolve_dir("--data-root", data_root, 0, cfg->data_root) ||
        resolve_dir("--out-dir", out_dir, 1, cfg->out_dir) ||
        (cfg->http_port >= 0 && resolve_dir("--web-root", web_root, 0, cfg->web_root)))
        return 2;
    if (token_file && read_token_file(token_file, cfg->token, sizeof cfg->token))
        return 2;
    if (!cfg->token[0] && !cfg->insecure && !bind_is_loopback(cfg->bind)) {
        fprintf(stderr,
                "splatd: refusing to listen on non-loopback address %s without --token-file "
                "(use --insecure to override)\n",
                cfg->bind);
        return 2;
    }

    mode_t mask = umask(022);
    umask(mask);
    cfg->file_mode = 0666 & ~mask;

    signal(SIGPIPE, SIG_IGN);
    if (evthread_use_pthreads() != 0) {
        fprintf(stderr, "splatd: libevent has no pthreads support\n");
        return 1;
    }
    if (server_start(&srv) != 0) {
        fprintf(stderr, "splatd: out of memory at start-up\n");
        return 1;
    }
    /* Under --mpi the ranks hold the voxels; rank 0 loads headers and
     * its own slabs (docs/parallel.md, "Rank 0 holds only its slabs"). */
    static const ds_remote mpi_voxels = {mpi_frame_volume_stats, NULL};
    srv.ranks = mpi_size;
    if (mpi_size > 1) {
        srv.remote = &mpi_voxels;
        mpi_frame_rank0_setup(cfg->data_root, srv.render);
    }
    sp_err err = {0};
    if (net_listen(&srv, &err) || http_start(&srv, &err)) {
        fprintf(stderr, "splatd: %s\n", err.text);
        return 1;
    }
    /* A warm spare netCDF reader process, so the first OPEN does not wait
     * for one to start (server/data/nc_reader.c). */
    nc_reader_prestart();
    srv.sigint_ev = evsignal_new(srv.base, SIGINT, on_signal, &srv);
    srv.sigterm_ev = evsignal_new(srv.base, SIGTERM, on_signal, &srv);
    evsignal_add(srv.sigint_ev, NULL);
    evsignal_add(srv.sigterm_ev, NULL);
    log_msg(LOG_INFO, "splatd %s listening on %s port %d; data root %s; out dir %s; %d threads; "
            "cache %zu MiB%s",
            SPLATD_VERSION, cfg->bind, cfg->port, cfg->data_root, cfg->out_dir, cfg->threads,
            cfg->cache_bytes >> 20, cfg->token[0] ? "; AUTH required" : "");
    if (srv.http)
        log_msg(LOG_INFO, "web page on http://%s:%d/ (files from %s)", cfg->bind, http_port(&srv),
                cfg->web_root);
    log_msg(LOG_INFO, "memory bound (docs/splatd.1, MEMORY): cache %zu + frames %zu + %d clients "
            "x (%zu output + %d frame + 1 input) MiB = %zu MiB",
            cfg->cache_bytes >> 20, cfg->frame_bytes >> 20, cfg->max_clients,
            cfg->output_limit >> 20, NET_MAX_FRAME_MB, server_memory_bound_mb(cfg));

    event_base_dispatch(srv.base);
    http_stop(&srv);

    event_free(srv.sigint_ev);
    event_free(srv.sigterm_ev);
    server_stop(&srv);
    /* the render context is gone: rank 0's slabs are freed without it */
    if (use_mpi)
        mpi_frame_rank0_setup(cfg->data_root, NULL);
    int lost = 0;
    if (use_mpi && (lost = mpi_frame_stop()) == 0)
        transport_mpi_finalize();
    if (lost) {
        /* docs/splatd.1, EXIT STATUS: the job lost a rank */
        log_msg(LOG_INFO, "stopped (the MPI job had lost a rank: exit status %d)", lost);
        return lost;
    }
    log_msg(LOG_INFO, "stopped");
    return 0;
}
