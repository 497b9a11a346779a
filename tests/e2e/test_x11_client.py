"""splatview under Xvfb, against the real splatd.

Each test starts an Xvfb (24-bit TrueColor, 8-bit PseudoColor, ...), a
splatd on a free port and splatview with -v, drives it with xdotool, reads
its log, captures its window with xwd and compares the image area with the
frame splatd renders for the same state on a separate connection (the
state is the list of commands splatview logged as sent).  Helpers live in
tests/x11/.  Missing Xvfb, xdotool or xwd is a failure, not a skip.
"""
import contextlib
import os
import shutil
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "x11"))

import harness  # noqa: E402
import xharness  # noqa: E402

NEGHIP = ("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8; COLORMAP hot; "
          "OPACITY 0 0 40 0 255 0.4; VIEW 30 20")
TITLE_RGB = (0x33, 0x66, 0x99)   # client/config.h COL_TITLE
ERROR_RGB = (0xff, 0x66, 0x66)   # COL_ERROR
PANELS = ("data", "view", "classification", "lighting", "render", "output")


@contextlib.contextmanager
def viewer(x, port, args):
    """splatview for the duration of a block; on a clean exit of the block
    it must also exit cleanly (status 0, no sanitizer report)."""
    v = xharness.Viewer(x, port, args)
    ok = False
    try:
        yield v
        ok = True
    finally:
        v.stop(check=ok)


def image_area(v, shot):
    x, y, w, h = v.layout()["image"]
    return shot.crop(x, y, w, h)


def expected_frame(v, port, entries, token=None):
    return xharness.server_frame(port, [m for _, m in v.sent(entries)], token)


def check_matches_server(v, port, limit, entries=None, token=None):
    """The image area equals splatd's frame for the logged state."""
    entries = entries or v.wait_idle()
    shot, hdr = v.capture()
    got = image_area(v, shot)
    want = expected_frame(v, port, entries, token)
    mae = xharness.mae_per_channel(got, want)
    assert max(mae) < limit, "image area differs from the server's frame: MAE %s" % mae
    return shot, got, mae


def check_panels_drawn(v, shot):
    lay = v.layout()
    for name in PANELS + ("status",):
        x, y, w, h = lay[name]
        title = shot.crop(x, y, w, 16)
        counts = {}
        for i in range(0, len(title.rgb), 3):
            c = tuple(title.rgb[i:i + 3])
            counts[c] = counts.get(c, 0) + 1
        top = max(counts, key=counts.get)
        assert top == TITLE_RGB, "%s: title bar colour %s, not %s" % (name, top, TITLE_RGB)
        assert counts.get((255, 255, 255), 0) > 20, "%s: no title text drawn" % name
        body = shot.crop(x, y + 16, w, h - 16) if name != "status" else title
        assert len(body.colours()) >= 4, "%s: panel body looks empty" % name


def count(entries, pred):
    return sum(1 for _, m in entries if pred(m))


def max_renders_in_flight(msgs):
    """The most RENDERs (RENDER, RENDER LATEST) waiting for their status
    line at once: every request sent joins a FIFO, every status line
    answers its head (replies come in request order)."""
    fifo, most = [], 0
    for m in msgs:
        if m.startswith("> "):
            fifo.append(m[2:])
        elif m.startswith("< OK") or m.startswith("< ERR "):
            fifo.pop(0)
        most = max(most, sum(1 for r in fifo if r.split()[0] == "RENDER"))
    return most


def test_x11_24bit_truecolor_matches_server_frame():
    with xharness.Xvfb(24) as x, harness.Server() as s:
        with viewer(x, s.port, ["-e", NEGHIP]) as v:
            e = v.wait_idle()
            assert any(m.startswith("visual TrueColor 24-bit") for _, m in e), e[:3]
            shot, got, mae = check_matches_server(v, s.port, 2.0, e)
            assert len(got.colours()) > 50, "image area is nearly uniform"
            check_panels_drawn(v, shot)
            # Keyboard: arrows rotate, + zooms, r resets; q quits cleanly.
            v.xdotool("key", "--window", v.layout()["window"], "Left")
            v.xdotool("key", "--window", v.layout()["window"], "plus")
            e = v.wait(lambda e: count(e, lambda m: m == "> ZOOM 1.1") and v.idle_state(e),
                       what="ZOOM after +")
            assert count(e, lambda m: m == "> VIEW 35.00 20.00"), "Left arrow did not rotate"
            v.xdotool("key", "--window", v.layout()["window"], "r")
            v.wait(lambda e: count(e, lambda m: m == "> VIEW 0.00 0.00"), what="reset view")
            # (the window is gone before xdotool sends the key release)
            x.run("xdotool", "key", "--window", str(v.layout()["window"]), "q", check=False)
            v.proc.wait(timeout=10)
            assert v.proc.returncode == 0, v.log_text()[-2000:]


def test_x11_8bit_pseudocolor_matches_server_frame():
    with xharness.Xvfb(8) as x, harness.Server() as s:
        with viewer(x, s.port, ["-e", NEGHIP]) as v:
            e = v.wait_idle()
            assert any(m.startswith("visual PseudoColor 8-bit") and "cube" in m for _, m in e), \
                [m for _, m in e if m.startswith("visual")]
            shot, got, mae = check_matches_server(v, s.port, 12.0, e)
            # Ordered dithering keeps local means: over 8x8 blocks the
            # error is far below one cube step.
            want = expected_frame(v, s.port, e)
            block = xharness.mae_per_channel(xharness.box_mean(got), xharness.box_mean(want))
            assert max(block) < 3.0, "8x8 block means differ: %s (pixel MAE %s)" % (block, mae)
            check_panels_drawn(v, shot)


def test_x11_16bit_truecolor_and_8bit_grayscale():
    """Pixel values from the visual's masks (5:6:5) and the grey ramp."""
    for depth, xargs, vargs, limit, want in ((16, [], [], 3.0, "TrueColor 16-bit"),
                                             (8, ["-cc", "1"], ["-visual", "8"], 6.0, "GrayScale")):
        with xharness.Xvfb(depth, extra=xargs) as x, harness.Server() as s:
            with viewer(x, s.port, vargs + ["-e", NEGHIP]) as v:
                e = v.wait_idle()
                assert any(m.startswith("visual " + want) for _, m in e), \
                    [m for _, m in e if m.startswith("visual")]
                if want == "GrayScale":
                    assert count(e, lambda m: m.startswith("> FORMAT gray8")), "grey display asks gray8"
                check_matches_server(v, s.port, limit, e)


def test_x11_without_e_opens_first_dataset():
    with xharness.Xvfb(24) as x, harness.Server() as s:
        with viewer(x, s.port, []) as v:
            e = v.wait_idle()
            sent = [m for _, m in v.sent(e)]
            assert sent[0] == "LIST", sent[:3]
            opens = [m for m in sent if m.startswith("OPEN ")]
            # The data root's first entry in LIST order that can be opened.
            c = s.client()
            files = [l.split()[1] for l in c.ok("LIST")[0]]
            assert opens and opens[0].split()[1] == files[0], (opens, files)
            check_matches_server(v, s.port, 2.0, e)


def test_x11_drag_coalesces_low_quality_then_one_full_render():
    with xharness.Xvfb(24) as x, harness.Server() as s:
        with viewer(x, s.port, ["-e", NEGHIP]) as v:
            v.wait_idle()
            before = image_area(v, v.capture()[0])
            ix, iy, iw, ih = v.layout()["image"]
            cx, cy = ix + iw // 2, iy + ih // 2
            steps = 24
            path = [(cx + 6 * k, cy + 2 * k) for k in range(steps + 1)]
            n0 = len(v.entries())
            v.drag(path)
            e = v.wait_idle(since=n0)
            drag = e[n0:]
            msgs = [m for _, m in drag]
            release = next(i for i, m in enumerate(msgs) if m.startswith("release"))
            during, after = msgs[:release], msgs[release:]
            views = [m for m in during if m.startswith("> VIEW")]
            renders_low = [m for m in during if m.startswith("render drag quality")]
            motions = [m for m in during if m.startswith("motion")]
            assert views and renders_low, msgs
            # Coalesced: fewer VIEW commands than pointer positions, never
            # more than two RENDERs in flight while dragging (issue 11).
            assert len(views) < steps, "%d VIEWs for %d motions: not coalesced" % (len(views), steps)
            assert len(views) <= len(motions)
            assert max_renders_in_flight(msgs) <= 2, msgs
            # Low QUALITY while dragging (0.5 = half of 1), set before the
            # first drag render.
            first_low = msgs.index(renders_low[0])
            assert "> QUALITY 0.5" in msgs[:first_low], msgs[:first_low]
            # On release exactly one full-quality render, at QUALITY 1.
            full = [m for m in after if m.startswith("render full quality")]
            assert len(full) == 1, after
            assert "> QUALITY 1" in after, after
            assert not [m for m in after if m.startswith("render drag quality")], after
            # The picture changed, and the final one is the full-quality frame.
            shot, got, _ = check_matches_server(v, s.port, 2.0, e)
            diff = xharness.mae_per_channel(got, before)
            assert max(diff) > 1.0, "image did not change after the drag: %s" % diff


def test_x11_alpha_point_drag_changes_image():
    with xharness.Xvfb(24) as x, harness.Server() as s:
        with viewer(x, s.port, ["-e", NEGHIP]) as v:
            v.wait_idle()
            before = image_area(v, v.capture()[0])
            pts = v.tf_points()
            assert pts and len(pts) == 3, pts
            px, py = pts[1]          # (40, 0): raise it to about 0.5
            n0 = len(v.entries())
            v.drag([(px, py), (px + 10, py - 20), (px + 20, py - 45)], pause=0.05)
            e = v.wait_idle(since=n0)
            new = [m for _, m in e[n0:]]
            ops = [m for m in new if m.startswith("> OPACITY")]
            assert ops, new
            vals = [float(t) for t in ops[-1].split()[2:]]
            assert len(vals) == 6 and vals[3] > 0.2 and vals[2] > 40, ops[-1]
            shot, got, _ = check_matches_server(v, s.port, 2.0, e)
            diff = xharness.mae_per_channel(got, before)
            assert max(diff) > 1.0, "moving the control point did not change the image"
            # Button 3 on the moved point deletes it.
            pts = v.tf_points()
            n0 = len(v.entries())
            v.click(*pts[1], button=3)
            ops = v.wait(lambda e: [m for _, m in e[n0:] if m.startswith("> OPACITY")],
                         what="OPACITY after deleting a point")
            assert len(ops[-1].split()) == 6, ops   # "> OPACITY" and two points


def test_x11_time_slider_sends_time():
    with xharness.Xvfb(24) as x, harness.Server() as s:
        with viewer(x, s.port, ["-e", "OPEN wrf-python_ci_test_file.nc; VAR QVAPOR; "
                                        "COLORMAP rainbow; VIEW 20 30"]) as v:
            v.wait_idle()
            before = image_area(v, v.capture()[0])
            x0, y0, w, h = v.layout()["time"]
            # The track's right end is the last step (4 steps: index 3).
            n0 = len(v.entries())
            v.click(x0 + w - 54 - 5, y0 + h // 2)
            e = v.wait_idle(since=n0)
            new = [m for _, m in e[n0:]]
            assert "> TIME 3" in new, new
            i = new.index("> TIME 3")
            oks = [m for m in new[i:] if m.startswith("< OK 3 ")]
            assert oks, new
            # The step's date (TIME's DATE line) is what the panel shows.
            v.wait(lambda e: any(m.startswith("time 3 ") for _, m in e), what="time label")
            shown = [m for _, m in v.entries() if m.startswith("time 3 ")]
            assert shown[-1] == "time 3 2005-08-28T21:00:00Z (t = 1260)", shown
            # ... and on the slider itself, in place of the step number.
            slider = [m for _, m in v.entries() if m.startswith("time slider ")]
            assert slider[-1] == "time slider 2005-08-28 21:00", slider
            shot, got, _ = check_matches_server(v, s.port, 2.0, e)
            diff = xharness.mae_per_channel(got, before)
            assert max(diff) > 0.2, "time step 3 looks like step 0: %s" % diff


def _kill(server):
    server.proc.kill()
    server.proc.wait()
    server.logf.close()
    shutil.rmtree(server.tmp, ignore_errors=True)


def test_x11_server_killed_client_stays_and_reconnects():
    with xharness.Xvfb(24) as x:
        s1 = harness.Server().start()
        port = s1.port
        try:
            with viewer(x, port, ["-e", NEGHIP]) as v:
                v.wait_idle()
                # Change the state away from -e, so the reconnect must replay it.
                v.xdotool("key", "--window", v.layout()["window"], "Right", "Down")
                v.wait(lambda e: count(e, lambda m: m == "> VIEW 25.00 25.00") and v.idle_state(e),
                       what="arrow keys")
                e = v.wait_idle()
                before = image_area(v, v.capture()[0])
                _kill(s1)
                v.wait(lambda e: count(e, lambda m: m.startswith("message error: server gone")),
                       what="the error message")
                time.sleep(0.3)
                assert v.alive(), "splatview exited when the server went away"
                shot = v.capture()[0]
                ix, iy, iw, ih = v.layout()["image"]
                banner = shot.crop(ix, iy, iw, 20)
                assert tuple(ERROR_RGB) in {tuple(c) for c in banner.colours()}, "no banner"
                sx, sy, sw, sh = v.layout()["status"]
                status = shot.crop(sx, sy, sw, sh)
                assert tuple(ERROR_RGB) in {tuple(c) for c in status.colours()}, "no error text"
                # The server comes back on the same port; Reconnect restores the session.
                s2 = harness.Server()
                s2.port = port
                with s2:
                    n0 = len(v.entries())
                    rx, ry, rw, rh = v.layout()["reconnect"]
                    v.click(rx + rw // 2, ry + rh // 2)
                    # Under heavy load a first click has been seen to register
                    # as a press with no release and no reconnect (not
                    # reproduced on an idle machine); a user clicks again.
                    try:
                        v.wait(lambda e: any(m.startswith("connected to") for _, m in e[n0:]),
                               timeout=5.0, what="the reconnect")
                    except AssertionError:
                        v.click(rx + rw // 2, ry + rh // 2)
                    e = v.wait_idle(since=n0)
                    new = [m for _, m in e[n0:]]
                    assert any(m.startswith("connected to") for m in new), new
                    assert "> OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8" in new, new
                    assert "> VIEW 25.00 25.00" in new, new
                    got = image_area(v, v.capture()[0])
                    mae = xharness.mae_per_channel(got, before)
                    assert max(mae) < 2.0, "state not restored after reconnect: %s" % mae
        finally:
            if s1.proc.poll() is None:
                _kill(s1)


def test_x11_token_auth_and_server_errors_in_words():
    with xharness.Xvfb(24) as x, harness.Server(token="s3cret-token") as s:
        tf = os.path.join(s.tmp, "client-token")
        with open(tf, "w") as f:
            f.write("s3cret-token\n")
        with viewer(x, s.port, ["-token-file", tf, "-e",
                                "OPEN no_such_file.nc; " + NEGHIP + "; VIEW abc 20"]) as v:
            e = v.wait_idle()
            msgs = [m for _, m in e]
            assert msgs[msgs.index("connected to 127.0.0.1:%d" % s.port) + 1:][1] == \
                "> AUTH ********", "AUTH must be first and its token never logged"
            assert "s3cret-token" not in v.log_text()
            errs = [m for m in msgs if m.startswith("message error: OPEN: ERR 404")]
            assert errs, [m for m in msgs if "ERR" in m]
            assert [m for m in msgs if m.startswith("message error: VIEW: ERR 400")], msgs
            # The failed commands change nothing: the view is still 30 20 and
            # the frame is the server's for that state.
            assert "> VIEW 30.00 20.00" not in msgs, "a malformed VIEW must not touch the model"
            check_matches_server(v, s.port, 2.0, e, token="s3cret-token")
            # Without the token every command is refused, and the client says so.
        with viewer(x, s.port, ["-e", NEGHIP]) as v:
            v.wait(lambda e: [m for _, m in e if m.startswith("message error: OPEN: ERR 401")],
                   what="401 in words")
            assert v.alive()


def test_x11_resize_sends_size_and_rerenders():
    with xharness.Xvfb(24) as x, harness.Server() as s:
        with viewer(x, s.port, ["-e", NEGHIP]) as v:
            v.wait_idle()
            n0 = len(v.entries())
            v.xdotool("windowsize", v.layout()["window"], 900, 700)
            e = v.wait(lambda e: [m for _, m in e[n0:] if m.startswith("> SIZE")] and
                       v.idle_state(e) and e, what="SIZE after resize")
            x0, y0, w, h = v.layout()["image"]
            # Window 900x700: the right column is 900 * 2/5 + 6 = 366 wide, the
            # colour bar 64: image = 900 - 366 - 3*6 - 64 wide, 700 - 20 - 190 - 3*6 high.
            assert (w, h) == (452, 472), (w, h)
            sizes = [m for _, m in e[n0:] if m.startswith("> SIZE")]
            assert sizes[-1] == "> SIZE 452 472", sizes
            check_matches_server(v, s.port, 2.0, v.wait_idle(since=n0))


def test_x11_lists_and_opens_a_name_with_spaces():
    """LIST quotes a name with spaces; splatview parses the quoted FILE
    line and sends the name back as one quoted word (docs/protocol.md,
    "Names")."""
    import tempfile
    root = tempfile.mkdtemp(prefix="splatd-x11-spaces-")
    try:
        shutil.copy(harness.shared("bucky_32x32x32_uint8.raw"),
                    os.path.join(root, "my brick_32x32x32_uint8.raw"))
        with xharness.Xvfb(24) as x, harness.Server(data_root=root) as s:
            with viewer(x, s.port, []) as v:
                e = v.wait_idle()
                sent = [m for _, m in v.sent(e)]
                opens = [m for m in sent if m.startswith("OPEN ")]
                assert opens == ['OPEN "my brick_32x32x32_uint8.raw" 32 32 32 uint8'], sent
                statuses = [m for _, m in v.statuses(e)]
                assert any(m.startswith('OK "my brick_32x32x32_uint8.raw" value 32 32 32 1 ')
                           for m in statuses), statuses
                assert not any(m.startswith("ERR") for m in statuses), statuses
                check_matches_server(v, s.port, 2.0, e)
    finally:
        shutil.rmtree(root)


def test_x11_all_missing_step_and_save_without_replacing():
    """A VAR reply with `- -` (no valid value, docs/protocol.md RANGE) is
    understood: no "unexpected VAR reply", no HISTOGRAM asked for it, and
    the HISTOGRAM 409 of an all-missing step is not shown as an error.  The
    `s` key's SAVE skips a name that exists (409) to the next number."""
    import test_all_missing
    root = test_all_missing.make_root()
    try:
        with xharness.Xvfb(24) as x, harness.Server(data_root=root) as s:
            with open(os.path.join(s.out_dir, "splatview-001.png"), "wb") as f:
                f.write(b"an earlier run's")
            with viewer(x, s.port, ["-e", "OPEN allmissing.nc; VAR E"]) as v:
                e = v.wait_idle()
                msgs = [m for _, m in e]
                statuses = [m for _, m in v.statuses(e)]
                assert "OK E 4 3 2 2 - -" in statuses, statuses
                assert not any("unexpected VAR reply" in m for m in msgs), msgs
                assert not any(m.startswith("message error") for m in msgs), msgs
                # (TIME's reply asks for a histogram: 409, told as information)
                assert any(m.startswith("ERR 409 HISTOGRAM: no valid values") for m in statuses)
                assert any(m.startswith("message info: HISTOGRAM: no valid values") for m in msgs)
                n = len(e)
                v.xdotool("key", "--window", v.layout()["window"], "s")
                e = v.wait(lambda e: any(m.startswith("< OK splatview-002.png ") for _, m in e[n:])
                           and e, what="SAVE of the next free name")
                sent = [m for _, m in v.sent(e[n:])]
                assert sent[:2] == ["SAVE splatview-001.png", "SAVE splatview-002.png"], sent
                with open(os.path.join(s.out_dir, "splatview-001.png"), "rb") as f:
                    assert f.read() == b"an earlier run's"
                w, h, _, px = harness.read_png(os.path.join(s.out_dir, "splatview-002.png"))
                assert w >= 16 and h >= 16 and set(px) == {0}   # all missing: black background
    finally:
        shutil.rmtree(root)
