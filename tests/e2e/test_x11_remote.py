"""splatview on the remote path (issue 11), under Xvfb, against the real
splatd: JPEG frames while the camera moves and lossless ones on release,
two RENDERs in flight while dragging, delta frames when the camera is still
(TF edits, time steps), RENDER LATEST answered `OK skipped` (counted as
dropped, the next frame shown), the status line's fps, KB/frame and link
throughput, and the clean fall-back on an old server without JPEG, delta or
RENDER LATEST (tests/x11/oldserver.py answers those lines as splatd did
before them).

The link is tests/tools/pace_proxy.py (PaceProxy: a rate and a round trip).
Expected images are splatd's frames for the same state on a separate
connection, decoded by tests/e2e/harness.py (djpeg for JPEG, its own tile
copy for delta)."""
import os
import sys
import time

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(HERE, "x11"))
sys.path.insert(0, os.path.join(HERE, "tools"))

import harness  # noqa: E402
import oldserver  # noqa: E402
import xharness  # noqa: E402
from pace_proxy import PaceProxy  # noqa: E402
from test_x11_client import NEGHIP, viewer, check_matches_server, max_renders_in_flight  # noqa: E402

WRF = "OPEN wrf-python_ci_test_file.nc; VAR QVAPOR; COLORMAP rainbow; VIEW 20 30"
DEG_PER_PIXEL = 0.5   # docs/splatview.1: dragging in the image turns the camera 0.5 degrees a pixel


def frames(msgs):
    """(encoding, nbytes) of every FRAME header logged."""
    return [(m.split()[6], int(m.split()[7])) for m in msgs if m.startswith("< FRAME ")]


def exact(v, port, entries):
    shot, got, mae = check_matches_server(v, port, 0.01, entries)
    assert max(mae) == 0, mae
    return got


def test_x11_delta_frames_rebuild_the_servers_frames():
    with xharness.Xvfb(24) as x, harness.Server() as s:
        with viewer(x, s.port, ["-e", WRF]) as v:
            e = v.wait_idle()
            msgs = [m for _, m in e]
            assert "> FORMAT rgb8 zlib 1 delta" in msgs, msgs
            assert "< OK rgb8 zlib 1 delta" in msgs, msgs
            assert frames(msgs)[0][0] == "zlib"            # no reference yet: a full frame
            exact(v, s.port, e)
            # Time steps under a fixed camera: splatd's delta frames, each
            # rebuilt to the server's frame.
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
            # The same frame again (r with the view already reset): zero tiles, < 100 bytes.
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
            allmsgs = [m for _, m in e]
            assert sum(1 for enc, _ in frames(allmsgs) if enc == "delta") >= 5, frames(allmsgs)
            assert not [m for m in allmsgs if m.startswith("< ERR")], allmsgs


def drag_path(v, n=20):
    ix, iy, iw, ih = v.layout()["image"]
    cx, cy = ix + iw // 3, iy + ih // 2
    return [(cx + 5 * k, cy + k) for k in range(n + 1)]


def drag_timed(v, path, every=0.01):
    """One xdotool process: press at path[0], a motion every `every` s
    (xdotool's own sleep, faster than a round trip), release at the end."""
    win = v.layout()["window"]
    args = ["mousemove", "--window", win, path[0][0], path[0][1], "mousedown", 1]
    for px, py in path[1:]:
        args += ["sleep", every, "mousemove", "--window", win, px, py]
    v.xdotool(*(args + ["sleep", every, "mouseup", 1]))


def drag_slowly(v, n=20, every=0.01):
    n0 = len(v.entries())
    drag_timed(v, drag_path(v, n), every)
    e = v.wait_idle(since=n0)
    return e, [m for _, m in e[n0:]]


def final_view(path, az0, el0):
    """The camera at the end of a drag along path from (az0, el0)."""
    (x0, y0), (x1, y1) = path[0], path[-1]
    return "> VIEW %.2f %.2f" % (az0 - (x1 - x0) * DEG_PER_PIXEL, el0 + (y1 - y0) * DEG_PER_PIXEL)


def test_x11_jpeg_while_dragging_two_in_flight_lossless_on_release():
    # 20 Mbit/s with a 20 ms round trip.
    with xharness.Xvfb(24) as x, harness.Server() as s, PaceProxy(s.port, mbit=20, rtt_ms=20) as p:
        with viewer(x, p.port, ["-jpeg", "60", "-e", NEGHIP]) as v:
            v.wait_idle()
            e, msgs = drag_slowly(v)
            release = next(i for i, m in enumerate(msgs) if m.startswith("release"))
            during, after = msgs[:release], msgs[release:]
            first_render = next(i for i, m in enumerate(msgs) if m.startswith("> RENDER"))
            assert "> FORMAT rgb8 jpeg 60" in msgs[:first_render], msgs[:first_render + 1]
            assert "< OK rgb8 jpeg 60" in msgs, msgs
            # RENDER LATEST while dragging, splatd's JPEG frames.
            assert "> RENDER LATEST" in during, during
            encs = [enc for enc, _ in frames(during)]
            assert len(encs) >= 2 and set(encs) == {"jpeg"}, encs
            assert max_renders_in_flight(msgs) == 2, msgs
            # On release: lossless again (the first after a JPEG is full),
            # the final frame the server's exactly, at the drag's end.
            assert "> FORMAT rgb8 zlib 1 delta" in after, after
            assert frames(after)[-1][0] == "zlib", frames(after)
            views = [m for m in msgs if m.startswith("> VIEW ")]
            assert views[-1] == final_view(drag_path(v), 30, 20), views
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
            assert not [m for m in msgs if m.startswith("< ERR") or m.startswith("message error")], msgs


def test_x11_render_latest_skipped_counts_dropped_and_shows_the_next_frame():
    """With two RENDER LATEST in flight the server skips one only when the
    next already waits behind it: here the uplink stalls a few times during
    the drag (PaceProxy.hold_up, as after a lost segment), so two requests
    reach splatd together and the first is answered `OK skipped`."""
    with xharness.Xvfb(24) as x, harness.Server() as s, PaceProxy(s.port, mbit=20, rtt_ms=20) as p:
        with viewer(x, p.port, ["-e", NEGHIP]) as v:
            v.wait_idle()
            path = drag_path(v, 24)
            n0 = len(v.entries())
            v.xdotool(*(v._move(*path[0]) + ["mousedown", 1]))
            for k, pt in enumerate(path[1:], 1):
                if k % 8 == 2:
                    p.hold_up(0.2)     # the next ~4 motions' requests are held
                v.xdotool(*v._move(*pt))
                time.sleep(0.03)
            time.sleep(0.25)
            v.xdotool("mouseup", 1)
            e = v.wait_idle(since=n0)
            msgs = [m for _, m in e[n0:]]
            skipped = [i for i, m in enumerate(msgs) if m == "< OK skipped"]
            assert skipped, msgs
            # Each skip counted as dropped, in order, and on the status line.
            dropped = [m for m in msgs if m.startswith("render skipped by the server: ")]
            assert dropped == ["render skipped by the server: %d dropped" % (k + 1)
                               for k in range(len(skipped))], dropped
            assert any(m.startswith("status ") and m.endswith(" | %d dropped" % len(skipped))
                       for m in msgs), [m for m in msgs if m.startswith("status ")]
            # Only RENDER LATEST is skipped; after each skip the next reply
            # is a frame, and it is shown.
            fifo = []
            for i, m in enumerate(msgs):
                if m.startswith("> "):
                    fifo.append(m[2:])
                elif m.startswith("< OK") or m.startswith("< ERR "):
                    req = fifo.pop(0)
                    if i in skipped:
                        assert req == "RENDER LATEST", (req, msgs[i - 5:i + 1])
                        nxt = next(j for j in range(i + 1, len(msgs))
                                   if msgs[j].startswith("< FRAME ") or msgs[j] == "< OK skipped")
                        assert msgs[nxt].startswith("< FRAME "), msgs[i:nxt + 1]
                        fid = msgs[nxt].split()[2]
                        assert any(m.startswith("shown frame %s " % fid) for m in msgs[nxt:]), fid
            # Every RENDER got a frame or a skip; no request is left over.
            renders = sum(1 for m in msgs if m in ("> RENDER", "> RENDER LATEST"))
            assert renders == len(frames(msgs)) + len(skipped), (renders, len(frames(msgs)))
            assert not fifo, fifo
            assert max_renders_in_flight(msgs) == 2, msgs
            # The drag ends on the right view, the server's frame exactly.
            views = [m for m in msgs if m.startswith("> VIEW ")]
            assert views[-1] == final_view(path, 30, 20), views
            exact(v, s.port, e)


def test_x11_falls_back_on_a_server_without_jpeg_delta_latest():
    with xharness.Xvfb(24) as x, harness.Server() as s, oldserver.OldServer(s.port) as p:
        with viewer(x, p.port, ["-e", NEGHIP]) as v:
            e = v.wait_idle()
            msgs = [m for _, m in e]
            i = msgs.index("> FORMAT rgb8 zlib 1 delta")
            assert msgs[i + 1:].count("> FORMAT rgb8 zlib 1") == 1, msgs
            assert ("< ERR 400 FORMAT: too many arguments; usage: "
                    "FORMAT <rgb8|rgba8|gray8> [zlib|raw] [level 0..9]") in msgs, msgs
            assert "message info: server has no delta frames: full frames" in msgs, msgs
            e, drag = drag_slowly(v, n=12)
            assert "> FORMAT rgb8 jpeg 75" in drag, drag
            assert "< ERR 400 FORMAT: encoding must be one of zlib|raw, got 'jpeg'" in drag, drag
            assert "message info: server has no JPEG frames: lossless while dragging" in drag, drag
            assert "< ERR 400 RENDER: too many arguments; usage: RENDER" in drag, drag
            assert "render latest: not supported; plain RENDER" in drag, drag
            allmsgs = [m for _, m in e]
            assert not any(m.startswith("message error") for m in allmsgs), \
                [m for m in allmsgs if m.startswith("message error")]
            assert {enc for enc, _ in frames(allmsgs)} == {"zlib"}
            exact(v, s.port, e)
            # A second drag tries none of them again.
            e, drag = drag_slowly(v, n=8)
            assert not [m for m in drag if "jpeg" in m or m == "> RENDER LATEST" or "delta" in m], drag
            exact(v, s.port, e)
            assert p.refused == {"FORMAT delta": 1, "FORMAT jpeg": 1, "RENDER LATEST": 1}, p.refused
