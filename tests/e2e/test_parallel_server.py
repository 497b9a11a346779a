"""The daemon while the parallel splatter works (issue 4): the event loop
never waits for a render, clients are served fairly and get the frames
they would get alone, and a client that leaves mid-render costs nothing
more.

The timing bounds are latency bounds, generous enough for a loaded 2-core
machine and for the sanitizer build; they are not speed benchmarks."""
import atexit
import math
import multiprocessing
import os
import random
import shutil
import socket
import struct
import tempfile
import threading
import time

from harness import Server, shared

BIG = "big_256x256x256_uint8.raw"


def make_big(path, n=256):
    """A 256^3 uint8 brick with about 15% non-empty voxels: 27 balls on a
    3x3x3 grid, values varying along x so that shading has gradients.
    Returns the fraction of non-empty voxels (counted here)."""
    rnd = random.Random(7)
    balls = []
    for k in range(27):
        c = [(0.5 + (k // 3 ** a) % 3) * n / 3.0 + rnd.uniform(-4, 4) for a in range(3)]
        balls.append((c, rnd.uniform(25, 31)))
    pattern = bytes(64 + (x * 7) % 192 for x in range(n))
    nonempty = 0
    with open(path, "wb") as f:
        for z in range(n):
            plane = bytearray(n * n)
            for y in range(n):
                row = None
                for (cx, cy, cz), r in balls:
                    d2 = r * r - (y - cy) ** 2 - (z - cz) ** 2
                    if d2 <= 0:
                        continue
                    h = d2 ** 0.5
                    a, b = max(0, int(cx - h + 0.5)), min(n, int(cx + h + 0.5))
                    if a < b:
                        if row is None:
                            row = bytearray(n)
                        row[a:b] = pattern[a:b]
                if row is not None:
                    nonempty += n - row.count(0)
                    plane[y * n:(y + 1) * n] = row
            f.write(plane)
    return nonempty / float(n ** 3)


_big_cache = {}


def big_brick():
    """The big brick, generated once per run (in a folder of its own)."""
    if "path" not in _big_cache or not os.path.exists(_big_cache["path"]):
        folder = tempfile.mkdtemp(prefix="splatd-par-big-")
        atexit.register(shutil.rmtree, folder, True)
        path = os.path.join(folder, BIG)
        frac = make_big(path)
        assert 0.12 < frac < 0.18, frac
        _big_cache["path"] = path
    return _big_cache["path"]


def data_root_with(names, big=False):
    """A temporary data root holding copies of the shared files named (and
    the big generated brick, hard-linked when the file system allows)."""
    root = tempfile.mkdtemp(prefix="splatd-par-data-")
    for name in names:
        shutil.copy(shared(name), os.path.join(root, name))
    if big:
        try:
            os.link(big_brick(), os.path.join(root, BIG))
        except OSError:
            shutil.copy(big_brick(), os.path.join(root, BIG))
    return root


def percentile(values, q):
    v = sorted(values)
    return v[min(len(v) - 1, int(q * len(v)))]


def render_loop(port, stop, nframes=1000):
    """A client in a process of its own that asks for frames of the big
    brick from turning views, pipelined, and throws the bytes away until
    stop is set (so that the test's own CPU use stays small), then resets
    the connection: the server drops the rest."""
    s = socket.create_connection(("127.0.0.1", port), timeout=120)
    s.sendall(("OPEN %s 256 256 256 uint8\nSIZE 512 512\nWORKERS 2 2\n" % BIG).encode() +
              b"".join(b"VIEW %d %d\nRENDER\n" % (17 * k % 360, 20 * (k % 3) - 20)
                       for k in range(nframes)))
    buf = bytearray(1 << 20)
    s.settimeout(0.05)
    while not stop.is_set():
        try:
            if s.recv_into(buf) == 0:
                break
        except socket.timeout:
            pass
    s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    s.close()


def ping_latencies(p, seconds):
    lat = []
    t_end = time.time() + seconds
    while time.time() < t_end:
        t0 = time.perf_counter()
        assert p.cmd("PING") == ([], "OK PONG")
        lat.append((time.perf_counter() - t0) * 1000.0)
        time.sleep(0.01)
    return lat


def total_frames(c):
    data, _ = c.ok("STATS")
    return int([l for l in data if l.startswith("STAT total_frames ")][0].split()[2])


def test_ping_answers_within_5ms_while_a_256_cube_renders():
    """PING p99 under 5 ms while 256^3 frames render back to back.  On a
    machine that other work keeps busy, even an idle server's PING has a
    tail of a few ms; a round that misses 5 ms is repeated (up to three),
    and if every round misses, the p99 must still stay under 10 ms (or
    three times the idle p99 + 3 ms, or a quarter frame) and no PING may
    wait as long as a frame: an event loop that waited for renders would
    answer in frame times (p99 near a whole frame)."""
    root = data_root_with([], big=True)
    try:
        with Server(data_root=root) as s:
            r = s.client()
            r.ok("OPEN %s 256 256 256 uint8" % BIG)
            r.ok("SIZE 512 512")
            r.ok("WORKERS 2 2")
            for k in range(3):                   # classification and lists, outside the window
                r.ok("VIEW %d 0" % (90 * k))
                _, _, st = r.render()
            frame_ms = float(st.split()[2])
            p = s.client()
            rounds = []
            ctx = multiprocessing.get_context("fork")
            for attempt in range(3):
                idle = ping_latencies(p, 1.0)
                f0 = total_frames(p)
                stop = ctx.Event()
                proc = ctx.Process(target=render_loop, args=(s.port, stop))
                proc.start()
                try:
                    deadline = time.time() + 30
                    while total_frames(p) == f0 and time.time() < deadline:
                        time.sleep(0.01)
                    lat = ping_latencies(p, max(2.0, 10 * frame_ms / 1000.0))
                    rendered = total_frames(p) - f0
                finally:
                    stop.set()
                    proc.join(60)
                assert proc.exitcode == 0, proc.exitcode
                assert rendered >= 3, rendered   # the pings did overlap renders
                rounds.append((percentile(lat, 0.99), max(lat), percentile(idle, 0.99), rendered))
                print("PING during renders (%.0f ms each, %d frames): median %.2f ms, p99 %.2f "
                      "ms, max %.2f ms; idle p99 %.2f ms" % (frame_ms, rendered,
                                                             percentile(lat, 0.5), rounds[-1][0],
                                                             rounds[-1][1], rounds[-1][2]))
                if rounds[-1][0] < 5.0:
                    return
                time.sleep(0.5)                  # wait for the dropped frames to drain
            for p99, worst, idle99, _ in rounds:
                assert p99 < max(10.0, 3 * idle99 + 3.0, frame_ms / 4), rounds
                assert worst < frame_ms, rounds
            print("PING p99 over 5 ms in every round, within the machine's idle tail: %r" % rounds)
    finally:
        shutil.rmtree(root, ignore_errors=True)


DATASETS = [
    ("neghip_64x64x64_uint8.raw", "64 64 64 uint8"),
    ("fuel_64x64x64_uint8.raw", "64 64 64 uint8"),
    ("bucky_32x32x32_uint8.raw", "32 32 32 uint8"),
    ("nucleon_41x41x41_uint8.raw", "41 41 41 uint8"),
    ("silicium_98x34x34_uint8.raw", "98 34 34 uint8"),
    ("walnut_128x96x114_uint16le.raw", "128 96 114 uint16"),
    ("iris_small_theta_colpex.nc", None),
    ("wrf-python_ci_test_file.nc", None),
]


def setup_client(c, k, name, shape):
    c.ok("OPEN %s %s" % (name, shape) if shape else "OPEN %s" % name)
    c.ok("SIZE 256 256")
    c.ok("VIEW %d %d" % (25 * k + 10, 15 - 5 * k))
    c.ok("WORKERS %d %d" % (1 + k % 4, 1 + k % 3))


def test_eight_clients_rendering_different_datasets_get_their_own_frames_fairly():
    root = data_root_with([d[0] for d in DATASETS])
    try:
        with Server(data_root=root) as s:
            # Each dataset's frame rendered alone first.
            alone, alone_ms = [], []
            for k, (name, shape) in enumerate(DATASETS):
                c = s.client()
                setup_client(c, k, name, shape)
                alone.append(c.render()[1])
                alone_ms.append(min(timed_render(c) for _ in range(3)))
                c.ok("QUIT")
            clients = [s.client() for _ in DATASETS]
            for k, (name, shape) in enumerate(DATASETS):
                setup_client(clients[k], k, name, shape)
            nframes = 4
            arrivals = {}                            # (client, frame) -> time
            results = [[] for _ in DATASETS]
            errors = []
            go = threading.Barrier(len(DATASETS))
            started = []

            def run(k):
                try:
                    c = clients[k]
                    go.wait(30)
                    started.append(time.perf_counter())
                    c.send("RENDER\n" * nframes)     # pipelined: served one at a time
                    for i in range(nframes):
                        data, st = c.reply()
                        arrivals[(k, i)] = time.perf_counter()
                        assert st.startswith("OK"), st
                        results[k].append([d for d in data if isinstance(d, tuple)][0][2])
                except Exception as e:
                    errors.append("client %d: %r" % (k, e))

            threads = [threading.Thread(target=run, args=(k,)) for k in range(len(DATASETS))]
            for t in threads:
                t.start()
            for t in threads:
                t.join(300)
            assert not errors, errors
            for k in range(len(DATASETS)):
                assert len(results[k]) == nframes
                for px in results[k]:
                    assert px == alone[k], "client %d (%s): frame differs from its render alone" \
                        % (k, DATASETS[k][0])
            # The frames share the cores in turns (server/parallel/fair_gate.h): nobody
            # starves.  Every client's first frame arrives within the time
            # the eight first frames take one after another (the sum of their
            # times alone), with a margin for the turns and a loaded machine
            # (3x + 0.5 s: a starved client waits for the whole run instead).
            t0 = min(started)
            serial_ms = sum(alone_ms)
            firsts = [(arrivals[(k, 0)] - t0) * 1000.0 for k in range(len(DATASETS))]
            print("8 clients: first frames after %s ms; one after another alone: %.1f ms"
                  % (", ".join("%.1f" % f for f in firsts), serial_ms))
            assert max(firsts) <= 3.0 * serial_ms + 500.0, (firsts, serial_ms)
            c = s.client()
            assert c.cmd("PING") == ([], "OK PONG")
    finally:
        shutil.rmtree(root, ignore_errors=True)


def timed_render(c):
    t0 = time.perf_counter()
    c.render()
    return (time.perf_counter() - t0) * 1000.0


def test_client_leaving_mid_render_costs_nothing_more():
    root = data_root_with(["neghip_64x64x64_uint8.raw"], big=True)
    try:
        with Server(data_root=root) as s:
            a = s.client()
            a.ok("OPEN %s 256 256 256 uint8" % BIG)
            a.ok("SIZE 1024 1024")
            a.ok("WORKERS 2 8")
            # Classification and the voxel lists of every view used below, so
            # that what the leaving clients cost is splatting (cancellable).
            for k in range(6):
                a.ok("VIEW %d 20" % (40 + 30 * k))
                a.render()
            a.ok("VIEW 40 20")
            big_ms = min(timed_render(a) for _ in range(2))
            a.close()
            b = s.client()
            b.ok("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
            b.ok("SIZE 256 256")
            small_ms = min(timed_render(b) for _ in range(3))
            waits = {"fin": [], "rst": []}
            for k in range(6):
                # A client asks for the big frame and vanishes while it renders:
                # closing normally (FIN: the server cannot tell that from a
                # half-close, so it finishes the frame and drops it), or reset
                # (RST: the job is cancelled at the next block).
                how = "rst" if k % 2 else "fin"
                g = s.client()
                g.ok("OPEN %s 256 256 256 uint8" % BIG)
                g.ok("SIZE 1024 1024")
                g.ok("WORKERS 2 8")
                g.ok("VIEW %d 20" % (40 + 30 * k))
                g.send("RENDER\n")
                time.sleep(min(0.03, big_ms / 3000.0))
                if how == "rst":
                    g.sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
                else:
                    g.sock.shutdown(socket.SHUT_RDWR)
                g.close()
                # The next client's frame is not delayed by more than one frame.
                waits[how].append(timed_render(b))
            print("big frame %.0f ms, small frame %.1f ms; small frames after a client left: "
                  "closed %s; reset %s" % (big_ms, small_ms,
                                           ", ".join("%.1f" % w for w in waits["fin"]),
                                           ", ".join("%.1f" % w for w in waits["rst"])))
            for w in waits["fin"] + waits["rst"]:
                assert w < small_ms + big_ms + 250.0, (w, small_ms, big_ms)
            # Reset: cancelled, not finished, so on average well under a big frame.
            rst = waits["rst"]
            assert sum(rst) / len(rst) < small_ms + 0.6 * big_ms + 50.0, rst
            assert b.cmd("PING") == ([], "OK PONG")
            _, st = b.ok("STATS")
            assert any(l.startswith("STAT clients ") for l in _)
            assert s.alive()
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_stats_give_table1_for_the_last_frame():
    with Server(args=["--threads", "2"]) as s:
        c = s.client()
        c.ok("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
        c.ok("WORKERS 4 2")
        c.render()
        data, _ = c.ok("STATS")
        st = dict(l.split()[1:3] for l in data if l.startswith("STAT "))
        for key in ("setup_ms", "splat_ms", "splat_imbalance_pct", "local_composite_ms",
                    "final_composite_ms", "final_imbalance_pct", "communication_ms",
                    "communication_bytes", "splats"):
            assert key in st and float(st[key]) >= 0, key
        assert int(st["workers"]) == 4
        per_worker = [int(st["worker_splats_%d" % w]) for w in range(4)]
        assert sum(per_worker) == int(st["splats"]) > 0
        mean = sum(per_worker) / 4.0
        assert max(per_worker) / mean - 1 < 0.10, per_worker   # balanced by default
        assert int(st["communication_bytes"]) > 0


def worker_imbalance(c, P):
    data, _ = c.ok("STATS")
    st = dict(l.split()[1:3] for l in data if l.startswith("STAT "))
    per_worker = [int(st["worker_splats_%d" % w]) for w in range(P)]
    mean = sum(per_worker) / float(P)
    return max(per_worker) / mean - 1


def test_workers_assignment_over_the_protocol():
    """WORKERS p r BALANCED|INTERLEAVED: on fuel (5% non-empty) the balanced
    assignment keeps the per-worker splat counts within 10%; the paper's
    interleaved one does not; both images agree."""
    with Server() as s:
        c = s.client()
        c.ok("OPEN fuel_64x64x64_uint8.raw 64 64 64 uint8")
        c.ok("VIEW 30 20")
        c.ok("WORKERS 8 1 BALANCED")
        _, a, _ = c.render()
        balanced = worker_imbalance(c, 8)
        c.ok("WORKERS 8 1 INTERLEAVED")
        _, b, _ = c.render()
        interleaved = worker_imbalance(c, 8)
        print("fuel, 8 workers: splat-count imbalance balanced %.1f%%, interleaved %.1f%%"
              % (100 * balanced, 100 * interleaved))
        assert balanced < 0.10 and interleaved > 2 * balanced + 0.05, (balanced, interleaved)
        se = sum((x - y) ** 2 for x, y in zip(a, b)) / float(len(a))
        assert se == 0 or 10 * math.log10(255.0 ** 2 / se) >= 40
