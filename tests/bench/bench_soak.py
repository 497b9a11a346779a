#!/usr/bin/env python3
"""Soak (figures, not pass/fail; exit 1 only if a reply was wrong):
200 clients x 1000 mixed commands each against one daemon: metadata,
setters, small renders, histograms, listings, deliberate bad input (whose
ERR is the expected answer), reconnects.  Prints the latency per command
kind (p50, p99 at the client, wall clock), the unexpected errors (must be
0), and the daemon's RSS after warm-up (the first 10% of each client's
commands) and at the end (growth must stay under 5%).

Usage: bench_soak.py [splatd binary] [--clients N] [--commands N]"""
import argparse
import os
import random
import sys
import threading
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "e2e"))
from harness import Client, Server  # noqa: E402

VOLUMES = [
    "OPEN bucky_32x32x32_uint8.raw 32 32 32 uint8",
    "OPEN nucleon_41x41x41_uint8.raw 41 41 41 uint8",
    "OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8",
    "OPEN wrf-python_ci_test_file.nc",
]

# (kind, weight, command maker, expected status prefix)
MIX = [
    ("PING", 20, lambda r: "PING", "OK PONG"),
    ("VIEW", 15, lambda r: "VIEW %d %d" % (r.randrange(360), r.randrange(-89, 90)), "OK"),
    ("RENDER", 15, lambda r: "RENDER", "OK"),
    ("RANGE", 8, lambda r: "RANGE", "OK"),
    ("HISTOGRAM", 6, lambda r: "HISTOGRAM %d" % r.choice([8, 16, 64]), "OK"),
    ("STATS", 5, lambda r: "STATS", "OK"),
    ("INFO", 4, lambda r: "INFO", "OK"),
    ("COLORMAP", 4, lambda r: "COLORMAP %s" % r.choice(["gray", "hot", "rainbow"]), "OK"),
    ("LIST", 3, lambda r: "LIST", "OK"),
    ("SIZE", 3, lambda r: "SIZE %d %d" % (r.choice([32, 64, 96]), r.choice([32, 64])), "OK"),
    ("OPEN", 3, lambda r: r.choice(VOLUMES), "OK"),
    ("BAD", 8, lambda r: r.choice(["SIZE 1 1", "NOSUCH", "VIEW a b", "OPEN ../etc/passwd",
                                   "TIME -1", "HISTOGRAM 0", "OPEN missing.nc"]), "ERR"),
    ("RECONNECT", 1, None, None),
]


def pct(xs, p):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(p / 100.0 * len(xs)))] if xs else float("nan")


def rss_kb(pid):
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("binary", nargs="?")
    ap.add_argument("--clients", type=int, default=200)
    ap.add_argument("--commands", type=int, default=1000)
    a = ap.parse_args()
    kinds = [m[0] for m in MIX]
    weights = [m[1] for m in MIX]
    lat = {k: [] for k in kinds}
    unexpected = []
    lock = threading.Lock()
    warm = threading.Barrier(a.clients + 1)
    with Server(binary=a.binary, args=["--log-level", "warn", "--max-clients",
                                        str(a.clients + 16)]) as s:

        def setup(c, r):
            c.ok(r.choice(VOLUMES))
            c.ok("SIZE 64 64")

        def client(k):
            r = random.Random(k)
            c = Client(s.port, timeout=120)
            mine = {kk: [] for kk in kinds}
            bad = []
            try:
                setup(c, r)
                for i in range(a.commands):
                    if i == a.commands // 10:
                        warm.wait(600)
                    kind = r.choices(kinds, weights)[0]
                    if kind == "RECONNECT":
                        c.cmd("QUIT")
                        c.close()
                        c = Client(s.port, timeout=120)
                        setup(c, r)
                        continue
                    m = MIX[kinds.index(kind)]
                    line = m[2](r)
                    t0 = time.perf_counter()
                    data, status = c.cmd(line)
                    mine[kind].append((time.perf_counter() - t0) * 1e3)
                    if not status.startswith(m[3]):
                        bad.append("%s -> %s" % (line, status))
                c.cmd("QUIT")
            except Exception as e:  # a dropped connection is an error too
                bad.append("client %d: %r" % (k, e))
                try:
                    warm.abort()
                except threading.BrokenBarrierError:
                    pass
            finally:
                c.close()
            with lock:
                for kk in kinds:
                    lat[kk].extend(mine[kk])
                unexpected.extend(bad)

        t0 = time.time()
        threads = [threading.Thread(target=client, args=(k,)) for k in range(a.clients)]
        for t in threads:
            t.start()
        try:
            warm.wait(600)
            rss_warm = rss_kb(s.proc.pid)
        except threading.BrokenBarrierError:
            rss_warm = rss_kb(s.proc.pid)
        for t in threads:
            t.join()
        wall = time.time() - t0
        rss_end = rss_kb(s.proc.pid)
        total = sum(len(v) for v in lat.values())
        print("soak: %d clients x %d commands = %d requests in %.1f s (%.0f/s)"
              % (a.clients, a.commands, total, wall, total / wall))
        for kk in kinds:
            if lat[kk]:
                print("soak_latency_ms %-9s n %6d p50 %7.3f p99 %8.3f max %8.3f"
                      % (kk, len(lat[kk]), pct(lat[kk], 50), pct(lat[kk], 99), max(lat[kk])))
        every = [x for v in lat.values() for x in v]
        print("soak_latency_ms all       n %6d p50 %7.3f p99 %8.3f" % (len(every), pct(every, 50),
                                                                       pct(every, 99)))
        growth = (rss_end - rss_warm) / rss_warm * 100 if rss_warm else float("nan")
        print("soak_rss_mb after warm-up %.1f, at the end %.1f: growth %.1f%% (target < 5%%)"
              % (rss_warm / 1024, rss_end / 1024, growth))
        print("soak_unexpected_errors %d" % len(unexpected))
        for u in unexpected[:10]:
            print("  " + u)
        return 1 if unexpected else 0


if __name__ == "__main__":
    sys.exit(main())
