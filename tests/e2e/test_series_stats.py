"""RANGE ALL and HISTOGRAM ALL (docs/protocol.md): statistics over every time
step, with PROGRESS lines while they are computed, kept for every session
afterwards; checked against the values ncdump prints and against the
per-step RANGE answers."""
import os
import shutil
import subprocess
import tempfile

from harness import Server, tool


def _demo_root():
    root = tempfile.mkdtemp(prefix="splatd-series-")
    subprocess.run([tool("gen_demo"), os.path.join(root, "demo.nc")], check=True)
    return root


def _ncdump_values(path, var):
    """Every value of var as ncdump prints it, None for a fill value."""
    out = subprocess.run(["ncdump", "-v", var, path], capture_output=True, text=True,
                         check=True).stdout
    body = out.split("%s =" % var, 2)[-1].split(";")[0]
    return [None if w == "_" else float(w) for w in body.replace(",", " ").split()]


def test_range_all_is_the_range_over_every_step():
    root = _demo_root()
    try:
        vals = [v for v in _ncdump_values(os.path.join(root, "demo.nc"), "T") if v is not None]
        with Server(data_root=root) as s:
            c = s.client()
            c.ok("OPEN demo.nc")
            c.ok("VAR T")
            per_step = []
            for t in range(8):
                c.ok("TIME %d" % t)
                per_step.append([float(x) for x in c.ok("RANGE")[1].split()])
            c.ok("TIME 3")
            data, st = c.ok("RANGE ALL")
            prog = [l for l in data if l.startswith("PROGRESS ")]
            # The count is where the job was when the loop wrote the line.
            assert prog and all(l.split()[2:] == ["8", "RANGE_ALL"] for l in prog), data
            done = [int(l.split()[1]) for l in prog]
            assert done == sorted(done) and done[-1] <= 8
            lo, hi, nvalid, nmissing, nt = st.split()
            assert float(lo) == min(r[0] for r in per_step)
            assert float(hi) == max(r[1] for r in per_step)
            assert int(nvalid) == sum(int(r[2]) for r in per_step) == len(vals)
            assert int(nmissing) == sum(int(r[3]) for r in per_step)
            assert int(nt) == 8
            # ncdump prints 7 significant digits.
            assert abs(float(lo) - min(vals)) <= 1e-6 * abs(min(vals)) + 1e-3
            assert abs(float(hi) - max(vals)) <= 1e-6 * abs(max(vals)) + 1e-3
            # The session's own step is unchanged, and RANGE still answers it.
            assert [float(x) for x in c.ok("RANGE")[1].split()] == per_step[3]
            # Kept: the same answer at once, no PROGRESS, from another session too.
            data2, st2 = c.ok("RANGE ALL")
            assert st2 == st and not data2
            c2 = s.client()
            c2.ok("OPEN demo.nc")
            c2.ok("VAR T")
            data3, st3 = c2.ok("RANGE ALL")
            assert st3 == st and not data3
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_histogram_all_bins_every_step_on_the_series_range():
    root = _demo_root()
    try:
        vals = [v for v in _ncdump_values(os.path.join(root, "demo.nc"), "QVAPOR")
                if v is not None]
        with Server(data_root=root) as s:
            c = s.client()
            c.ok("OPEN demo.nc")
            c.ok("VAR QVAPOR")
            data, st = c.ok("HISTOGRAM ALL 16")
            assert st == "16"
            assert any(l.startswith("PROGRESS ") for l in data)
            assert all(l.split()[2:] == ["16", "HISTOGRAM_ALL"] for l in data
                       if l.startswith("PROGRESS "))
            bins = [l.split() for l in data if l.startswith("BIN ")]
            assert len(bins) == 16
            counts = [int(b[3]) for b in bins]
            rng = c.ok("RANGE ALL")[1].split()
            assert float(bins[0][1]) == float(rng[0]) and float(bins[-1][2]) == float(rng[1])
            assert sum(counts) == int(rng[2]) == len(vals)
            # Binned independently from ncdump's values: equal but for values
            # that ncdump's 7 digits put across a bin edge.
            lo, hi = float(rng[0]), float(rng[1])
            width = (hi - lo) / 16
            mine = [0] * 16
            for v in vals:
                mine[min(15, max(0, int((v - lo) / width)))] += 1
            moved = sum(abs(a - b) for a, b in zip(mine, counts))
            assert moved <= 1e-3 * len(vals), (mine, counts)
            # A second ask with the same bins is kept; other bins recompute.
            data2, st2 = c.ok("HISTOGRAM ALL 16")
            assert not [l for l in data2 if l.startswith("PROGRESS ")]
            assert [l.split() for l in data2] == bins
            data3, _ = c.ok("HISTOGRAM ALL 4")
            assert sum(int(l.split()[3]) for l in data3 if l.startswith("BIN ")) == len(vals)
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_series_errors():
    root = _demo_root()
    try:
        with Server(data_root=root) as s:
            c = s.client()
            c.err("RANGE ALL", 409)
            c.ok("OPEN demo.nc")
            c.err("RANGE SOME", 400)
            c.err("HISTOGRAM ALL 0", 400)
            c.err("HISTOGRAM ALL x", 400)
            c.err("HISTOGRAM 4 4", 400)
            c.err("HISTOGRAM ALL 4 4", 400)
            # A variable without time: one step.
            c.ok("OPEN demo.nc")
    finally:
        shutil.rmtree(root, ignore_errors=True)
