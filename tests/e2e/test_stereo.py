"""STEREO (docs/protocol.md): two eyes turned by -/+ half the separation
about the camera's up axis.  A small ball at a known depth moves between
the left and right images by 2 scale depth sin(separation / 2) pixels
(the toe-in camera of server/render/view.c); SIDE and ANAGLYPH are made of the
same two images."""
import math
import os
import shutil
import tempfile

from harness import Server

N = 32
W = 128


def _ball_root(cy):
    """A ball of radius 2.5 at grid (16, cy, 16) in an empty N^3 brick."""
    root = tempfile.mkdtemp(prefix="splatd-stereo-")
    data = bytearray(N ** 3)
    for z in range(N):
        for y in range(N):
            for x in range(N):
                if (x - 16) ** 2 + (y - cy) ** 2 + (z - 16) ** 2 <= 2.5 ** 2:
                    data[x + N * (y + N * z)] = 255
    with open(os.path.join(root, "ball.raw"), "wb") as f:
        f.write(bytes(data))
    return root


def _frames(c):
    data, st = c.cmd("RENDER")
    assert st.startswith("OK "), st
    return [d for d in data if isinstance(d, tuple)], st


def _centroid_x(px, w, h):
    sx = sw = 0.0
    for y in range(h):
        for x in range(w):
            v = px[3 * (y * w + x)]
            sx += v * (x + 0.5)
            sw += v
    assert sw > 0
    return sx / sw


def _setup(c):
    c.ok("OPEN ball.raw %d %d %d uint8" % (N, N, N))
    c.ok("SIZE %d %d" % (W, W))
    c.ok("VIEW 0 0")  # looking along +y: a smaller y is nearer the eye
    c.ok("SHADE OFF")
    c.ok("OPACITY 0 0 100 0 255 1")


def test_disparity_matches_the_eye_separation():
    for cy, sign in ((8, 1), (23, -1)):
        root = _ball_root(cy)
        try:
            with Server(data_root=root) as s:
                c = s.client()
                _setup(c)
                sep = 10.0
                assert c.ok("STEREO %g PAIR" % sep)[1] == "10 PAIR"
                frames, st = _frames(c)
                assert len(frames) == 2
                ids = [f[1]["id"] for f in frames]
                assert ids == [ids[0], ids[0] + 1] and st.split()[1] == str(ids[1])
                left, right = frames[0][2], frames[1][2]
                d = _centroid_x(left, W, W) - _centroid_x(right, W, W)
                # view depth of the ball: toward the eye (-y) from the centre
                depth = (N - 1) / 2.0 - cy
                radius = 0.5 * math.sqrt(3 * (N - 1) ** 2)
                scale = W / (2 * radius)
                want = 2 * scale * depth * math.sin(math.radians(sep / 2))
                assert abs(d - want) < 0.25, (cy, d, want)
                assert (d > 0) == (sign > 0)
        finally:
            shutil.rmtree(root, ignore_errors=True)


def test_side_and_anaglyph_are_made_of_the_pair():
    root = _ball_root(8)
    try:
        with Server(data_root=root) as s:
            c = s.client()
            _setup(c)
            c.ok("COLORMAP 0 0 0 0 255 1 0.6 0.2")
            c.ok("STEREO 6 PAIR")
            (fl, fr), _ = _frames(c)
            left, right = fl[2], fr[2]
            c.ok("STEREO 6 SIDE")
            (side,), _ = _frames(c)
            assert side[1]["width"] == 2 * W and side[1]["height"] == W
            row = 3 * W
            for y in range(W):
                both = side[2][2 * row * y:2 * row * (y + 1)]
                assert both[:row] == left[row * y:row * (y + 1)]
                assert both[row:] == right[row * y:row * (y + 1)]
            c.ok("STEREO 6 ANAGLYPH")
            (ana,), _ = _frames(c)
            assert ana[1]["width"] == W
            px = ana[2]
            assert px[0::3] == left[0::3]
            assert px[1::3] == right[1::3] and px[2::3] == right[2::3]
            # The eyes differ, and neither is the centre view.
            assert left != right
            c.ok("STEREO OFF")
            _, centre, _ = c.render()
            assert centre != left and centre != right
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_stereo_errors_and_state():
    root = _ball_root(8)
    try:
        with Server(data_root=root) as s:
            c = s.client()
            _setup(c)
            c.ok("STEREO 4 ANAGLYPH")
            before = c.ok("STATE")[0]
            assert "SET STEREO 4 ANAGLYPH" in before
            for bad in ("STEREO 0 PAIR", "STEREO 31 PAIR", "STEREO x PAIR", "STEREO 5 FOO",
                        "STEREO ON", "STEREO 5", "STEREO 5 PAIR X"):
                c.err(bad, 400)
            assert c.ok("STATE")[0] == before
            (want,), _ = _frames(c)
            c2 = s.client()
            for line in before:
                c2.ok(line[4:])
            (got,), _ = _frames(c2)
            assert got[2] == want[2]
            # Side by side must fit in 4096 pixels.
            c.ok("SIZE 2049 64")
            c.err("STEREO 4 SIDE", 413)
            c.ok("SIZE 2048 64")
            c.ok("STEREO 4 SIDE")
            c.ok("SIZE 2100 64")
            c.err("RENDER", 413)
    finally:
        shutil.rmtree(root, ignore_errors=True)
