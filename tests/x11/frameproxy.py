"""A proxy between splatview and splatd that gives a server without them
the frames docs/protocol.md documents for issue 11: `FORMAT <pixfmt> jpeg
<q>` (JFIF made here by cjpeg from the server's lossless frame), `FORMAT ...
delta` (the tile list of "Delta frames", computed here against the last
lossless frame sent on the connection), and `RENDER LATEST` (sent on as
RENDER: nothing is dropped).  It also paces the server-to-client direction:
a link of `rate` bytes a second and `delay` seconds one way.

The encoders are the test's own (cjpeg, python's zlib), independent of the
client under test, so a client that shows the server's frame bit for bit
through this proxy decodes deltas right.

    with FrameProxy(server_port, delay=0.01, rate=2.5e6) as p:
        v = Viewer(x, p.port, [...])
        ... p.stats["delta"], p.stats["bytes"]
"""
import collections
import heapq
import socket
import subprocess
import threading
import time
import zlib

CHANNELS = {"rgb8": 3, "rgba8": 4, "gray8": 1}


def jpeg_encode(raw, w, h, pixfmt, quality):
    """raw pixels -> JFIF through cjpeg (libjpeg-turbo-progs)."""
    magic = b"P5" if pixfmt == "gray8" else b"P6"
    pnm = b"%s\n%d %d\n255\n" % (magic, w, h) + raw
    p = subprocess.run(["cjpeg", "-quality", str(quality)], input=pnm, capture_output=True,
                       check=True)
    return p.stdout


def delta_list(ref, raw, w, h, ch, tile):
    """The documented tile list (little-endian): tile_w, tile_h, ntiles, then
    each changed tile's index and pixels, row-major, clipped at the edges."""
    cols = (w + tile - 1) // tile
    rows = (h + tile - 1) // tile
    out = bytearray()
    n = 0
    for ty in range(rows):
        for tx in range(cols):
            x0, y0 = tx * tile, ty * tile
            cw, chh = min(tile, w - x0), min(tile, h - y0)
            parts = [raw[((y0 + y) * w + x0) * ch:((y0 + y) * w + x0 + cw) * ch] for y in range(chh)]
            old = [ref[((y0 + y) * w + x0) * ch:((y0 + y) * w + x0 + cw) * ch] for y in range(chh)]
            if parts != old:
                out += (ty * cols + tx).to_bytes(4, "little") + b"".join(parts)
                n += 1
    return tile.to_bytes(2, "little") + tile.to_bytes(2, "little") + n.to_bytes(4, "little") + out, n


class Link:
    """The paced server-to-client direction: each chunk is serialised at
    `rate` bytes a second after the previous one, then takes `delay`."""

    def __init__(self, sock, rate, delay):
        self.sock, self.rate, self.delay = sock, rate, delay
        self.busy_until = 0.0
        self.queue = []
        self.seq = 0
        self.cv = threading.Condition()
        self.closed = False
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def send(self, data):
        now = time.monotonic()
        serial = len(data) / self.rate if self.rate else 0.0
        self.busy_until = max(now, self.busy_until) + serial
        with self.cv:
            self.seq += 1
            heapq.heappush(self.queue, (self.busy_until + self.delay, self.seq, data))
            self.cv.notify()

    def run(self):
        while True:
            with self.cv:
                while not self.queue and not self.closed:
                    self.cv.wait()
                if not self.queue:
                    return
                t, _, data = self.queue[0]
                wait = t - time.monotonic()
                if wait > 0:
                    self.cv.wait(wait)
                    continue
                heapq.heappop(self.queue)
            try:
                self.sock.sendall(data)
            except OSError:
                return

    def close(self):
        with self.cv:
            self.closed = True
            self.cv.notify()
        self.thread.join(timeout=10)


class FrameProxy:
    def __init__(self, upstream_port, delay=0.0, rate=None, tile=32):
        self.upstream = upstream_port
        self.delay, self.rate, self.tile = delay, rate, tile
        self.stats = collections.Counter()
        self.lock = threading.Lock()
        self.listener = socket.socket()
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listener.bind(("127.0.0.1", 0))
        self.listener.listen(4)
        self.port = self.listener.getsockname()[1]
        self.threads, self.socks = [], []
        self.running = True

    def __enter__(self):
        t = threading.Thread(target=self.accept, daemon=True)
        t.start()
        self.threads.append(t)
        return self

    def __exit__(self, *exc):
        self.running = False
        self.listener.close()
        for s in self.socks:
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            s.close()
        for t in self.threads:
            t.join(timeout=10)
        return False

    def count(self, key, n=1):
        with self.lock:
            self.stats[key] += n

    def accept(self):
        while self.running:
            try:
                c, _ = self.listener.accept()
            except OSError:
                return
            u = socket.create_connection(("127.0.0.1", self.upstream))
            for s in (c, u):
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.socks += [c, u]
            pending = collections.deque()
            for target in (lambda: self.up(c, u, pending), lambda: self.down(u, c, pending)):
                t = threading.Thread(target=target, daemon=True)
                t.start()
                self.threads.append(t)

    # client -> server: FORMAT jpeg/delta and RENDER LATEST rewritten
    def up(self, c, u, pending):
        buf = b""
        try:
            while True:
                data = c.recv(65536)
                if not data:
                    u.shutdown(socket.SHUT_WR)
                    return
                buf += data
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    words = line.decode("ascii", "replace").split()
                    req = {"word": words[0].upper() if words else ""}
                    if req["word"] == "FORMAT" and len(words) >= 2:
                        pf = words[1].lower()
                        enc = words[2].lower() if len(words) >= 3 else "zlib"
                        if enc == "jpeg":
                            q = int(words[3]) if len(words) >= 4 else 75
                            req["mode"] = ("jpeg", q, 1)
                            line = b"FORMAT %s zlib 1" % pf.encode()
                        elif words[-1].lower() == "delta":
                            level = words[3] if len(words) >= 5 else "1"
                            req["mode"] = ("delta", 0, int(level))
                            line = b"FORMAT %s %s %s" % (pf.encode(), enc.encode(), level.encode())
                        else:
                            req["mode"] = ("plain", 0, 0)
                    elif req["word"] == "RENDER" and len(words) == 2 and words[1].upper() == "LATEST":
                        line = b"RENDER"
                        self.count("latest")
                    if words:
                        pending.append(req)
                    u.sendall(line + b"\n")
        except OSError:
            return

    # server -> client: frames re-encoded, everything paced
    def down(self, u, c, pending):
        link = Link(c, self.rate, self.delay)
        mode, ref = ("plain", 0, 0), None
        buf = b""
        try:
            while True:
                while b"\n" not in buf:
                    data = u.recv(65536)
                    if not data:
                        return
                    buf += data
                line, buf = buf.split(b"\n", 1)
                text = line.decode("ascii", "replace")
                if text.startswith("FRAME "):
                    _, fid, w, h, pf, enc, n = text.split()
                    w, h, n = int(w), int(h), int(n)
                    while len(buf) < n:
                        data = u.recv(max(65536, n - len(buf)))
                        if not data:
                            return
                        buf += data
                    payload, buf = buf[:n], buf[n:]
                    raw = zlib.decompress(payload) if enc == "zlib" else payload
                    kind, q, level = mode
                    head = pending[0] if pending else {}
                    if kind == "jpeg" and pf != "rgba8" and head.get("word") == "RENDER":
                        payload, enc = jpeg_encode(raw, w, h, pf, q), "jpeg"
                        ref = None                   # a JPEG is never a reference
                    elif kind == "delta" and head.get("word") == "RENDER":
                        if ref is not None and ref[:3] == (w, h, pf):
                            lst, tiles = delta_list(ref[3], raw, w, h, CHANNELS[pf], self.tile)
                            z = zlib.compress(lst, level)
                            if len(z) < len(payload):
                                payload, enc = z, "delta"
                                self.count("delta_tiles", tiles)
                        ref = (w, h, pf, raw)
                    self.count(enc)
                    self.count("bytes", len(payload))
                    link.send(b"FRAME %s %d %d %s %s %d\n" % (fid.encode(), w, h, pf.encode(),
                                                              enc.encode(), len(payload)) + payload)
                    continue
                if (text.startswith("OK") or text.startswith("ERR ")) and pending:
                    req = pending.popleft()
                    if req["word"] == "FORMAT" and text.startswith("OK") and "mode" in req:
                        mode, ref = req["mode"], None    # a new FORMAT: no reference
                    elif req["word"] == "SIZE" and text.startswith("OK"):
                        ref = None
                link.send(line + b"\n")
        except OSError:
            return
        finally:
            link.close()
            try:
                c.shutdown(socket.SHUT_WR)
            except OSError:
                pass
