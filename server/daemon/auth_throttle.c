/* Per-address AUTH failure windows; see auth_throttle.h. */
#include "server/daemon/auth_throttle.h"

#include <stdio.h>
#include <string.h>

static auth_peer *find(auth_throttle *t, const char *host, double now, bool create)
{
    auth_peer *oldest = &t->peer[0];
    for (int i = 0; i < AUTH_PEERS; i++) {
        auth_peer *p = &t->peer[i];
        if (p->host[0] && strcmp(p->host, host) == 0) {
            if (now - p->window_start_ms > AUTH_WINDOW_S * 1000.0) {
                p->window_start_ms = now; /* a new window */
                p->fails = 0;
            }
            return p;
        }
        if (!p->host[0] || p->window_start_ms < oldest->window_start_ms)
            oldest = p;
    }
    if (!create)
        return NULL;
    snprintf(oldest->host, sizeof oldest->host, "%s", host);
    oldest->window_start_ms = now;
    oldest->fails = 0;
    return oldest;
}

int auth_throttle_wait_s(auth_throttle *t, const char *host, double now_ms)
{
    auth_peer *p = find(t, host, now_ms, false);
    if (!p || p->fails < AUTH_MAX_FAILS)
        return 0;
    double left = AUTH_WINDOW_S - (now_ms - p->window_start_ms) / 1000.0;
    return left > 0 ? (int)left + 1 : 0;
}

void auth_throttle_fail(auth_throttle *t, const char *host, double now_ms)
{
    auth_peer *p = find(t, host, now_ms, true);
    p->fails++;
}
