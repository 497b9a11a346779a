/* AUTH guessing, throttled per peer address (docs/daemon.md, "Hostile
 * clients").  Every wrong token is answered only after AUTH_FAIL_DELAY_MS
 * (net.c holds the connection meanwhile), and an address with more than
 * AUTH_MAX_FAILS wrong tokens within AUTH_WINDOW_S gets no more tries until
 * the window has passed, over any number of connections: a guesser gets a
 * few tries a minute instead of thousands a second.  A small table of
 * recent addresses; the oldest entry gives way to a new address. */
#ifndef SPLATD_AUTH_THROTTLE_H
#define SPLATD_AUTH_THROTTLE_H

#include <stdbool.h>

#define AUTH_FAIL_DELAY_MS 500
#define AUTH_MAX_FAILS 10
#define AUTH_WINDOW_S 60
#define AUTH_PEERS 256

typedef struct auth_peer {
    char host[64];
    double window_start_ms;
    int fails;
} auth_peer;

typedef struct auth_throttle {
    auth_peer peer[AUTH_PEERS];
} auth_throttle;

/* Seconds until host may try again (0: it may now). */
int auth_throttle_wait_s(auth_throttle *t, const char *host, double now_ms);
/* Counts a wrong token from host. */
void auth_throttle_fail(auth_throttle *t, const char *host, double now_ms);

#endif
