"""splatview on the remote path (issue 11), under Xvfb: JPEG frames while
the camera moves and lossless ones on release, two RENDERs in flight
while dragging, delta frames when the camera is still (TF edits, time
steps), the status line's fps, KB/frame and link throughput, and the clean
fall-back on a server without JPEG, delta or RENDER LATEST.

Today's splatd lacks them (docs/protocol.md documents the wire format;
the server side is another change), so the JPEG and delta tests run
through tests/x11/frameproxy.py, which makes those frames from the
server's lossless ones with its own encoders (cjpeg, zlib, its own tile
diff).  Expected images are splatd's frames on a separate connection."""
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "x11"))

import frameproxy  # noqa: E402
import harness  # noqa: E402
import xharness  # noqa: E402
from test_x11_client import (NEGHIP, viewer, image_area, check_matches_server,  # noqa: E402
                             max_renders_in_flight)

WRF = "OPEN wrf-python_ci_test_file.nc; VAR QVAPOR; COLORMAP rainbow; VIEW 20 30"


def frames(msgs):
    """(encoding, nbytes) of every FRAME header logged."""
    return [(m.split()[6], int(m.split()[7])) for m in msgs if m.startswith("< FRAME ")]


def exact(v, port, entries):
    shot, got, mae = check_matches_server(v, port, 0.01, entries)
    assert max(mae) == 0, mae
    return got


def test_x11_delta_frames_rebuild_the_servers_frames():
    with xharness.Xvfb(24) as x, harness.Server() as s, frameproxy.FrameProxy(s.port) as p:
        with viewer(x, p.port, ["-e", WRF]) as v:
            e = v.wait_idle()
            msgs = [m for _, m in e]
            assert "> FORMAT rgb8 zlib 1 delta" in msgs, msgs
            assert frames(msgs)[0][0] == "zlib"            # no reference yet: a full frame
            exact(v, s.port, e)
            # Time steps under a fixed camera: delta frames, each the server's frame.
            tx, ty, tw, th = v.layout()["time"]
            for step in (1, 2, 3):
                n0 = len(v.entries())
                track = tw - 40 - 120 - 8
                v.click(tx + 40 + 4 + track * step // 3, ty + th // 2)
                e = v.wait_idle(since=n0)
                new = [m for _, m in e[n0:]]
                assert "> TIME %d" % step in new, new
                assert frames(new) and frames(new)[-1][0] == "delta", new
                exact(v, s.port, e)
            # A TF edit on part of the range: a delta, the server's frame.
            pts = v.tf_points()
            n0 = len(v.entries())
            v.drag([pts[1], (pts[1][0] + 10, pts[1][1] - 30)], pause=0.05)
            e = v.wait_idle(since=n0)
            new = [m for _, m in e[n0:]]
            assert any(m.startswith("> OPACITY") for m in new), new
            assert frames(new)[-1][0] == "delta", new
            exact(v, s.port, e)
            # The same frame again (r with the view already reset twice): zero tiles, < 100 bytes.
            win = v.layout()["window"]
            v.xdotool("key", "--window", win, "r")
            v.wait_idle()
            n0 = len(v.entries())
            v.xdotool("key", "--window", win, "r")
            e = v.wait_idle(since=n0)
            new = [m for _, m in e[n0:]]
            assert frames(new) and frames(new)[-1][0] == "delta" and frames(new)[-1][1] < 100, new
            assert "delta 0 tile(s)" in new, new
            exact(v, s.port, e)
            status = [m for m in new if m.startswith("status ")]
            assert status and "delta 0 tiles" in status[-1], status
            assert p.stats["delta"] >= 5, p.stats
test_x11_delta_frames_rebuild_the_servers_frames.skip_sanitized = True


def drag_slowly(v, n=20, pause=0.03):
    ix, iy, iw, ih = v.layout()["image"]
    cx, cy = ix + iw // 3, iy + ih // 2
    n0 = len(v.entries())
    v.drag([(cx + 5 * k, cy + k) for k in range(n + 1)], pause=pause)
    e = v.wait_idle(since=n0)
    return e, [m for _, m in e[n0:]]


def test_x11_jpeg_while_dragging_two_in_flight_lossless_on_release():
    # 20 Mbit/s with a 20 ms round trip (all of it on the frames' side).
    with xharness.Xvfb(24) as x, harness.Server() as s, \
            frameproxy.FrameProxy(s.port, delay=0.02, rate=2.5e6) as p:
        with viewer(x, p.port, ["-jpeg", "60", "-e", NEGHIP]) as v:
            v.wait_idle()
            e, msgs = drag_slowly(v)
            release = next(i for i, m in enumerate(msgs) if m.startswith("release"))
            during, after = msgs[:release], msgs[release:]
            first_render = next(i for i, m in enumerate(msgs) if m.startswith("> RENDER"))
            assert "> FORMAT rgb8 jpeg 60" in msgs[:first_render], msgs[:first_render + 1]
            # RENDER LATEST while dragging (the proxy answers it), plain RENDER after.
            assert "> RENDER LATEST" in during, during
            encs = [enc for enc, _ in frames(during)]
            assert encs and set(encs) == {"jpeg"}, encs
            assert max_renders_in_flight(msgs) == 2, msgs
            # On release: lossless again, the final frame the server's exactly.
            assert "> FORMAT rgb8 zlib 1 delta" in after, after
            assert frames(after)[-1][0] == "zlib", frames(after)
            exact(v, s.port, e)
            jpeg_kb = [n for enc, n in frames(during) if enc == "jpeg"]
            full_kb = [n for enc, n in frames(after) if enc == "zlib"]
            assert max(jpeg_kb) * 3 < min(full_kb), (jpeg_kb, full_kb)
            # The status line: fps, KB/frame, link throughput, the encoding.
            st = [m for m in during + after if m.startswith("status ") and "jpeg" in m]
            assert st, [m for m in msgs if m.startswith("status")]
            w = st[-1].split()
            assert float(w[1]) > 0 and w[2] == "fps" and w[5] == "KB/frame" and w[7] == "link"
            assert float(w[8]) > 0, st[-1]
            assert p.stats["latest"] >= 1 and p.stats["jpeg"] >= 2, p.stats
test_x11_jpeg_while_dragging_two_in_flight_lossless_on_release.skip_sanitized = True


def test_x11_falls_back_on_a_server_without_jpeg_delta_latest():
    with xharness.Xvfb(24) as x, harness.Server() as s:
        with viewer(x, s.port, ["-e", NEGHIP]) as v:
            e = v.wait_idle()
            msgs = [m for _, m in e]
            i = msgs.index("> FORMAT rgb8 zlib 1 delta")
            assert "> FORMAT rgb8 zlib 1" in msgs[i + 1:], msgs
            assert "message info: server has no delta frames: full frames" in msgs, msgs
            e, drag = drag_slowly(v, n=12)
            assert "> FORMAT rgb8 jpeg 75" in drag, drag
            assert "message info: server has no JPEG frames: lossless while dragging" in drag, drag
            assert "render latest: not supported; plain RENDER" in drag, drag
            allmsgs = [m for _, m in e]
            assert not any(m.startswith("message error") for m in allmsgs), \
                [m for m in allmsgs if m.startswith("message error")]
            assert {enc for enc, _ in frames(allmsgs)} == {"zlib"}
            exact(v, s.port, e)
            # A second drag tries neither again.
            e, drag = drag_slowly(v, n=8)
            assert not [m for m in drag if "jpeg" in m or m == "> RENDER LATEST" or "delta" in m], drag
            exact(v, s.port, e)
test_x11_falls_back_on_a_server_without_jpeg_delta_latest.skip_sanitized = True
