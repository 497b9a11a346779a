"""A proxy in front of splatd that makes it look like splatd before issue 11:
it answers `FORMAT ... jpeg ...`, `FORMAT ... delta` and `RENDER LATEST`
itself, with the `ERR 400` that server gave (its words, from
server/daemon/cmd_view.c's cmd_format and server/daemon/commands.c's arity check at commit
2c13c6e), and passes every other line through.  For splatview's fall-back
test (tests/e2e/test_x11_remote.py).

Replies must stay in request order, so a refused line is sent on to splatd
as `PING` and its `OK PONG` is replaced by the old server's ERR; replies
are parsed (FRAME payloads skipped by their length) to find status lines.

    with OldServer(server_port) as p:
        ... connect to p.port; p.refused["FORMAT jpeg"] ...
"""
import collections
import socket
import threading

FORMAT_USAGE = "FORMAT <rgb8|rgba8|gray8> [zlib|raw] [level 0..9]"


def old_reply(words):
    """The old server's ERR for a request it lacked, or None to pass it on."""
    cmd = words[0].upper()
    args = words[1:]
    if cmd == "RENDER" and args and args[0].upper() == "LATEST":
        return "RENDER LATEST", "ERR 400 RENDER: too many arguments; usage: RENDER"
    if cmd != "FORMAT" or len(args) < 2:
        return None
    if args[-1].lower() == "delta" or args[1].lower() == "jpeg":
        kind = "FORMAT jpeg" if args[1].lower() == "jpeg" else "FORMAT delta"
        if len(args) > 3:        # the dispatcher's arity check came first
            return kind, "ERR 400 FORMAT: too many arguments; usage: " + FORMAT_USAGE
        # cmd_format: arg_choice("FORMAT", "encoding", ...) over zlib|raw
        return kind, "ERR 400 FORMAT: encoding must be one of zlib|raw, got '%.40s'" % args[1]
    return None


class OldServer:
    def __init__(self, upstream_port):
        self.upstream = upstream_port
        self.refused = collections.Counter()
        self.listener = socket.socket()
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listener.bind(("127.0.0.1", 0))
        self.listener.listen(4)
        self.port = self.listener.getsockname()[1]
        self.threads, self.socks = [], []

    def __enter__(self):
        self._start(self._accept)
        return self

    def __exit__(self, *exc):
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

    def _start(self, fn, *args):
        t = threading.Thread(target=fn, args=args, daemon=True)
        t.start()
        self.threads.append(t)

    def _accept(self):
        while True:
            try:
                c, _ = self.listener.accept()
            except OSError:
                return
            u = socket.create_connection(("127.0.0.1", self.upstream))
            for s in (c, u):
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.socks += [c, u]
            pending = collections.deque()   # per request: None, or the ERR to answer
            self._start(self._up, c, u, pending)
            self._start(self._down, u, c, pending)

    def _up(self, c, u, pending):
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
                    if not words:                  # empty lines get no reply
                        u.sendall(line + b"\n")
                        continue
                    old = old_reply(words)
                    if old:
                        self.refused[old[0]] += 1
                        line = b"PING"
                    pending.append(old[1] if old else None)
                    u.sendall(line + b"\n")
        except OSError:
            return

    def _down(self, u, c, pending):
        buf = b""

        def fill(n):
            nonlocal buf
            while len(buf) < n:
                data = u.recv(65536)
                if not data:
                    raise EOFError
                buf += data

        try:
            while True:
                while b"\n" not in buf:
                    fill(len(buf) + 1)
                line, buf = buf.split(b"\n", 1)
                out = line + b"\n"
                if line.startswith(b"FRAME "):
                    n = int(line.split()[6])
                    fill(n)
                    out, buf = out + buf[:n], buf[n:]
                elif (line.startswith(b"OK") or line.startswith(b"ERR ")) and pending:
                    err = pending.popleft()
                    if err:
                        assert line == b"OK PONG", line
                        out = err.encode() + b"\n"
                c.sendall(out)
        except (OSError, EOFError):
            pass
        try:
            c.shutdown(socket.SHUT_WR)
        except OSError:
            pass
