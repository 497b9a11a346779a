/* Fuzz harness: the request-line parser and the whole command table on a
 * real session (docs/testing.md, "Fuzzing").
 *
 * One server as server/daemon/main.c builds it (event base, volume cache, render
 * context, job queue, spare netCDF reader) serves a data root of small real
 * files; each input is one connection whose bufferevent is one end of a
 * libevent bufferevent pair.  The input is split into lines as the
 * connection's input path splits them (LF, an optional CR stripped, the
 * 8192-byte limit, a partial last line dropped at EOF); each line goes
 * through commands_dispatch and the loop runs until its job is done.  The
 * other end of the pair collects the replies, which are then checked: every
 * request line that is not blank gets exactly one status line (OK ... or
 * ERR <code> with a protocol code), FRAME units parse and carry their
 * payload, which decodes (jpeg by TurboJPEG, delta against the previous
 * frame).  A first line "#token <word>" runs the input with AUTH required.
 */
#include <event2/buffer.h>
#include <event2/bufferevent.h>
#include <event2/event.h>
#include <event2/thread.h>
#include <signal.h>
#include <string.h>
#include <turbojpeg.h>

#include "proto/frame.h"
#include "proto/tokenize.h"
#include "server/daemon/commands.h"
#include "server/data/dataset.h"
#include "server/daemon/jobs.h"
#include "server/data/nc_reader.h"
#include "server/daemon/net.h"
#include "server/render/render.h"
#include "server/daemon/server.h"
#include "server/daemon/session.h"
#include "server/data/vcache.h"
#include "shared/log.h"
#include "shared/timing.h"
#include "tests/fuzz/fuzz_util.h"

#define CACHE_BYTES (64u << 20)
#define MAX_ANCHORS 16

static server srv;
static char root_dir[512], out_dir[512];
/* One dataset kept open per netCDF file of the data root: an OPEN of that
 * file then shares its running reader process (nc_reader.h) instead of
 * starting one, which keeps an input fast.  A daemon with another client
 * holding the file open behaves the same. */
static dataset *anchors[MAX_ANCHORS];
static int nanchors;

static struct evbuffer *replies;  /* what the peer end received, per input */

static void remove_tree(void)
{
    char sub[600];
    snprintf(sub, sizeof sub, "%s/sub", root_dir);
    fuzz_empty_dir(sub);
    rmdir(sub);
    fuzz_empty_dir(root_dir);
    rmdir(root_dir);
    fuzz_empty_dir(out_dir);
    rmdir(out_dir);
}

static void add_file(const char *src, const char *name, bool netcdf)
{
    char dst[700];
    snprintf(dst, sizeof dst, "%s/%s", root_dir, name);
    if (fuzz_copy_file(src, dst) != 0)
        return;  /* optional: the inputs then get 404/400 for it */
    if (netcdf && nanchors < MAX_ANCHORS) {
        sp_err err = {0};
        dataset *ds = NULL;
        if (dataset_open_netcdf(dst, name, &ds, &err) == 0)
            anchors[nanchors++] = ds;
        else
            fprintf(stderr, "fuzz_commands: %s does not open: %s\n", name, err.text);
    }
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    /* A reader process started by the harness (nc_reader.h): libFuzzer
     * calls this before it reads the arguments. */
    nc_reader_entry(*argc, *argv);
    log_set_level(getenv("FUZZ_VERBOSE") ? LOG_INFO : LOG_ERROR);
    setenv("SPLATD_READER_TIMEOUT", "10", 0);
    signal(SIGPIPE, SIG_IGN);
    fuzz_mkdtemp(root_dir, sizeof root_dir, "root");
    fuzz_mkdtemp(out_dir, sizeof out_dir, "out");
    atexit(remove_tree);

    char src[1024], sub[600];
    const char *shared = fuzz_shared_data();
    snprintf(sub, sizeof sub, "%s/sub", root_dir);
    mkdir(sub, 0755);
    snprintf(src, sizeof src, "%s/bucky_32x32x32_uint8.raw", shared);
    add_file(src, "bucky_32x32x32_uint8.raw", false);
    add_file(src, "sub/bucky.raw", false);
    snprintf(src, sizeof src, "%s/nucleon_41x41x41_uint8.raw", shared);
    add_file(src, "nucleon_41x41x41_uint8.raw", false);
    snprintf(src, sizeof src, "%s/nibabel_minc1_4d.mnc", shared);
    add_file(src, "nibabel_minc1_4d.mnc", true);
    snprintf(src, sizeof src, "%s/geocat_NCEP_06_climo.nc", shared);
    add_file(src, "geocat_NCEP_06_climo.nc", true);
    snprintf(src, sizeof src, "%s/wrf-python_ci_test_file.nc", shared);
    add_file(src, "wrf-python_ci_test_file.nc", true);
    add_file(FUZZ_REPO_DIR "/build/demo/atmos_demo.nc", "atmos_demo.nc", true);
    /* The netCDF harness's seeds: small files of every format. */
    static const char *const seeds[] = {"classic_minc.nc", "offset64_geocat.nc", "nc4_wrf.nc",
                                        "nc4classic_iris.nc", "cdf5_types.nc"};
    for (size_t i = 0; i < sizeof seeds / sizeof seeds[0]; i++) {
        snprintf(src, sizeof src, "%s/tests/fuzz/corpus/netcdf/%s", FUZZ_REPO_DIR, seeds[i]);
        add_file(src, seeds[i], true);
    }
    snprintf(src, sizeof src, "%s/not_netcdf.nc", root_dir);
    fuzz_write_file(src, (const uint8_t *)"CDF\001garbage", 11);

    /* The daemon's own defaults and start-up (server/daemon/server.c): every limit
     * acts as it does in splatd. */
    server_config *cfg = &srv.cfg;
    server_config_defaults(cfg);
    if (!realpath(root_dir, cfg->data_root) || !realpath(out_dir, cfg->out_dir))
        fuzz_die("realpath");
    cfg->cache_bytes = CACHE_BYTES;
    cfg->threads = 2;
    if (evthread_use_pthreads() != 0)
        fuzz_die("evthread_use_pthreads");
    replies = evbuffer_new();
    if (server_start(&srv) != 0 || !replies)
        fuzz_die("server");
    nc_reader_prestart();
    return 0;
}

static void peer_read(struct bufferevent *bev, void *arg)
{
    (void)arg;
    evbuffer_add_buffer(replies, bufferevent_get_input(bev));
}

static bool protocol_code(int code)
{
    static const int codes[] = {400, 401, 403, 404, 409, 413, 500, 503};
    for (size_t i = 0; i < sizeof codes / sizeof codes[0]; i++)
        if (code == codes[i])
            return true;
    return false;
}

/* Checks the reply stream: returns the number of status lines; aborts on a
 * malformed FRAME unit or an ERR without a protocol code. */
static long check_replies(void)
{
    long statuses = 0;
    uint8_t *prev = NULL; /* the last lossless frame: what a delta applies to */
    frame_header_info prev_h = {0};
    for (;;) {
        size_t len;
        char *line = evbuffer_readln(replies, &len, EVBUFFER_EOL_LF);
        if (!line)
            break;
        if (strncmp(line, "FRAME ", 6) == 0) {
            frame_header_info h;
            if (frame_parse_header(line, &h) != 0) {
                fprintf(stderr, "fuzz_commands: bad FRAME header '%s'\n", line);
                abort();
            }
            if (evbuffer_get_length(replies) < h.nbytes) {
                fprintf(stderr, "fuzz_commands: FRAME payload short\n");
                abort();
            }
            uint8_t *payload = malloc(h.nbytes ? h.nbytes : 1);
            size_t raw = (size_t)h.width * (size_t)h.height * (size_t)frame_pixfmt_channels(h.pixfmt);
            uint8_t *pixels = malloc(raw);
            if (!payload || !pixels)
                fuzz_die("out of memory");
            evbuffer_remove(replies, payload, h.nbytes);
            int bad;
            if (h.encoding == ENC_JPEG) {
                /* one JPEG of the frame's size, decoded without a warning */
                tjhandle tj = tjInitDecompress();
                int jw = 0, jh = 0, sub, cs;
                bad = !tj || tjDecompressHeader3(tj, payload, h.nbytes, &jw, &jh, &sub, &cs) ||
                      jw != h.width || jh != h.height ||
                      tjDecompress2(tj, payload, h.nbytes, pixels, h.width, 0, h.height,
                                    h.pixfmt == PIX_GRAY8 ? TJPF_GRAY : TJPF_RGB, 0);
                if (tj)
                    tjDestroy(tj);
            } else if (h.encoding == ENC_DELTA) {
                /* applied to the previous lossless frame of the same shape */
                bad = !prev || prev_h.width != h.width || prev_h.height != h.height ||
                      prev_h.pixfmt != h.pixfmt;
                if (!bad) {
                    memcpy(pixels, prev, raw);
                    bad = frame_apply_delta(&h, payload, pixels) != 0;
                }
            } else {
                bad = frame_decode(&h, payload, pixels) != 0;
            }
            if (bad) {
                fprintf(stderr, "fuzz_commands: FRAME payload does not decode\n");
                abort();
            }
            free(payload);
            if (h.encoding == ENC_JPEG) {
                free(pixels); /* never a reference */
                free(prev);
                prev = NULL;
            } else {
                free(prev);
                prev = pixels;
                prev_h = h;
            }
        } else if (strcmp(line, "OK") == 0 || strncmp(line, "OK ", 3) == 0) {
            statuses++;
        } else if (strncmp(line, "ERR ", 4) == 0) {
            statuses++;
            int code = atoi(line + 4);
            if (!protocol_code(code) || strlen(line) < 9 || line[7] != ' ') {
                fprintf(stderr, "fuzz_commands: not an ERR <code> <text> line: '%s'\n", line);
                abort();
            }
        }
        free(line);
    }
    free(prev);
    evbuffer_drain(replies, evbuffer_get_length(replies));
    return statuses;
}

/* Lets the peer end take everything the connection has written. */
static void pump(struct bufferevent *peer)
{
    bufferevent_enable(peer, EV_READ);
    event_base_loop(srv.base, EVLOOP_NONBLOCK);
    bufferevent_disable(peer, EV_READ);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const uint8_t *p = data, *end = data + size;
    srv.cfg.token[0] = '\0';
    if (size > 7 && memcmp(p, "#token ", 7) == 0) {
        const uint8_t *nl = memchr(p, '\n', size);
        size_t n = nl ? (size_t)(nl - p) - 7 : size - 7;
        if (n >= 8 && n < sizeof srv.cfg.token && !memchr(p + 7, ' ', n) && !memchr(p + 7, '\0', n)) {
            memcpy(srv.cfg.token, p + 7, n);
            srv.cfg.token[n] = '\0';
            if (n && srv.cfg.token[n - 1] == '\r')
                srv.cfg.token[n - 1] = '\0';
        }
        p = nl ? nl + 1 : end;
    }

    /* Peer reads stay off while commands run, so that replies queue in the
     * connection's output as they would for a socket not yet writable. */
    struct bufferevent *pair[2];
    if (bufferevent_pair_new(srv.base, 0, pair) != 0)
        fuzz_die("bufferevent_pair_new");
    bufferevent_setcb(pair[1], peer_read, NULL, NULL, NULL);
    bufferevent_disable(pair[1], EV_READ);
    conn *c = calloc(1, sizeof *c);
    if (!c)
        fuzz_die("out of memory");
    c->srv = &srv;
    c->bev = pair[0];
    c->id = ++srv.total_connections;
    c->opened_ms = now_ms();
    snprintf(c->peer, sizeof c->peer, "fuzz:%lu", c->id);
    session_init(&c->sess, &srv);
    c->next = srv.conns;
    if (srv.conns)
        srv.conns->prev = c;
    srv.conns = c;
    srv.nclients++;
    bufferevent_enable(pair[0], EV_READ | EV_WRITE);

    long expected = 0;
    bool freed = false;
    while (p < end) {
        const uint8_t *nl = memchr(p, '\n', (size_t)(end - p));
        if (!nl)
            break;  /* a partial last line is dropped at EOF (server/daemon/net.c) */
        size_t len = (size_t)(nl - p);
        const uint8_t *next = nl + 1;
        if (len > 0 && p[len - 1] == '\r')
            len--;
        if (len > PROTO_MAX_LINE) {
            conn_err(c, SP_BAD_REQUEST, "line too long (over %d bytes)", PROTO_MAX_LINE);
            expected++;
            conn_close_after_flush(c);
            break;
        }
        /* An exact-size copy, so that a read past the line is caught. */
        char *line = malloc(len + 1);
        char *words_copy = malloc(len + 1);
        if (!line || !words_copy)
            fuzz_die("out of memory");
        memcpy(line, p, len);
        line[len] = '\0';
        memcpy(words_copy, line, len + 1);
        char *words[PROTO_MAX_WORDS];
        if (proto_tokenize(words_copy, words, PROTO_MAX_WORDS) != 0)
            expected++;
        free(words_copy);
        c->commands++;
        commands_dispatch(c, line);
        free(line);
        if (srv.conns != c) {  /* the connection freed itself (closing, output empty) */
            freed = true;
            break;
        }
        while (conn_busy(c))
            event_base_loop(srv.base, EVLOOP_ONCE);
        pump(pair[1]);
        if (conn_closing(c))
            break;
        p = next;
    }
    while (!freed && conn_busy(c))
        event_base_loop(srv.base, EVLOOP_ONCE);
    if (!freed)
        pump(pair[1]);
    /* Frees the connection (its session: dataset, volume) as a daemon
     * stopping does. */
    net_shutdown(&srv);
    event_base_loop(srv.base, EVLOOP_NONBLOCK);
    bufferevent_free(pair[1]);
    event_base_loop(srv.base, EVLOOP_NONBLOCK);

    long got = check_replies();
    /* A connection that freed itself took its unsent output along. */
    if (!freed && got != expected) {
        fprintf(stderr, "fuzz_commands: %ld request lines but %ld status lines\n", expected, got);
        abort();
    }
    fuzz_empty_dir(out_dir);
    return 0;
}
