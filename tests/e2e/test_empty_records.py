"""A file whose record dimension is still empty (time = UNLIMITED with 0
records, as a model writes it before its first output step): it opens, its
variables without the time dimension render as usual, a time-dependent one
is refused with the reason, and TIME answers without a coordinate."""
import os
import shutil
import subprocess
import tempfile

from harness import Server

CDL = """netcdf empty {
dimensions: time = UNLIMITED ; lev = 3 ; lat = 4 ; lon = 5 ;
variables:
  double time(time) ; time:units = "hours since 2000-01-01" ;
  float U(time, lev, lat, lon) ;
  float T(lev, lat, lon) ;
data:
  T = %s ;
}
""" % ", ".join(str(i + 1) for i in range(60))


def test_an_empty_record_dimension_is_zero_steps_not_an_error():
    root = tempfile.mkdtemp(prefix="splatd-empty-")
    try:
        cdl = os.path.join(root, "empty.cdl")
        with open(cdl, "w") as f:
            f.write(CDL)
        subprocess.run(["ncgen", "-o", os.path.join(root, "empty.nc"), cdl], check=True)
        with Server(data_root=root) as s:
            c = s.client()
            # OPEN selects T, the first renderable variable: 5 x 4 x 3, one step, 1..60.
            assert c.ok("OPEN empty.nc")[1] == "empty.nc T 5 4 3 1 1 60"
            assert c.ok("RANGE")[1] == "1 60 60 0"
            c.render()
            assert "DIM time 0 UNLIMITED" in c.cmd("DIMS")[0]
            assert "TIMEAXIS time 0 hours since 2000-01-01".split()[:3] == \
                [l for l in c.cmd("INFO")[0] if l.startswith("TIMEAXIS")][0].split()[:3]
            st = c.err("VAR U", 409)
            assert "no time steps" in st, st
            assert c.ok("TIME 0")[1] == "0 - -"
            assert c.cmd("TIME 1")[1].startswith("ERR 400")
            assert c.ok("RANGE")[1] == "1 60 60 0"       # unchanged by the errors
    finally:
        shutil.rmtree(root, ignore_errors=True)
