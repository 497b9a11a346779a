"""Geoscience data shown the way its users see it (docs/data.md,
"Orientation"): +x east, +y north, +z up from the file's CF coordinates,
whatever order it stores them in.

Synthetic CF files (written here with ncgen) hold one bright feature in the
north-east top corner of an otherwise empty field; latitude runs north to
south or south to north, the vertical axis is pressure (grows downward),
height with positive="up" or depth with positive="down", stored both ways.
Seen from above (VIEW 0 90: +x right, +y up) the feature must be in the
top-right quadrant of the image; from the south (VIEW 0 0: +x right, +z up)
in the top-right quadrant too; for both renderers.  FLIP reverses an axis on
top of that; the real files of ../shared/data keep their orientation.
"""
import os
import shutil
import subprocess
import tempfile
import zlib

from harness import Server

NX, NY, NZ = 12, 10, 8


def cdl(name, lats, levs, lev_atts):
    """A T(lev, lat, lon) field, 100 in the cells whose longitude, latitude and
    height are all in the upper third (east, north, up), 0 elsewhere."""
    lons = [i * 30.0 for i in range(NX)]
    lon_hi = lons[-1] - (lons[-1] - lons[0]) / 3
    lat_hi = max(lats) - (max(lats) - min(lats)) / 3
    up = lev_atts.get("positive", "up") == "up" and "hPa" not in lev_atts.get("units", "")
    top = max(levs) if up else min(levs)
    bottom = min(levs) if up else max(levs)
    lev_hi = top - (top - bottom) / 3
    vals = []
    for lev in levs:
        for lat in lats:
            for lon in lons:
                hi_z = lev >= lev_hi if up else lev <= lev_hi
                vals.append(100 if lon >= lon_hi and lat >= lat_hi and hi_z else 0)
    atts = "".join('  lev:%s = "%s" ;\n' % kv for kv in lev_atts.items())
    return """netcdf %s {
dimensions: lon = %d ; lat = %d ; lev = %d ;
variables:
  double lon(lon) ; lon:units = "degrees_east" ;
  double lat(lat) ; lat:units = "degrees_north" ;
  double lev(lev) ;
%s  float T(lev, lat, lon) ;
data:
  lon = %s ;
  lat = %s ;
  lev = %s ;
  T = %s ;
}
""" % (name, NX, NY, NZ, atts, ", ".join("%g" % x for x in lons),
       ", ".join("%g" % x for x in lats), ", ".join("%g" % x for x in levs),
       ", ".join(str(v) for v in vals))


LAT_UP = [-80 + 160.0 * i / (NY - 1) for i in range(NY)]
LAT_DOWN = LAT_UP[::-1]
PLEV_DOWN = [1000, 925, 850, 700, 500, 300, 200, 100]        # surface first
CASES = {
    # name: (latitudes, levels, level attributes)
    "lat_n2s_plev_sfc_first": (LAT_DOWN, PLEV_DOWN, {"units": "hPa"}),
    "lat_s2n_plev_top_first": (LAT_UP, PLEV_DOWN[::-1], {"units": "hPa"}),
    "lat_n2s_height_up": (LAT_DOWN, [i * 1000.0 for i in range(NZ)],
                          {"units": "m", "positive": "up"}),
    "lat_s2n_height_up_top_first": (LAT_UP, [(NZ - 1 - i) * 1000.0 for i in range(NZ)],
                                    {"units": "m", "positive": "up"}),
    "lat_s2n_depth_down": (LAT_UP, [i * 10.0 for i in range(NZ)],
                           {"units": "m", "positive": "down"}),
    "lat_n2s_depth_down_bottom_first": (LAT_DOWN, [(NZ - 1 - i) * 10.0 for i in range(NZ)],
                                        {"units": "m", "positive": "down"}),
}


def make_root():
    root = tempfile.mkdtemp(prefix="splatd-cf-")
    for name, (lats, levs, atts) in CASES.items():
        path = os.path.join(root, name + ".cdl")
        with open(path, "w") as f:
            f.write(cdl(name, lats, levs, atts))
        subprocess.run(["ncgen", "-o", os.path.join(root, name + ".nc"), path], check=True)
        os.unlink(path)
    return root


def centroid(c):
    """Brightness centroid of a gray8 frame, as fractions (x right, y down)."""
    data, status = c.cmd("RENDER")
    assert status.startswith("OK"), status
    _, hdr, px = [d for d in data if isinstance(d, tuple)][0]
    w, h = hdr["width"], hdr["height"]
    sx = sy = tot = 0.0
    for y in range(h):
        row = px[y * w:(y + 1) * w]
        for x, v in enumerate(row):
            if v > 20:
                sx += v * x
                sy += v * y
                tot += v
    assert tot > 0, "the feature is not visible"
    return sx / tot / w, sy / tot / h


def setup(c, name):
    c.ok("OPEN %s.nc" % name)
    c.ok("FORMAT gray8 raw")
    c.ok("SIZE 96 96")
    c.ok("SHADE OFF")
    c.ok("SPACING 1 1 1")   # a cube of cells: the picture's corners are the data's
    c.ok("OPACITY 0 0 50 0 100 1")
    c.ok("COLORMAP gray")


def test_feature_in_the_north_east_top_corner_shows_top_right_from_above_and_from_the_south():
    root = make_root()
    try:
        with Server(data_root=root) as s:
            c = s.client()
            for name in CASES:
                setup(c, name)
                for renderer in ("SPLAT", "SLICE"):
                    c.ok("RENDERER " + renderer)
                    c.ok("VIEW 0 90")
                    x, y = centroid(c)
                    assert x > 0.55 and y < 0.45, (name, renderer, "from above", x, y)
                    c.ok("VIEW 0 0")
                    x, y = centroid(c)
                    assert x > 0.55 and y < 0.45, (name, renderer, "from the south", x, y)
                # PROBE through the feature's centre seen from above hits it.
                c.ok("RENDERER SPLAT")
                c.ok("VIEW 0 90")
                x, y = centroid(c)
                data, status = c.cmd("PROBE %d %d" % (int(x * 96), int(y * 96)))
                assert status.startswith("OK"), (name, status)
                assert float(status.split()[-1]) > 50, (name, status)
                # ... and names where it is: east and north of the upper thirds
                coord = {l.split()[1]: float(l.split()[2]) for l in data if l.startswith("COORD ")}
                lats, levs, atts = CASES[name]
                assert coord["lon"] >= 330 * 2 / 3 - 15, (name, coord)
                assert coord["lat"] >= max(lats) - (max(lats) - min(lats)) / 3 - 10, (name, coord)
                assert set(coord) == {"lon", "lat", "lev"}, coord
                data, status = c.cmd("INFO")
                axes = [l for l in data if l.startswith("AXIS ")]
                assert [a.split()[1] for a in axes] == ["x", "y", "z"], axes
                lats, levs, atts = CASES[name]
                assert axes[1].split()[-1] == ("FLIPPED" if lats[0] > lats[-1] else "-"), axes
                assert axes[0].split()[3] == "longitude" and axes[1].split()[3] == "latitude"
                assert axes[2].split()[3] == "vertical", axes
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_flip_reverses_an_axis_and_changes_nothing_on_a_bad_argument():
    root = make_root()
    try:
        with Server(data_root=root) as s:
            c = s.client()
            setup(c, "lat_s2n_depth_down")
            c.ok("VIEW 0 90")
            x0, y0 = centroid(c)
            assert c.ok("FLIP y ON")[1] == "y ON"
            x1, y1 = centroid(c)
            assert x1 > 0.55 and y1 > 0.55, (x1, y1)        # now south-east
            assert c.ok("FLIP x ON")[1] == "x ON"
            x2, y2 = centroid(c)
            assert x2 < 0.45 and y2 > 0.55, (x2, y2)        # south-west
            info = [l for l in c.cmd("INFO")[0] if l.startswith("AXIS ")]
            # depth grows downward: the file's own orientation already flips z
            assert [a.split()[-1] for a in info] == ["FLIPPED", "FLIPPED", "FLIPPED"], info
            for bad in ("FLIP w ON", "FLIP x MAYBE", "FLIP x"):
                assert c.cmd(bad)[1].startswith("ERR 400"), bad
            assert centroid(c) == (x2, y2)                   # unchanged
            c.ok("FLIP x OFF")
            c.ok("FLIP y OFF")
            assert centroid(c) == (x0, y0)
            # A new OPEN starts from the file's own orientation.
            c.ok("FLIP z ON")
            setup(c, "lat_s2n_depth_down")
            c.ok("VIEW 0 90")
            assert centroid(c) == (x0, y0)
        with Server() as s:
            c = s.client()
            assert c.cmd("FLIP x ON")[1].startswith("ERR 409")
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_real_files_keep_their_orientation():
    """NCEP: latitude ascending in units "degrees north", pressure levels
    surface first: nothing is flipped.  WRF: no coordinate variables on its
    grid dimensions: nothing is flipped."""
    with Server() as s:
        c = s.client()
        c.ok("OPEN geocat_NCEP_06_climo.nc")
        axes = [l for l in c.cmd("INFO")[0] if l.startswith("AXIS ")]
        assert [a.split()[3] for a in axes] == ["longitude", "latitude", "vertical"], axes
        assert [a.split()[-1] for a in axes] == ["-", "-", "-"], axes
        c.ok("OPEN wrf-python_ci_test_file.nc")
        axes = [l for l in c.cmd("INFO")[0] if l.startswith("AXIS ")]
        assert [a.split()[-1] for a in axes] == ["-", "-", "-"], axes


def test_geographic_grids_get_a_vertical_scale_and_spacing_answers_it():
    """Degrees across and levels up share no unit: the default makes the
    box a quarter as high as it is wide; INFO says so, SPACING with no
    arguments answers the spacing in force."""
    with Server() as s:
        c = s.client()
        c.ok("OPEN geocat_NCEP_06_climo.nc")
        sp = [l for l in c.cmd("INFO")[0] if l.startswith("SPACING ")][0].split()
        assert sp[-1] == "geographic", sp
        sx, sy, sz = (float(x) for x in sp[1:4])
        nx, ny, nz = 128, 64, 12
        assert abs(sz * (nz - 1) - 0.25 * max(sx * (nx - 1), sy * (ny - 1))) < 1e-3 * sz
        assert c.ok("SPACING")[1] == " ".join(sp[1:4])
        c.ok("SPACING 1 1 30")
        assert c.ok("SPACING")[1] == "1 1 30"
        assert [l for l in c.cmd("INFO")[0] if l.startswith("SPACING ")][0].endswith(" user")
        assert c.cmd("SPACING 1 2")[1].startswith("ERR 400")
        assert c.ok("SPACING")[1] == "1 1 30"


def test_probe_answers_coordinates_and_the_date():
    """PROBE's COORD lines: longitude, latitude and level at the point it
    found (the demo's grid: lon -110 + 0.5 i, lat 20 + 0.5 j, lev 0.25 +
    0.5 k km), and the time step's date."""
    from harness import BUILD
    with Server(data_root=os.path.join(BUILD, "demo")) as s:
        c = s.client()
        c.ok("OPEN atmos_demo.nc")
        c.ok("TIME 3")
        c.ok("VIEW 0 90")
        data, status = c.cmd("PROBE 256 256")
        assert status.startswith("OK"), status
        gx, gy, gz = (float(v) for v in status.split()[1:4])
        coord = {l.split()[1]: l.split()[2:] for l in data if l.startswith("COORD ")}
        assert abs(float(coord["lon"][0]) - (-110 + 0.5 * gx)) < 1e-3, (coord, gx)
        assert abs(float(coord["lat"][0]) - (20 + 0.5 * gy)) < 1e-3, (coord, gy)
        assert abs(float(coord["lev"][0]) - (0.25 + 0.5 * gz)) < 1e-3, (coord, gz)
        assert coord["lon"][1] == "degrees_east" and coord["lev"][1] == "km"
        assert coord["time"] == ["2026-01-01T09:00:00Z"], coord
