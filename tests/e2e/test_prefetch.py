"""Reading ahead in time (docs/daemon.md "Time series"): after TIME moves,
the next steps are read in the background, so stepping on waits for
nothing; checked with a reader slowed down on purpose
(SPLATD_TEST_READ_DELAY_MS), against the same steps read without it."""
import os
import shutil
import subprocess
import tempfile
import time

from harness import Server, tool

DELAY_MS = 150


def _series_root(steps=12, n=24):
    root = tempfile.mkdtemp(prefix="splatd-prefetch-")
    subprocess.run([tool("gen_series"), os.path.join(root, "series.nc"), str(steps), str(n)],
                   check=True)
    return root


def _stats(c):
    data, _ = c.ok("STATS")
    return dict(l.split()[1:3] for l in data if l.startswith("STAT "))


def test_stepping_forward_reads_ahead():
    root = _series_root()
    try:
        with Server(data_root=root) as plain:
            c = plain.client()
            c.ok("OPEN series.nc")
            want = {}
            for t in range(12):
                c.ok("TIME %d" % t)
                want[t] = c.ok("RANGE")[1]
        env = dict(os.environ, SPLATD_TEST_READ_DELAY_MS=str(DELAY_MS))
        with Server(data_root=root, env=env) as s:
            c = s.client()
            c.ok("OPEN series.nc")
            t0 = time.perf_counter()
            c.ok("TIME 1")  # read now: nothing was ahead yet
            first = (time.perf_counter() - t0) * 1000
            assert first >= DELAY_MS
            st = _stats(c)
            depth = int(st["prefetch_depth"])
            assert depth == 8, st
            # Give the prefetch time to read steps 2..9, then step through them.
            deadline = time.time() + 30
            while int(_stats(c)["prefetch_steps_read"]) < depth and time.time() < deadline:
                time.sleep(0.05)
            assert int(_stats(c)["prefetch_steps_read"]) == depth
            waits = []
            for t in range(2, 2 + depth):
                t0 = time.perf_counter()
                c.ok("TIME %d" % t)
                waits.append((time.perf_counter() - t0) * 1000)
                assert c.ok("RANGE")[1] == want[t]
            # Found decoded: no step waited for the slow reader.
            assert max(waits) < DELAY_MS / 2, waits
            st = _stats(c)
            assert float(st["read_ms"]) >= DELAY_MS
            assert float(st["read_ms_total"]) >= depth * DELAY_MS
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_prefetch_follows_direction_and_stops_with_the_file():
    root = _series_root()
    try:
        env = dict(os.environ, SPLATD_TEST_READ_DELAY_MS="40")
        with Server(data_root=root, env=env) as s:
            c = s.client()
            c.ok("OPEN series.nc")
            c.ok("TIME 11")
            c.ok("TIME 10")  # backwards: 9 .. 2 are read
            deadline = time.time() + 30
            while _stats(c)["prefetch_running"] == "1" and time.time() < deadline:
                time.sleep(0.05)
            read = int(_stats(c)["prefetch_steps_read"])
            assert read >= 8
            t0 = time.perf_counter()
            c.ok("TIME 5")
            assert (time.perf_counter() - t0) * 1000 < 30
            # A new OPEN while a prefetch runs: the old one stops, the daemon
            # stays well (the job holds the dataset until it ends).
            c.ok("TIME 4")
            c.ok("OPEN series.nc")
            c.ok("TIME 1")
            c.close()
            c2 = s.client()
            c2.ok("PING")
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_prefetch_steps_flag():
    """--prefetch-steps 0 reads nothing ahead; a value out of 0..8 is refused
    at start with the flag named."""
    from harness import splatd_bin
    root = _series_root()
    try:
        with Server(data_root=root, args=["--prefetch-steps", "0"]) as s:
            c = s.client()
            c.ok("OPEN series.nc")
            c.ok("TIME 1")
            c.ok("TIME 2")
            time.sleep(0.3)
            st = _stats(c)
            assert st["prefetch_steps_read"] == "0" and st["prefetch_running"] == "0", st
        for bad in ("9", "-1", "x"):
            p = subprocess.run([splatd_bin(), "--prefetch-steps", bad, "--data-root", root],
                               capture_output=True, text=True, timeout=10)
            assert p.returncode == 2 and "--prefetch-steps" in p.stderr, (bad, p.returncode,
                                                                         p.stderr)
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_a_full_cache_does_not_shrink_the_depth():
    """Steps already shown stay cached (evictable): once they fill the
    budget, reading ahead still gets its full depth (they are evicted for
    it), not one step."""
    root = _series_root(steps=40, n=32)
    try:
        # 32^3 steps are 160 KiB decoded: a 4 MiB budget holds ~25 of them.
        with Server(data_root=root, args=["--cache-mb", "4"]) as s:
            c = s.client()
            c.ok("OPEN series.nc")
            data, st = c.ok("ANIMATE 0 39")
            assert st.split()[0] == "40"
            stats = _stats(c)
            assert int(stats["memory_accounted_bytes"]) > 3 * 2 ** 20, stats
            c.ok("TIME 5")
            c.ok("TIME 6")
            assert _stats(c)["prefetch_depth"] == "8", _stats(c)
    finally:
        shutil.rmtree(root, ignore_errors=True)
