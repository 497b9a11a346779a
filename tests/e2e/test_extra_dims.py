"""INDEX <dim> <i>: a 4-D variable whose outer dimension is not time (an
ensemble member, ERA-Interim's `month`) is no longer held at index 0.  VAR,
RANGE, HISTOGRAM and RENDER follow the index; INFO lists it; bad input
changes nothing; OPEN starts again at 0."""
import os
import shutil
import subprocess
import tempfile

from harness import Server

NM, NZ, NY, NX = 3, 4, 5, 6


def cdl():
    # V(time, member, lev, lat, lon) = 100 * (member + 1) + lev; W without member
    v = []
    for t in range(2):
        for m in range(NM):
            for z in range(NZ):
                v += [100 * (m + 1) + z + 1000 * t] * (NY * NX)
    w = [7.0] * (NZ * NY * NX)
    return """netcdf extra {
dimensions: time = 2 ; member = %d ; lev = %d ; lat = %d ; lon = %d ;
variables:
  double time(time) ; time:units = "days since 2000-01-01" ;
  float V(time, member, lev, lat, lon) ;
  float W(member, lev, lat, lon) ;
  float Z(lev, lat, lon) ;
data:
  time = 0, 1 ;
  V = %s ;
  W = %s ;
  Z = %s ;
}
""" % (NM, NZ, NY, NX, ", ".join(str(x) for x in v),
       ", ".join("%g" % (x + m) for m in range(NM) for x in w[:NZ * NY * NX]),
       ", ".join("1" for _ in range(NZ * NY * NX)))


def test_index_selects_an_extra_dimension_for_every_command():
    root = tempfile.mkdtemp(prefix="splatd-extra-")
    try:
        path = os.path.join(root, "extra.cdl")
        with open(path, "w") as f:
            f.write(cdl())
        subprocess.run(["ncgen", "-o", os.path.join(root, "extra.nc"), path], check=True)
        with Server(data_root=root) as s:
            c = s.client()
            assert c.ok("OPEN extra.nc")[1] == "extra.nc V 6 5 4 2 100 103"
            extra = [l for l in c.cmd("INFO")[0] if l.startswith("EXTRA ")]
            assert extra == ["EXTRA member 0 3"], extra
            c.render()
            assert c.ok("INDEX member 2")[1] == "member 2"
            assert c.ok("RANGE")[1] == "300 303 120 0"
            bins = [l for l in c.cmd("HISTOGRAM 4")[0] if l.startswith("BIN ")]
            assert float(bins[0].split()[1]) == 300
            c.render()
            assert [l for l in c.cmd("INFO")[0] if l.startswith("EXTRA ")] == ["EXTRA member 2 3"]
            # TIME and VAR keep it.
            c.ok("TIME 1")
            assert c.ok("RANGE")[1] == "1300 1303 120 0"
            assert c.ok("VAR W")[1].split()[-2:] == ["9", "9"]     # 7 + member 2
            # Bad input: an index out of range, a dimension that is not extra,
            # an unknown one: 400, nothing changes.
            for bad in ("INDEX member 3", "INDEX member -1", "INDEX lat 1", "INDEX nosuch 0",
                        "INDEX member x"):
                assert c.cmd(bad)[1].startswith("ERR 400"), bad
            assert c.ok("RANGE")[1].split()[:2] == ["9", "9"]
            # A variable without the dimension: INDEX is a 400, Z renders as usual.
            c.ok("VAR Z")
            assert c.cmd("INDEX member 1")[1].startswith("ERR 400")
            c.render()
            # OPEN starts from index 0 again.
            c.ok("OPEN extra.nc")
            assert c.ok("RANGE")[1] == "100 103 120 0"
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_state_carries_index_and_flip():
    root = tempfile.mkdtemp(prefix="splatd-extra-")
    try:
        path = os.path.join(root, "extra.cdl")
        with open(path, "w") as f:
            f.write(cdl())
        subprocess.run(["ncgen", "-o", os.path.join(root, "extra.nc"), path], check=True)
        with Server(data_root=root) as s:
            c = s.client()
            c.ok("OPEN extra.nc")
            c.ok("INDEX member 2")
            c.ok("FLIP y ON")
            c.ok("TIME 1")
            c.ok("FORMAT rgba8 raw")
            data, status = c.cmd("STATE")
            lines = [l[4:] for l in data if l.startswith("SET ")]
            assert lines[:5] == ["OPEN extra.nc", "VAR V", "INDEX member 2", "FLIP y ON",
                                 "TIME 1"], lines
            _, want, _ = c.render()
            d = s.client()
            for line in lines:
                d.ok(line)
            assert d.ok("RANGE")[1] == "1300 1303 120 0"
            assert d.render()[1] == want
    finally:
        shutil.rmtree(root, ignore_errors=True)
