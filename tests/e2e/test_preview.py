"""Variables larger than the memory budget (--cache-mb) open as strided
previews: OPEN always answers the metadata, the preview holds every k-th
sample along each axis (k the smallest that fits; nc_get_vars, or rows of a
raw brick), says so (PREVIEW 1/k in the OPEN/VAR reply and INFO), renders
and probes as usual; `VAR <name> FULL` asks for all of it and answers 413
with the sizes when it cannot fit."""
import os
import shutil
import subprocess
import tempfile

from harness import Server

N = 80   # 80^3 voxels = 2.56 MB decoded; a 2 MB budget (a quarter for the volume) needs k = 2


def value(x, y, z):
    return x + 100 * y + 10000 * z


def test_a_variable_larger_than_the_budget_opens_as_a_strided_preview():
    root = tempfile.mkdtemp(prefix="splatd-preview-")
    try:
        vals = ", ".join(str(value(x, y, z)) for z in range(N) for y in range(N) for x in range(N))
        cdl = os.path.join(root, "big.cdl")
        with open(cdl, "w") as f:
            f.write("netcdf big {\ndimensions: z = %d ; y = %d ; x = %d ;\nvariables:\n"
                    "  float V(z, y, x) ;\ndata:\n  V = %s ;\n}\n" % (N, N, N, vals))
        subprocess.run(["ncgen", "-o", os.path.join(root, "big.nc"), cdl], check=True)
        os.unlink(cdl)
        with open(os.path.join(root, "big.raw"), "wb") as f:
            f.write(bytes((x + y + z) % 251 for z in range(N) for y in range(N) for x in range(N)))
        with Server(data_root=root, args=["--cache-mb", "2"]) as s:
            c = s.client()
            st = c.ok("OPEN big.nc")[1]
            assert st == "big.nc V 80 80 80 1 0 %d PREVIEW 1/2" % value(78, 78, 78), st
            # the preview's values are exactly the samples at even indices
            assert c.ok("RANGE")[1] == "0 %d %d 0" % (value(78, 78, 78), 40 ** 3)
            info = c.cmd("INFO")[0]
            assert any(l.startswith("PREVIEW 1/2 40 40 40 of 80 80 80") for l in info), info
            c.ok("SIZE 64 64")
            c.render()
            assert c.cmd("PROBE 32 32")[1].startswith(("OK", "ERR 404"))
            st = c.err("VAR V FULL", 413)
            assert "MB" in st and "budget" in st, st
            assert c.ok("RANGE")[1] == "0 %d %d 0" % (value(78, 78, 78), 40 ** 3)  # unchanged
            assert c.cmd("VAR V EVERYTHING")[1].startswith("ERR 400")
            # a raw brick too: rows read at every other sample
            st = c.ok("OPEN big.raw %d %d %d uint8" % (N, N, N))[1]
            assert st.endswith("PREVIEW 1/2"), st
            mx = max((x + y + z) % 251 for z in range(0, N, 2) for y in range(0, N, 2)
                     for x in range(0, N, 2))
            assert c.ok("RANGE")[1] == "0 %d %d 0" % (mx, 40 ** 3)
        # With room for it, the same file opens whole.
        with Server(data_root=root, args=["--cache-mb", "64"]) as s:
            c = s.client()
            assert c.ok("OPEN big.nc")[1] == "big.nc V 80 80 80 1 0 %d" % value(79, 79, 79)
            assert c.ok("VAR V FULL")[1] == "V 80 80 80 1 0 %d" % value(79, 79, 79)
    finally:
        shutil.rmtree(root, ignore_errors=True)
