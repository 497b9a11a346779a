"""Hostile clients (issue: "make the daemon hold under hostile use"): one
client must not stall or starve the others, hold the renderer for minutes,
pin memory past the flags, lock everyone out with silent sockets, spin the
daemon when descriptors run out, or guess the token quickly.

Each test reproduces one of the attacks and asserts the bound the daemon
keeps (docs/daemon.md, "Hostile clients"; docs/splatd.1, MEMORY).
"""
import os
import shutil
import signal
import socket
import struct
import subprocess
import tempfile
import threading
import time

from harness import SHARED_DATA, Client, ProtocolError, Server

SANITIZED = os.environ.get("SPLATD_SANITIZED") == "1"
# ASan+UBSan builds run the same work 2-4x slower: bounds on time scale.
SLOW = 3.0 if SANITIZED else 1.0


def stat(c, name):
    data, status = c.cmd("STATS")
    assert status.startswith("OK"), status
    for line in data:
        parts = line.split()
        if parts[:2] == ["STAT", name]:
            return float(parts[2])
    raise AssertionError("no STAT %s in %r" % (name, data))


def proc_status(pid, field):
    """A /proc/<pid>/status field in kB (VmRSS, VmHWM)."""
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    raise AssertionError(field)


def cpu_seconds(pid):
    with open("/proc/%d/stat" % pid) as f:
        fields = f.read().rsplit(")", 1)[1].split()
    ticks = os.sysconf("SC_CLK_TCK")
    return (int(fields[11]) + int(fields[12])) / ticks   # utime + stime


def big_slice(c):
    """A 4096x4096 SLICE frame of neghip: pixel samples just under the
    default per-frame work limit, about 10-30 s of one core."""
    c.ok("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
    c.ok("RENDERER SLICE")
    c.ok("SIZE 4096 4096")
    c.ok("QUALITY 0.25")
    c.ok("ZOOM 1.5")


def wait_frames_running(c, want, timeout):
    """Polls STAT frames_running until it equals want; returns the seconds
    it took, or None."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout:
        if stat(c, "frames_running") == want:
            return time.perf_counter() - t0
        time.sleep(0.01)
    return None


def test_small_frame_is_not_held_behind_a_4096_slice_render_and_the_slice_stops_on_disconnect():
    with Server() as s:
        small = s.client()
        small.ok("OPEN bucky_32x32x32_uint8.raw 32 32 32 uint8")
        small.ok("SIZE 64 64")
        small.render()
        alone = []
        for _ in range(5):
            t0 = time.perf_counter()
            small.render()
            alone.append((time.perf_counter() - t0) * 1000)
        big = s.client()
        big_slice(big)
        big.send("RENDER\n")
        watcher = s.client()
        assert wait_frames_running(watcher, 1, 10) is not None, "the big frame never started"
        time.sleep(0.3)
        waits = []
        for _ in range(10):
            t0 = time.perf_counter()
            small.render()
            waits.append((time.perf_counter() - t0) * 1000)
        queue_ms = stat(small, "queue_ms")
        print("64x64 frame alone %.1f ms (median), behind a 4096x4096 SLICE: median %.1f ms, "
              "worst %.1f ms; queue_ms %.2f" % (sorted(alone)[2], sorted(waits)[5], max(waits),
                                                queue_ms))
        assert max(waits) < 200 * SLOW, waits
        assert stat(watcher, "frames_running") == 1, "the big frame ended early"
        # The big frame's client leaves (a reset: a FIN alone is a half-close,
        # after which the client may still read its frame): the frame stops
        # within ~100 ms.
        big.sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        t_close = time.perf_counter()
        big.close()
        took = wait_frames_running(watcher, 0, 10)
        assert took is not None, "the SLICE frame went on after its client left"
        print("SLICE stopped %.0f ms after its client left" % (took * 1000))
        assert took < 0.2 * SLOW, took
        del t_close
        assert watcher.cmd("PING") == ([], "OK PONG")


def test_sigterm_stops_a_long_render_at_once():
    s = Server().start()
    try:
        big = s.client()
        big_slice(big)
        big.send("RENDER\n")
        watcher = s.client()
        assert wait_frames_running(watcher, 1, 10) is not None
        time.sleep(0.2)
        t0 = time.perf_counter()
        s.proc.send_signal(signal.SIGTERM)
        rc = s.proc.wait(30)
        took = time.perf_counter() - t0
        print("SIGTERM during a 4096x4096 SLICE frame: exit %d after %.0f ms" % (rc, took * 1000))
        assert rc == 0, s.log()
        assert took < 1.0 * SLOW, took
        log = s.log()
        for bad in ("AddressSanitizer", "runtime error:", "LeakSanitizer"):
            assert bad not in log, log[-4000:]
    finally:
        s.stop()
        shutil.rmtree(s.tmp, ignore_errors=True)


def test_frame_over_the_work_limit_is_refused_with_the_limit():
    with Server() as s:
        c = s.client()
        c.ok("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
        c.ok("SIZE 64 64")
        _, before, _ = c.render()
        c.ok("RENDERER SLICE")
        c.ok("SIZE 4096 4096")
        t0 = time.perf_counter()
        status = c.err("RENDER", 413)
        assert "--max-frame-work" in status and "1e+09" in status, status
        assert time.perf_counter() - t0 < 1.0 * SLOW
        # The state is as it was: the small frame is unchanged.
        c.ok("RENDERER SPLAT")
        c.ok("SIZE 64 64")
        assert c.render()[1] == before
    # The flag raises (or lowers) the limit.
    with Server(args=["--max-frame-work", "1e7"]) as s:
        c = s.client()
        c.ok("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
        c.ok("RENDERER SLICE")
        c.ok("SIZE 512 512")
        assert "1e+07" in c.err("RENDER", 413)
        c.ok("SIZE 128 128")
        c.render()


def write_raw(path, n, seed):
    """An n^3 uint8 brick with a ball whose value depends on seed."""
    import array
    a = array.array("B", bytes(n * n * n))
    r2 = (n * 0.4) ** 2
    c = (n - 1) / 2.0
    i = 0
    for z in range(n):
        for y in range(n):
            dy2 = (y - c) ** 2 + (z - c) ** 2
            for x in range(n):
                if (x - c) ** 2 + dy2 < r2:
                    a[i] = 50 + (seed * 17) % 200
                i += 1
    with open(path, "wb") as f:
        a.tofile(f)


def test_memory_budget_counts_volumes_held_by_sessions():
    n = 160                       # 4 MB of uint8 -> 20.5 MB decoded (float + valid byte)
    budget_mb = 96
    vol_mb = n ** 3 * 5 / 2 ** 20
    root = tempfile.mkdtemp(prefix="splatd-mem-")
    try:
        write_raw(os.path.join(root, "v0.raw"), n, 0)
        for k in range(1, 10):
            shutil.copy(os.path.join(root, "v0.raw"), os.path.join(root, "v%d.raw" % k))
        with Server(data_root=root, args=["--cache-mb", str(budget_mb)]) as s:
            base_kb = proc_status(s.proc.pid, "VmRSS")
            clients = [s.client() for _ in range(10)]
            opened, refused = 0, 0
            for k, c in enumerate(clients):
                data, status = c.cmd("OPEN v%d.raw %d %d %d uint8" % (k, n, n, n))
                if status.startswith("OK"):
                    opened += 1
                    c.ok("SIZE 128 128")
                    data, status = c.cmd("RENDER")
                    if status.startswith("ERR 413"):
                        refused += 1
                else:
                    assert status.startswith("ERR 413"), status
                    assert "budget" in status, status
                    refused += 1
            watcher = s.client()
            accounted = stat(watcher, "memory_accounted_bytes")
            budget = stat(watcher, "cache_budget_bytes")
            peak_kb = proc_status(s.proc.pid, "VmHWM")
            margin_mb = 64            # code, frames, per-connection buffers, allocator slack
            print("10 clients on 10 volumes of %.1f MB, budget %d MB: %d opened, %d refused; "
                  "accounted %.1f MB; RSS at start %.1f MB, peak %.1f MB (bound %.1f MB)"
                  % (vol_mb, budget_mb, opened, refused, accounted / 2 ** 20, base_kb / 1024,
                     peak_kb / 1024, base_kb / 1024 + budget_mb + margin_mb))
            assert accounted <= budget
            assert opened >= 2 and refused >= 1, (opened, refused)
            if not SANITIZED:     # ASan's quarantine and shadow memory are not ours
                assert peak_kb / 1024 <= base_kb / 1024 + budget_mb + margin_mb, peak_kb
            # A client that closes its dataset frees room for another.
            for c in clients:
                c.close()
            time.sleep(0.3)
            late = s.client()
            late.ok("OPEN v9.raw %d %d %d uint8" % (n, n, n))
            late.render()
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_idle_and_half_line_connections_are_closed():
    with Server(args=["--idle-timeout", "2", "--line-timeout", "1"]) as s:
        silent = s.client()
        half = s.client()
        half.send("PIN")                    # never finished
        active = s.client()
        t0 = time.perf_counter()
        closed = {}
        while time.perf_counter() - t0 < 4.5 and len(closed) < 2:
            assert active.cmd("PING") == ([], "OK PONG")
            for name, c in (("silent", silent), ("half", half)):
                if name in closed:
                    continue
                c.sock.settimeout(0.05)
                try:
                    chunk = c.sock.recv(4096)
                except socket.timeout:
                    continue
                c.buf += chunk
                if not chunk or b"\n" in c.buf:
                    closed[name] = (time.perf_counter() - t0, c.buf.decode())
            time.sleep(0.2)
        print("closed: %r" % closed)
        assert "half" in closed and closed["half"][0] < 3.0, closed
        assert "ERR 400" in closed["half"][1] and "line" in closed["half"][1]
        assert "silent" in closed and 1.5 < closed["silent"][0] < 4.5, closed
        assert "idle" in closed["silent"][1]
        assert silent.closed_by_server(3) and half.closed_by_server(3)
        assert active.cmd("PING") == ([], "OK PONG")      # an active client stays
        assert stat(active, "timeouts_idle") >= 1 and stat(active, "timeouts_line") >= 1


def test_silent_sockets_at_the_client_cap_give_way_to_a_new_client():
    with Server(args=["--max-clients", "4", "--idle-timeout", "4"]) as s:
        squatters = [socket.create_connection(("127.0.0.1", s.port)) for _ in range(4)]
        time.sleep(0.2)
        c = Client(s.port, timeout=10)
        assert c.readline().startswith("ERR 503")       # full, nobody silent long enough yet
        c.close()
        time.sleep(2.3)                                  # half the idle timeout
        c = Client(s.port, timeout=10)
        assert c.cmd("PING") == ([], "OK PONG")
        assert stat(c, "evicted_idle") == 1
        c.close()
        for q in squatters:
            q.close()


def test_descriptor_exhaustion_pauses_accepting_without_spinning():
    limit = 40
    s = Server()
    cmd = ["prlimit", "--nofile=%d:%d" % (limit, limit), "--"] + s.command_line()
    s.command_line = lambda: cmd
    with s:
        held = []
        try:
            for _ in range(limit + 20):
                held.append(socket.create_connection(("127.0.0.1", s.port), timeout=2))
        except OSError:
            pass
        time.sleep(0.5)
        cpu0, log0 = cpu_seconds(s.proc.pid), s.log().count("accept failed")
        time.sleep(3.0)
        cpu = cpu_seconds(s.proc.pid) - cpu0
        lines = s.log().count("accept failed") - log0
        print("descriptors exhausted (limit %d, %d sockets): %.2f s CPU in 3 s, %d log lines"
              % (limit, len(held), cpu, lines))
        assert cpu < 0.3 * SLOW, cpu
        assert lines <= 12, lines
        for h in held:
            h.close()
        time.sleep(0.6)
        c = Client(s.port, timeout=10)
        assert c.cmd("PING") == ([], "OK PONG")           # it recovers by itself
        assert stat(c, "accept_pauses") >= 1
        c.close()


def test_slow_readers_pin_at_most_the_output_limit_each():
    nclients, output_mb, frame_mb = 30, 2, 4              # 1024x1024 rgba8 raw = 4 MiB
    with Server(args=["--output-mb", str(output_mb)]) as s:
        base_kb = proc_status(s.proc.pid, "VmRSS")
        readers = []
        for _ in range(nclients):
            c = s.client()
            c.ok("OPEN bucky_32x32x32_uint8.raw 32 32 32 uint8")
            c.ok("SIZE 1024 1024")
            c.ok("FORMAT rgba8 raw")
            c.send("RENDER\n" * 30)                        # and never read
            readers.append(c)
        watcher = s.client()
        deadline = time.time() + 60
        prev = -1
        while time.time() < deadline:                      # until the queues stop growing
            time.sleep(1.0)
            now = proc_status(s.proc.pid, "VmRSS")
            if now == prev and stat(watcher, "frames_running") == 0:
                break
            prev = now
        rss_kb = proc_status(s.proc.pid, "VmRSS")
        bound_mb = nclients * (output_mb + frame_mb) + 64
        print("%d slow readers, --output-mb %d: RSS %.1f -> %.1f MB (bound %.1f MB over start; "
              "the old 32 MiB queue limit would allow %d MB)"
              % (nclients, output_mb, base_kb / 1024, rss_kb / 1024, bound_mb,
                 nclients * (32 + frame_mb)))
        if not SANITIZED:         # ASan's quarantine and shadow memory are not ours
            assert (rss_kb - base_kb) / 1024 <= bound_mb
        assert watcher.cmd("PING") == ([], "OK PONG")
        for c in readers:
            c.close()


def test_wrong_tokens_are_answered_late_and_throttled_per_address():
    token = "correct-horse-battery"
    with Server(token=token) as s:
        c = s.client()
        t0 = time.perf_counter()
        assert c.cmd("AUTH wrong-guess-1")[1].startswith("ERR 401")
        delay = time.perf_counter() - t0
        assert delay >= 0.45, delay
        # Guesses over fresh connections, eight at a time.
        statuses = []
        lock = threading.Lock()

        def guesser(k):
            for i in range(3):
                g = Client(s.port, timeout=30)
                try:
                    st = g.cmd("AUTH guess-%d-%d" % (k, i))[1]
                except (ProtocolError, OSError):
                    st = "closed"
                with lock:
                    statuses.append(st)
                g.close()

        t0 = time.perf_counter()
        ts = [threading.Thread(target=guesser, args=(k,)) for k in range(8)]
        for t in ts:
            t.start()
        for t in ts:
            t.join(60)
        took = time.perf_counter() - t0
        wrong = sum(1 for st in statuses if st.startswith("ERR 401"))
        blocked = sum(1 for st in statuses if st.startswith("ERR 503"))
        rate = len(statuses) / took
        print("24 guesses over fresh connections: %d compared (401), %d refused unchecked (503), "
              "%.1f guesses/s" % (wrong, blocked, rate))
        assert wrong + 1 <= 10, statuses            # the address's window allows 10
        assert blocked >= 24 - 9, statuses
        assert rate < 20, rate
        # Now even the right token waits for the window to pass.
        g = Client(s.port, timeout=30)
        st = g.cmd("AUTH " + token)[1]
        assert st.startswith("ERR 503") and "try again in" in st, st
        g.close()
        log = s.log()
        assert log.count("wrong AUTH token") <= 10 + 1, log.count("wrong AUTH token")


def test_a_flood_of_bad_commands_is_not_a_flood_of_log_lines():
    with Server() as s:
        c = s.client()
        n = 3000
        c.send("NOSUCH\n" * n)
        for _ in range(n):
            assert c.reply()[1].startswith("ERR 400 unknown command")
        assert c.cmd("PING") == ([], "OK PONG")
        log = s.log()
        lines = log.count(": ERR 400 unknown command")
        print("%d bad commands: %d ERR lines in the log, then %r" % (
            n, lines, [l for l in log.splitlines() if "not logged" in l][:1]))
        assert 1 <= lines <= 20, lines
