#!/usr/bin/env python3
"""Playback figures for docs/client.md ("Playback"): splatview
at its default geometry (a 512x512 image) plays a series with loop on at
full speed (ANIMATE without fps) for a few seconds; the frames per second
shown are counted from its -v log ('play frame' lines), the server's own
rate from ANIMATE's OK.

    python3 tests/x11/measure_playback.py [seconds]
"""
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "e2e"))

import harness  # noqa: E402
import xharness  # noqa: E402


def measure(root, scene, seconds):
    with xharness.Xvfb(24) as x, harness.Server(data_root=root) as s:
        v = xharness.Viewer(x, s.port, ["-e", scene])
        try:
            v.wait_idle()
            win = v.layout()["window"]
            v.xdotool("key", "--window", win, "l")
            n0 = len(v.entries())
            v.xdotool("key", "--window", win, "space")
            time.sleep(seconds)
            v.xdotool("key", "--window", win, "space")
            v.wait(lambda e: "play off" in [m for _, m in e[n0:]], what="pause")
            e = v.entries()[n0:]
        finally:
            v.stop()
    frames = [t for t, m in e if m.startswith("play frame ")]
    shown = [t for t, m in e if m.startswith("shown frame ")]
    gaps = [b - a for a, b in zip(frames, frames[1:])]
    oks = [m for _, m in e if m.startswith("play ok ")]
    return dict(frames=len(frames), fps=(len(frames) - 1) / (frames[-1] - frames[0]),
                shown=len(shown), median_ms=1000 * statistics.median(gaps), server=oks[:2])


def main():
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 5.0
    root = tempfile.mkdtemp(prefix="splatview-playback-")
    try:
        subprocess.run([harness.tool("gen_demo"), os.path.join(root, "demo.nc")], check=True)
        subprocess.run([harness.tool("gen_series"), os.path.join(root, "series.nc"), "120", "64"],
                       check=True)
        for name, scene in (("demo T (8 steps)", "OPEN demo.nc; VAR T; VIEW 20 40"),
                            ("gen_series 120 x 64^3", "OPEN series.nc; VIEW 30 25")):
            r = measure(root, scene, seconds)
            print("%-24s %4d frames  %5.1f fps  median %5.1f ms  shown %d  %s"
                  % (name, r["frames"], r["fps"], r["median_ms"], r["shown"], r["server"]))
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
