#include "client/net.h"

#include <errno.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "proto/tokenize.h"
#include "shared/growbuf.h"

#define NET_READ_CHUNK 65536

void net_init(net_conn *c, const net_callbacks *cb, void *ctx)
{
    memset(c, 0, sizeof *c);
    c->fd = -1;
    c->state = NET_DOWN;
    c->cb = *cb;
    c->ctx = ctx;
    framedec_init(&c->dec);
}

static void set_options(int fd)
{
    int one = 1;
    /* Small request lines must not wait for Nagle's timer: the latency of a
     * drag is the round trip plus the render. */
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
    fcntl(fd, F_SETFD, FD_CLOEXEC);
}

int net_connect(net_conn *c, const char *host, int port, char *err, size_t errlen)
{
    net_close(c, NULL);
    char portstr[16];
    snprintf(portstr, sizeof portstr, "%d", port);
    struct addrinfo hints = {0}, *res = NULL;
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_STREAM;
    hints.ai_flags = AI_NUMERICSERV;
    int rc = getaddrinfo(host, portstr, &hints, &res);
    if (rc != 0) {
        snprintf(err, errlen, "cannot resolve %s: %s", host, gai_strerror(rc));
        return -1;
    }
    int saved = 0;
    for (struct addrinfo *ai = res; ai; ai = ai->ai_next) {
        int fd = socket(ai->ai_family, ai->ai_socktype, ai->ai_protocol);
        if (fd < 0) {
            saved = errno;
            continue;
        }
        set_options(fd);
        int r = connect(fd, ai->ai_addr, ai->ai_addrlen);
        if (r == 0 || errno == EINPROGRESS) {
            c->fd = fd;
            c->state = r == 0 ? NET_UP : NET_CONNECTING;
            break;
        }
        saved = errno;
        close(fd);
    }
    freeaddrinfo(res);
    if (c->fd < 0) {
        snprintf(err, errlen, "cannot connect to %s:%d: %s", host, port, strerror(saved));
        return -1;
    }
    c->in_len = 0;
    c->in_payload = false;
    c->out_len = 0;
    framedec_reset(&c->dec);
    if (c->state == NET_UP && c->cb.connected)
        c->cb.connected(c->ctx);
    return 0;
}

void net_close(net_conn *c, const char *why)
{
    if (c->fd >= 0)
        close(c->fd);
    bool was_open = c->state != NET_DOWN;
    c->fd = -1;
    c->state = NET_DOWN;
    c->in_len = 0;
    c->out_len = 0;
    c->in_payload = false;
    if (why && was_open && c->cb.down)
        c->cb.down(c->ctx, why);
}

void net_free(net_conn *c)
{
    net_close(c, NULL);
    free(c->in);
    free(c->out);
    free(c->payload);
    free(c->pixels);
    framedec_free(&c->dec);
    c->in = c->out = NULL;
    c->payload = c->pixels = NULL;
}

short net_poll_events(const net_conn *c)
{
    if (c->state == NET_DOWN)
        return 0;
    if (c->state == NET_CONNECTING)
        return POLLOUT;
    return (short)(POLLIN | (c->out_len ? POLLOUT : 0));
}

static void write_out(net_conn *c)
{
    while (c->out_len > 0) {
        ssize_t n = send(c->fd, c->out, c->out_len, MSG_NOSIGNAL);
        if (n < 0) {
            if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)
                return;
            char why[160];
            snprintf(why, sizeof why, "send failed: %s", strerror(errno));
            net_close(c, why);
            return;
        }
        c->bytes_out += (uint64_t)n;
        memmove(c->out, c->out + n, c->out_len - (size_t)n);
        c->out_len -= (size_t)n;
    }
}

int net_send_line(net_conn *c, const char *line)
{
    if (c->state == NET_DOWN)
        return -1;
    size_t n = strlen(line);
    if (growbuf_reserve(&c->out, &c->out_cap, c->out_len + n + 1, 4096) != 0)
        return -1;
    memcpy(c->out + c->out_len, line, n);
    c->out[c->out_len + n] = '\n';
    c->out_len += n + 1;
    /* Try at once: usually the whole line goes out without waiting. */
    if (c->state == NET_UP)
        write_out(c);
    return 0;
}

/* The payload is complete: inflate it and hand the pixels over. */
static void finish_frame(net_conn *c)
{
    size_t raw = (size_t)c->frame.width * (size_t)c->frame.height *
                 (size_t)frame_pixfmt_channels(c->frame.pixfmt);
    c->in_payload = false;
    if (growbuf_reserve(&c->pixels, &c->pixels_cap, raw, 4096) != 0) {
        net_close(c, "out of memory for a frame");
        return;
    }
    const char *why = NULL;
    if (framedec_decode(&c->dec, &c->frame, c->payload, c->pixels, &why) != 0) {
        net_close(c, why);
        return;
    }
    if (c->cb.frame)
        c->cb.frame(c->ctx, &c->frame, c->pixels);
}

static void start_frame(net_conn *c, const char *line)
{
    if (frame_parse_header(line, &c->frame) != 0) {
        net_close(c, "malformed FRAME header from server");
        return;
    }
    if (growbuf_reserve(&c->payload, &c->payload_cap, c->frame.nbytes ? c->frame.nbytes : 1,
                        4096) != 0) {
        net_close(c, "out of memory for a frame");
        return;
    }
    c->payload_got = 0;
    c->in_payload = true;
    if (c->frame.nbytes == 0)
        finish_frame(c);
}

/* Consumes c->in: payload bytes first, then whole lines.  Returns when the
 * buffer holds only a partial line (or the connection closed). */
static void consume(net_conn *c)
{
    size_t pos = 0;
    while (c->state == NET_UP && pos < c->in_len) {
        if (c->in_payload) {
            size_t want = c->frame.nbytes - c->payload_got;
            size_t have = c->in_len - pos;
            size_t take = have < want ? have : want;
            memcpy(c->payload + c->payload_got, c->in + pos, take);
            c->payload_got += take;
            pos += take;
            if (c->payload_got == c->frame.nbytes)
                finish_frame(c);
            continue;
        }
        char *nl = memchr(c->in + pos, '\n', c->in_len - pos);
        if (!nl) {
            if (c->in_len - pos > PROTO_MAX_LINE + 1)
                net_close(c, "line from server too long");
            break;
        }
        *nl = '\0';
        char *line = c->in + pos;
        size_t len = (size_t)(nl - line);
        if (len > 0 && line[len - 1] == '\r')
            line[len - 1] = '\0';
        pos = (size_t)(nl - c->in) + 1;
        if (strncmp(line, "FRAME ", 6) == 0)
            start_frame(c, line);
        else if (c->cb.line)
            c->cb.line(c->ctx, line);
    }
    if (c->state != NET_UP)
        return;
    memmove(c->in, c->in + pos, c->in_len - pos);
    c->in_len -= pos;
}

static void read_in(net_conn *c)
{
    for (;;) {
        ssize_t n;
        if (c->in_payload && c->in_len == 0) {
            /* Large payloads go straight into the payload buffer. */
            n = recv(c->fd, c->payload + c->payload_got, c->frame.nbytes - c->payload_got, 0);
            if (n > 0) {
                c->bytes_in += (uint64_t)n;
                c->payload_got += (size_t)n;
                if (c->payload_got == c->frame.nbytes) {
                    finish_frame(c);
                    if (c->state != NET_UP)
                        return;
                }
                continue;
            }
        } else {
            if (growbuf_reserve(&c->in, &c->in_cap, c->in_len + NET_READ_CHUNK, 4096) != 0) {
                net_close(c, "out of memory");
                return;
            }
            n = recv(c->fd, c->in + c->in_len, NET_READ_CHUNK, 0);
            if (n > 0) {
                c->bytes_in += (uint64_t)n;
                c->in_len += (size_t)n;
                consume(c);
                if (c->state != NET_UP)
                    return;
                continue;
            }
        }
        if (n == 0) {
            net_close(c, "server closed the connection");
            return;
        }
        if (errno == EAGAIN || errno == EWOULDBLOCK)
            return;
        if (errno == EINTR)
            continue;
        char why[160];
        snprintf(why, sizeof why, "receive failed: %s", strerror(errno));
        net_close(c, why);
        return;
    }
}

void net_handle(net_conn *c, short revents)
{
    if (c->state == NET_CONNECTING) {
        if (!(revents & (POLLOUT | POLLERR | POLLHUP)))
            return;
        int soerr = 0;
        socklen_t len = sizeof soerr;
        getsockopt(c->fd, SOL_SOCKET, SO_ERROR, &soerr, &len);
        if (soerr != 0) {
            char why[160];
            snprintf(why, sizeof why, "cannot connect: %s", strerror(soerr));
            net_close(c, why);
            return;
        }
        c->state = NET_UP;
        if (c->cb.connected)
            c->cb.connected(c->ctx);
        if (c->state == NET_UP)
            write_out(c);
        return;
    }
    if (c->state != NET_UP)
        return;
    if (revents & (POLLIN | POLLHUP | POLLERR))
        read_in(c);
    if (c->state == NET_UP && (revents & POLLOUT))
        write_out(c);
}
