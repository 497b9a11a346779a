#!/usr/bin/env python3
"""Time series (figures, not pass/fail; docs/daemon.md "Time series"):
ANIMATE's frames per second at 512x512 with 2 workers, on the demo file
(8 steps, 64x64x32) and a generated series (100 steps of 128^3, netCDF-4,
one deflated chunk a step: tests/tools/gen_series.c), with the pipelined
reader (the default: steps read ahead while one renders) and without it
(--prefetch-steps 0), same run; the read ms per step (prefetch's
read_ms_total / prefetch_steps_read), the render ms of a step, and the
memory the prefetch holds ahead (its depth x the step's decoded size) and
how much the accounted memory grew (the cache keeps shown steps too).  Each series is played once to warm nothing: a
fresh daemon per run, so every step is read from the file.
Usage: bench_animate.py [splatd binary]"""
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "e2e"))
from harness import Server, tool  # noqa: E402


def stats(c):
    return dict(l.split()[1:3] for l in c.ok("STATS")[0] if l.startswith("STAT "))


def play(binary, root, setup, steps, prefetch):
    args = ["--log-level", "warn", "--threads", "2"]
    if not prefetch:
        args += ["--prefetch-steps", "0"]
    with Server(binary=binary, data_root=root, args=args) as s:
        c = s.client()
        for cmd in setup:
            words = c.ok(cmd)[1].split()
        # OPEN/VAR reply: [path] var nx ny nz nt min max
        nx, ny, nz = (int(w) for w in words[-6:-3])
        step_bytes = nx * ny * nz * 5  # float value + validity byte
        for cmd in ("SIZE 512 512", "WORKERS 2 1"):
            c.ok(cmd)
        base = int(stats(c)["memory_accounted_bytes"])
        mon = s.client()
        peak = [base]
        done = threading.Event()

        def watch():
            while not done.is_set():
                peak[0] = max(peak[0], int(stats(mon)["memory_accounted_bytes"]))
                time.sleep(0.05)

        th = threading.Thread(target=watch)
        th.start()
        t0 = time.perf_counter()
        c.send("ANIMATE 1 %d\n" % (steps - 1))
        data, st = c.reply()
        wall = time.perf_counter() - t0
        done.set()
        th.join()
        st_after = stats(c)
        peak = peak[0]
        frames = int(st.split()[1]) if st.startswith("OK ") else 0
        # render ms of one step, read from the cache (warm)
        c.ok("TIME 0")
        _, _, rst = c.render()
        render_ms = float(rst.split()[2]) + float(rst.split()[3])
        read = int(st_after.get("prefetch_steps_read", "0"))
        # Read ms a step: the prefetch's mean; without it, what the last
        # frame waited for its step (it read it itself).
        read_ms = (float(st_after["read_ms_total"]) / read if read
                   else float(st_after["wait_for_data_ms"]))
        # What the prefetch keeps ahead: depth steps of the volume's size
        # (memory_accounted_bytes also grows by the steps already shown,
        # which the cache keeps up to --cache-mb: not the prefetch's).
        depth = int(st_after.get("prefetch_depth", "0"))
        return frames / wall, read_ms, render_ms, depth * step_bytes / 2**20, (peak - base) / 2**20


def main():
    binary = sys.argv[1] if len(sys.argv) > 1 else None
    root = tempfile.mkdtemp(prefix="splatd-bench-animate-")
    try:
        subprocess.run([tool("gen_demo"), os.path.join(root, "demo.nc")], check=True)
        t0 = time.time()
        subprocess.run([tool("gen_series"), os.path.join(root, "series.nc"), "100", "128"],
                       check=True)
        print("generated series.nc (100 x 128^3) in %.1f s" % (time.time() - t0))
        cases = [("demo T (8 x 64x64x32)", ["OPEN demo.nc", "VAR T"], 8),
                 ("series V (100 x 128^3)", ["OPEN series.nc"], 100)]
        print("ANIMATE at 512x512, 2 workers (fresh daemon each run: every step read from the file)")
        print("%-24s %-9s %8s %9s %10s %12s %10s" % ("series", "pipeline", "fps", "read_ms",
                                                    "render_ms", "prefetch_MB", "cache_MB+"))
        for name, setup, steps in cases:
            for prefetch in (False, True, False, True):  # alternated: the machine is shared
                fps, read_ms, render_ms, ahead_mb, grown_mb = play(binary, root, setup, steps,
                                                                   prefetch)
                print("%-24s %-9s %8.1f %9.2f %10.2f %12.1f %10.1f" % (
                    name, "on" if prefetch else "off", fps, read_ms, render_ms, ahead_mb,
                    grown_mb), flush=True)
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
