#!/usr/bin/env python3
"""A link emulator for tests and make bench: a TCP proxy between a client
and splatd that paces the server-to-client direction to a given rate and
adds a round-trip delay (docs/daemon.md "The remote path").

Model: a link of `rate` bits/s with a one-way delay of rtt/2 each way.
Server-to-client bytes are serialised at the rate (a byte leaves no earlier
than the link is free) and arrive rtt/2 after they leave; client-to-server
bytes only see the delay (requests are a few bytes).  The proxy reads what
the server sends as fast as it comes, so the server's socket does not
block: the queue, like a router's, is in the proxy.  That is what a long
fat link does to a frame: its bytes take size*8/rate to get through, and
the first of them rtt/2.

    python3 tests/tools/pace_proxy.py --listen 7001 --to 127.0.0.1:7000 \
        --mbit 20 --rtt-ms 20

or from python: `with PaceProxy(target_port, mbit=20, rtt_ms=20) as p:`
and connect to p.port.
"""
import argparse
import heapq
import socket
import threading
import time

CHUNK = 16384  # bytes per paced piece: 6.5 ms at 20 Mbit/s


class _Pipe:
    """One direction: reader thread stamps each chunk with its arrival time
    at the far end; writer thread delivers chunks at those times."""

    def __init__(self, src, dst, bits_per_s, delay_s):
        self.src, self.dst = src, dst
        self.rate = bits_per_s
        self.delay = delay_s
        self.link_free = 0.0
        self.queue = []  # (deliver_at, seq, bytes)
        self.seq = 0
        self.cv = threading.Condition()
        self.eof = False
        self.bytes = 0
        self.hold_until = 0.0
        self.threads = [threading.Thread(target=self._read, daemon=True),
                        threading.Thread(target=self._write, daemon=True)]
        for t in self.threads:
            t.start()

    def _read(self):
        try:
            while True:
                data = self.src.recv(CHUNK)
                if not data:
                    break
                now = time.monotonic()
                with self.cv:
                    start = max(now, self.link_free)
                    leave = start + (len(data) * 8.0 / self.rate if self.rate else 0.0)
                    self.link_free = leave
                    at = max(leave + self.delay, self.hold_until)
                    heapq.heappush(self.queue, (at, self.seq, data))
                    self.seq += 1
                    self.cv.notify()
        except OSError:
            pass
        with self.cv:
            self.eof = True
            self.cv.notify()

    def _write(self):
        try:
            while True:
                with self.cv:
                    while not self.queue and not self.eof:
                        self.cv.wait()
                    if not self.queue:
                        break
                    at, _, data = self.queue[0]
                    wait = at - time.monotonic()
                    if wait > 0:
                        self.cv.wait(wait)
                        continue
                    heapq.heappop(self.queue)
                    # Everything due goes in one write (a held burst
                    # arrives together, as TCP delivers it after a stall).
                    while self.queue and self.queue[0][0] <= time.monotonic():
                        data += heapq.heappop(self.queue)[2]
                self.dst.sendall(data)
                self.bytes += len(data)
        except OSError:
            pass
        try:
            self.dst.shutdown(socket.SHUT_WR)
        except OSError:
            pass


class PaceProxy:
    """Listens on an ephemeral loopback port (self.port); every accepted
    client gets its own paced connection to the target."""

    def __init__(self, target_port, mbit=20.0, rtt_ms=20.0, target_host="127.0.0.1",
                 listen_port=0):
        self.target = (target_host, target_port)
        self.rate = mbit * 1e6
        self.delay = rtt_ms / 2000.0
        self.lsock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.lsock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.lsock.bind(("127.0.0.1", listen_port))
        self.lsock.listen(16)
        self.port = self.lsock.getsockname()[1]
        self.socks = []
        self.pipes = []
        self.stopped = False
        self.thread = threading.Thread(target=self._accept, daemon=True)
        self.thread.start()

    def _accept(self):
        while not self.stopped:
            try:
                client, _ = self.lsock.accept()
            except OSError:
                return
            server = socket.create_connection(self.target)
            for s in (client, server):
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.socks += [client, server]
            # Down: the paced direction.  Up: requests, delay only.
            self.pipes.append(_Pipe(server, client, self.rate, self.delay))
            self.pipes.append(_Pipe(client, server, 0, self.delay))

    def hold_up(self, seconds):
        """Stalls the client-to-server direction: what the clients send in
        the next `seconds` is delivered at once when they are over (a
        stalled uplink: a lost segment retransmitted, TCP then delivering
        everything behind it in order)."""
        until = time.monotonic() + seconds
        for p in self.pipes[1::2]:
            with p.cv:
                p.hold_until = until

    def bytes_down(self):
        return sum(p.bytes for p in self.pipes[0::2])

    def close(self):
        self.stopped = True
        try:
            self.lsock.close()
        except OSError:
            pass
        for s in self.socks:
            try:
                s.close()
            except OSError:
                pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--listen", type=int, required=True)
    ap.add_argument("--to", required=True, help="host:port of splatd")
    ap.add_argument("--mbit", type=float, default=20.0)
    ap.add_argument("--rtt-ms", type=float, default=20.0)
    a = ap.parse_args()
    host, port = a.to.rsplit(":", 1)
    p = PaceProxy(int(port), a.mbit, a.rtt_ms, host, a.listen)
    print("pace_proxy: 127.0.0.1:%d -> %s at %g Mbit/s, %g ms round trip"
          % (p.port, a.to, a.mbit, a.rtt_ms), flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        p.close()


if __name__ == "__main__":
    main()
