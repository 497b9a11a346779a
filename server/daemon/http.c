/* The web front end: see http.h for the API and why a tab's session is a
 * connection of the daemon. */
#include "server/daemon/http.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/random.h>
#include <unistd.h>

#include <event2/buffer.h>
#include <event2/bufferevent.h>
#include <event2/event.h>
#include <event2/http.h>
#include <event2/keyvalq_struct.h>

#include "proto/frame.h"
#include "proto/tokenize.h"
#include "server/daemon/net.h"
#include "shared/growbuf.h"
#include "shared/image.h"
#include "shared/log.h"

#define HTTP_MAX_BODY (64 * 1024)   /* command lines per POST: 8 full-length lines */
#define HTTP_MAX_HEADERS (16 * 1024)
#define HTTP_TIMEOUT_S 30           /* a stalled HTTP client is dropped (evhttp) */
#define SESSION_MARK "<!--SPLATD-SESSION-->"

/* What a response may load: its own files, frames as blob: URLs, nothing
 * from elsewhere; no framing; no inline script (the page has none). */
static const char CSP[] = "default-src 'none'; script-src 'self'; style-src 'self'; "
                          "img-src 'self' blob: data:; connect-src 'self'; "
                          "base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

/* The page's files: nothing else is ever served. */
static const struct {
    const char *name, *type;
} page_files[] = {
    {"index.html", "text/html; charset=utf-8"},
    {"app.js", "text/javascript; charset=utf-8"},
    {"style.css", "text/css; charset=utf-8"},
};
#define NPAGE_FILES (sizeof page_files / sizeof page_files[0])

/* One POST waiting for its replies: one status line per command line. */
typedef struct pending {
    struct evhttp_request *req;       /* NULL: the HTTP client left */
    struct evhttp_connection *evcon;
    int statuses_left;
    struct evbuffer *out;
    struct pending *next;
} pending;

typedef struct http_session {
    struct http_front *front;
    unsigned long n;                  /* public: in the page and the URLs */
    char secret[33];                  /* private: in the HttpOnly cookie */
    struct bufferevent *end;          /* our end of the pair; net.c has the other */
    pending *head, *tail;
    /* The FRAME unit being read. */
    frame_header_info fh;
    size_t frame_left;
    bool frame_skip;                  /* no room to keep it: its bytes are dropped */
    unsigned char *payload;
    size_t payload_len, payload_cap;
    /* The last frame, decoded (zlib, raw, delta) or as sent (jpeg). */
    unsigned char *pixels;
    size_t pixels_cap;
    frame_header_info shown;
    bool have_pixels, last_jpeg;
    unsigned char *jpeg;
    size_t jpeg_len, jpeg_cap;
    struct http_session *prev, *next;
} http_session;

typedef struct http_front {
    server *srv;
    struct evhttp *http;
    struct evhttp_bound_socket *sock;
    int port;
    char *file_data[NPAGE_FILES];
    size_t file_len[NPAGE_FILES];
    http_session *sessions;
    unsigned long next_n;
} http_front;

static void security_headers(struct evhttp_request *req)
{
    struct evkeyvalq *h = evhttp_request_get_output_headers(req);
    evhttp_add_header(h, "Content-Security-Policy", CSP);
    evhttp_add_header(h, "X-Content-Type-Options", "nosniff");
    evhttp_add_header(h, "X-Frame-Options", "DENY");
    evhttp_add_header(h, "Referrer-Policy", "no-referrer");
    evhttp_add_header(h, "Cache-Control", "no-store");
}

/* An HTTP-level refusal, with the protocol's ERR line as its body. */
static void reply_err(struct evhttp_request *req, int code, const char *reason, const char *text)
{
    struct evbuffer *b = evbuffer_new();
    security_headers(req);
    evhttp_add_header(evhttp_request_get_output_headers(req), "Content-Type",
                      "text/plain; charset=us-ascii");
    if (b)
        evbuffer_add_printf(b, "ERR %d %s\n", code, text);
    evhttp_send_reply(req, code, reason, b);
    if (b)
        evbuffer_free(b);
}

/* ---- sessions ---------------------------------------------------------- */

static void pending_finish(pending *p)
{
    if (p->req) {
        security_headers(p->req);
        evhttp_add_header(evhttp_request_get_output_headers(p->req), "Content-Type",
                          "text/plain; charset=us-ascii");
        evhttp_send_reply(p->req, 200, "OK", p->out);
    }
    evbuffer_free(p->out);
    free(p);
}

static void session_free(http_session *s)
{
    http_front *f = s->front;
    while (s->head) {
        pending *p = s->head;
        s->head = p->next;
        /* The session ended under it (QUIT, a closing ERR, the idle
         * timeout): what it got is its answer. */
        if (p->req && evbuffer_get_length(p->out) == 0) {
            reply_err(p->req, 503, "Session Ended", "the session ended");
            p->req = NULL;
        }
        pending_finish(p);
    }
    if (s->prev)
        s->prev->next = s->next;
    else
        f->sessions = s->next;
    if (s->next)
        s->next->prev = s->prev;
    if (s->end) {
        /* Tell net.c's end: EOF there closes the daemon's connection. */
        bufferevent_flush(s->end, EV_WRITE, BEV_FINISHED);
        bufferevent_free(s->end);
    }
    free(s->payload);
    free(s->pixels);
    free(s->jpeg);
    free(s);
}

/* A complete FRAME unit: keep what GET /api/frame shows. */
static void frame_done(http_session *s)
{
    frame_header_info *h = &s->fh;
    if (h->encoding == ENC_JPEG) {
        if (growbuf_fit(&s->jpeg, &s->jpeg_cap, s->payload_len) == 0) {
            memcpy(s->jpeg, s->payload, s->payload_len);
            s->jpeg_len = s->payload_len;
            s->last_jpeg = true;
            s->shown = *h;
        }
        return;
    }
    size_t bytes = (size_t)h->width * (size_t)h->height * (size_t)frame_pixfmt_channels(h->pixfmt);
    if (h->encoding == ENC_DELTA) {
        /* Against the previous lossless frame of the same shape. */
        bool same = s->have_pixels && s->shown.width == h->width &&
                    s->shown.height == h->height && s->shown.pixfmt == h->pixfmt;
        s->have_pixels = same && frame_apply_delta(h, s->payload, s->pixels) == 0;
    } else {
        s->have_pixels = growbuf_fit(&s->pixels, &s->pixels_cap, bytes) == 0 &&
                         frame_decode(h, s->payload, s->pixels) == 0;
    }
    s->last_jpeg = false;
    s->shown = *h;
}

static bool is_status(const char *line)
{
    return strncmp(line, "OK", 2) == 0 || strncmp(line, "ERR ", 4) == 0;
}

static void on_session_read(struct bufferevent *bev, void *arg)
{
    http_session *s = arg;
    struct evbuffer *in = bufferevent_get_input(bev);
    for (;;) {
        if (s->frame_left) {
            size_t n = evbuffer_get_length(in);
            if (n == 0)
                return;
            if (n > s->frame_left)
                n = s->frame_left;
            if (s->frame_skip) {
                evbuffer_drain(in, n);
            } else {
                evbuffer_remove(in, s->payload + s->payload_len, n);
                s->payload_len += n;
            }
            s->frame_left -= n;
            if (s->frame_left == 0 && !s->frame_skip)
                frame_done(s);
            continue;
        }
        size_t len = 0;
        char *line = evbuffer_readln(in, &len, EVBUFFER_EOL_LF);
        if (!line)
            return;
        pending *p = s->head;
        if (p)
            evbuffer_add_printf(p->out, "%s\n", line);
        if (strncmp(line, "FRAME ", 6) == 0 && frame_parse_header(line, &s->fh) == 0) {
            /* No room to keep it: its bytes are skipped as they come (the
             * whole payload need not have arrived yet). */
            s->frame_skip = growbuf_fit(&s->payload, &s->payload_cap, s->fh.nbytes ? s->fh.nbytes : 1) != 0;
            s->payload_len = 0;
            s->frame_left = s->fh.nbytes;
            if (s->frame_left == 0 && !s->frame_skip)
                frame_done(s);
        } else if (is_status(line) && p && --p->statuses_left == 0) {
            s->head = p->next;
            if (!s->head)
                s->tail = NULL;
            pending_finish(p);
        }
        free(line);
    }
}

static void on_session_event(struct bufferevent *bev, short what, void *arg)
{
    http_session *s = arg;
    if (what & (BEV_EVENT_EOF | BEV_EVENT_ERROR)) {
        on_session_read(bev, s); /* what came before the end */
        session_free(s);
    }
}

static http_session *session_new(http_front *f, struct evhttp_request *req, int *refused)
{
    server *srv = f->srv;
    *refused = 0;
    http_session *s = calloc(1, sizeof *s);
    if (!s)
        return NULL;
    unsigned char rnd[16];
    if (getrandom(rnd, sizeof rnd, 0) != (ssize_t)sizeof rnd) {
        free(s);
        return NULL;
    }
    for (size_t i = 0; i < sizeof rnd; i++)
        snprintf(s->secret + 2 * i, 3, "%02x", rnd[i]);
    struct bufferevent *pair[2];
    if (bufferevent_pair_new(srv->base, BEV_OPT_CLOSE_ON_FREE | BEV_OPT_DEFER_CALLBACKS, pair)) {
        free(s);
        return NULL;
    }
    char *addr = NULL;
    ev_uint16_t port = 0;
    evhttp_connection_get_peer(evhttp_request_get_connection(req), &addr, &port);
    char peer[96], host[64];
    snprintf(host, sizeof host, "%s", addr ? addr : "?");
    snprintf(peer, sizeof peer, "http %s:%u", host, (unsigned)port);
    if (!net_adopt(srv, pair[0], peer, host)) {
        bufferevent_free(pair[1]);
        free(s);
        *refused = 1;
        return NULL;
    }
    s->front = f;
    s->n = ++f->next_n;
    s->end = pair[1];
    bufferevent_setcb(s->end, on_session_read, NULL, on_session_event, s);
    bufferevent_enable(s->end, EV_READ | EV_WRITE);
    s->next = f->sessions;
    if (f->sessions)
        f->sessions->prev = s;
    f->sessions = s;
    return s;
}

/* The session a request names (?s=<n>) and proves (cookie splatd_<n>). */
static http_session *session_of(http_front *f, struct evhttp_request *req)
{
    const char *query = evhttp_uri_get_query(evhttp_request_get_evhttp_uri(req));
    if (!query)
        return NULL;
    struct evkeyvalq kv;
    if (evhttp_parse_query_str(query, &kv))
        return NULL;
    const char *sv = evhttp_find_header(&kv, "s");
    char *end = NULL;
    unsigned long n = sv ? strtoul(sv, &end, 10) : 0;
    bool ok_n = sv && *sv && end && *end == '\0';
    evhttp_clear_headers(&kv);
    if (!ok_n)
        return NULL;
    http_session *s = f->sessions;
    while (s && s->n != n)
        s = s->next;
    if (!s)
        return NULL;
    const char *cookie = evhttp_find_header(evhttp_request_get_input_headers(req), "Cookie");
    char name[40];
    int nl = snprintf(name, sizeof name, "splatd_%lu=", n);
    for (const char *c = cookie; c && *c;) {
        while (*c == ' ' || *c == ';')
            c++;
        if (strncmp(c, name, (size_t)nl) == 0) {
            const char *v = c + nl;
            size_t vl = strcspn(v, ";");
            /* Compared in constant time: the secret is the credential. */
            unsigned diff = vl != 32;
            for (size_t i = 0; i < 32; i++)
                diff |= (unsigned)(unsigned char)(i < vl ? v[i] : 0) ^
                        (unsigned)(unsigned char)s->secret[i];
            return diff ? NULL : s;
        }
        c = strchr(c, ';');
    }
    return NULL;
}

/* ---- handlers ---------------------------------------------------------- */

static void serve_file(http_front *f, struct evhttp_request *req, size_t k, http_session *s)
{
    struct evbuffer *b = evbuffer_new();
    if (!b) {
        reply_err(req, 503, "Busy", "out of memory");
        return;
    }
    const char *data = f->file_data[k];
    size_t len = f->file_len[k];
    const char *mark = s ? strstr(data, SESSION_MARK) : NULL;
    if (mark) {
        evbuffer_add(b, data, (size_t)(mark - data));
        evbuffer_add_printf(b, "%lu", s->n);
        size_t skip = (size_t)(mark - data) + strlen(SESSION_MARK);
        evbuffer_add(b, data + skip, len - skip);
    } else {
        evbuffer_add(b, data, len);
    }
    security_headers(req);
    struct evkeyvalq *h = evhttp_request_get_output_headers(req);
    evhttp_add_header(h, "Content-Type", page_files[k].type);
    if (s) {
        char cookie[160];
        int max_age = f->srv->cfg.idle_timeout_s > 0 ? 2 * f->srv->cfg.idle_timeout_s : 86400;
        snprintf(cookie, sizeof cookie, "splatd_%lu=%s; Path=/; HttpOnly; SameSite=Strict; Max-Age=%d",
                 s->n, s->secret, max_age);
        evhttp_add_header(h, "Set-Cookie", cookie);
    }
    evhttp_send_reply(req, 200, "OK", b);
    evbuffer_free(b);
}

static void on_close_connection(struct evhttp_connection *evcon, void *arg)
{
    http_front *f = arg;
    for (http_session *s = f->sessions; s; s = s->next)
        for (pending *p = s->head; p; p = p->next)
            if (p->evcon == evcon)
                p->req = NULL;
}

static void api_cmd(http_front *f, struct evhttp_request *req)
{
    const char *csrf = evhttp_find_header(evhttp_request_get_input_headers(req), "X-Splatd");
    if (!csrf || strcmp(csrf, "1") != 0) {
        reply_err(req, 403, "Forbidden", "POST needs the header X-Splatd: 1");
        return;
    }
    http_session *s = session_of(f, req);
    if (!s) {
        reply_err(req, 401, "Unauthorized", "no session: load / first");
        return;
    }
    struct evbuffer *body = evhttp_request_get_input_buffer(req);
    size_t len = evbuffer_get_length(body);
    if (len > HTTP_MAX_BODY) {
        reply_err(req, 413, "Payload Too Large", "more than 65536 bytes of commands");
        return;
    }
    char *text = malloc(len + 2);
    if (!text) {
        reply_err(req, 503, "Busy", "out of memory");
        return;
    }
    evbuffer_copyout(body, text, len);
    if (len == 0 || text[len - 1] != '\n')
        text[len++] = '\n';
    text[len] = '\0';
    /* Count the replies to wait for: one per line the daemon does not
     * ignore (the tokenizer's rule: a line of blanks has no reply). */
    int statuses = 0;
    for (char *l = text; l < text + len;) {
        char *nl = memchr(l, '\n', (size_t)(text + len - l));
        size_t ll = (size_t)(nl - l);
        char copy[PROTO_MAX_LINE + 2];
        if (ll > PROTO_MAX_LINE) {
            statuses++; /* "line too long": answered, then the session ends */
        } else {
            memcpy(copy, l, ll);
            copy[ll] = '\0';
            if (ll && copy[ll - 1] == '\r')
                copy[ll - 1] = '\0';
            char *words[PROTO_MAX_WORDS];
            if (proto_tokenize(copy, words, PROTO_MAX_WORDS) != 0)
                statuses++;
        }
        l = nl + 1;
    }
    if (statuses == 0) {
        free(text);
        reply_err(req, 400, "Bad Request", "no command in the body");
        return;
    }
    pending *p = calloc(1, sizeof *p);
    if (!p || !(p->out = evbuffer_new())) {
        free(p);
        free(text);
        reply_err(req, 503, "Busy", "out of memory");
        return;
    }
    p->req = req;
    p->evcon = evhttp_request_get_connection(req);
    p->statuses_left = statuses;
    evhttp_connection_set_closecb(p->evcon, on_close_connection, f);
    if (s->tail)
        s->tail->next = p;
    else
        s->head = p;
    s->tail = p;
    bufferevent_write(s->end, text, len);
    free(text);
}

static void api_frame(http_front *f, struct evhttp_request *req)
{
    http_session *s = session_of(f, req);
    if (!s) {
        reply_err(req, 401, "Unauthorized", "no session: load / first");
        return;
    }
    struct evbuffer *b = evbuffer_new();
    if (!b) {
        reply_err(req, 503, "Busy", "out of memory");
        return;
    }
    const char *type;
    if (s->last_jpeg) {
        evbuffer_add(b, s->jpeg, s->jpeg_len);
        type = "image/jpeg";
    } else if (s->have_pixels) {
        char *png = NULL;
        size_t png_len = 0;
        FILE *mem = open_memstream(&png, &png_len);
        sp_err err = {0};
        int rc = mem ? image_write_png_file(mem, s->pixels, s->shown.width, s->shown.height,
                                            frame_pixfmt_channels(s->shown.pixfmt), &err)
                     : -1;
        if (mem)
            fclose(mem);
        if (rc) {
            free(png);
            evbuffer_free(b);
            reply_err(req, 500, "Internal Server Error", "the frame could not be written as PNG");
            return;
        }
        evbuffer_add(b, png, png_len);
        free(png);
        type = "image/png";
    } else {
        evbuffer_free(b);
        reply_err(req, 409, "Conflict", "no frame yet: RENDER first");
        return;
    }
    security_headers(req);
    struct evkeyvalq *h = evhttp_request_get_output_headers(req);
    evhttp_add_header(h, "Content-Type", type);
    evhttp_add_header(h, "Pragma", "no-cache");
    char id[32];
    snprintf(id, sizeof id, "%lu", s->shown.id);
    evhttp_add_header(h, "X-Splatd-Frame", id);
    evhttp_send_reply(req, 200, "OK", b);
    evbuffer_free(b);
}

static void on_request(struct evhttp_request *req, void *arg)
{
    http_front *f = arg;
    enum evhttp_cmd_type cmd = evhttp_request_get_command(req);
    const char *raw = evhttp_uri_get_path(evhttp_request_get_evhttp_uri(req));
    char *path = raw ? evhttp_uridecode(raw, 0, NULL) : NULL;
    if (!path) {
        reply_err(req, 400, "Bad Request", "no path");
        return;
    }
    /* Only the page's own names: anything with a dot segment, a backslash
     * or a doubled slash is an escape attempt. */
    if (strstr(path, "..") || strchr(path, '\\') || strstr(path, "//") || strstr(path, "/.")) {
        free(path);
        reply_err(req, 403, "Forbidden", "path refused");
        return;
    }
    if (f->srv->stopping) {
        free(path);
        reply_err(req, 503, "Busy", "the daemon is stopping");
        return;
    }
    if (strcmp(path, "/api/cmd") == 0) {
        if (cmd == EVHTTP_REQ_POST)
            api_cmd(f, req);
        else
            reply_err(req, 405, "Method Not Allowed", "/api/cmd takes POST");
    } else if (strcmp(path, "/api/frame") == 0) {
        if (cmd == EVHTTP_REQ_GET)
            api_frame(f, req);
        else
            reply_err(req, 405, "Method Not Allowed", "/api/frame takes GET");
    } else if (cmd != EVHTTP_REQ_GET) {
        reply_err(req, 405, "Method Not Allowed", "the page's files take GET");
    } else if (strcmp(path, "/") == 0 || strcmp(path, "/index.html") == 0) {
        int refused = 0;
        http_session *s = session_new(f, req, &refused);
        if (!s) {
            char text[80];
            snprintf(text, sizeof text, "too many clients (limit %d)", f->srv->cfg.max_clients);
            reply_err(req, 503, "Busy", refused ? text : "out of memory");
        } else {
            serve_file(f, req, 0, s);
        }
    } else {
        size_t k = 1;
        while (k < NPAGE_FILES && strcmp(path + 1, page_files[k].name) != 0)
            k++;
        if (k < NPAGE_FILES)
            serve_file(f, req, k, NULL);
        else
            reply_err(req, 404, "Not Found", "no such page");
    }
    free(path);
}

/* ---- start and stop ---------------------------------------------------- */

static int load_file(const char *dir, const char *name, char **data, size_t *len, sp_err *err)
{
    char path[4200];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    int fd = open(path, O_RDONLY | O_CLOEXEC);
    if (fd < 0)
        return sp_fail(err, SP_INTERNAL, "--web-root: cannot read %s: %s", path, strerror(errno));
    size_t cap = 65536, n = 0;
    char *buf = malloc(cap + 1);
    for (;;) {
        if (!buf) {
            close(fd);
            return sp_fail(err, SP_INTERNAL, "out of memory reading %s", path);
        }
        ssize_t r = read(fd, buf + n, cap - n);
        if (r < 0 && errno == EINTR)
            continue;
        if (r <= 0)
            break;
        n += (size_t)r;
        if (n == cap) {
            if (cap >= (4u << 20))
                break; /* a page's file is small; stop at 4 MiB */
            cap *= 2;
            char *b = realloc(buf, cap + 1);
            if (!b)
                free(buf);
            buf = b;
        }
    }
    close(fd);
    if (!buf)
        return sp_fail(err, SP_INTERNAL, "out of memory reading %s", path);
    buf[n] = '\0';
    *data = buf;
    *len = n;
    return 0;
}

int http_start(server *srv, sp_err *err)
{
    if (srv->cfg.http_port < 0)
        return 0;
    http_front *f = calloc(1, sizeof *f);
    if (!f)
        return sp_fail(err, SP_INTERNAL, "out of memory for the web front end");
    f->srv = srv;
    srv->http = f;
    /* The files are read once, at start: nothing is read from disk per
     * request, and nothing but these can be served. */
    for (size_t k = 0; k < NPAGE_FILES; k++) {
        int rc = load_file(srv->cfg.web_root, page_files[k].name, &f->file_data[k],
                           &f->file_len[k], err);
        if (rc)
            return rc;
    }
    f->http = evhttp_new(srv->base);
    if (!f->http)
        return sp_fail(err, SP_INTERNAL, "out of memory for the web front end");
    evhttp_set_max_body_size(f->http, HTTP_MAX_BODY);
    evhttp_set_max_headers_size(f->http, HTTP_MAX_HEADERS);
    evhttp_set_timeout(f->http, HTTP_TIMEOUT_S);
    evhttp_set_allowed_methods(f->http, EVHTTP_REQ_GET | EVHTTP_REQ_POST | EVHTTP_REQ_HEAD);
    evhttp_set_gencb(f->http, on_request, f);
    f->sock = evhttp_bind_socket_with_handle(f->http, srv->cfg.bind, (ev_uint16_t)srv->cfg.http_port);
    if (!f->sock)
        return sp_fail(err, SP_BUSY, "cannot listen for HTTP on %s port %d: %s", srv->cfg.bind,
                       srv->cfg.http_port, strerror(errno));
    struct sockaddr_storage ss;
    socklen_t sl = sizeof ss;
    if (getsockname(evhttp_bound_socket_get_fd(f->sock), (struct sockaddr *)&ss, &sl) == 0)
        f->port = ntohs(ss.ss_family == AF_INET6 ? ((struct sockaddr_in6 *)&ss)->sin6_port
                                                 : ((struct sockaddr_in *)&ss)->sin_port);
    return 0;
}

int http_port(const server *srv)
{
    return srv->http ? srv->http->port : 0;
}

void http_stop(server *srv)
{
    http_front *f = srv->http;
    if (!f)
        return;
    while (f->sessions)
        session_free(f->sessions);
    if (f->http)
        evhttp_free(f->http);
    for (size_t k = 0; k < NPAGE_FILES; k++)
        free(f->file_data[k]);
    free(f);
    srv->http = NULL;
}
