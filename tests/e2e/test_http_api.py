"""The web front end's API (server/daemon/http.h; docs/daemon.md, "The web
front end"): the protocol over HTTP.  Each reply through POST /api/cmd is
compared line by line with the reply a TCP client gets for the same
commands in the same state; GET /api/frame's PNG is decoded here (an
independent reader, harness.read_png) and compared with the TCP frame's
pixels; and every refusal the issue lists is sent: no session (401), no
CSRF header (403), an oversized body (413), path escapes (403), the
session cap (shared with TCP clients), idle expiry, QUIT, a token."""
import http.client
import os
import re
import socket
import tempfile
import time

from harness import Server, free_port, read_png, shared


def _server(args=(), **kw):
    port = free_port()
    s = Server(args=["--http-port", str(port)] + list(args), **kw)
    s.http_port = port
    return s


class Web:
    """One browser tab: the cookie jar and the session number."""

    def __init__(self, port):
        self.port = port
        self.cookies = {}
        self.session = None

    def request(self, method, path, body=None, headers=None, cookies=True):
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=60)
        h = dict(headers or {})
        if cookies and self.cookies:
            h["Cookie"] = "; ".join("%s=%s" % kv for kv in self.cookies.items())
        conn.request(method, path, body=body, headers=h)
        r = conn.getresponse()
        data = r.read()
        for k, v in r.getheaders():
            if k.lower() == "set-cookie":
                name, value = v.split(";", 1)[0].split("=", 1)
                self.cookies[name] = value
        conn.close()
        return r, data

    def open(self):
        r, page = self.request("GET", "/")
        assert r.status == 200, (r.status, page)
        m = re.search(rb'name="splatd-session" content="(\d+)"', page)
        assert m, page[:400]
        self.session = int(m.group(1))
        return r, page

    def cmd(self, lines, headers=None, session=None):
        body = "".join(l + "\n" for l in lines).encode()
        h = {"X-Splatd": "1", "Content-Type": "text/plain"}
        h.update(headers or {})
        r, data = self.request("POST", "/api/cmd?s=%d" % (session or self.session), body, h)
        return r, data.decode("ascii", "replace")

    def frame(self):
        return self.request("GET", "/api/frame?s=%d" % self.session)


def _tcp_lines(client, lines):
    """Replies of a TCP client as text lines, FRAME payloads left out (as
    /api/cmd gives them)."""
    out = []
    for line in lines:
        client.send(line + "\n")
        if not line.strip():
            continue
        while True:
            l = client.readline()
            out.append(l)
            if l.startswith("FRAME "):
                client.readexact(int(l.split()[6]))
            if l.startswith("OK") or l.startswith("ERR "):
                break
    return out


def _normalise(lines):
    """Timings differ between two runs of one command; nothing else may."""
    out = []
    for l in lines:
        l = re.sub(r"^(OK \d+) [0-9.]+ [0-9.]+$", r"\1 <ms> <ms>", l)
        if l.startswith("STAT "):
            l = l.split()[0] + " " + l.split()[1]
        out.append(l)
    return out


SCRIPT = [
    "PING", "VERSION", "HELP", "HELP RENDER", "LIST", "BOGUS 1 2", "STATE",
    "OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8", "INFO", "DIMS", "VARS", "RANGE",
    "HISTOGRAM 16", "SIZE 96 80", "SIZE 8 8", "VIEW 30 20", "ZOOM 1.5", "PAN 3 -2",
    "COLORMAP hot", "OPACITY 0 0 200 0.9", "OPACITY 1 2", "SHADE ON", "LIGHT 1 0.2 0.3 1",
    "RENDERER SLICE", "RENDERER SPLAT", "KERNEL TENT", "WORKERS 2 2", "QUALITY 2",
    "CLIP 0 0 1 2", "CLIP z 0.5", "CLIP OFF", "ISO 100", "ISO OFF", "RENDER", "PROBE 40 40", "STATE",
    "OPEN ../etc/passwd", "OPEN /etc/passwd", "SAVE ../x.png", "",
    "OPEN geocat_NCEP_06_climo.nc", "INFO", "VAR T", "TIME 0", "RANGE", "RENDER", "STATS",
]


def test_every_command_answers_as_on_tcp():
    with _server() as s:
        web = Web(s.http_port)
        web.open()
        tcp = s.client()
        want = _normalise(_tcp_lines(tcp, SCRIPT))
        got = []
        for line in SCRIPT:            # one POST per line, as the page sends them
            if not line:
                continue
            r, text = web.cmd([line])
            assert r.status == 200, (line, r.status, text)
            got += text.splitlines()
        assert _normalise(got) == want, "\n".join(
            "%s | %s" % (a, b) for a, b in zip(_normalise(got), want) if a != b)
        # The same lines in one POST: the same replies, in order.
        web2 = Web(s.http_port)
        web2.open()
        r, text = web2.cmd([l for l in SCRIPT])
        assert r.status == 200
        assert _normalise(text.splitlines()) == want


def test_frame_is_the_tcp_frame():
    with _server() as s:
        setup = ["OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8", "SIZE 120 90",
                 "VIEW 35 25", "COLORMAP rainbow", "OPACITY 0 0 255 0.8"]
        tcp = s.client()
        for l in setup:
            tcp.ok(l)
        hdr, pixels, _ = tcp.render()
        web = Web(s.http_port)
        web.open()
        r, f = web.frame()
        assert r.status == 409, r.status          # nothing rendered yet
        r, text = web.cmd(setup + ["RENDER"])
        assert r.status == 200 and "FRAME 1 120 90 rgb8 zlib" in text, text
        r, png = web.frame()
        assert r.status == 200 and r.getheader("Content-Type") == "image/png"
        assert "no-store" in r.getheader("Cache-Control")
        assert r.getheader("X-Splatd-Frame") == "1"
        with tempfile.NamedTemporaryFile(suffix=".png") as t:
            t.write(png)
            t.flush()
            w, h, ch, px = read_png(t.name)
        assert (w, h, ch) == (120, 90, 3)
        assert px == pixels
        # Delta frames: the page's frame is the TCP client's, applied.
        steps = ["FORMAT rgb8 delta", "RENDER", "CLIP 1 0 0 0", "RENDER", "CLIP 1 0 0 4", "RENDER"]
        pixels2 = None
        for step in steps:      # the harness applies each delta to its last frame
            tcp.send(step + "\n")
            data, st = tcp.reply()
            assert st.startswith("OK"), (step, st)
            for d in data:
                if isinstance(d, tuple):
                    pixels2 = d[2]
        r, text = web.cmd(steps)
        assert text.count(" delta ") >= 2, text    # the FORMAT echo and a delta FRAME
        assert re.search(r"^FRAME \d+ 120 90 rgb8 delta ", text, re.M), text
        r, png = web.frame()
        with tempfile.NamedTemporaryFile(suffix=".png") as t:
            t.write(png)
            t.flush()
            assert read_png(t.name)[3] == pixels2
        # JPEG frames come as JPEG.
        r, text = web.cmd(["FORMAT rgb8 jpeg 80", "RENDER"])
        assert " jpeg " in text, text
        r, jpg = web.frame()
        assert r.status == 200 and r.getheader("Content-Type") == "image/jpeg"
        assert jpg[:3] == b"\xff\xd8\xff"


def test_refusals():
    with _server() as s:
        web = Web(s.http_port)
        r, _ = web.open()
        for k in ("Content-Security-Policy", "X-Content-Type-Options"):
            assert r.getheader(k), k
        assert "default-src 'none'" in r.getheader("Content-Security-Policy")
        assert r.getheader("X-Content-Type-Options") == "nosniff"
        cookie = r.getheader("Set-Cookie")
        assert "HttpOnly" in cookie and "SameSite=Strict" in cookie, cookie
        # No CSRF header: 403, and the command did not run.
        r, text = web.cmd(["OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8"],
                          headers={"X-Splatd": "0"})
        assert r.status == 403 and text.startswith("ERR 403"), (r.status, text)
        r, text = web.cmd(["INFO"])
        assert text.startswith("ERR 409"), text
        # No session, a wrong secret, another tab's number with my cookie: 401.
        other = Web(s.http_port)
        other.open()
        anon = Web(s.http_port)
        anon.session = web.session
        assert anon.cmd(["PING"])[0].status == 401
        forged = Web(s.http_port)
        forged.session = web.session
        forged.cookies = {"splatd_%d" % web.session: "0" * 32}
        assert forged.cmd(["PING"])[0].status == 401
        assert web.cmd(["PING"], session=other.session)[0].status == 401
        assert web.cmd(["PING"], session=999999)[0].status == 401
        r, _ = anon.request("GET", "/api/frame?s=%d" % web.session)
        assert r.status == 401
        # Oversized body: 413.
        r, _ = web.request("POST", "/api/cmd?s=%d" % web.session, b"PING\n" * 20000,
                           {"X-Splatd": "1"})
        assert r.status == 413, r.status
        # Paths: the page's files only.
        for p in ("/app.js", "/style.css"):
            r, body = web.request("GET", p)
            assert r.status == 200 and body, p
            assert r.getheader("X-Content-Type-Options") == "nosniff"
        for p in ("/../README.md", "/%2e%2e/README.md", "/..%2fMakefile", "/.git/config",
                  "/web/../Makefile", "/%2e%2e%2f%2e%2e%2fetc/passwd", "/a\\b", "/a%5cb"):
            r, _ = web.request("GET", p)
            assert r.status in (400, 403), (p, r.status)
        r, body = web.request("GET", "//etc/passwd")     # an authority, not a path
        assert r.status in (400, 403, 404) and b"root:" not in body, r.status
        for p in ("/index.htm", "/splatd", "/api", "/favicon.ico"):
            r, _ = web.request("GET", p)
            assert r.status == 404, (p, r.status)
        assert web.request("GET", "/api/cmd?s=%d" % web.session)[0].status == 405
        assert web.request("POST", "/app.js", b"", {"X-Splatd": "1"})[0].status == 405
        # A body with no command: 400; the session still works.
        r, text = web.cmd(["", "  "])
        assert r.status == 400, (r.status, text)
        assert web.cmd(["PING"])[1] == "OK PONG\n"
        # QUIT ends the session.
        r, text = web.cmd(["QUIT"])
        assert text.startswith("OK"), text
        time.sleep(0.2)
        assert web.cmd(["PING"])[0].status == 401
        assert s.alive()


def test_sessions_share_the_client_cap_and_expire():
    with _server(args=["--max-clients", "2", "--idle-timeout", "2"]) as s:
        a, b = Web(s.http_port), Web(s.http_port)
        a.open()
        b.open()
        r, text = Web(s.http_port).request("GET", "/")
        assert r.status == 503 and b"too many clients (limit 2)" in text, (r.status, text)
        t = socket.create_connection(("127.0.0.1", s.port), timeout=10)
        assert t.recv(200).startswith(b"ERR 503 too many clients"), "TCP shares the cap"
        t.close()
        assert a.cmd(["PING"])[1] == "OK PONG\n"
        # Idle past --idle-timeout: the session is gone, and its place free.
        time.sleep(3.5)
        assert a.cmd(["PING"])[0].status == 401
        assert b.cmd(["PING"])[0].status == 401
        c = Web(s.http_port)
        c.open()
        assert c.cmd(["PING"])[1] == "OK PONG\n"


def test_token_is_asked_once_per_session():
    with _server(token="s3cret-token") as s:
        web = Web(s.http_port)
        web.open()
        r, text = web.cmd(["OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8"])
        assert text.startswith("ERR 401"), text
        assert web.cmd(["AUTH s3cret-token"])[1].startswith("OK")
        r, text = web.cmd(["OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8"])
        assert text.startswith("OK"), text
        other = Web(s.http_port)
        other.open()
        assert other.cmd(["INFO"])[1].startswith("ERR 401"), "bound to the session"


def test_a_stalled_http_client_holds_nobody():
    with _server() as s:
        stalled = []
        for _ in range(4):
            k = socket.create_connection(("127.0.0.1", s.http_port), timeout=10)
            k.send(b"POST /api/cmd?s=1 HTTP/1.1\r\nHost: x\r\nContent-Length: 100\r\n\r\nPI")
            stalled.append(k)
        never = socket.create_connection(("127.0.0.1", s.http_port), timeout=10)
        never.send(b"GET / HTTP/1.1\r\nHost: x\r\n")      # headers never finished
        tcp = s.client()
        worst = 0.0
        for _ in range(20):
            t0 = time.perf_counter()
            tcp.ok("PING")
            worst = max(worst, time.perf_counter() - t0)
        assert worst < 0.5, worst
        web = Web(s.http_port)
        web.open()
        assert web.cmd(["PING"])[1] == "OK PONG\n"
        # Oversized headers are refused, not buffered.
        k = socket.create_connection(("127.0.0.1", s.http_port), timeout=10)
        k.send(b"GET / HTTP/1.1\r\nHost: x\r\nX-Big: " + b"a" * 40000 + b"\r\n\r\n")
        head = k.recv(100)
        assert head.startswith(b"HTTP/1.1 4"), head
        for k2 in stalled + [never, k]:
            k2.close()
        assert s.alive()


def test_http_is_off_unless_asked():
    with Server() as s:
        port = free_port()
        try:
            socket.create_connection(("127.0.0.1", port), timeout=2).close()
            raise AssertionError("something listens on %d" % port)
        except ConnectionRefusedError:
            pass
        s.client().ok("PING")
