"""Each MPI rank reads only its blocks (docs/parallel.md, "Each rank reads
its blocks", "Rank 0 holds only its slabs"): under `mpirun -np N splatd
--mpi` rank 0 plans every frame from the ranks' counts and holds, as every
rank does, only its home slab and its slabs; each rank r opens the file itself and reads
only the slices of the blocks of its workers (w % N == r, or with
--mpi-rank0 serve 1 + w % (N - 1) == r), one ghost slice
each side, along the frame's sheet axis, keeping one such set of slices per
axis (while together they hold no more than the whole) and reading again
only when the plan needs slices it does not hold.

The slices are computed here independently, from the dataset's shape and
the WORKERS decomposition (INTERLEAVED: P x R uniform slabs of whole
sheets, slab k to worker k mod P, docs/parallel.md "Blocks and
assignment"), and each rank's STAT rank<i>_read_bytes must be those slices
times the bytes of one slice of the file, its rank<i>_volume_bytes the
slices it holds times 5 bytes a voxel (value and validity); over the ranks
the slices add up to about the whole, not N times it.  The images stay the
threaded daemon's, byte for byte, on netCDF files and a raw brick, through
levels of detail, ISO, CLIP and FLIP; and a rank whose --data-root lacks
the file gets the volume from rank 0 (and says so in the log)."""
import os
import shutil
import subprocess
import tempfile

from harness import Server
from test_mpi_daemon import MpiServer, _need_mpirun, _render, _stats

DATA = "/work/shared/data"
GEOCAT = ["OPEN geocat_NCEP_06_climo.nc", "VAR T"]      # float T(time, lev 17, lat 64, lon 128)
GEOCAT_SHAPE, GEOCAT_ELEM = (128, 64, 17), 4
WRF = ["OPEN wrf-python_ci_test_file.nc", "VAR QVAPOR"]
NEGHIP = ["OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8"]
NEGHIP_SHAPE, NEGHIP_ELEM = (64, 64, 64), 1


def rank_of(w, nranks, serve):
    """The rank that runs worker w: w % N, or with --mpi-rank0 serve
    1 + w % (N - 1) (docs/parallel.md, "Rank 0 only serving")."""
    return 1 + w % (nranks - 1) if serve else w % nranks


def interleaved_runs(n, workers, per_worker, rank, nranks, serve=False):
    """The runs of slices rank `rank` reads along an axis of n slices for
    WORKERS workers per_worker INTERLEAVED: its blocks, one slice more each
    side, merged where they meet."""
    want = min(workers * per_worker, n)
    runs = []
    for k in range(want):
        if rank_of(k % workers, nranks, serve) != rank:
            continue
        lo, hi = max(0, n * k // want - 1), min(n, n * (k + 1) // want + 1)
        if runs and lo <= runs[-1][1]:
            runs[-1][1] = max(runs[-1][1], hi)
        else:
            runs.append([lo, hi])
    return runs


def slab_bytes(held, shape):
    """Bytes of the slabs held (axis -> runs): 5 a voxel (value, mask)."""
    voxels = shape[0] * shape[1] * shape[2]
    return sum(sum(hi - lo for lo, hi in runs) * (voxels // shape[a]) * 5
               for a, runs in held.items())


def covers(held, need):
    return all(any(a <= lo and hi <= b for a, b in held) for lo, hi in need)


def _check_reads(np, setup, shape, elem, plan, serve=False):
    """Renders each (WORKERS, VIEW) of plan on one -np np daemon (rank 0
    only serving when serve) and checks every rank's bytes against the runs
    computed here; returns the rows."""
    rows = []
    extra = ["--mpi-rank0", "serve"] if serve else []
    with MpiServer(np, args=["--threads", "1"] + extra) as s:
        c = s.client()
        held = {r: {} for r in range(np)}   # rank -> axis -> runs held
        read = {r: 0 for r in range(np)}
        for workers, view in plan:
            p, rr = (int(x) for x in workers.split()[:2])
            _render(c, setup, workers, "GAUSS", view)
            st = _stats(c)
            axis = int(st["sheet_axis"])
            n = shape[axis]
            voxels = shape[0] * shape[1] * shape[2]
            slice_voxels = voxels // n
            total = 0
            for r in range(np):
                need = interleaved_runs(n, p, rr, r, np, serve)
                total += sum(hi - lo for lo, hi in need)
                if need and not covers(held[r].get(axis, []), need):
                    held[r][axis] = need
                    read[r] += sum(hi - lo for lo, hi in need) * slice_voxels * elem
                    # the other axes' slabs stay while all hold no more
                    # than the whole would
                    for other in (0, 1, 2):
                        if other != axis and other in held[r] and \
                                slab_bytes(held[r], shape) > voxels * 5:
                            del held[r][other]
                    assert int(st["rank%d_slices" % r]) == sum(hi - lo for lo, hi in need)
                    assert int(st["rank%d_slab_runs" % r]) == len(need)
                assert int(st["rank%d_read_bytes" % r]) == read[r], (np, workers, view, r, st)
                assert int(st["rank%d_home_bytes" % r]) == \
                    home_bytes(shape, r, np, 1 if serve else 0), (np, workers, view, r, st)
                resident = slab_bytes(held[r], shape)
                assert int(st["rank%d_volume_bytes" % r]) == resident, (np, workers, view, r, st)
            # every slice is in some block (dense data); ghosts add at most
            # two per block: about the whole, not np times it
            assert n <= total <= n + 2 * min(p * rr, n), (total, n)
            rows.append((np, workers, view, axis, [int(st["rank%d_read_bytes" % r])
                                                   for r in range(np)]))
    return rows


def test_each_rank_reads_its_slices_netcdf():
    _need_mpirun()
    plan = [("4 1 INTERLEAVED", "30 20"), ("4 1 INTERLEAVED", "10 5"),
            ("4 2 INTERLEAVED", "30 20"), ("4 1 INTERLEAVED", "100 70"),
            ("3 2 INTERLEAVED", "200 -30")]
    for np in (2, 4):
        rows = _check_reads(np, GEOCAT, GEOCAT_SHAPE, GEOCAT_ELEM, plan)
        # the first frame: each rank reads less than the whole, and all
        # together about the whole (the ghosts), not np times it
        whole = GEOCAT_SHAPE[0] * GEOCAT_SHAPE[1] * GEOCAT_SHAPE[2] * GEOCAT_ELEM
        assert max(rows[0][4]) < whole, rows[0]
        assert sum(rows[0][4]) < 2 * whole, rows[0]
        assert len({row[3] for row in rows}) >= 2, rows  # more than one sheet axis


def test_ranks_read_their_slices_with_rank0_only_serving():
    """--mpi-rank0 serve: the workers' slices move to ranks 1..N-1 (rank 0
    needs none of its own, 0 slices), and so do the home slabs (rank 0
    holds no voxel at all); at -np 2 rank 1 runs every worker and
    so reads the whole (plus nothing: no ghost outside the volume), at -np 3
    ranks 1 and 2 share it."""
    _need_mpirun()
    plan = [("4 1 INTERLEAVED", "30 20"), ("3 2 INTERLEAVED", "200 -30"),
            ("4 1 INTERLEAVED", "100 70")]
    for np in (2, 3):
        rows = _check_reads(np, GEOCAT, GEOCAT_SHAPE, GEOCAT_ELEM, plan, serve=True)
        whole = GEOCAT_SHAPE[0] * GEOCAT_SHAPE[1] * GEOCAT_SHAPE[2] * GEOCAT_ELEM
        if np == 3:
            assert max(rows[0][4][1:]) < whole, rows[0]
        else:
            assert rows[0][4][1] == whole, rows[0]
    _check_reads(3, NEGHIP, NEGHIP_SHAPE, NEGHIP_ELEM,
                 [("2 1 INTERLEAVED", "30 20"), ("5 1 INTERLEAVED", "110 10")], serve=True)


def test_each_rank_reads_its_slices_raw_brick():
    _need_mpirun()
    plan = [("2 1 INTERLEAVED", "30 20"), ("4 1 INTERLEAVED", "30 20"),
            ("4 1 INTERLEAVED", "110 10")]
    for np in (2, 4):
        _check_reads(np, NEGHIP, NEGHIP_SHAPE, NEGHIP_ELEM, plan)


CASES = [  # (dataset commands, extra commands, WORKERS, VIEW)
    (GEOCAT, [], "4 2", "30 20"),
    (GEOCAT, ["FLIP z ON"], "3 1", "120 -35"),
    (GEOCAT, ["ISO 260 4 0.8"], "4 1", "60 40"),
    (GEOCAT, ["CLIP 0.3 1 0.2 23"], "4 2 INTERLEAVED", "200 15"),
    (GEOCAT, ["QUALITY 0.5"], "4 1", "30 20"),
    (WRF, [], "4 1", "45 30"),
    (NEGHIP, ["QUALITY 0.25"], "4 2", "70 25"),
    (NEGHIP, ["QUALITY 0.5", "ISO 120 20 0.9"], "2 2", "10 80"),
    (NEGHIP, [], "5 1", "300 -60"),
]


def _image(c, d, extra, workers, view):
    c.ok("QUALITY 1")
    c.ok("ISO OFF")
    c.ok("CLIP OFF")
    return _render(c, d + extra, workers, "GAUSS", view)


def test_slab_images_equal_the_threaded_daemon():
    _need_mpirun()
    with Server(args=["--threads", "2"]) as s:
        c = s.client()
        want = [_image(c, *case) for case in CASES]
    # the last: rank 0 only serving, ranks 1 and 2 reading their slabs
    for np, threads, extra in ((2, 1, []), (4, 1, []), (3, 2, []),
                               (3, 1, ["--mpi-rank0", "serve"])):
        with MpiServer(np, args=["--threads", str(threads)] + extra) as s:
            c = s.client()
            for case, w in zip(CASES, want):
                got = _image(c, *case)
                assert got == w, ("differs from the threaded image", np, threads, extra, case)
                st = _stats(c)
                assert int(st["rank1_read_bytes"]) > 0 or case[2].startswith("5 1"), (case, st)
            assert "sends it whole" not in s.log(), s.log()[-2000:]


class SplitRootServer(MpiServer):
    """Rank 0 with the shared data, the other ranks with an empty
    --data-root (mpirun's MPMD form: one command line per rank group)."""

    def __init__(self, np, empty_root, **kw):
        super().__init__(np, **kw)
        self.empty_root = empty_root

    def command_line(self):
        one = Server.command_line(self)
        rest = list(one)
        i = rest.index("--data-root") if "--data-root" in rest else -1
        if i >= 0:
            rest[i + 1] = self.empty_root
        else:
            rest += ["--data-root", self.empty_root]
        return ["mpirun", "--oversubscribe", "-np", "1"] + one + ["--mpi", ":",
                "-np", str(self.np - 1)] + rest + ["--mpi"]


def test_rank_without_the_file_gets_the_volume_from_rank0():
    _need_mpirun()
    empty = tempfile.mkdtemp(prefix="splatd-empty-root-")
    try:
        with Server(args=["--threads", "1"]) as s:
            c = s.client()
            want = [_image(c, *case) for case in CASES[:2] + CASES[6:7]]
        with SplitRootServer(2, empty, args=["--threads", "1"]) as s:
            c = s.client()
            for case, w in zip(CASES[:2] + CASES[6:7], want):
                assert _image(c, *case) == w, case
                st = _stats(c)
                assert int(st["rank1_read_bytes"]) == 0, st
                assert int(st["rank1_volume_bytes"]) == int(st["rank0_volume_bytes"]), st
            assert "is not under this rank's --data-root" in s.log(), s.log()[-2000:]
            assert "rank 0 sends it whole" in s.log()
    finally:
        shutil.rmtree(empty, ignore_errors=True)


IRIS = ["OPEN iris_small_theta_colpex.nc", "VAR air_potential_temperature"]
IRIS_SHAPE = (83, 83, 10)  # float (time 6, model_level_number 10, lat 83, lon 83)


def test_new_time_step_or_variable_is_read_again():
    """A time step or a variable is a new volume: each rank reads its slices
    of it anew (and only those), and the image is the threaded daemon's."""
    _need_mpirun()
    steps = [(IRIS, "TIME %d" % t) for t in (0, 1, 3, 1)] + \
            [(GEOCAT, "VAR T"), (GEOCAT, "VAR U"), (GEOCAT, "VAR T")]
    with Server(args=["--threads", "1"]) as s:
        c = s.client()
        want = [_render(c, d + [sel], "3 1 INTERLEAVED", "GAUSS", "30 20") for d, sel in steps]
    with MpiServer(2, args=["--threads", "1"]) as s:
        c = s.client()
        for (d, sel), w in zip(steps, want):
            assert _render(c, d + [sel], "3 1 INTERLEAVED", "GAUSS", "30 20") == w, sel
            st = _stats(c)
            shape = IRIS_SHAPE if d is IRIS else GEOCAT_SHAPE
            axis = int(st["sheet_axis"])
            need = interleaved_runs(shape[axis], 3, 1, 1, 2)
            slices = sum(hi - lo for lo, hi in need)
            voxels = shape[0] * shape[1] * shape[2]
            # one read of this volume's slices: the step's or variable's own
            assert int(st["rank1_read_bytes"]) == slices * voxels // shape[axis] * 4, (sel, st)
            assert int(st["rank1_volume_bytes"]) == slices * voxels // shape[axis] * 5, (sel, st)


def home_range(nz, r, nranks, first=0):
    """The z slices rank r owns for the plans' counts (docs/parallel.md,
    "Plans from the ranks' counts"): its even share of the ranks from
    `first` on (1: rank 0 only serves and owns none), cut down to a
    multiple of 4; the last rank's ends at nz."""
    if r < first:
        return 0, 0
    k, n = r - first, nranks - first
    lo = 0 if k == 0 else nz * k // n // 4 * 4
    hi = nz if k == n - 1 else nz * (k + 1) // n // 4 * 4
    return lo, max(lo, hi)


def home_bytes(shape, r, nranks, first=0):
    """What rank r holds of its home slab: its slices and 4 ghosts each
    side, 5 bytes a voxel."""
    lo, hi = home_range(shape[2], r, nranks, first)
    if hi <= lo:
        return 0
    return (min(shape[2], hi + 4) - max(0, lo - 4)) * shape[0] * shape[1] * 5


def test_ranks_count_their_home_slabs():
    """Each rank > 0 reads its home z slab (its share, 4 ghost slices each
    side) once per volume and counts its part of every new list's counts
    there; rank 0 counts its share from the whole.  A repeated frame needs
    no counts; a new sheet axis or a new transfer function does.  The
    images stay the threaded daemon's (BALANCED plans from the summed
    counts)."""
    _need_mpirun()
    frames = [(GEOCAT, [], "30 20"), (GEOCAT, [], "30 20"), (GEOCAT, [], "120 70"),
              (GEOCAT, ["ISO 260 4 0.8"], "120 70"), (NEGHIP, [], "30 20"),
              (NEGHIP, ["QUALITY 0.25"], "30 20")]
    with Server(args=["--threads", "1"]) as s:
        c = s.client()
        want = [_image(c, d, extra, "4 2", view) for d, extra, view in frames]
    for np in (2, 4):
        with MpiServer(np, args=["--threads", "1"]) as s:
            c = s.client()
            for i, ((d, extra, view), w) in enumerate(zip(frames, want)):
                assert _image(c, d, extra, "4 2", view) == w, (np, i)
                st = _stats(c)
                shape = GEOCAT_SHAPE if d is GEOCAT else NEGHIP_SHAPE
                counted = [float(st["rank%d_count_ms" % r]) for r in range(np)]
                for r in range(np):
                    assert int(st["rank%d_home_bytes" % r]) == home_bytes(shape, r, np), \
                        (np, i, r, st)
                # the second frame repeats the first: its counts are known
                if i == 1:
                    assert counted == [0.0] * np, (np, counted)
                else:
                    assert all(ms > 0 for ms in counted), (np, i, counted)


# A float variable with fill values, a NaN and values outside valid_range
# scattered through it (every z slice has some), 20 x 12 x 26: its
# statistics summed from the ranks' home slabs must be the whole's.
HOLES_CDL = """netcdf holes {
dimensions:
    z = 26 ;
    y = 12 ;
    x = 20 ;
variables:
    float H(z, y, x) ;
        H:_FillValue = -999.f ;
        H:valid_range = -50.f, 1000.f ;
data:
 H = %s ;
}
"""


def _holes_root():
    root = tempfile.mkdtemp(prefix="splatd-holes-")
    vals = []
    for i in range(26 * 12 * 20):
        z = i // 240
        if i % 37 == 5:
            vals.append("-999")
        elif i % 101 == 7:
            vals.append("NaN")
        elif i % 89 == 3:
            vals.append("5000")          # above valid_range: missing
        else:
            vals.append("%.3f" % (((i * 7919) % 1013) / 3.0 - 40 + z))
    cdl = os.path.join(root, "holes.cdl")
    with open(cdl, "w") as f:
        f.write(HOLES_CDL % ", ".join(vals))
    subprocess.run(["ncgen", "-o", os.path.join(root, "holes.nc"), cdl], check=True)
    os.remove(cdl)
    for name in ("geocat_NCEP_06_climo.nc", "neghip_64x64x64_uint8.raw",
                 "wrf-python_ci_test_file.nc"):
        shutil.copyfile(os.path.join(DATA, name), os.path.join(root, name))  # tmp only
    return root


LEAN_SELECTIONS = [
    (["OPEN holes.nc"], "H", (20, 12, 26)),
    (GEOCAT, "T", GEOCAT_SHAPE),
    (["OPEN geocat_NCEP_06_climo.nc", "VAR U", "FLIP z ON"], "U", GEOCAT_SHAPE),
    (WRF, "QVAPOR", None),
    (NEGHIP, None, NEGHIP_SHAPE),
]


def _lean_answers(c, setup):
    """What a client sees of a selection: the replies of its commands,
    RANGE, a SPLAT image, and the commands that read voxels on rank 0
    (HISTOGRAM, PROBE, OPACITY AUTO, a SLICE image, a cut face)."""
    out = [c.ok(line)[1] for line in setup]
    out.append(c.ok("RANGE")[1])
    c.ok("SIZE 96 80")
    c.ok("WORKERS 3 1")
    c.ok("VIEW 30 20")
    out.append(c.render()[1])
    out.append(c.ok("HISTOGRAM 16"))
    out.append(c.cmd("PROBE 48 40"))
    c.ok("RENDERER SLICE")
    out.append(c.render()[1])
    c.ok("RENDERER SPLAT")
    out.append(c.cmd("OPACITY AUTO"))
    out.append(c.render()[1])
    return out


def test_rank0_holds_only_its_slabs():
    """Under --mpi rank 0 loads a variable's header only: its range and
    counts are summed from the ranks' home slabs (exactly the whole's,
    fill values, NaN and valid_range included), its SPLAT frames render its
    own slabs, HISTOGRAM sums the ranks' bins of their home slabs,
    OPACITY AUTO their measured slices, and it holds about 1/N of the
    volume, not the whole; the commands that read voxels on rank 0 (PROBE,
    SLICE) read the whole there when asked; all answer as the threaded
    daemon does."""
    _need_mpirun()
    root = _holes_root()
    try:
        with Server(args=["--threads", "1"], data_root=root) as s:
            c = s.client()
            want = [_lean_answers(c, setup) for setup, _, _ in LEAN_SELECTIONS]
        for np in (2, 4):
            with MpiServer(np, args=["--threads", "1"], data_root=root) as s:
                c = s.client()
                for (setup, var, shape), w in zip(LEAN_SELECTIONS, want):
                    # before anything reads voxels on rank 0: only its slabs
                    cached = int(_stats(c)["cache_bytes"])
                    for line in setup:
                        c.ok(line)
                    assert c.ok("RANGE")[1] == w[len(setup)], (np, setup)
                    c.ok("SIZE 96 80")
                    c.ok("WORKERS 3 1")
                    c.ok("VIEW 30 20")
                    assert c.render()[1] == w[len(setup) + 1], (np, setup)
                    st = _stats(c)
                    # no decoded volume added to rank 0's cache: its home
                    # slab and its slabs of the frame's plan, each less
                    # than the whole
                    assert int(st["cache_bytes"]) <= cached, (np, setup, st["cache_bytes"])
                    if shape:
                        whole = shape[0] * shape[1] * shape[2] * 5
                        assert int(st["rank0_home_bytes"]) == home_bytes(shape, 0, np), \
                            (np, setup, st)
                        assert 0 < int(st["rank0_volume_bytes"]) < whole, (np, setup, st)
                    # HISTOGRAM: the ranks bin their home slabs, the bins
                    # are summed; still no whole on rank 0
                    assert c.ok("HISTOGRAM 16") == w[len(setup) + 2], (np, setup)
                    # OPACITY AUTO: the ranks measure their home slabs and
                    # rank 0 sums the slices in z order (the same bits)
                    assert c.cmd("OPACITY AUTO") == w[len(setup) + 5], (np, setup)
                    assert int(_stats(c)["cache_bytes"]) <= cached, (np, setup)
                    got = _lean_answers(c, setup)
                    assert got == w, (np, setup, [i for i, (a, b) in
                                                  enumerate(zip(got, w)) if a != b])
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_animate_under_mpi_equals_the_threaded_daemon():
    """ANIMATE through a time series under --mpi (rank 0 holding headers:
    each step's statistics are summed from the ranks' home slabs, and the
    steps read ahead are introduced to the ranks while frames render):
    every frame equals the threaded daemon's, forwards and backwards, and
    so do RANGE ALL and HISTOGRAM ALL afterwards (each step's statistics
    and bins summed from the ranks, no step read whole on rank 0)."""
    _need_mpirun()
    from harness import tool
    root = tempfile.mkdtemp(prefix="splatd-mpi-animate-")
    try:
        subprocess.run([tool("gen_series"), os.path.join(root, "series.nc"), "12", "40"],
                       check=True)
        setup = ["OPEN series.nc", "SIZE 96 80", "VIEW 30 25", "WORKERS 3 1"]

        def run(c, mpi=False):
            for line in setup:
                c.ok(line)
            out = []
            for a in ("ANIMATE 0 11 1", "ANIMATE 10 1 3"):
                data, st = c.ok(a)
                out.append(([d[2] for d in data if isinstance(d, tuple)], st.split()[0]))
            cached = int(_stats(c)["cache_bytes"])
            out.append(c.ok("RANGE ALL")[1])
            # the bins (PROGRESS lines come only from a pass that reads)
            data, st = c.ok("HISTOGRAM ALL 8")
            out.append(([l for l in data if l.startswith("BIN ")], st))
            out.append(c.ok("RANGE")[1])
            if mpi:
                # every step's statistics and bins came from the ranks:
                # no step was read whole on rank 0
                assert int(_stats(c)["cache_bytes"]) <= cached, (cached, _stats(c))
            return out

        with Server(args=["--threads", "2"], data_root=root) as s:
            want = run(s.client())
        for np in (2, 3):
            with MpiServer(np, args=["--threads", "1"], data_root=root) as s:
                got = run(s.client(), mpi=True)
                assert len(got[0][0]) == 12 and len(got[1][0]) == 4, (np, got[0][1], got[1][1])
                for k, (g, w) in enumerate(zip(got, want)):
                    assert g == w, (np, k)
    finally:
        shutil.rmtree(root, ignore_errors=True)
