"""A real GCM file with latitude stored north to south, from a Debian
package (tests/data/README.md has its provenance): ECHAM5 temperature
t(time, lev, lat, lon) on a T63 Gaussian grid, 192 x 96 x 17, latitude
88.57 .. -88.57 (north first), pressure levels 100000 .. 1000 Pa (surface
first), one step, 2001-01-01.

splatd must show it north up: INFO reports the latitude axis FLIPPED, and
seen from above (VIEW 0 90) the northernmost row of the file is at the top
of the image, in both renderers and in PROBE.  The expected values are read
here from the file itself with ncdump, independently of splatd.  The feature
that tells north from south: on 1 January the northern (winter) polar
stratosphere is the coldest air in the file (about 190 K at 10 hPa) and the
southern (summer) one is some 60 K warmer, so from above, with every sample
opaque, the top of the picture must be dark and the bottom bright.

The same package's CAM file vinth2p.nc stores its hybrid levels model top
first (positive="down") with latitude ascending: from the south (VIEW 0 0)
the model top must be at the top of the picture.

The files come from an installed package (tools/deps.sh test installs it),
not from the repository: where one is missing its test is skipped with a
message, except in CI (CI=true), where a missing file is a failure.
"""
import os
import re
import subprocess
import unittest

from harness import Server

PACKAGE = "libncarg-data"
FOLDER = "/usr/share/ncarg/data/nug"
FILE = "rectilinear_grid_3D.nc"
VAR = "t"
# The same package's CAM file: hybrid levels stored top first, positive="down".
CAM_FOLDER = "/usr/share/ncarg/data/cdf"
CAM_FILE = "vinth2p.nc"
CAM_VAR = "T"
W = H = 192


def require_file(folder=FOLDER, name=FILE):
    path = os.path.join(folder, name)
    if os.path.isfile(path):
        return path
    msg = ("%s is missing: it is shipped by the Debian package %s "
           "(tools/deps.sh test installs it; see tests/data/README.md)" % (path, PACKAGE))
    if os.environ.get("CI") == "true":
        raise AssertionError(msg)
    raise unittest.SkipTest(msg)


_cache = {}


def read_file(path, var=VAR):
    """The coordinate variables and var as lists of floats, from ncdump's
    text (no netCDF library of ours involved)."""
    if path not in _cache:
        txt = subprocess.run(["ncdump", "-v", "lon,lat,lev," + var, path], capture_output=True,
                             text=True, check=True).stdout
        header, body = txt.split("\ndata:", 1)
        dims = {m.group(1): int(m.group(2))
                for m in re.finditer(r"^\s+(\w+) = (?:UNLIMITED ; // \()?(\d+)", header, re.M)}
        out = {"dims": dims, "var": var}
        for m in re.finditer(r"^\s*(\w+) =(.*?);", body, re.M | re.S):
            out[m.group(1)] = [float(v) for v in m.group(2).replace("\n", " ").split(",")]
        _cache[path] = out
    return _cache[path]


def stored(f, i, j, k):
    """The variable (time, lev, lat, lon) at stored indices lon i, lat j,
    lev k of time 0."""
    nx, ny = f["dims"]["lon"], f["dims"]["lat"]
    return f[f["var"]][(k * ny + j) * nx + i]


def trilinear(f, x, j, z):
    """The variable interpolated at stored indices lon x, lat j, lev z."""
    n = (f["dims"]["lon"], f["dims"]["lat"], f["dims"]["lev"])
    g, base, frac = (x, j, z), [], []
    for a in range(3):
        k = min(max(int(g[a] // 1), 0), n[a] - 1)
        base.append(k)
        frac.append(min(max(g[a] - k, 0.0), 1.0))
    s = 0.0
    for q in range(8):
        c, w = [], 1.0
        for a in range(3):
            up = (q >> a) & 1
            c.append(min(base[a] + up, n[a] - 1))
            w *= frac[a] if up else 1 - frac[a]
        s += w * stored(f, *c)
    return s


def setup(c, f, name=FILE, view="0 90"):
    """Every sample opaque, gray from 0.2 at time 0's minimum to 1 at its
    maximum: each pixel shows the face of the box that looks at the viewer."""
    var = f["var"]
    vals = f[var][:f["dims"]["lon"] * f["dims"]["lat"] * f["dims"]["lev"]]
    lo, hi = min(vals), max(vals)
    c.ok("OPEN " + name)
    c.ok("VAR " + var)
    c.ok("FORMAT gray8 raw")
    c.ok("SIZE %d %d" % (W, H))
    c.ok("SHADE OFF")
    c.ok("COLORMAP %r 0.2 0.2 0.2 %r 1 1 1" % (lo, hi))
    c.ok("OPACITY %r 1 %r 1" % (lo, hi))
    c.ok("VIEW " + view)
    return lo, hi


def frame_box(px, renderer):
    """The rows and columns of a W x H gray8 frame that the data cover
    (background 0, the data's darkest gray 0.2 * 255): r0, r1, c0, c1."""
    rows_hit = [y for y in range(H) if max(px[y * W:(y + 1) * W]) > 25]
    cols_hit = [x for x in range(W) if max(px[x::W]) > 25]
    r0, r1, c0, c1 = rows_hit[0], rows_hit[-1], cols_hit[0], cols_hit[-1]
    assert rows_hit == list(range(r0, r1 + 1)), (renderer, rows_hit)
    assert cols_hit == list(range(c0, c1 + 1)), (renderer, cols_hit)
    return r0, r1, c0, c1


def row_means(px, r0, r1, c0, c1):
    """Mean gray of each row, over the columns inside the data (0 outside)."""
    return [sum(px[y * W + c0 + 1:y * W + c1]) / (c1 - c0 - 1) if r0 <= y <= r1 else 0
            for y in range(H)]


def profile_errors(rows, r0, r1, profile, gray):
    """How well the inner rows r0+1..r1-1 match profile (one value per
    shown index, index 0 at the top row), as stored and reversed:
    (correlation, mean abs gray difference) for each."""
    inner = list(range(r0 + 1, r1))
    seen = [rows[y] for y in inner]
    n = len(profile)
    out = []
    for prof in (profile, profile[::-1]):
        want = [gray(prof[min(int((y - r0 + 0.5) / (r1 - r0 + 1) * n), n - 1)]) for y in inner]
        out.append((correlation(seen, want),
                    sum(abs(a - b) for a, b in zip(seen, want)) / len(seen)))
    return out


def edge_probe(c, px, rows):
    """PROBE down column px at each of rows in turn; the first hit (the
    picture's edge rows are the kernel's fringe, which a ray may miss) as
    (grid x, y, z, value, {dimension: coordinate})."""
    for py in rows:
        data, status = c.cmd("PROBE %d %d" % (px, py))
        if status.startswith("OK "):
            coord = {l.split()[1]: float(l.split()[2]) for l in data
                     if l.startswith("COORD ") and l.split()[1] != "time"}
            gx, gy, gz, value = (float(v) for v in status.split()[1:5])
            return gx, gy, gz, value, coord
        assert status.startswith("ERR 404"), status
    raise AssertionError("no PROBE hit in column %d, rows %s" % (px, list(rows)))


def correlation(a, b):
    n = len(a)
    ma, mb = sum(a) / n, sum(b) / n
    cov = sum((x - ma) * (y - mb) for x, y in zip(a, b))
    va = sum((x - ma) ** 2 for x in a) ** 0.5
    vb = sum((y - mb) ** 2 for y in b) ** 0.5
    return cov / (va * vb)


def test_the_file_stores_latitude_north_to_south_and_info_says_it_is_flipped():
    path = require_file()
    f = read_file(path)
    nx, ny, nz = f["dims"]["lon"], f["dims"]["lat"], f["dims"]["lev"]
    lat, lon, lev = f["lat"], f["lon"], f["lev"]
    # What makes this file worth testing: north first, surface first.
    assert (nx, ny, nz) == (192, 96, 17), f["dims"]
    assert lat[0] > 88 and lat[-1] < -88 and all(a > b for a, b in zip(lat, lat[1:])), lat[:3]
    assert all(a > b for a, b in zip(lev, lev[1:])) and lev[0] == 100000, lev
    with Server(data_root=FOLDER) as s:
        c = s.client()
        c.ok("OPEN " + FILE)
        status = c.ok("VAR " + VAR)[1].split()
        assert status[:5] == [VAR, str(nx), str(ny), str(nz), "1"], status
        assert abs(float(status[5]) - min(f[VAR])) < 1e-3, (status, min(f[VAR]))
        assert abs(float(status[6]) - max(f[VAR])) < 1e-3, (status, max(f[VAR]))
        data, _ = c.ok("INFO")
        axes = [l.split() for l in data if l.startswith("AXIS ")]
        assert [a[:4] for a in axes] == [["AXIS", "x", "lon", "longitude"],
                                         ["AXIS", "y", "lat", "latitude"],
                                         ["AXIS", "z", "lev", "vertical"]], axes
        ranges = {a[1]: [float(v) for v in a[-3].split("..")] for a in axes}
        assert abs(ranges["y"][0] - lat[0]) < 1e-5 and abs(ranges["y"][1] - lat[-1]) < 1e-5, axes
        assert abs(ranges["x"][0] - lon[0]) < 1e-5 and abs(ranges["x"][1] - lon[-1]) < 1e-5, axes
        assert ranges["z"] == [lev[0], lev[-1]], axes
        # Latitude runs north to south along its index: shown reversed.  Longitude
        # ascends and pressure falls upward from the surface: shown as stored.
        assert [a[-1] for a in axes] == ["-", "FLIPPED", "-"], axes
        assert axes[2][4] == "down" and axes[1][-2] == "degrees_north", axes
        assert "SELECTED %s 0 %d %d %d 1" % (VAR, nx, ny, nz) in data, data


def test_the_northernmost_row_is_at_the_top_from_above_in_both_renderers():
    path = require_file()
    f = read_file(path)
    nx, ny, nz = f["dims"]["lon"], f["dims"]["lat"], f["dims"]["lev"]
    top = nz - 1            # 10 hPa, the level an opaque view from above shows
    zonal = [sum(stored(f, i, j, top) for i in range(nx)) / nx for j in range(ny)]
    # The feature, from the file: the stored first rows (north) are the cold ones.
    north, south = sum(zonal[:5]) / 5, sum(zonal[-5:]) / 5
    assert south - north > 40, (north, south)
    with Server(data_root=FOLDER) as s:
        c = s.client()
        lo, hi = setup(c, f)

        def gray(v):
            return 255 * (0.2 + 0.8 * (v - lo) / (hi - lo))

        for renderer in ("SPLAT", "SLICE"):
            c.ok("RENDERER " + renderer)
            hdr, px, _ = c.render()
            assert (hdr["width"], hdr["height"]) == (W, H), hdr
            r0, r1, c0, c1 = frame_box(px, renderer)
            # The globe, 360 by 177 degrees, seen from above: twice as wide as high.
            aspect = (c1 - c0 + 1) / (r1 - r0 + 1)
            assert 1.8 < aspect < 2.2, (renderer, r0, r1, c0, c1)
            rows = row_means(px, r0, r1, c0, c1)
            # North up: the top row is the file's first (northernmost) row.
            (r_up, err_up), (r_down, err_down) = profile_errors(rows, r0, r1, zonal, gray)
            assert r_up > 0.95 and r_down < 0, (renderer, r_up, r_down)
            assert err_up < 3 and err_down > 10 * err_up, (renderer, err_up, err_down)
            # The top rows are the dark (northern winter) ones.
            assert sum(rows[r0 + 1:r0 + 6]) / 5 < gray(north) + 8, (renderer, rows[r0:r0 + 6])
            assert sum(rows[r1 - 5:r1]) / 5 > gray(south) - 8, (renderer, rows[r1 - 5:r1 + 1])

            # PROBE near the top of the picture hits the file's northernmost row...
            mid = (c0 + c1) // 2
            gx, gy, gz, value, coord = edge_probe(c, mid, range(r0, r0 + 4))
            assert gy > ny - 1.5 and gz > nz - 1.5, (renderer, gx, gy, gz)
            assert coord["lat"] > f["lat"][1], (renderer, coord)
            want = trilinear(f, gx, ny - 1 - gy, gz)       # shown y -> stored row
            assert abs(value - want) < 0.05, (renderer, value, want)
            assert abs(trilinear(f, gx, gy, gz) - want) > 20   # the unflipped reading is far off
            lon = f["lon"][0] + (f["lon"][1] - f["lon"][0]) * gx
            assert abs(coord["lon"] - lon) < 1e-3, (coord, lon)
            # ... and near the bottom its southernmost.
            gx, gy, gz, value, coord = edge_probe(c, mid, range(r1, r1 - 4, -1))
            assert gy < 0.5 and coord["lat"] < f["lat"][-2], (renderer, gy, coord)
            want = trilinear(f, gx, ny - 1 - gy, gz)
            assert abs(value - want) < 0.05, (renderer, value, want)


def test_cam_levels_stored_top_first_show_the_model_top_at_the_top_from_the_south():
    """vinth2p.nc (same package): CAM T(time=2, lev=18, lat=64, lon=128),
    hybrid sigma-pressure levels 4.8 .. 992.5 stored model top first with
    positive="down", latitude ascending.  splatd must reverse z only; from
    the south (VIEW 0 0) every row of the picture is a level of the file's
    southernmost row, the top row its first level (the model top)."""
    path = require_file(CAM_FOLDER, CAM_FILE)
    f = read_file(path, CAM_VAR)
    nx, ny, nz = f["dims"]["lon"], f["dims"]["lat"], f["dims"]["lev"]
    lat, lev = f["lat"], f["lev"]
    assert (nx, ny, nz) == (128, 64, 18), f["dims"]
    assert all(a < b for a, b in zip(lat, lat[1:])), lat[:3]
    assert all(a < b for a, b in zip(lev, lev[1:])) and lev[0] < 5 and lev[-1] > 990, lev
    # The southernmost row's zonal mean at each level, model top first.
    levels = [sum(stored(f, i, 0, k) for i in range(nx)) / nx for k in range(nz)]
    with Server(data_root=CAM_FOLDER) as s:
        c = s.client()
        lo, hi = setup(c, f, CAM_FILE, "0 0")
        axes = [l.split() for l in c.ok("INFO")[0] if l.startswith("AXIS ")]
        assert [a[-1] for a in axes] == ["-", "-", "FLIPPED"], axes
        assert axes[2][2:5] == ["lev", "vertical", "down"], axes

        def gray(v):
            return 255 * (0.2 + 0.8 * (v - lo) / (hi - lo))

        for renderer in ("SPLAT", "SLICE"):
            c.ok("RENDERER " + renderer)
            hdr, px, _ = c.render()
            r0, r1, c0, c1 = frame_box(px, renderer)
            rows = row_means(px, r0, r1, c0, c1)
            (r_up, err_up), (r_down, err_down) = profile_errors(rows, r0, r1, levels, gray)
            assert r_up > 0.9 and r_down < r_up - 0.5, (renderer, r_up, r_down)
            assert err_up < 5 and err_down > 4 * err_up, (renderer, err_up, err_down)
            # PROBE in the top row hits the model top of the southernmost row.
            mid = (c0 + c1) // 2
            gx, gy, gz, value, coord = edge_probe(c, mid, range(r0, r0 + 4))
            assert gy < 0.5 and gz > nz - 1.5, (renderer, gx, gy, gz)
            assert coord["lev"] < lev[1] and coord["lat"] < lat[1], (renderer, coord)
            want = trilinear(f, gx, gy, nz - 1 - gz)       # shown z -> stored level
            assert abs(value - want) < 0.05, (renderer, value, want)
            assert abs(trilinear(f, gx, gy, gz) - want) > 10   # the unflipped reading is far off
            # ... and in the bottom row the level nearest the ground.
            gx, gy, gz, value, coord = edge_probe(c, mid, range(r1, r1 - 4, -1))
            assert gz < 0.5 and coord["lev"] > lev[-2], (renderer, gz, coord)
            want = trilinear(f, gx, gy, nz - 1 - gz)
            assert abs(value - want) < 0.05, (renderer, value, want)
