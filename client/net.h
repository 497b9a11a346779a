/* The one TCP connection to splatd, never blocking: a non-blocking connect,
 * an output queue written when the socket is writable, and an input state
 * machine (the memcached way) that either collects a text line or the
 * payload bytes of a FRAME unit, so that a frame arriving in many pieces is
 * gathered into one buffer and decoded (client/framedec.h: zlib, raw,
 * jpeg, delta) only when complete. */
#ifndef SPLATVIEW_NET_H
#define SPLATVIEW_NET_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "client/framedec.h"
#include "proto/frame.h"

enum net_state { NET_DOWN, NET_CONNECTING, NET_UP };

typedef struct net_callbacks {
    void (*connected)(void *ctx);
    /* A data or status line, without its newline (modifiable). */
    void (*line)(void *ctx, char *line);
    /* A complete, decoded FRAME unit: w*h*channels bytes, valid until the
     * next call.  payload_bytes is what crossed the network. */
    void (*frame)(void *ctx, const frame_header_info *h, const uint8_t *pixels);
    /* The connection failed or ended; why is in words. */
    void (*down)(void *ctx, const char *why);
} net_callbacks;

typedef struct net_conn {
    int fd;
    int state;                   /* enum net_state */
    net_callbacks cb;
    void *ctx;
    /* input */
    char *in;                    /* received bytes not yet consumed */
    size_t in_len, in_cap;
    bool in_payload;             /* reading a FRAME payload */
    frame_header_info frame;
    uint8_t *payload;            /* frame.nbytes, reused */
    size_t payload_got, payload_cap;
    uint8_t *pixels;             /* decoded frame, reused */
    size_t pixels_cap;
    framedec dec;                /* JPEG and delta decoding, the reference frame */
    /* output */
    char *out;
    size_t out_len, out_cap;
    /* counters */
    uint64_t bytes_in, bytes_out;
} net_conn;

void net_init(net_conn *c, const net_callbacks *cb, void *ctx);
/* Starts connecting (numeric or resolvable host).  Returns 0 (connecting or
 * up; callbacks follow) or -1 with err filled (nothing to wait for). */
int net_connect(net_conn *c, const char *host, int port, char *err, size_t errlen);
/* Queues one request line (a "\n" is appended).  Returns 0, or -1 when the
 * connection is not up. */
int net_send_line(net_conn *c, const char *line);
/* The poll(2) events to wait for (0 when down). */
short net_poll_events(const net_conn *c);
/* Handles readiness: finishes a connect, writes queued output, reads and
 * dispatches everything available.  Callbacks may call net_close. */
void net_handle(net_conn *c, short revents);
/* Closes the socket; calls down(why) if why is non-NULL. */
void net_close(net_conn *c, const char *why);
void net_free(net_conn *c);

#endif
