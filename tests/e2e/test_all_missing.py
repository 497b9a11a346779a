"""A time step whose every value is missing: RANGE, VAR and OPEN give its
min and max as `-` (never 0), HISTOGRAM is ERR 409, RENDER shows only the
background (docs/protocol.md, RANGE and HISTOGRAM).  The file is written by
ncgen from CDL into a temporary data root."""
import os
import shutil
import subprocess
import tempfile

from harness import Server

# E: every value is _FillValue at both steps (and it is the first
# renderable variable, so OPEN's summary shows it).  T: step 0 holds
# 1..24, step 1 is all _FillValue.  4 x 3 x 2 voxels.
CDL = """netcdf allmissing {
dimensions:
    time = UNLIMITED ;
    z = 2 ;
    y = 3 ;
    x = 4 ;
variables:
    float E(time, z, y, x) ;
        E:_FillValue = -999.f ;
    float T(time, z, y, x) ;
        T:_FillValue = -999.f ;
data:
 E = %s ;
 T = %s ;
}
"""


def make_root():
    root = tempfile.mkdtemp(prefix="splatd-missing-")
    fill = ", ".join(["-999"] * 24)
    t = ", ".join(str(v) for v in range(1, 25)) + ", " + fill
    cdl = os.path.join(root, "allmissing.cdl")
    with open(cdl, "w") as f:
        f.write(CDL % (fill + ", " + fill, t))
    subprocess.run(["ncgen", "-o", os.path.join(root, "allmissing.nc"), cdl], check=True)
    os.unlink(cdl)
    return root


def test_all_missing_step_has_no_range():
    root = make_root()
    try:
        with Server(data_root=root) as s:
            c = s.client()
            assert c.ok("OPEN allmissing.nc")[1] == "allmissing.nc E 4 3 2 2 - -"
            assert c.ok("RANGE")[1] == "- - 0 24"
            assert c.ok("VAR T")[1] == "T 4 3 2 2 1 24"
            assert c.ok("RANGE")[1] == "1 24 24 0"
            bins, st = c.ok("HISTOGRAM 4")
            assert st == "4" and [b.split()[3] for b in bins] == ["6", "6", "6", "6"]
            c.ok("TIME 1")
            assert c.ok("RANGE")[1] == "- - 0 24"
            st = c.err("HISTOGRAM", 409)
            assert "no valid values" in st, st
            c.err("HISTOGRAM 8", 409)
            # VAR keeps the time index: the same all-missing step
            assert c.ok("VAR T")[1] == "T 4 3 2 2 - -"
            # nothing to draw: the background alone
            c.ok("BACKGROUND 0 0.5 1")
            c.ok("SIZE 32 32")
            _, px, _ = c.render()
            assert px == bytes([0, 128, 255]) * (32 * 32)
            # the session survives the 409s: back to the step with values
            c.ok("TIME 0")
            assert c.ok("RANGE")[1] == "1 24 24 0"
            assert c.ok("HISTOGRAM 2")[1] == "2"
    finally:
        shutil.rmtree(root)


def test_all_missing_step_state_replays():
    """STATE at an all-missing step replays (the classification's range is
    a made-up 0..1 there; its numbers must still be valid setter input)."""
    root = make_root()
    try:
        with Server(data_root=root) as s:
            c = s.client()
            c.ok("OPEN allmissing.nc")
            c.ok("VAR T")
            c.ok("TIME 1")
            c.ok("VAR T")
            data, st = c.cmd("STATE")
            assert st == "OK %d" % len(data)
            c2 = s.client()
            for line in data:
                c2.ok(line[4:])
            assert c2.cmd("STATE") == (data, st)
            assert c2.ok("RANGE")[1] == "- - 0 24"
    finally:
        shutil.rmtree(root)
