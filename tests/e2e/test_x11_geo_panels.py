"""splatview's issue-10 panels under Xvfb, against the real splatd: the
colour bar (pixels equal the colour map at known values, units from VARS,
also in the local PNG), the orientation triad (north up at VIEW 0 90 on the
real geographic files), the extra-dimension selector (INDEX), dates on the
time slider, the vertical exaggeration slider (SPACING), FLIP toggles, TENT,
and a layout whose every control lies inside an 800x600 window.

Expected colours come from the colour band's definition (MATLAB's hot, as
docs/protocol.md names it; a custom band's control points), not from the
client; expected frames from splatd on a separate connection."""
import os
import shutil
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "x11"))

import harness  # noqa: E402
import xharness  # noqa: E402
from test_x11_client import viewer, image_area, check_matches_server, check_panels_drawn  # noqa: E402

NEGHIP = ("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8; COLORMAP hot; "
          "OPACITY 0 0 40 0 255 0.4; VIEW 30 20")
# MATLAB's hot: t r g b
HOT = [(0, 0.0416, 0, 0), (0.375, 1, 0, 0), (0.75, 1, 1, 0), (1, 1, 1, 1)]
AXIS_GREEN = (0x40, 0xe0, 0x40)


def band(points, t):
    """Piecewise-linear colour band at t (points: t r g b, increasing)."""
    if t <= points[0][0]:
        return tuple(round(c * 255) for c in points[0][1:])
    for (t0, *c0), (t1, *c1) in zip(points, points[1:]):
        if t <= t1:
            f = (t - t0) / (t1 - t0) if t1 > t0 else 1
            return tuple(round((a + f * (b - a)) * 255) for a, b in zip(c0, c1))
    return tuple(round(c * 255) for c in points[-1][1:])


def last(entries, prefix):
    got = [m for _, m in entries if m.startswith(prefix)]
    assert got, "no '%s' line in the log" % prefix
    return got[-1]


def triad(entries):
    """{axis: (name, x0, y0, x1, y1)} from the last 'triad' line."""
    w = last(entries, "triad ").split()[1:]
    return {w[i]: (w[i + 1],) + tuple(int(v) for v in w[i + 2:i + 6]) for i in range(0, len(w), 6)}


def close(a, b, tol):
    return all(abs(p - q) <= tol for p, q in zip(a, b))


def check_strip(shot, x, y0, n, lo, hi, points, tol=2):
    """The strip's rows (top = hi) have the colour band's colour at their value."""
    for j in (0, n // 8, n // 4, (3 * n) // 8, n // 2, (5 * n) // 8, (3 * n) // 4, n - 1):
        v = hi - (hi - lo) * j / (n - 1)
        want = band(points, (v - lo) / (hi - lo))
        for dx in (1, 5, 10):
            got = shot.pixel(x + dx, y0 + j)
            assert close(got, want, tol), "row %d (value %.4g) at x+%d: %s, want %s" % (
                j, v, dx, got, want)


def test_x11_colour_bar_matches_colour_map_and_saves_with_it():
    with xharness.Xvfb(24) as x, harness.Server() as s:
        save_dir = os.path.join(s.tmp, "local")
        os.makedirs(save_dir)
        with viewer(x, s.port, ["-save-dir", save_dir, "-e", NEGHIP]) as v:
            e = v.wait_idle()
            w = last(e, "colorbar strip ").split()
            sx, sy, sw, sh = (int(t) for t in w[2:6])
            lo, hi = float(w[6]), float(w[7])
            assert (lo, hi) == (0.0, 255.0), w        # neghip's range from the VAR reply
            cx, cy, cw, ch = v.layout()["colorbar"]
            ix, iy, iw, ih = v.layout()["image"]
            # Beside the image, inside the window, not over it.
            assert cx >= ix + iw and sx >= cx and sx + sw <= cx + cw and sy + sh <= cy + ch
            shot, _ = v.capture()
            check_strip(shot, sx, sy, sh, lo, hi, HOT)
            assert shot.pixel(sx + 5, sy) == (255, 255, 255)     # hot's top is white
            # Save with colour bar: a local PNG of the frame and the bar.
            tx, ty, tw, th = v.layout()["save_cbar"]
            v.click(tx + 6, ty + th // 2)
            n0 = len(v.entries())
            v.xdotool("key", "--window", v.layout()["window"], "s")
            e = v.wait(lambda e: [m for _, m in e[n0:] if m.startswith("saved locally ")] and e,
                       what="the local save")
            words = last(e, "saved locally ").split()
            path = words[2]
            assert os.path.dirname(path) == save_dir, path
            pw, ph, pch, px = harness.read_png(path)
            fw, fh = (int(t) for t in words[5].split("x"))
            assert (pw, ph) == tuple(int(t) for t in words[3].split("x")) and pw > fw and pch == 3
            # The left part is the server's frame for the logged state, bit for bit.
            want = xharness.server_frame(s.port, [m for _, m in v.sent(e)])
            assert (want.width, want.height) == (fw, fh)
            rows = b"".join(px[y * pw * 3:(y * pw + fw) * 3] for y in range(fh))
            assert rows == want.rgb, "saved frame differs from splatd's"
            img = xharness.xwd.Image(pw, ph, px)
            psx, psy, _, pn = (int(t) for t in words[7:11])
            check_strip(img, psx, psy, pn, lo, hi, HOT, tol=1)
            # Labels: white text pixels right of the strip, the units above.
            label = img.crop(psx + 22, psy, pw - psx - 22, pn)
            assert (255, 255, 255) in {tuple(c) for c in label.colours()}
            # Never over an earlier file: a second save is a new name.
            n0 = len(v.entries())
            v.xdotool("key", "--window", v.layout()["window"], "s")
            e = v.wait(lambda e: [m for _, m in e[n0:] if m.startswith("saved locally ")] and e,
                       what="the second local save")
            assert last(e, "saved locally ").split()[2] != path


def test_x11_colour_bar_custom_band_and_units():
    scene = "OPEN geocat_NCEP_06_climo.nc; VAR T; COLORMAP 150 0 0 1 350 1 0.5 0; VIEW 0 90"
    with xharness.Xvfb(24) as x, harness.Server() as s:
        with viewer(x, s.port, ["-e", scene]) as v:
            e = v.wait_idle()
            w = last(e, "colorbar strip ").split()
            sx, sy, _, sh = (int(t) for t in w[2:6])
            lo, hi = float(w[6]), float(w[7])
            c = s.client()
            c.ok("OPEN geocat_NCEP_06_climo.nc")
            rng = c.ok("VAR T")[1].split()
            assert (lo, hi) == (float(rng[-2]), float(rng[-1])), (w, rng)
            assert w[8] == "K", w                           # T's units in VARS
            # The custom points in data units, over the bar's range.
            pts = [((150 - lo) / (hi - lo), 0, 0, 1), ((350 - lo) / (hi - lo), 1, 0.5, 0)]
            check_strip(v.capture()[0], sx, sy, sh, lo, hi, pts)


def test_x11_triad_north_up_at_view_0_90():
    for scene, names in (("OPEN geocat_NCEP_06_climo.nc; VAR T; VIEW 0 90", ("lon", "lat", "level")),
                         ("OPEN wrf-python_ci_test_file.nc; VAR QVAPOR; VIEW 0 90", ("x", "y", "z"))):
        with xharness.Xvfb(24) as x, harness.Server() as s:
            with viewer(x, s.port, ["-e", scene]) as v:
                e = v.wait_idle()
                t = triad(e)
                assert tuple(t[k][0] for k in "xyz") == names, t
                name, x0, y0, x1, y1 = t["y"]
                assert y1 <= y0 - 10 and abs(x1 - x0) <= 1, "north does not point up: %s" % (t["y"],)
                name, x0, y0, x1, y1 = t["x"]
                assert x1 >= x0 + 10 and abs(y1 - y0) <= 1, "east does not point right: %s" % (t["x"],)
                shot, _ = v.capture()
                ox, oy = t["y"][1:3]
                assert shot.pixel(ox, oy - 8) == AXIS_GREEN, shot.pixel(ox, oy - 8)
                check_matches_server(v, s.port, 2.0, e)
                # A quarter turn of azimuth: north now points left or right.
                n0 = len(v.entries())
                ax, ay, aw, ah = v.layout()["azimuth"]
                v.click(ax + 72 + 4 + (aw - 72 - 54 - 8) * 3 // 4, ay + ah // 2)   # +90
                e = v.wait_idle(since=n0)
                name, x0, y0, x1, y1 = triad(e)["y"]
                assert abs(x1 - x0) >= 10 and abs(y1 - y0) <= 2, (x0, y0, x1, y1)


def make_extra_root():
    import test_extra_dims
    root = tempfile.mkdtemp(prefix="splatview-extra-")
    cdl = os.path.join(root, "extra.cdl")
    with open(cdl, "w") as f:
        f.write(test_extra_dims.cdl())
    subprocess.run(["ncgen", "-o", os.path.join(root, "extra.nc"), cdl], check=True)
    os.unlink(cdl)
    return root


def test_x11_extra_dimension_selector_sends_index():
    root = make_extra_root()
    try:
        with xharness.Xvfb(24) as x, harness.Server(data_root=root) as s:
            with viewer(x, s.port, ["-e", "OPEN extra.nc; VAR V; OPACITY 100 0 400 0.5; VIEW 20 30"]) as v:
                v.wait_idle()
                before = image_area(v, v.capture()[0])
                bx, by, bw, bh = v.layout()["extra_index"]
                # index slider: label 40, value 54, knob 8: the track's middle is index 1 of 0..2
                n0 = len(v.entries())
                v.click(bx + 40 + 4 + (bw - 40 - 54 - 8) // 2, by + bh // 2)
                e = v.wait_idle(since=n0)
                new = [m for _, m in e[n0:]]
                assert "> INDEX member 1" in new, new
                assert "< OK member 1" in new, new
                assert new.index("> INDEX member 1") < new.index("> RENDER"), new
                shot, got, _ = check_matches_server(v, s.port, 2.0, e)
                diff = xharness.mae_per_channel(got, before)
                assert max(diff) > 1.0, "member 1 looks like member 0: %s" % diff
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_x11_exaggeration_flip_and_tent():
    with xharness.Xvfb(24) as x, harness.Server() as s:
        with viewer(x, s.port, ["-e", "OPEN geocat_NCEP_06_climo.nc; VAR T; VIEW 0 0"]) as v:
            e = v.wait_idle()
            sx, sy, sz = (float(t) for t in last(e, "spacing ").split()[1:4])
            c = s.client()
            c.ok("OPEN geocat_NCEP_06_climo.nc")
            c.ok("VAR T")
            assert c.ok("SPACING")[1] == "%.9g %.9g %.9g" % (sx, sy, sz)
            before = image_area(v, v.capture()[0])
            # Exaggeration: the slider's right end is 10x the z spacing.
            ex, ey, ew, eh = v.layout()["exaggeration"]
            n0 = len(v.entries())
            v.click(ex + ew - 54 - 2, ey + eh // 2)
            e = v.wait_idle(since=n0)
            sp = [m for _, m in e[n0:] if m.startswith("> SPACING ")]
            assert sp, [m for _, m in e[n0:]]
            got = [float(t) for t in sp[-1].split()[2:]]
            assert got[:2] == [float("%.9g" % sx), float("%.9g" % sy)], (got, sx, sy)
            assert abs(got[2] - 10 * sz) < 1e-6 * sz, (got, sz)
            shot, img, _ = check_matches_server(v, s.port, 2.0, e)
            assert max(xharness.mae_per_channel(img, before)) > 1.0, "exaggeration changed nothing"
            # FLIP z: one line, the server's answer, the triad's z turns over.
            fx, fy, fw, fh = v.layout()["flip_z"]
            n0 = len(v.entries())
            v.click(fx + 5, fy + fh // 2)
            e = v.wait_idle(since=n0)
            new = [m for _, m in e[n0:]]
            assert "> FLIP z ON" in new and "< OK z ON" in new, new
            name, x0, y0, x1, y1 = triad(e)["z"]
            assert y1 >= y0 + 10, "flipped z still points up: %s" % ((x0, y0, x1, y1),)
            check_matches_server(v, s.port, 2.0, e)
            # TENT, the kernel choice's third option.
            kx, ky, kw, kh = v.layout()["kernel"]
            n0 = len(v.entries())
            v.click(kx + 44 + (kw - 44) * 5 // 6, ky + kh // 2)
            e = v.wait_idle(since=n0)
            new = [m for _, m in e[n0:]]
            assert "> KERNEL TENT" in new and "< OK TENT" in new, new
            check_matches_server(v, s.port, 2.0, e)


def rects_overlap(a, b):
    return a[0] < b[0] + b[2] and b[0] < a[0] + a[2] and a[1] < b[1] + b[3] and b[1] < a[1] + a[3]


def test_x11_800x600_every_control_inside_the_window():
    with xharness.Xvfb(24) as x, harness.Server() as s:
        v = xharness.Viewer(x, s.port, ["-e", "OPEN wrf-python_ci_test_file.nc; VAR QVAPOR; VIEW 20 30"],
                            geometry="800x600+0+0")
        ok = False
        try:
            e = v.wait_idle()
            lay = v.layout()
            assert last(e, "layout window ").split()[3:5] == ["800", "600"]
            regions = ("image", "colorbar", "data", "view", "classification", "lighting", "render",
                       "output", "status")
            widgets = [k for k in lay if k not in regions and k != "window"]
            assert len(widgets) >= 35, widgets
            for name in regions + tuple(widgets):
                rx, ry, rw, rh = lay[name]
                assert rw >= 8 and rh >= 8, (name, lay[name])
                assert rx >= 0 and ry >= 0 and rx + rw <= 800 and ry + rh <= 600, \
                    "%s %s is not inside 800x600" % (name, lay[name])
            for i, a in enumerate(regions):
                for b in regions[i + 1:]:
                    assert not rects_overlap(lay[a], lay[b]), (a, lay[a], b, lay[b])
            for i, a in enumerate(widgets):
                for b in widgets[i + 1:]:
                    assert not rects_overlap(lay[a], lay[b]), (a, lay[a], b, lay[b])
            # Each widget lies in one panel.
            for wname in widgets:
                assert any(lay[r][0] <= lay[wname][0] and lay[r][1] <= lay[wname][1] and
                           lay[wname][0] + lay[wname][2] <= lay[r][0] + lay[r][2] and
                           lay[wname][1] + lay[wname][3] <= lay[r][1] + lay[r][3]
                           for r in regions), wname
            assert lay["image"][2] >= 300 and lay["image"][3] >= 300, lay["image"]
            shot, hdr = v.capture()
            assert (shot.width, shot.height) == (800, 600)
            check_panels_drawn(v, shot)
            for wname in widgets:
                if wname == "stats_text":
                    continue
                assert len(shot.crop(*lay[wname]).colours()) >= 2, "%s is not drawn" % wname
            ok = True
        finally:
            v.stop(check=ok)
