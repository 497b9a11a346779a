#!/usr/bin/env python3
"""Figures for docs/measurements.md, "splatview on the remote path": splatview
rotating neghip at 512x512 against splatd through tests/tools/pace_proxy.py
(PaceProxy: a link of a given rate and round trip; default 20 Mbit/s, 20
ms), with JPEG while dragging (-jpeg 75) and without (-jpeg 0: zlib level
1, delta), alternating, `runs` times each.  One xdotool process drags for a
few seconds, a motion event every 10 ms.  Prints frames per second while
dragging (median and range over the runs), KB/frame, frames splatd skipped
(RENDER LATEST's `OK skipped`) and the last status line.

    python3 tests/x11/measure_remote.py [seconds] [Mbit/s] [round trip ms] [runs]
"""
import os
import statistics
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "e2e"))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "tools"))

import harness  # noqa: E402
import xharness  # noqa: E402
from measure import settled  # noqa: E402
from pace_proxy import PaceProxy  # noqa: E402

SCENE = "OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8; COLORMAP hot; OPACITY 0 0 40 0 255 0.4; VIEW 30 20"


def run(jpeg, seconds, mbit, rtt_ms):
    with xharness.Xvfb(24) as x, harness.Server() as s, PaceProxy(s.port, mbit, rtt_ms) as p:
        v = xharness.Viewer(x, p.port, ["-jpeg", str(jpeg), "-e", SCENE])
        try:
            v.wait_idle()
            ix, iy, iw, ih = v.layout()["image"]
            cx, cy = ix + iw // 4, iy + ih // 2
            win = v.layout()["window"]
            args = ["mousemove", "--window", win, cx, cy, "mousedown", 1]
            for k in range(1, int(seconds * 100) + 1):
                dx = (k % 200) if (k // 200) % 2 == 0 else 200 - (k % 200)
                args += ["sleep", "0.01", "mousemove", "--window", win, cx + dx, cy + (k % 50)]
            args += ["mouseup", 1]
            n0 = len(v.entries())
            v.xdotool(*args)
            e = settled(v)[n0:]
            t0 = next(t for t, m in e if m.startswith("motion"))
            t1 = next(t for t, m in e if m.startswith("release"))
            shown = [t for t, m in e if m.startswith("shown frame") and t0 <= t <= t1]
            sizes = [int(m.split()[7]) for t, m in e if m.startswith("< FRAME") and t0 <= t <= t1]
            status = [m for t, m in e if m.startswith("status ") and t <= t1]
            skipped = sum(1 for t, m in e if m == "< OK skipped" and t0 <= t <= t1)
            fps = (len(shown) - 1) / (shown[-1] - shown[0]) if len(shown) > 1 else 0
            return fps, statistics.median(sizes) / 1024, skipped, status[-1] if status else ""
        finally:
            v.stop()


def main():
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 4.0
    mbit = float(sys.argv[2]) if len(sys.argv) > 2 else 20.0
    rtt = float(sys.argv[3]) if len(sys.argv) > 3 else 20.0
    runs = int(sys.argv[4]) if len(sys.argv) > 4 else 3
    res = {75: [], 0: []}
    for _ in range(runs):
        for jpeg in (75, 0):
            res[jpeg].append(run(jpeg, seconds, mbit, rtt))
    print("| frames while dragging | link | fps median (range) | KB/frame (median) "
          "| skipped | last status line |")
    print("|---|---|---|---|---|---|")
    for jpeg in (75, 0):
        fps = [r[0] for r in res[jpeg]]
        print("| %s | %g Mbit/s, %g ms | %.1f (%.1f-%.1f) | %.1f | %d | `%s` |" % (
            "JPEG 75" if jpeg else "zlib 1", mbit, rtt, statistics.median(fps), min(fps), max(fps),
            statistics.median(r[1] for r in res[jpeg]), sum(r[2] for r in res[jpeg]),
            res[jpeg][-1][3][7:]))


if __name__ == "__main__":
    main()
