"""Faults under `mpirun --enable-recovery -np N splatd --mpi` (docs/parallel.md,
"Faults under MPI"): a rank that dies (SIGKILL, between frames or in the
middle of one) or stops answering (SIGSTOP) makes rank 0 answer the SPLAT
frame `ERR 503` naming the rank and why, within a few seconds, and every
later SPLAT frame at once; rank 0 goes on serving the rest (SLICE frames,
STATS); the other ranks exit on rank 0's silence; SIGTERM to rank 0 ends
it with exit status 3 and kills what is left of the job on its node, so
mpirun exits and no process is left.

The bound asserted, 10 s from the fault to the answer with --mpi-timeout
2, is generous for a loaded 2-core machine and the sanitized build."""
import os
import signal
import subprocess
import time

from harness import splatd_bin
from test_mpi_daemon import MpiServer, NEGHIP, _need_mpirun
from test_parallel_server import BIG, big_brick

TIMEOUT_S = 2      # --mpi-timeout
ANSWER_S = 10.0    # fault to ERR 503, asserted
EXIT_LOST = 3      # docs/splatd.1, EXIT STATUS


class FaultServer(MpiServer):
    """mpirun with --enable-recovery: without it Open MPI ends the whole job,
    rank 0 included, as soon as one rank dies."""

    def command_line(self):
        cmd = super().command_line()
        return cmd[:1] + ["--enable-recovery"] + cmd[1:] + ["--mpi-timeout", str(TIMEOUT_S)]

    def stop_lost(self):
        """SIGTERM to rank 0 of a job that lost a rank: rank 0 exits 3, and
        then mpirun, with nothing of the job left behind."""
        for c in self.clients:
            c.close()
        pids = dict(self.ranks())
        r0 = pids.get(0)
        assert r0, "no rank 0 under mpirun: " + self.log()[-3000:]
        t0 = time.time()
        self.sigterm_rank0(r0)
        return pids, time.time() - t0


def _gone(pid):
    try:
        with open("/proc/%d/stat" % pid) as f:
            return f.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except OSError:
        return True


def _setup(c, setup, size="160 128", workers="4 1"):
    for line in setup:
        c.ok(line)
    c.ok("SIZE %s" % size)
    c.ok("WORKERS %s" % workers)


def _render_err(c):
    """RENDER that must fail: (seconds it took, the ERR line)."""
    t0 = time.time()
    c.send("RENDER\n")
    data, status = c.reply()
    return time.time() - t0, status


def _check_503(status, rank, why):
    assert status.startswith("ERR 503 "), status
    assert ("rank %d " % rank) in status, status
    assert why in status, status


def _after_loss(s, c, rank, why):
    """Later SPLAT frames answer at once; rank 0 goes on with the rest; the
    surviving ranks > 0 exit on rank 0's silence."""
    took, status = _render_err(c)
    _check_503(status, rank, why)
    assert took < 1.0, ("a later frame waited", took)
    # rank 0 alone still renders SLICE frames and answers STATS
    c.ok("RENDERER SLICE")
    hdr, pixels, _ = c.render()
    assert (hdr["width"], hdr["height"]) == (160, 128) and any(pixels), hdr
    c.ok("RENDERER SPLAT")
    data, status = c.cmd("STATS")
    assert status.startswith("OK"), status
    # a new client is told the same
    c2 = s.client()
    _setup(c2, [NEGHIP])
    _, status = _render_err(c2)
    _check_503(status, rank, why)
    # a file not read before: rank 0 alone reads it whole (its ranks would
    # hold the voxels: docs/parallel.md, "Rank 0 holds only its slabs")
    status = c2.ok("OPEN fuel_64x64x64_uint8.raw 64 64 64 uint8")[1]
    assert status.split()[-2:] == ["0", "255"], status
    data, status = c2.cmd("HISTOGRAM 4")
    assert status == "OK 4" and len(data) == 4, (data, status)
    assert sum(int(line.split()[-1]) for line in data) == 64 ** 3, data


def _end(s, lost_rank):
    others = {r: p for r, p in s.ranks().items() if r not in (0, lost_rank)}
    # the survivors exit by themselves once rank 0 is silent (--mpi-timeout)
    deadline = time.time() + TIMEOUT_S + ANSWER_S
    while time.time() < deadline and not all(_gone(p) for p in others.values()):
        time.sleep(0.1)
    assert all(_gone(p) for p in others.values()), ("survivors still there", others)
    assert s.alive(), "mpirun ended while rank 0 still served: " + s.log()[-3000:]
    pids, took = s.stop_lost()
    assert took < 10, took
    log = s.log()
    assert "exit status %d" % EXIT_LOST in log, log[-3000:]
    time.sleep(0.3)
    assert all(_gone(p) for p in pids.values()), ("left over", pids)
    out = subprocess.run(["pgrep", "-f", "--port %d " % s.port], capture_output=True, text=True)
    assert out.stdout.strip() == "", out.stdout
    for bad in ("AddressSanitizer", "runtime error:"):
        assert bad not in log, log[-6000:]


def _run(np, fault, rank, why, extra=()):
    """np ranks, rank `rank` sent `fault` between two frames."""
    _need_mpirun()
    s = FaultServer(np, args=["--threads", "1"] + list(extra)).start()
    try:
        assert len(s.ranks()) == np, s.ranks()
        assert "without --enable-recovery" not in s.log(), s.log()[-2000:]
        c = s.client()
        _setup(c, [NEGHIP])
        c.render()           # every rank holds the volume and its tables
        t0 = time.time()
        os.kill(s.ranks()[rank], fault)
        _, status = _render_err(c)
        took = time.time() - t0
        _check_503(status, rank, why)
        assert took < ANSWER_S, ("the answer took", took)
        _after_loss(s, c, rank, why)
        _end(s, rank)
    finally:
        if s.proc.poll() is None:
            s.proc.kill()
            s.proc.wait()
        for p in s.ranks().values():
            try:
                os.kill(p, signal.SIGKILL)
            except OSError:
                pass


def test_np2_rank_killed_between_frames():
    _run(2, signal.SIGKILL, 1, "died")


def test_np3_rank_killed_between_frames():
    _run(3, signal.SIGKILL, 2, "died")


def test_np3_rank_killed_between_frames_rank0_only_serving():
    # --mpi-rank0 serve: the lost rank ran workers, rank 0 none; the same 503
    _run(3, signal.SIGKILL, 2, "died", ["--mpi-rank0", "serve"])


def test_np2_rank_stopped():
    # a stopped process is alive: lost after --mpi-timeout of silence
    _run(2, signal.SIGSTOP, 1, "stopped answering")


def test_np3_rank_stopped():
    _run(3, signal.SIGSTOP, 1, "stopped answering")


def _cpu_ticks(pid):
    with open("/proc/%d/stat" % pid) as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])   # utime + stime


def _mid_frame(part, np=3, extra=()):
    """A large frame (256^3 at 768x768: a few hundred ms here), rank 1
    killed `part` of the way through it: its CPU time grew between the
    RENDER and the kill, so it was working on the frame."""
    _need_mpirun()
    path = big_brick()
    s = FaultServer(np, args=["--threads", "1"] + list(extra),
                    data_root=os.path.dirname(path)).start()
    try:
        c = s.client()
        _setup(c, ["OPEN %s 256 256 256 uint8" % BIG], "768 768", "%d 1" % (2 * np))
        c.render()               # the volume read, sent and classified
        t0 = time.time()
        c.render()
        frame_s = time.time() - t0
        pid = s.ranks()[1]
        c.ok("VIEW 40 30")
        before = _cpu_ticks(pid)
        c.send("RENDER\n")
        time.sleep(frame_s * part)
        during = _cpu_ticks(pid)
        t0 = time.time()
        os.kill(pid, signal.SIGKILL)
        data, status = c.reply()
        took = time.time() - t0
        assert during > before, ("rank 1 was not rendering", before, during, frame_s)
        assert took < ANSWER_S, took
        _check_503(status, 1, "died")
        _end(s, 1)
    finally:
        if s.proc.poll() is None:
            s.proc.kill()
            s.proc.wait()


def test_np3_rank_killed_early_in_a_frame():
    _mid_frame(1 / 3.0)


def test_np3_rank_killed_late_in_a_frame():
    _mid_frame(2 / 3.0)


def test_without_recovery_rank0_warns():
    """mpirun without --enable-recovery: rank 0 says at start that a rank
    that dies would end the whole job."""
    _need_mpirun()
    with MpiServer(2, args=["--threads", "1"]) as s:
        assert "without --enable-recovery" in s.log(), s.log()[-2000:]


def test_slow_is_not_silent():
    """--mpi-timeout 0.5 and a rank slowed down (stopped 60 ms of every 75:
    a fifth of its speed, like a loaded node): rank 0 waits for it longer
    than the timeout (its log says so), yet every frame renders, since the
    slow rank goes on beating; the heartbeats judge silence, not
    slowness."""
    _need_mpirun()
    import threading
    path = big_brick()

    class Short(FaultServer):
        def command_line(self):
            cmd = super().command_line()
            i = cmd.index("--mpi-timeout")
            return cmd[:i + 1] + ["0.5"] + cmd[i + 2:]

    with Short(2, args=["--threads", "1"], data_root=os.path.dirname(path)) as s:
        c = s.client()
        _setup(c, ["OPEN %s 256 256 256 uint8" % BIG], "768 768", "2 1")
        c.render()
        pid = s.ranks()[1]
        done = threading.Event()

        def throttle():
            while not done.is_set():
                os.kill(pid, signal.SIGSTOP)
                time.sleep(0.06)
                os.kill(pid, signal.SIGCONT)
                time.sleep(0.015)

        th = threading.Thread(target=throttle)
        th.start()
        try:
            for k in range(6):
                c.ok("VIEW %d 20" % (40 * k))
                c.render()
                if "over --mpi-timeout" in s.log():
                    break
        finally:
            done.set()
            th.join()
            os.kill(pid, signal.SIGCONT)
        log = s.log()
        assert "over --mpi-timeout" in log, ("no wait outlasted the timeout", log[-2000:])
        assert "stopped answering" not in log and "died" not in log, log[-2000:]


def test_mpi_timeout_is_checked():
    for bad in ("0", "abc", "4000", "-1"):
        p = subprocess.run([splatd_bin(), "--mpi-timeout", bad], capture_output=True,
                           text=True, timeout=30)
        assert p.returncode == 2, (bad, p.returncode, p.stderr)
        assert "--mpi-timeout must be seconds" in p.stderr, p.stderr


def test_np2_rank_killed_mid_frame():
    _mid_frame(0.5, np=2)


def test_np3_rank_killed_mid_frame_rank0_only_serving():
    _mid_frame(0.5, 3, ["--mpi-rank0", "serve"])
