"""Metadata and values of the real datasets in ../shared/data, through the
protocol, checked against values computed here independently: from
`ncdump` output (dimensions, variables, data with the CF rules applied in
python) and from the raw bytes of the raw bricks."""
import math
import re
import struct
import subprocess

from harness import Server, shared

NETCDF_FILES = ["wrf-python_ci_test_file.nc", "geocat_NCEP_06_climo.nc",
                "iris_small_theta_colpex.nc", "nibabel_minc1_4d.mnc"]


def ncdump_header(path):
    """-> (dims {name: (len, unlimited)}, vars {name: (type, [dims], {attr: text})})."""
    out = subprocess.run(["ncdump", "-h", path], capture_output=True, text=True,
                         check=True).stdout
    dims, variables = {}, {}
    section = None
    current = None
    for line in out.splitlines():
        s = line.strip()
        if s == "dimensions:":
            section = "dims"
            continue
        if s == "variables:":
            section = "vars"
            continue
        if s.startswith("//") or s.startswith("group attributes") or s == "}":
            section = None if s == "}" else section
            continue
        if section == "dims":
            m = re.match(r"(\S+) = (UNLIMITED ; // \((\d+) currently\)|(\d+) ;)", s)
            if m:
                if m.group(3):
                    dims[m.group(1)] = (int(m.group(3)), True)
                else:
                    dims[m.group(1)] = (int(m.group(4)), False)
        elif section == "vars":
            m = re.match(r"(\w+) (\S+?)(\((.*)\))? ;$", s)
            if m and not s.startswith(("//",)) and ":" not in s.split("(")[0]:
                name = m.group(2)
                dl = [d.strip() for d in m.group(4).split(",")] if m.group(4) else []
                variables[name] = (m.group(1), dl, {})
                current = name
                continue
            m = re.match(r"(\S+?):(\S+) = (.*) ;$", s)
            if m and m.group(1) in variables:
                variables[m.group(1)][2][m.group(2)] = m.group(3)
    return dims, variables


def ncdump_values(path, var):
    """All values of var in file order; fill values ('_') become None."""
    out = subprocess.run(["ncdump", "-v", var, "-p", "9,17", path], capture_output=True,
                         text=True, check=True).stdout
    body = out.split("data:", 1)[1]
    body = body.split("%s =" % var, 1)[1].rsplit(";", 1)[0]
    vals = []
    for tok in body.replace("\n", " ").split(","):
        tok = tok.strip()
        if not tok:
            continue
        if tok == "_":
            vals.append(None)
        else:
            vals.append(float(tok.rstrip("fbsLU").replace("NaNf", "nan").replace("NaN", "nan")))
    return vals


def attr_numbers(text):
    return [float(x.strip().rstrip("fbsLU")) for x in text.split(",")]


def cf_min_max(path, var, t, nt):
    """Independent CF decoding of var at time t: min, max, valid count."""
    dims, variables = ncdump_header(path)
    typ, dl, attrs = variables[var]
    vals = ncdump_values(path, var)
    step = len(vals) // nt
    vals = vals[t * step:(t + 1) * step]
    fill = attr_numbers(attrs["_FillValue"]) if "_FillValue" in attrs else []
    missing = attr_numbers(attrs["missing_value"]) if "missing_value" in attrs else []
    lo, hi = -math.inf, math.inf
    if "valid_range" in attrs:
        lo, hi = attr_numbers(attrs["valid_range"])
    if "valid_min" in attrs:
        lo = attr_numbers(attrs["valid_min"])[0]
    if "valid_max" in attrs:
        hi = attr_numbers(attrs["valid_max"])[0]
    scale = attr_numbers(attrs["scale_factor"])[0] if "scale_factor" in attrs else 1.0
    offset = attr_numbers(attrs["add_offset"])[0] if "add_offset" in attrs else 0.0
    good = []
    for v in vals:
        if v is None or math.isnan(v) or v in fill or v in missing or v < lo or v > hi:
            continue
        good.append(v * scale + offset)
    return min(good), max(good), len(good), len(vals) - len(good)


def close(a, b, rel=1e-5):
    return abs(a - b) <= rel * max(1.0, abs(a), abs(b))


def test_dims_and_vars_match_ncdump():
    with Server() as s:
        c = s.client()
        for f in NETCDF_FILES:
            c.ok("OPEN " + f)
            dims, variables = ncdump_header(shared(f))
            data, st = c.ok("DIMS")
            got = {}
            for d in data:
                p = d.split()
                got[p[1]] = (int(p[2]), len(p) > 3 and p[3] == "UNLIMITED")
            assert got == dims, (f, got, dims)
            data, st = c.ok("VARS")
            gotv = {}
            for d in data:
                p = d.split(" ", 6)
                gotv[p[1]] = (p[2], [] if p[3] == "-" else p[3].split(","), p[5])
            assert set(gotv) == set(variables), (f, set(gotv) ^ set(variables))
            for name, (typ, dl, attrs) in variables.items():
                assert gotv[name][0] == typ, (f, name, gotv[name], typ)
                assert gotv[name][1] == dl, (f, name)


def test_renderable_variables():
    with Server() as s:
        c = s.client()
        c.ok("OPEN wrf-python_ci_test_file.nc")
        data, _ = c.ok("VARS")
        rend = {d.split()[1] for d in data if d.split()[5] == "RENDERABLE"}
        for v in ("U", "V", "W", "PH", "PHB", "T", "P", "PB", "QVAPOR", "QCLOUD", "QRAIN"):
            assert v in rend, v
        for v in ("XLAT", "XLONG", "Times", "T2", "PSFC"):
            assert v not in rend, v
        c.ok("OPEN geocat_NCEP_06_climo.nc")
        data, _ = c.ok("VARS")
        rend = {d.split()[1] for d in data if d.split()[5] == "RENDERABLE"}
        assert {"T", "U", "V", "Z3", "OMEGA", "RELHUM", "SHUM"} <= rend, rend
        assert "PS" not in rend and "lat" not in rend


def test_wrf_values_time_labels():
    path = shared("wrf-python_ci_test_file.nc")
    with Server() as s:
        c = s.client()
        c.ok("OPEN wrf-python_ci_test_file.nc")
        for var in ("QVAPOR", "T"):
            st = c.ok("VAR " + var)[1].split()
            assert st[0] == var and st[1:5] == ["48", "48", "14", "4"], st
            for t in (0, 3):
                data, tst = c.ok("TIME %d" % t)
                lo, hi, nvalid, nmiss = cf_min_max(path, var, t, 4)
                r = c.ok("RANGE")[1].split()
                assert close(float(r[0]), lo) and close(float(r[1]), hi), (var, t, r, lo, hi)
                assert int(r[2]) == nvalid and int(r[3]) == nmiss
        data, st = c.ok("TIME 1")
        assert data == ["LABEL 2005-08-28_15:00:00", "DATE 2005-08-28T15:00:00Z"], data
        c.err("TIME 4", 400)
        c.err("TIME -1", 400)


def test_geocat_missing_values_and_levels():
    path = shared("geocat_NCEP_06_climo.nc")
    with Server() as s:
        c = s.client()
        st = c.ok("OPEN geocat_NCEP_06_climo.nc")[1]
        c.ok("VAR T")
        lo, hi, nvalid, nmiss = cf_min_max(path, "T", 0, 1)
        r = c.ok("RANGE")[1].split()
        assert close(float(r[0]), lo) and close(float(r[1]), hi), (r, lo, hi)
        assert (int(r[2]), int(r[3])) == (nvalid, nmiss)
        st = c.ok("VAR SHUM")[1].split()
        assert st[1:5] == ["128", "64", "8", "1"], st


def test_iris_time_axis_coordinate():
    path = shared("iris_small_theta_colpex.nc")
    times = ncdump_values(path, "time")
    with Server() as s:
        c = s.client()
        st = c.ok("OPEN iris_small_theta_colpex.nc")[1].split()
        assert st[1] == "air_potential_temperature" and st[2:6] == ["83", "83", "10", "6"], st
        for t in (0, 5):
            data, st = c.ok("TIME %d" % t)
            p = st.split(" ", 2)
            assert int(p[0]) == t and close(float(p[1]), times[t], 1e-12), (st, times[t])
            assert p[2] == "hours since 1970-01-01 00:00:00"
            lo, hi, nvalid, nmiss = cf_min_max(path, "air_potential_temperature", t, 6)
            r = c.ok("RANGE")[1].split()
            assert close(float(r[0]), lo) and close(float(r[1]), hi)
        data, _ = c.ok("INFO")
        assert "TIMEAXIS time 6 hours since 1970-01-01 00:00:00" in data, data
        assert "FORMAT netCDF-4" in data


def test_minc_file_opens_as_unsigned_bytes():
    with Server() as s:
        c = s.client()
        st = c.ok("OPEN nibabel_minc1_4d.mnc")[1].split()
        assert st[1] == "image" and st[2:6] == ["20", "20", "10", "2"], st
        data, _ = c.ok("INFO")
        assert "FORMAT classic" in data
        r = c.ok("RANGE")[1].split()
        assert int(r[2]) + int(r[3]) == 20 * 20 * 10
        assert float(r[0]) >= 0.0, r   # unsigned: no negative bytes


RAW = [("neghip_64x64x64_uint8.raw", (64, 64, 64), "uint8"),
       ("fuel_64x64x64_uint8.raw", (64, 64, 64), "uint8"),
       ("silicium_98x34x34_uint8.raw", (98, 34, 34), "uint8"),
       ("nucleon_41x41x41_uint8.raw", (41, 41, 41), "uint8"),
       ("bucky_32x32x32_uint8.raw", (32, 32, 32), "uint8"),
       ("walnut_128x96x114_uint16le.raw", (128, 96, 114), "uint16")]


def test_raw_bricks_min_max_histogram():
    with Server() as s:
        c = s.client()
        for name, (nx, ny, nz), typ in RAW:
            with open(shared(name), "rb") as f:
                raw = f.read()
            vals = raw if typ == "uint8" else struct.unpack("<%dH" % (len(raw) // 2), raw)
            st = c.ok("OPEN %s %d %d %d %s" % (name, nx, ny, nz, typ))[1].split()
            assert st[1:6] == ["value", str(nx), str(ny), str(nz), "1"], st
            r = c.ok("RANGE")[1].split()
            assert (float(r[0]), float(r[1])) == (min(vals), max(vals)), (name, r)
            assert (int(r[2]), int(r[3])) == (nx * ny * nz, 0)
            data, st = c.ok("HISTOGRAM 16")
            counts = [int(d.split()[3]) for d in data]
            lo, hi = min(vals), max(vals)
            width = (hi - lo) / 16.0
            expect = [0] * 16
            for v in vals:
                b = min(15, int((v - lo) / width)) if width > 0 else 0
                expect[b] += 1
            assert counts == expect, (name, counts, expect)
