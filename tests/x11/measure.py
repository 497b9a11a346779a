#!/usr/bin/env python3
"""Figures for docs/client.md, "splatview": end-to-end latency from pointer
motion to the new image on screen (median, loopback) and frames per second
while dragging, on neghip and the WRF file, for the 24-bit and the 8-bit
visual.  One xdotool process drags for a few seconds, a motion event every
10 ms (xdotool's own sleep, no process start-up in between).

Latency of a motion event: from splatview receiving it (its -v log line
"motion") to the "shown frame" of the first RENDER sent after it, i.e. the
first frame that includes it: network, render, encode, inflate, dither and
the XShmPutImage.  Delivery from xdotool through the X server is not
included (well under a millisecond on one machine).

    python3 tests/x11/measure.py [seconds]
    python3 tests/x11/measure.py --compare OLD_SPLATD [runs] [seconds]

--compare: the 24-bit visual only, splatview against this tree's splatd
(SPLATD_BIN or bin/splatd) with its default JPEG 75 while dragging and with
-jpeg 0 (lossless), and against OLD_SPLATD (an older build, e.g. one
before TCP_NODELAY; a server without JPEG gets lossless frames) with -jpeg
0, alternating, `runs` times each (default 3): medians and ranges.
"""
import os
import statistics
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "e2e"))

import harness  # noqa: E402
import xharness  # noqa: E402

SCENES = {
    "neghip 64^3": "OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8; COLORMAP hot; "
                   "OPACITY 0 0 40 0 255 0.4; VIEW 30 20",
    "WRF QVAPOR 48x48x14": "OPEN wrf-python_ci_test_file.nc; VAR QVAPOR; COLORMAP rainbow; "
                           "VIEW 20 30",
}


def client_share(entries):
    """Median ms per frame spent in the client: FRAME header to its status
    line (payload and inflate) plus status line to frame on screen (dither
    or convert and put), and idle gaps between a reply and the next RENDER."""
    sends = [t for t, m in entries if m.split()[:2] == [">", "RENDER"]]
    frames, oks, after = [], [], False
    for t, m in entries:
        if m.startswith("< FRAME"):
            frames.append(t)
            after = True
        elif after and (m.startswith("< OK") or m.startswith("< ERR")):
            oks.append(t)
            after = False
    shown = [t for t, m in entries if m.startswith("shown frame")]
    n = min(len(sends), len(frames), len(oks), len(shown))
    inflate = statistics.median((oks[i] - frames[i]) * 1000 for i in range(n))
    display = statistics.median((shown[i] - oks[i]) * 1000 for i in range(n))
    gaps = [(sends[i + 1] - oks[i]) * 1000 for i in range(n - 1)]
    return inflate + display, statistics.median(gaps)


def render_frames(entries):
    """(time sent, time shown) of every RENDER that got a frame, in order:
    requests and status lines paired through a FIFO (replies come in
    request order), the status line's id to the frame's `shown frame` line.
    A RENDER LATEST answered `OK skipped` has no frame and is left out."""
    fifo, out, shown = [], [], {}
    for t, m in entries:
        if m.startswith("shown frame "):
            shown.setdefault(m.split()[2], t)
    for t, m in entries:
        if m.startswith("> "):
            fifo.append((t, m[2:]))
        elif (m.startswith("< OK") or m.startswith("< ERR ")) and fifo:
            ts, req = fifo.pop(0)
            w = m.split()
            if req.split()[0] == "RENDER" and len(w) >= 3 and w[1] == "OK" and w[2] in shown:
                out.append((ts, shown[w[2]]))
    return out


def analyse(entries, t_start, t_end):
    motions = [t for t, m in entries if m.startswith("motion") and t_start <= t <= t_end]
    renders = render_frames(entries)
    shown = [t for t, m in entries if m.startswith("shown frame")]
    # A motion is on screen with the frame of the first RENDER sent after it.
    lat = []
    for tm in motions:
        k = next((i for i, (ts, _) in enumerate(renders) if ts >= tm), None)
        if k is not None:
            lat.append((renders[k][1] - tm) * 1000)
    during = [t for t in shown if t_start <= t <= t_end]
    fps = (len(during) - 1) / (during[-1] - during[0]) if len(during) > 1 else 0
    return lat, fps, len(motions), len(during)


def settled(v, quiet=0.5, timeout=60):
    """The log after a drag once every request has its status line and
    nothing was logged for `quiet` s (a frame that arrived right behind
    another may never be shown on its own, so frames shown are not counted)."""
    import time
    deadline = time.time() + timeout
    while time.time() < deadline:
        e = v.entries()
        if any(m.startswith("release") for _, m in e) and len(v.sent(e)) == len(v.statuses(e)):
            time.sleep(quiet)
            if len(v.entries()) == len(e):
                return e
        time.sleep(0.1)
    raise AssertionError("splatview did not settle after the drag")


def run(depth, name, scene, seconds, binary=None, vargs=()):
    with xharness.Xvfb(depth) as x, harness.Server(binary=binary) as s:
        v = xharness.Viewer(x, s.port, list(vargs) + ["-e", scene])
        try:
            v.wait_idle()
            ix, iy, iw, ih = v.layout()["image"]
            cx, cy = ix + iw // 4, iy + ih // 2
            win = v.layout()["window"]
            n = int(seconds * 100)
            args = ["mousemove", "--window", win, cx, cy, "mousedown", 1]
            for k in range(1, n + 1):
                # a back-and-forth sweep: 200 px right and back, a little down
                dx = (k % 200) if (k // 200) % 2 == 0 else 200 - (k % 200)
                args += ["sleep", "0.01", "mousemove", "--window", win, cx + dx, cy + (k % 50)]
            args += ["mouseup", 1]
            n0 = len(v.entries())
            v.xdotool(*args)
            e = settled(v)
            drag = e[n0:]
            t0 = next(t for t, m in drag if m.startswith("motion"))
            t1 = next(t for t, m in drag if m.startswith("release"))
            lat, fps, nm, nf = analyse(e, t0, t1)
            oks = [m.split() for _, m in drag
                   if m.startswith("< OK ") and len(m.split()) == 5 and m.split()[2].isdigit()]
            render_ms = [float(w[3]) for w in oks]
            encode_ms = [float(w[4]) for w in oks]
            frames = [int(m.split()[7]) for _, m in drag if m.startswith("< FRAME")]
            share, gap = client_share(drag)
            return dict(visual="%d-bit" % depth, data=name, motions=nm, frames=nf, fps=fps,
                        client_ms=share, gap_ms=gap,
                        lat_median=statistics.median(lat), lat_p90=sorted(lat)[int(0.9 * len(lat))],
                        render_ms=statistics.median(render_ms), encode_ms=statistics.median(encode_ms),
                        kb=statistics.median(frames) / 1024)
        finally:
            v.stop()


def compare(old_bin, runs, seconds):
    configs = [("this splatd, JPEG 75 while dragging", None, []),
               ("this splatd, lossless (-jpeg 0)", None, ["-jpeg", "0"]),
               ("old splatd, lossless (-jpeg 0)", old_bin, ["-jpeg", "0"])]
    res = {}
    for _ in range(runs):
        for name, scene in SCENES.items():
            for label, binary, vargs in configs:
                res.setdefault((name, label), []).append(run(24, name, scene, seconds, binary, vargs))
    print("| data | server, frames | fps median (range) | latency median (ms, range) "
          "| latency p90 (ms, median) | render / encode ms (median) | KB/frame |")
    print("|---|---|---|---|---|---|---|")
    for (name, label), rs in res.items():
        fps = [r["fps"] for r in rs]
        lat = [r["lat_median"] for r in rs]
        print("| %s | %s | %.1f (%.1f-%.1f) | %.1f (%.1f-%.1f) | %.1f | %.1f / %.1f | %.0f |" % (
            name, label, statistics.median(fps), min(fps), max(fps), statistics.median(lat),
            min(lat), max(lat), statistics.median(r["lat_p90"] for r in rs),
            statistics.median(r["render_ms"] for r in rs), statistics.median(r["encode_ms"] for r in rs),
            statistics.median(r["kb"] for r in rs)))


def main():
    if len(sys.argv) > 2 and sys.argv[1] == "--compare":
        runs = int(sys.argv[3]) if len(sys.argv) > 3 else 3
        compare(sys.argv[2], runs, float(sys.argv[4]) if len(sys.argv) > 4 else 4.0)
        return
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 4.0
    rows = [run(d, n, sc, seconds) for d in (24, 8) for n, sc in SCENES.items()]
    print("| visual | data | motion events | frames | fps while dragging | latency median (ms) "
          "| latency p90 (ms) | server render ms (median) | KB/frame | client ms/frame "
          "| reply to next RENDER (ms) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print("| %(visual)s | %(data)s | %(motions)d | %(frames)d | %(fps).1f | %(lat_median).1f "
              "| %(lat_p90).1f | %(render_ms).1f | %(kb).0f | %(client_ms).2f | %(gap_ms).2f |" % r)


if __name__ == "__main__":
    main()
