"""The web page (web/; docs/daemon.md, "The web front end") in a real
browser: Debian's chromium, headless, driven over the DevTools protocol by
puppeteer-core (tests/browser/, pinned in its package-lock.json).

tests/browser/drive_page.js loads the page from splatd --http-port at
1280x800, picks a file and a variable, drags in the image, moves an alpha
point and steps time, then dumps the canvas pixels and the session's
STATE.  Here STATE's `SET <line>` lines are replayed on a TCP connection
and the canvas must equal the TCP frame byte for byte; the page's PROBE,
its colour bar and its downloaded PNG are checked against what TCP
answers; at a phone's width (390 px) nothing may stick out of the
viewport.  No expected value comes from the page."""
import base64
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import unittest

from harness import REPO, Server, free_port, read_png

BROWSER_DIR = os.path.join(REPO, "tests", "browser")
CHROMIUM = os.environ.get("CHROMIUM", "/usr/bin/chromium")
FILE, VAR = "wrf-python_ci_test_file.nc", "T"


def _require(path, what):
    if os.path.exists(path) or shutil.which(path):
        return
    msg = "%s is missing (%s; tools/deps.sh test installs it)" % (path, what)
    if os.environ.get("CI") == "true":
        raise AssertionError(msg)
    raise unittest.SkipTest(msg)


def _lock_packages(path):
    try:
        with open(path) as f:
            pk = json.load(f).get("packages", {})
    except (OSError, ValueError):
        return None
    return {k: v.get("version") for k, v in pk.items() if k}


def ensure_node_modules():
    """`npm ci` unless node_modules already holds what the lockfile pins
    (npm's own record of it, node_modules/.package-lock.json), so a second
    run needs no network."""
    _require(CHROMIUM, "Debian package chromium")
    _require("node", "Debian package nodejs")
    want = _lock_packages(os.path.join(BROWSER_DIR, "package-lock.json"))
    have = _lock_packages(os.path.join(BROWSER_DIR, "node_modules", ".package-lock.json"))
    assert want, "tests/browser/package-lock.json is missing or empty"
    if have == want:
        return
    _require("npm", "Debian package npm")
    p = subprocess.run(["npm", "ci", "--no-audit", "--no-fund", "--prefer-offline"],
                       cwd=BROWSER_DIR, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, "npm ci failed:\n" + (p.stdout + p.stderr)[-3000:]


def _node(args, timeout=300):
    env = dict(os.environ, CHROMIUM=CHROMIUM)
    p = subprocess.run(["node"] + args, cwd=BROWSER_DIR, capture_output=True, text=True,
                       timeout=timeout, env=env)
    return p


def _server(**kw):
    port = free_port()
    s = Server(args=["--http-port", str(port)], **kw)
    s.http_port = port
    return s


def _tcp_frame(client, state_lines):
    """Replays STATE's SET lines on a fresh TCP connection and renders."""
    for line in state_lines:
        client.ok(line)
    hdr, pixels, _ = client.render()
    return hdr, pixels


def _assert_canvas_is(c, hdr, pixels):
    """The page's canvas (RGBA from getImageData) holds the frame's RGB
    bytes exactly."""
    assert (c["width"], c["height"]) == (hdr["width"], hdr["height"]) == (512, 512), (c, hdr)
    rgba = base64.b64decode(c["rgba"])
    assert len(rgba) == 512 * 512 * 4
    assert all(a == 255 for a in rgba[3::4]), "canvas not opaque"
    rgb = bytearray(len(rgba) // 4 * 3)
    rgb[0::3], rgb[1::3], rgb[2::3] = rgba[0::4], rgba[1::4], rgba[2::4]
    diff = sum(1 for a, b in zip(rgb, pixels) if a != b)
    assert diff == 0, "%d of %d bytes differ from the TCP frame" % (diff, len(pixels))
    assert len(set(pixels)) > 8, "the frame is flat: nothing was rendered"


def test_page_canvas_equals_the_tcp_frame():
    ensure_node_modules()
    tmp = tempfile.mkdtemp(prefix="splatd-browser-")
    try:
        out_json = os.path.join(tmp, "out.json")
        shot = os.path.join(tmp, "screenshot-web.png")
        with _server() as s:
            url = "http://127.0.0.1:%d/" % s.http_port
            p = _node(["drive_page.js", url, out_json, shot, FILE, VAR])
            out = json.load(open(out_json)) if os.path.exists(out_json) else {}
            assert p.returncode == 0, "drive_page.js failed:\n%s\n%s" % (
                p.stderr[-3000:], json.dumps(out.get("debug"))[:3000])
            assert out["errors"] == [], out["errors"]

            state = out["state"].splitlines()
            assert state[-1].startswith("OK"), state
            sets = [l[4:] for l in state if l.startswith("SET ")]
            assert len(sets) == int(state[-1].split()[1]), state
            # What the page was made to do is in the session.
            assert "OPEN %s" % FILE in sets and "VAR %s" % VAR in sets, sets
            assert "TIME 1" in sets, "the step button did not step time: %s" % sets
            view = [l for l in sets if l.startswith("VIEW ")][0].split()
            assert (float(view[1]), float(view[2])) == (out["after_drag"]["az"],
                                                        out["after_drag"]["el"]), (view, out["after_drag"])
            # 96 px right, 40 px down at 0.5 degree per pixel (splatview's rule).
            assert (float(view[1]), float(view[2])) == (-48.0, 20.0), view
            before, after = out["alpha_before"][-1], out["alpha_after"][-1]
            assert after[0] < before[0] and after[1] < before[1], (before, after)
            opacity = [l for l in sets if l.startswith("OPACITY ")][0].split()[1:]
            assert abs(float(opacity[-2]) - after[0]) < 1e-4 * abs(after[0]) + 1e-6, (opacity, after)
            assert abs(float(opacity[-1]) - after[1]) <= 5e-5, (opacity, after)
            assert "FORMAT rgb8 zlib 1 delta" in sets, sets

            # The drag as splatview does it: JPEG, half quality, RENDER LATEST,
            # coalesced; on release one full-quality lossless RENDER.
            log = out["log"]
            views = [i for i, l in enumerate(log) if l.startswith("VIEW ")]
            assert 1 < len(views) <= 24, "motion events were not coalesced or not sent: %s" % log
            first = views[0]
            assert "FORMAT rgb8 jpeg 75" in log[:log.index("RENDER LATEST")], log
            assert "QUALITY 0.5" in log[:log.index("RENDER LATEST")], log
            last_latest = len(log) - 1 - log[::-1].index("RENDER LATEST")
            # The release: exactly one RENDER, after QUALITY and FORMAT went back.
            release = log[last_latest + 1:log.index([l for l in log if l.startswith("OPACITY ")][0])]
            assert release.count("RENDER") == 1 and release[-1] == "RENDER", release
            assert "QUALITY 1" in release and "FORMAT rgb8 zlib 1 delta" in release, release
            assert "RENDER LATEST" not in log[last_latest + 1:], log
            assert first < log.index("RENDER LATEST"), log
            assert out["max_inflight"] == 1, out["max_inflight"]
            drag_frames = [f for f in out["frames"] if f["encoding"] == "jpeg"]
            assert drag_frames and all(f["drag"] and not f["lossless"] for f in drag_frames), out["frames"]
            last = out["last_frame"]
            assert last["lossless"] and not last["drag"], last

            # The canvas is the frame TCP renders for the same state, exactly.
            tcp = s.client()
            hdr, pixels = _tcp_frame(tcp, sets)
            _assert_canvas_is(out["canvas"], hdr, pixels)

            # PROBE at the image centre: the reply TCP gives.
            pr = out["probe"]["probe"]
            data, status = tcp.cmd("PROBE %d %d" % (pr["px"], pr["py"]))
            assert status == pr["status"], (status, pr)
            assert [d[6:] for d in data if d.startswith("COORD ")] == pr["coords"], (data, pr)
            assert status.split()[4] in out["probe"]["text"], out["probe"]

            # The colour bar spans the VAR reply's range, in VARS' units.
            fresh = s.client()
            fresh.ok("OPEN " + FILE)
            _, st = fresh.ok("VAR " + VAR)
            lo, hi = float(st.split()[5]), float(st.split()[6])
            cb = out["var_reply"]["colorbar"]
            assert abs(cb["lo"] - lo) <= 1e-6 * abs(lo) and abs(cb["hi"] - hi) <= 1e-6 * abs(hi), (cb, st)
            units = [l.split()[4] for l in fresh.ok("VARS")[0] if l.split()[1] == VAR][0]
            assert cb["units"] == units.replace("_", " ") and units != "-", (cb, units)

            # Save: the browser's download is the frame's PNG.
            saved = out["saved"]
            assert saved.get("path") and saved["type"] == "image/png", saved
            w, h, ch, px = read_png(saved["path"])
            assert (w, h, ch) == (512, 512, 3) and px == pixels

            # An ERR is on the status line, and the session is unchanged.
            err = out["err"]
            data, st = s.client().cmd("OPEN neghip_64x64x64_uint8.raw 10 10 10 uint8")
            assert err["status"] == "OPEN: " + st and st.startswith("ERR 400"), (err, st)
            assert err["error_class"] and err["file"] == "neghip_64x64x64_uint8.raw", err
            assert err["state"].splitlines()[0] == "SET OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8", err

            # A phone's width: controls under the image, nothing overflows.
            ph = out["phone"]
            assert ph["viewport"] == 390, ph
            assert ph["overflow"] == [], ph["overflow"]
            assert ph["scroll_width"] <= ph["viewport"], ph
            assert ph["controls_top"] >= ph["view_bottom"], ph
            assert ph["view_width"] <= 390, ph

            # The screenshot is a 1280x800 PNG of the page.
            w, h, _, _ = read_png(shot)
            assert (w, h) == (1280, 800), (w, h)
            if os.environ.get("SPLATD_WEB_SCREENSHOT"):
                shutil.copy(shot, os.environ["SPLATD_WEB_SCREENSHOT"])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def test_page_asks_for_the_token_once():
    ensure_node_modules()
    tmp = tempfile.mkdtemp(prefix="splatd-browser-")
    try:
        out_json = os.path.join(tmp, "out.json")
        with _server(token="w3b-t0ken") as s:
            url = "http://127.0.0.1:%d/" % s.http_port
            p = _node(["drive_page.js", "--auth", url, out_json, "w3b-t0ken"])
            assert p.returncode == 0, "drive_page.js --auth failed:\n" + p.stderr[-3000:]
            out = json.load(open(out_json))
            assert out["errors"] == [], out["errors"]
            assert "ERR 401" in out["asked_status"], out["asked_status"]
            assert out["form_hidden"], out
            log = out["log"]
            assert log.count("AUTH ********") == 1, log
            # After AUTH the page lists and opens the first file as without a token.
            assert log[log.index("AUTH ********") + 1] == "LIST", log
            assert any(l.startswith("OPEN ") for l in log[log.index("AUTH ********"):]), log
            assert "w3b-t0ken" not in json.dumps(log)
            assert out["state"].splitlines()[0].startswith("SET OPEN "), out["state"]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def test_page_controls_index_play_wheel_renderer_light():
    """The extra-dimension index, play (TIME steps paced by the page),
    the wheel, renderer, a light and quality: each reaches the session,
    and the canvas is again the TCP frame of the state."""
    ensure_node_modules()
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from test_extra_dims import cdl
    root = tempfile.mkdtemp(prefix="splatd-browser-data-")
    try:
        with open(os.path.join(root, "extra.cdl"), "w") as f:
            f.write(cdl())
        subprocess.run(["ncgen", "-o", os.path.join(root, "extra.nc"),
                        os.path.join(root, "extra.cdl")], check=True)
        out_json = os.path.join(root, "out.json")
        with _server(data_root=root) as s:
            url = "http://127.0.0.1:%d/" % s.http_port
            p = _node(["drive_page.js", "--controls", url, out_json, "extra.nc"])
            out = json.load(open(out_json)) if os.path.exists(out_json) else {}
            assert p.returncode == 0, "drive_page.js --controls failed:\n" + p.stderr[-3000:]
            assert out["errors"] == [], out["errors"]
            assert out["extra_visible"] and out["extra_text"] == "2 of 3", out
            sets = [l[4:] for l in out["state"].splitlines() if l.startswith("SET ")]
            assert "INDEX member 2" in sets, sets
            # fit to step: the alpha band over member 2's range at the step
            # (V = 100 (member + 1) + lev + 1000 t: 300..303 at t = 0).
            opacity = [float(x) for x in [l for l in sets if l.startswith("OPACITY ")][0].split()[1:]]
            t = out["model"]["time"]
            assert (opacity[0], opacity[-2]) == (300 + 1000 * t, 303 + 1000 * t), (opacity, t)
            assert "RENDERER SLICE" in sets and "QUALITY 2" in sets, sets
            light = [l for l in sets if l.startswith("LIGHT 0 ")]
            assert light, sets
            dx, dy, dz = (float(x) for x in light[0].split()[2:5])
            # azimuth 40 degrees in view space: x = cos(el) sin(az), z = cos(el) cos(az)
            assert abs(math.degrees(math.atan2(dx, dz)) - 40) < 0.01, light
            zoom = float([l for l in sets if l.startswith("ZOOM ")][0].split()[1])
            assert abs(zoom - 1.1 ** 2) < 1e-4 and abs(zoom - out["model"]["zoom"]) < 1e-5, (zoom, out["model"])
            # Play: TIME lines step 0 -> 1 -> 0 ... (two steps: it loops),
            # no faster than the 10 fps asked for; pause stops it.
            played = [st for st in out["steps"] if st["playing"]]
            assert len(played) >= 4, out["steps"]
            times = [st["time"] for st in played]
            assert all(b == (a + 1) % 2 for a, b in zip(times, times[1:])), times
            gaps = [b["t"] - a["t"] for a, b in zip(played, played[1:])]
            assert min(gaps) >= 90, gaps
            assert out["play_label"] == "play", out
            log = out["log"]
            assert sum(1 for l in log if l.startswith("TIME ")) >= 4, log
            assert "TIME %d" % out["model"]["time"] in sets, (sets, out["model"])
            assert out["max_inflight"] == 1
            tcp = s.client()
            hdr, pixels = _tcp_frame(tcp, sets)
            _assert_canvas_is(out["canvas"], hdr, pixels)
    finally:
        shutil.rmtree(root, ignore_errors=True)
