"""ANIMATE and STOP (docs/protocol.md, docs/daemon.md "Time series"): one
STEP line and one FRAME per step, each equal to TIME t + RENDER bit for bit;
any line stops it after the current frame; pacing to fps; a client that
never reads holds at most two frames; and with a slow reader the rate is
that of the slower of reading and rendering, not of their sum."""
import os
import shutil
import statistics
import subprocess
import tempfile
import time

from harness import Client, Server, tool


def _series_root(steps=16, n=32):
    root = tempfile.mkdtemp(prefix="splatd-animate-")
    subprocess.run([tool("gen_series"), os.path.join(root, "series.nc"), str(steps), str(n)],
                   check=True)
    subprocess.run([tool("gen_demo"), os.path.join(root, "demo.nc")], check=True)
    return root


def _frames(data):
    return [d for d in data if isinstance(d, tuple)]


def _check_against_time_render(s, setup, t0, t1, step):
    c = s.client()
    for cmd in setup:
        c.ok(cmd)
    data, st = c.ok("ANIMATE %d %d %d" % (t0, t1, step))
    steps = [int(l.split()[1]) for l in data if isinstance(l, str) and l.startswith("STEP ")]
    want_steps = list(range(t0, t1 + (1 if t1 >= t0 else -1), step if t1 >= t0 else -step))
    assert steps == want_steps, (steps, want_steps)
    frames = _frames(data)
    assert len(frames) == len(want_steps) and int(st.split()[0]) == len(frames)
    # Each STEP line comes right before its frame.
    kinds = ["S" if isinstance(d, str) else "F" for d in data]
    assert kinds == ["S", "F"] * len(frames), kinds
    ref = s.client()
    for cmd in setup:
        ref.ok(cmd)
    for t, f in zip(want_steps, frames):
        ref.ok("TIME %d" % t)
        _, px, _ = ref.render()
        assert f[2] == px, "step %d differs from TIME %d + RENDER" % (t, t)
    # The session is left at the last step.
    _, px, _ = c.render()
    assert px == frames[-1][2]
    return data


def test_animate_frames_equal_time_and_render():
    root = _series_root()
    try:
        with Server(data_root=root) as s:
            _check_against_time_render(s, ["OPEN series.nc", "SIZE 96 80", "VIEW 30 25"], 0, 15, 1)
            # Backwards, every third step, and delta frames (rebuilt by the harness).
            _check_against_time_render(s, ["OPEN series.nc", "SIZE 96 80", "FORMAT rgb8 zlib 1 delta"],
                                       14, 2, 3)
            data = _check_against_time_render(s, ["OPEN demo.nc", "VAR T", "SIZE 128 96",
                                                  "VIEW 0 60"], 0, 7, 1)
            dates = [l.split()[2] for l in data if isinstance(l, str) and l.startswith("STEP ")]
            assert dates[0] == "2026-01-01T00:00:00Z" and dates[1] == "2026-01-01T03:00:00Z"
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_a_line_stops_it_after_the_current_frame():
    root = _series_root()
    try:
        with Server(data_root=root) as s:
            c = s.client()
            c.ok("OPEN series.nc")
            c.ok("SIZE 64 64")
            c.send("ANIMATE 0 15 1 10\n")  # 10 fps: 1.6 s for all
            line = c.readline()
            assert line.startswith("STEP 0 "), line
            t_stop = time.perf_counter()
            c.send("STOP\n")
            data, st = c.reply()
            waited = time.perf_counter() - t_stop
            n = int(st.split()[1])
            # The frame in flight when STOP came (and no more), and soon.
            assert 1 <= n <= 3, (n, data)
            assert waited < 0.5, waited
            data, st2 = c.reply()
            assert st2 == "OK" and not data
            c.ok("PING")
            # Any other line stops it too, and is then answered.
            c.send("ANIMATE 0 15 1 10\n")
            c.readline()
            c.send("TIME 3\n")
            _, st = c.reply()
            assert int(st.split()[1]) < 16
            _, st = c.reply()
            assert st.startswith("OK 3 ")
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_pacing_to_fps():
    root = _series_root()
    try:
        with Server(data_root=root) as s:
            c = s.client()
            c.ok("OPEN series.nc")
            c.ok("SIZE 64 64")
            t0 = time.perf_counter()
            _, st = c.ok("ANIMATE 0 9 1 20")
            wall = time.perf_counter() - t0
            # Ten frames at 20 fps: the last starts 0.45 s after the first.
            assert 0.44 <= wall <= 1.5, wall
            frames, ms = st.split()
            assert int(frames) == 10 and float(ms) >= 440
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_a_client_that_never_reads_holds_at_most_two_frames():
    root = _series_root(steps=40, n=32)
    try:
        with Server(data_root=root) as s:
            stalled = Client(s.port)
            stalled.sock.setsockopt(__import__("socket").SOL_SOCKET,
                                    __import__("socket").SO_RCVBUF, 4096)
            for cmd in ("OPEN series.nc", "SIZE 1024 1024", "FORMAT rgb8 raw"):
                stalled.ok(cmd)
            frame = 1024 * 1024 * 3
            stalled.send("ANIMATE 0 39\n")  # and never read
            watcher = s.client()
            time.sleep(1.5)
            st1 = dict(l.split()[1:3] for l in watcher.ok("STATS")[0])
            time.sleep(1.0)
            st2 = dict(l.split()[1:3] for l in watcher.ok("STATS")[0])
            # Paced: no frame is made while two wait for the peer.
            assert st1["total_frames"] == st2["total_frames"], (st1["total_frames"],
                                                                st2["total_frames"])
            assert int(st2["output_queued_bytes"]) <= 2 * (frame + 100), st2["output_queued_bytes"]
            assert int(st2["total_frames"]) < 40
            stalled.close()
            time.sleep(0.3)
            watcher.ok("PING")
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_errors():
    root = _series_root()
    try:
        with Server(data_root=root) as s:
            c = s.client()
            c.err("ANIMATE 0 1", 409)
            c.ok("OPEN series.nc")
            for bad in ("ANIMATE 0 16", "ANIMATE -1 3", "ANIMATE 0 3 0", "ANIMATE 0 3 1 0",
                        "ANIMATE x 3", "ANIMATE 0 3 1 5000", "ANIMATE 0"):
                c.err(bad, 400)
            assert c.ok("STOP")[1] == ""
            c.ok("TIME 5")
            assert c.ok("RANGE")[1] == c.ok("RANGE")[1]
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_reading_overlaps_rendering():
    """A reader slowed to D ms a step (SPLATD_TEST_READ_DELAY_MS) and a
    frame that takes about as long to render: ANIMATE's time per frame is
    well under read + render, which a reader that waited for the renderer
    (or the reverse) cannot go below.  How close it comes to max(read,
    render) is a speed figure for make bench (bench_animate.py), not a
    pass/fail bound: on a loaded two-core machine under ASan the render
    alone varies by a third."""
    root = _series_root(steps=14, n=32)
    delay = 80
    try:
        env = dict(os.environ, SPLATD_TEST_READ_DELAY_MS=str(delay))
        with Server(data_root=root, env=env) as s:
            c = s.client()
            c.ok("OPEN series.nc")
            c.ok("RENDERER SLICE")
            # A frame size whose render (with encoding) takes about D ms.
            best = None
            for size in (128, 192, 256, 384, 512, 768, 1024):
                c.ok("SIZE %d %d" % (size, size))
                ms = []
                for _ in range(3):
                    _, _, st = c.render()
                    ms.append(float(st.split()[2]) + float(st.split()[3]))
                m = statistics.median(ms)
                best = (size, m)
                if m >= 0.6 * delay:
                    break
            size, render_ms = best
            c.ok("SIZE %d %d" % (size, size))
            c.ok("TIME 0")
            t0 = time.perf_counter()
            _, st = c.ok("ANIMATE 1 13")
            per_frame = (time.perf_counter() - t0) * 1000 / 13
            print("read %d ms, render %.1f ms at %d^2: %.1f ms a frame (sum %.1f)" % (
                delay, render_ms, size, per_frame, delay + render_ms))
            assert per_frame < 0.85 * (delay + render_ms), (per_frame, delay, render_ms)
            stats = dict(l.split()[1:3] for l in c.ok("STATS")[0])
            assert int(stats["prefetch_steps_read"]) >= 8
    finally:
        shutil.rmtree(root, ignore_errors=True)
