#!/usr/bin/env python3
"""The remote path (figures, not pass/fail; docs/daemon.md "The remote path"):
frames per second and KB/frame for each frame format over emulated links
(tests/tools/pace_proxy.py: 20 Mbit/s with 20 ms round trip, 100 Mbit/s
with 5 ms) and loopback, at 512x512, for three things a user does:
- rotate: the walnut CT (128x96x114, head-sized), a new view every frame;
- step: the demo atmosphere (gen_demo), fixed camera, time steps 0..7;
- tf: the walnut, fixed camera, the opacity band edited every frame;
each with two requests in flight (the next view is sent before the last
frame has arrived).  Formats: zlib 1, jpeg 75, zlib 1 delta (when the
server knows them).  Then encode_ms (median, server-reported) per format
for WORKERS 1 1 and 2 1 on loopback.
Usage: bench_remote.py [splatd binary] [--frames N]"""
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "e2e"))
sys.path.insert(0, os.path.join(HERE, "..", "tools"))
from harness import Client, Server, shared, tool  # noqa: E402
from pace_proxy import PaceProxy  # noqa: E402

WALNUT = "OPEN walnut_128x96x114_uint16le.raw 128 96 114 uint16"
FORMATS = [("zlib1", "FORMAT rgb8 zlib 1"), ("jpeg75", "FORMAT rgb8 jpeg 75"),
           ("delta", "FORMAT rgb8 zlib 1 delta")]
LINKS = [("20Mbit/20ms", 20, 20), ("100Mbit/5ms", 100, 5), ("loopback", None, None)]


def read_reply(c):
    """One reply; returns (payload bytes of its FRAME or 0, status line)."""
    nbytes = 0
    while True:
        line = c.readline()
        if line.startswith("OK") or line.startswith("ERR "):
            return nbytes, line
        if line.startswith("FRAME "):
            n = int(line.split()[6])
            c.readexact(n)
            nbytes += n + len(line) + 1


def frames_rotate(i, rng):
    return ["VIEW %d 20" % (i * 6 % 360), "RENDER"]


def frames_step(i, rng):
    return ["TIME %d" % (i % 8), "RENDER"]


def frames_tf(i, rng):
    """The opacity band's ramp moved a little each frame (values as
    fractions of the range)."""
    lo, hi = rng
    f = 0.25 + 0.05 * (i % 6)
    v = [lo + (hi - lo) * x for x in (0.0, f, f + 0.1, 1.0)]
    return ["OPACITY %g 0 %g 0 %g 0.35 %g 0.6" % tuple(v), "RENDER"]


SCENES = [("rotate", WALNUT, frames_rotate), ("step", "OPEN demo.nc; VAR T", frames_step),
          ("tf", WALNUT, frames_tf)]


def run_scene(port, setup, fmt, frames_fn, nframes, in_flight=2):
    c = Client(port, timeout=120)
    for cmd in setup.split("; ") + ["SIZE 512 512", fmt]:
        _, st = read_reply_after(c, cmd)
        if not st.startswith("OK"):
            c.close()
            return None
    _, st = read_reply_after(c, "RANGE")
    rng = tuple(float(x) for x in st.split()[1:3])
    sent = 0
    done = 0
    sizes = []
    t0 = None

    def send_next():
        nonlocal sent
        c.send("".join(x + "\n" for x in frames_fn(sent, rng)))
        sent += 1

    for _ in range(in_flight):
        send_next()
    while done < nframes + 2:
        for _ in frames_fn(0, rng)[:-1]:
            read_reply(c)
        n, st = read_reply(c)
        if not st.startswith("OK"):
            c.close()
            raise RuntimeError("RENDER -> %s" % st)
        done += 1
        if done == 2:
            t0 = time.perf_counter()  # two warm-up frames
        elif done > 2:
            sizes.append(n)
        if sent < nframes + 2:
            send_next()
    dt = time.perf_counter() - t0
    c.close()
    return len(sizes) / dt, statistics.mean(sizes) / 1024.0


def read_reply_after(c, cmd):
    c.send(cmd + "\n")
    return read_reply(c)


def encode_figures(port):
    print("\nencode_ms (server-reported median of 20 frames, walnut 512x512, rotating):")
    print("%-8s %10s %10s" % ("format", "WORKERS 1", "WORKERS 2"))
    for name, fmt in FORMATS[:2]:
        row = []
        for w in (1, 2):
            c = Client(port, timeout=120)
            ok = True
            for cmd in (WALNUT, "SIZE 512 512", fmt, "WORKERS %d 1" % w):
                _, st = read_reply_after(c, cmd)
                ok = ok and st.startswith("OK")
            ms = []
            for i in range(20 if ok else 0):
                read_reply_after(c, "VIEW %d 20" % (i * 7))
                _, st = read_reply_after(c, "RENDER")
                ms.append(float(st.split()[3]))
            c.close()
            row.append("%10.2f" % statistics.median(ms) if ms else "%10s" % "n/a")
        print("%-8s %s" % (name, " ".join(row)))


def main():
    binary = None
    nframes = 40
    args = sys.argv[1:]
    if args and not args[0].startswith("--"):
        binary = args.pop(0)
    if "--frames" in args:
        nframes = int(args[args.index("--frames") + 1])
    root = tempfile.mkdtemp(prefix="splatd-bench-remote-")
    subprocess.run([tool("gen_demo"), os.path.join(root, "demo.nc")], check=True)
    with open(shared("walnut_128x96x114_uint16le.raw"), "rb") as f, \
            open(os.path.join(root, "walnut_128x96x114_uint16le.raw"), "wb") as g:
        g.write(f.read())
    with Server(binary=binary, data_root=root, args=["--log-level", "warn"]) as s:
        print("remote path, 512x512, two requests in flight, %d frames a run (median of the"
              " run's rate):" % nframes)
        print("%-12s %-7s %-7s %8s %9s" % ("link", "scene", "format", "fps", "KB/frame"))
        for lname, mbit, rtt in LINKS:
            for scene, setup, fn in SCENES:
                for fname, fmt in FORMATS:
                    if mbit is None:
                        r = run_scene(s.port, setup, fmt, fn, nframes)
                    else:
                        with PaceProxy(s.port, mbit=mbit, rtt_ms=rtt) as p:
                            r = run_scene(p.port, setup, fmt, fn, nframes)
                    if r is None:
                        print("%-12s %-7s %-7s %8s %9s" % (lname, scene, fname, "n/a", "n/a"))
                    else:
                        print("%-12s %-7s %-7s %8.1f %9.1f" % (lname, scene, fname, r[0], r[1]),
                              flush=True)
        encode_figures(s.port)
    shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
