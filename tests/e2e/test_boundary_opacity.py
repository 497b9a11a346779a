"""OPACITY AUTO (Kindlmann-Durkin boundary opacity, docs/protocol.md) through
the daemon: on blurred nested shells written by the test, the boundaries it
answers are the steps' midpoints, the band it sets shows in STATE and in
the image, and its bad arguments change nothing."""
import math
import os
import shutil
import struct
import tempfile

from harness import Server

N = 48


def _shells_root():
    """float32 raw brick: 0 outside radius 19, 100 down to radius 9, 200
    inside, each step blurred by a Gaussian of sigma 1.5 voxels; and a
    constant brick."""
    root = tempfile.mkdtemp(prefix="splatd-shells-")
    c = (N - 1) / 2.0
    step = lambda r, r0: 0.5 * (1 + math.erf((r0 - r) / (1.5 * math.sqrt(2))))
    vals = []
    for z in range(N):
        for y in range(N):
            for x in range(N):
                r = math.sqrt((x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2)
                vals.append(100 * step(r, 19) + 100 * step(r, 9))
    with open(os.path.join(root, "shells.raw"), "wb") as f:
        f.write(struct.pack("<%df" % len(vals), *vals))
    with open(os.path.join(root, "flat.raw"), "wb") as f:
        f.write(bytes([7]) * 16 ** 3)
    return root


def _state_line(c, cmd):
    data, _ = c.ok("STATE")
    return [l for l in data if l.startswith("SET %s " % cmd)]


def test_opacity_auto_finds_the_boundaries():
    root = _shells_root()
    try:
        with Server(data_root=root) as s:
            c = s.client()
            c.ok("OPEN shells.raw %d %d %d float32" % (N, N, N))
            c.ok("SIZE 96 96")
            _, before, _ = c.render()
            data, st = c.ok("OPACITY AUTO")
            bounds = [float(l.split()[1]) for l in data if l.startswith("BOUNDARY ")]
            assert len(bounds) == 2, data
            assert abs(bounds[0] - 50) < 1.5 and abs(bounds[1] - 150) < 1.5, bounds
            n, sigma, width = st.split()
            assert int(n) == 2 and abs(float(sigma) - 1.5) < 0.15 and width == sigma, st
            # The band is an ordinary alpha band: 64 points in STATE, peaking
            # at the boundaries, clear on the plateaus.
            op = _state_line(c, "OPACITY")[0].split()[2:]
            pts = [(float(op[i]), float(op[i + 1])) for i in range(0, len(op), 2)]
            assert len(pts) == 64
            near = lambda v: min(pts, key=lambda p: abs(p[0] - v))[1]
            assert near(50) > 0.3 and near(150) > 0.3
            assert near(100) < 0.05 and near(2) < 0.05 and near(198) < 0.05
            _, after, _ = c.render()
            assert after != before
            # A given sigma and width are used as given.
            _, st = c.ok("OPACITY AUTO 3 1.5")
            assert st.split()[1:] == ["3", "1.5"], st
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_opacity_auto_errors_change_nothing():
    root = _shells_root()
    try:
        with Server(data_root=root) as s:
            c = s.client()
            c.err("OPACITY AUTO", 409)
            c.ok("OPEN flat.raw 16 16 16 uint8")
            band = _state_line(c, "OPACITY")
            st = c.err("OPACITY AUTO", 409)
            assert "no gradient" in st
            for bad in ("OPACITY AUTO 0", "OPACITY AUTO -1", "OPACITY AUTO x",
                        "OPACITY AUTO 1 0", "OPACITY AUTO 1 2 3"):
                c.err(bad, 400)
            assert _state_line(c, "OPACITY") == band
            c.ok("OPEN shells.raw %d %d %d float32" % (N, N, N))
            band = _state_line(c, "OPACITY")
            c.err("OPACITY AUTO nan", 400)
            assert _state_line(c, "OPACITY") == band
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_opacity_auto_on_real_files_gives_a_band():
    """On real data (a CT scan, a simulation, a climatology) the band is not
    empty and peaks at the boundaries it reports."""
    with Server() as s:
        c = s.client()
        for setup in (["OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8"],
                      ["OPEN walnut_128x96x114_uint16le.raw 128 96 114 uint16"],
                      ["OPEN geocat_NCEP_06_climo.nc", "VAR T"]):
            for cmd in setup:
                c.ok(cmd)
            data, st = c.ok("OPACITY AUTO")
            bounds = [float(l.split()[1]) for l in data if l.startswith("BOUNDARY ")]
            assert bounds, (setup, data, st)
            op = _state_line(c, "OPACITY")[0].split()[2:]
            pts = [(float(op[i]), float(op[i + 1])) for i in range(0, len(op), 2)]
            assert max(a for _, a in pts) > 0.2, (setup, pts)
            for b in bounds:
                near = min(pts, key=lambda p: abs(p[0] - b))
                assert near[1] > 0.1, (setup, b, near)
