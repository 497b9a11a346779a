#!/usr/bin/env python3
"""Per-rank resident memory under `mpirun -np N splatd --mpi` (figures, not
pass/fail; docs/parallel.md, "Each rank reads its blocks"): a 256^3 uint8
brick of 27 balls (15% non-empty) in a scratch data root, WORKERS N 1 (one
worker per rank) and WORKERS 4 1, VmRSS of every rank (/proc/<pid>/status)
before the OPEN, after frames along one sheet axis, and after frames along
all three; with each rank reading its slabs, and with the ranks > 0 given
an empty --data-root so that rank 0 sends them the whole volume (the
broadcast this replaced); and with rank 0 only serving (--mpi-rank0
serve: the workers on ranks 1..N-1).  Also each rank's STAT read and held
bytes, its home slab (docs/parallel.md, "Rank 0 holds only its slabs"),
and the median STAT last_ms of the frames.  SPLATD_BIN picks the binary
(a build from before a change, for its figures beside the new ones).
Usage: bench_mpi_memory.py [nranks ...]   (default 1 2 4)"""
import math
import os
import shutil
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "e2e"))
from harness import Server  # noqa: E402
from test_mpi_daemon import MpiServer, _render, _stats  # noqa: E402
from test_mpi_reads import SplitRootServer  # noqa: E402

N = 256
NAME = "balls_256x256x256_uint8.raw"


def make_balls(path, n=N):
    """27 balls on a 3 x 3 x 3 grid, value 255 at the centre falling to 1
    at the surface; 0 outside (about 15% of the voxels inside)."""
    r = (0.15 * n ** 3 / (27 * 4.0 / 3.0 * math.pi)) ** (1.0 / 3.0)
    centres = [(n * (i + 0.5) / 3, n * (j + 0.5) / 3, n * (k + 0.5) / 3)
               for i in range(3) for j in range(3) for k in range(3)]
    with open(path, "wb") as f:
        for z in range(n):
            plane = bytearray(n * n)
            for cx, cy, cz in centres:
                dz = z + 0.5 - cz
                if abs(dz) >= r:
                    continue
                for y in range(int(cy - r), int(cy + r) + 1):
                    if not 0 <= y < n:
                        continue
                    dy = y + 0.5 - cy
                    w2 = r * r - dz * dz - dy * dy
                    if w2 <= 0:
                        continue
                    w = math.sqrt(w2)
                    row = y * n
                    for x in range(max(0, int(cx - w)), min(n, int(cx + w) + 1)):
                        d = math.sqrt((x + 0.5 - cx) ** 2 + dy * dy + dz * dz)
                        if d < r:
                            plane[row + x] = max(1, int(255 * (1 - d / r)))
            f.write(plane)


def rss_kb(pid):
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def ranks_rss(s):
    pids = s.ranks()
    return [rss_kb(pids[r]) for r in sorted(pids)]


def measure(np, root, workers, split=False, serve=False):
    cls = SplitRootServer if split else MpiServer
    kw = {"data_root": root, "args": ["--threads", "1", "--log-level", "warn"] +
          (["--mpi-rank0", "serve"] if serve else [])}
    empty = tempfile.mkdtemp(prefix="splatd-empty-") if split else None
    s = cls(np, empty, **kw) if split else cls(np, **kw)
    with s:
        c = s.client()
        time.sleep(0.3)
        before = ranks_rss(s)
        setup = ["OPEN %s %d %d %d uint8" % (NAME, N, N, N), "SIZE 512 512"]
        _render(c, setup, workers, "GAUSS", "30 20")
        ms = []
        for view in ("35 20", "40 25", "45 20", "30 25", "35 15"):   # the same axis
            _render(c, [], workers, "GAUSS", view)
            ms.append(float(_stats(c)["last_ms"]))
        one = ranks_rss(s)
        st1 = _stats(c) if np > 1 else {}
        st1["median_ms"] = sorted(ms)[len(ms) // 2]
        for view in ("110 10", "20 80"):   # the other two sheet axes
            _render(c, [], workers, "GAUSS", view)
        three = ranks_rss(s)
        st3 = _stats(c) if np > 1 else {}
    if empty:
        shutil.rmtree(empty, ignore_errors=True)
    return before, one, three, st1, st3


def main():
    nps = [int(a) for a in sys.argv[1:]] or [1, 2, 4]
    root = tempfile.mkdtemp(prefix="splatd-bench-mpi-")
    try:
        make_balls(os.path.join(root, NAME))
        whole_mb = N ** 3 * 5 / 2 ** 20
        print("volume %d^3 uint8: %.1f MB decoded (float + mask)" % (N, whole_mb))
        for np in nps:
            for workers in sorted({"%d 1" % max(np, 1), "4 1"}):
                modes = [(False, False), (True, False), (False, True)] if np > 1 else \
                    [(False, False)]
                for split, serve in modes:
                    b, o, t, st1, st3 = measure(np, root, workers, split, serve)
                    tag = "broadcast" if split else "rank 0 serving" if serve else "own slabs"
                    print("np %d WORKERS %s (%s): VmRSS MB per rank: idle %s | one axis %s | "
                          "three axes %s | %.1f ms/frame" % (
                              np, workers, tag, " ".join("%.0f" % (k / 1024) for k in b),
                              " ".join("%.0f" % (k / 1024) for k in o),
                              " ".join("%.0f" % (k / 1024) for k in t), st1["median_ms"]))
                    if np > 1:
                        print("    held MB one axis: %s; three axes: %s; read MB: %s" % (
                            " ".join("%.1f" % (int(st1["rank%d_volume_bytes" % r]) / 2 ** 20)
                                     for r in range(np)),
                            " ".join("%.1f" % (int(st3["rank%d_volume_bytes" % r]) / 2 ** 20)
                                     for r in range(np)),
                            " ".join("%.1f" % (int(st3["rank%d_read_bytes" % r]) / 2 ** 20)
                                     for r in range(np))))
                        # the home slabs the plans' counts come from (0: a
                        # binary from before them, or a rank sent the whole)
                        print("    home slab MB: %s" % " ".join(
                            "%.1f" % (int(st3.get("rank%d_home_bytes" % r, 0)) / 2 ** 20)
                            for r in range(np)))
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
