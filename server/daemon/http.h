/* The web front end (docs/daemon.md, "The web front end"): an HTTP/1.1
 * server on the daemon's own libevent loop (libevent's evhttp), whose API
 * is the protocol itself.
 *
 * Each browser tab is a session, and each session is a connection of the
 * daemon like a TCP one: a bufferevent pair whose one end net.c serves
 * through the same command table, limits, jobs and replies (net_adopt),
 * and whose other end this file writes command lines into and reads reply
 * lines from.  So every command, limit, error code and path rule is the
 * TCP one because it is the same code; the client cap counts tabs and TCP
 * clients together, and the idle timeout ends a tab's session as it ends a
 * TCP connection.
 *
 *   GET /             the page (web/index.html), starting a session: its
 *                     number goes into the page, its secret into a cookie
 *                     splatd_<n> (HttpOnly, SameSite=Strict)
 *   GET /app.js, /style.css   the page's own files, nothing else
 *   POST /api/cmd?s=<n>       command lines in, reply lines out, exactly
 *                     as on TCP except that FRAME payloads are left out
 *   GET /api/frame?s=<n>      the session's last frame, image/png (or
 *                     image/jpeg when the frame came as JPEG), no-store
 *
 * A request with no valid session is 401; a POST without the header
 * `X-Splatd: 1` (which a cross-site form cannot send) is 403; bodies and
 * headers are capped (413 / 400); paths with `..` or escapes are 403;
 * every response carries a strict Content-Security-Policy and nosniff. */
#ifndef SPLATD_HTTP_H
#define SPLATD_HTTP_H

#include "server/daemon/server.h"
#include "shared/error.h"

/* Loads the page's files from cfg.web_root and listens on cfg.http_port
 * (at cfg.bind, the TCP port's address and token rules).  0 when
 * cfg.http_port is 0 (off) or it listens; 500/503 when it cannot. */
int http_start(server *srv, sp_err *err);
/* The port it listens on (0: off). */
int http_port(const server *srv);
/* Stops listening and ends every session. */
void http_stop(server *srv);

#endif
