"""CLIP <plane> RAMP <v0> <v1> (docs/protocol.md, server/render/clip_face.h): the cut
face shows the data as an opaque grey ramp, in both renderers; a pixel on
the face equals the ramp of the value PROBE finds there (within 2/255),
and that value is the analytic one of the test's volume."""
import os
import shutil
import struct
import tempfile

from harness import Server

N = 32


def _ramp_root():
    """value = 10 x + 3 y + z, float32: the value at any point is known."""
    root = tempfile.mkdtemp(prefix="splatd-clipramp-")
    vals = [10.0 * x + 3.0 * y + z for z in range(N) for y in range(N) for x in range(N)]
    with open(os.path.join(root, "ramp.raw"), "wb") as f:
        f.write(struct.pack("<%df" % len(vals), *vals))
    return root


def _pixel(px, w, x, y):
    i = 3 * (y * w + x)
    return px[i], px[i + 1], px[i + 2]


def _check_face(c, v0, v1, w, h, want_front=True):
    """Every probed pixel of a grid over the image that lies on the face:
    its grey is the ramp of the probed value, which is the analytic value."""
    _, px, _ = c.render()
    on_face = 0
    for y in range(2, h, 5):
        for x in range(2, w, 5):
            data, st = c.cmd("PROBE %d %d" % (x, y))
            if not st.startswith("OK "):
                continue
            gx, gy, gz, value = (float(t) for t in st.split()[1:5])
            analytic = 10 * gx + 3 * gy + gz
            assert abs(value - analytic) < 1e-3 * (1 + abs(analytic)), (x, y, st)
            grey = min(1.0, max(0.0, (value - v0) / (v1 - v0))) * 255
            r, g, b = _pixel(px, w, x, y)
            assert r == g == b, (x, y, r, g, b)
            assert abs(r - grey) <= 2, (x, y, r, grey, st)
            on_face += 1
    return on_face


def test_the_cut_face_is_the_grey_ramp_of_the_data():
    root = _ramp_root()
    try:
        with Server(data_root=root) as s:
            c = s.client()
            c.ok("OPEN ramp.raw %d %d %d float32" % (N, N, N))
            c.ok("SIZE 96 80")
            c.ok("OPACITY 0 0 500 0")  # transparent data: only the face shows
            for renderer in ("SPLAT", "SLICE"):
                c.ok("RENDERER " + renderer)
                for view in ("VIEW 30 20", "VIEW 200 -30"):
                    c.ok(view)
                    # An oblique plane: the face's values vary over it.
                    assert c.ok("CLIP 0.3 1 0.2 23 RAMP 50 300")[1].endswith("RAMP 50 300")
                    assert _check_face(c, 50, 300, 96, 80) > 30
                    # The other side kept: the face is seen from behind the
                    # (transparent) data, the same greys.
                    c.ok("CLIP -0.3 -1 -0.2 -23 RAMP 50 300")
                    assert _check_face(c, 50, 300, 96, 80) > 30
            # RAMP OFF: a plain cut of transparent data is black.
            c.ok("RENDERER SPLAT")
            c.ok("CLIP 0.3 1 0.2 23 RAMP OFF")
            _, px, _ = c.render()
            assert max(px) == 0
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_data_in_front_of_the_face_is_composited_over_it():
    """Kept data between the eye and the face: opaque data hides the face,
    so those pixels are not the face's grey."""
    root = _ramp_root()
    try:
        with Server(data_root=root) as s:
            c = s.client()
            c.ok("OPEN ramp.raw %d %d %d float32" % (N, N, N))
            c.ok("SIZE 64 64")
            c.ok("VIEW 0 0")          # looking along +y: the face y = 10 is behind y < 10
            c.ok("COLORMAP 0 1 0 0 500 1 0 0")  # red data
            c.ok("OPACITY 0 1 500 1")
            c.ok("SHADE OFF")
            c.ok("CLIP 0 -1 0 -10 RAMP 0 400")  # keep y <= 10
            _, px, _ = c.render()
            r, g, b = _pixel(px, 64, 32, 32)
            assert r > 240 and g < 5 and b < 5, (r, g, b)
            # Half as opaque: the face's grey shows through, equally in every channel.
            c.ok("OPACITY 0 0.02 500 0.02")
            _, px, _ = c.render()
            r2, g2, b2 = _pixel(px, 64, 32, 32)
            assert g2 == b2 and g2 > 20 and r2 > g2, (r2, g2, b2)
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_clip_ramp_errors_and_state():
    root = _ramp_root()
    try:
        with Server(data_root=root) as s:
            c = s.client()
            c.ok("OPEN ramp.raw %d %d %d float32" % (N, N, N))
            c.ok("SIZE 64 48")
            c.ok("CLIP 1 0 0 10 RAMP 0 200")
            before = c.ok("STATE")[0]
            for bad in ("CLIP 1 0 0 10 RAMP 5 5", "CLIP 1 0 0 10 RAMP x 5",
                        "CLIP 1 0 0 10 RAMP 5 nan", "CLIP 1 0 0 10 FOO 1 2",
                        "CLIP 1 0 0 10 RAMP", "CLIP 1 0 0 10 RAMP ON",
                        "CLIP 1 0 0 10 RAMP 1 2 3"):
                c.err(bad, 400)
            assert c.ok("STATE")[0] == before
            assert "SET CLIP 1 0 0 10 RAMP 0 200" in before
            _, want, _ = c.render()
            # STATE replayed into a new connection gives the same frame.
            c2 = s.client()
            for line in before:
                c2.ok(line[4:])
            _, got, _ = c2.render()
            assert got == want
    finally:
        shutil.rmtree(root, ignore_errors=True)
