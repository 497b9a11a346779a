"""RENDER, PROBE and FORMAT through the daemon: frame units, pixel formats
and encodings, the probe's answers, and bad arguments."""
import os
import shutil
import struct
import tempfile
import zlib

from harness import Server, shared


def _ball_root(n=32, value=200):
    """A data root with a ball of constant value in an empty n^3 uint8 brick."""
    root = tempfile.mkdtemp(prefix="splatd-ball-")
    c = (n - 1) / 2.0
    r = n / 4.0
    data = bytearray(n * n * n)
    for z in range(n):
        for y in range(n):
            for x in range(n):
                if (x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2 <= r * r:
                    data[x + n * (y + n * z)] = value
    with open(os.path.join(root, "ball.raw"), "wb") as f:
        f.write(bytes(data))
    return root


def test_frame_formats_and_encodings():
    with Server() as s:
        c = s.client()
        c.ok("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
        c.ok("SIZE 64 48")
        hdr, rgb, st = c.render()
        assert (hdr["width"], hdr["height"], hdr["pixfmt"], hdr["encoding"]) == (64, 48, "rgb8", "zlib")
        assert len(rgb) == 64 * 48 * 3
        assert hdr["nbytes"] < len(rgb)                    # zlib pays for itself
        fid, render_ms, encode_ms = st.split()[1:]
        assert int(fid) == hdr["id"] == 1 and float(render_ms) > 0 and float(encode_ms) >= 0
        c.ok("FORMAT rgba8 raw")
        hdr, rgba, st = c.render()
        assert hdr["id"] == 2 and hdr["encoding"] == "raw" and hdr["nbytes"] == 64 * 48 * 4
        assert bytes(rgba[i] for i in range(len(rgba)) if i % 4 != 3) == rgb
        c.ok("FORMAT gray8 zlib 9")
        hdr, gray, st = c.render()
        assert hdr["pixfmt"] == "gray8" and len(gray) == 64 * 48
        for i in range(0, 64 * 48, 97):
            r, g, b = rgb[3 * i:3 * i + 3]
            assert abs(gray[i] - (0.299 * r + 0.587 * g + 0.114 * b)) <= 1.0
        data, _ = c.ok("STATS")
        stats = dict(d.split()[1:3] for d in data)
        assert int(stats["frames"]) == 3
        assert int(stats["frame_raw_bytes"]) == 64 * 48
        assert float(stats["compression_ratio"]) > 1.0
        assert int(stats["splats"]) > 0


def test_background_and_empty_transfer_function():
    with Server() as s:
        c = s.client()
        c.ok("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
        c.ok("SIZE 32 32")
        c.ok("OPACITY 0 0 255 0")                           # everything transparent
        c.ok("BACKGROUND 0.2 0.4 0.6")
        hdr, px, _ = c.render()
        expect = bytes([51, 102, 153]) * (32 * 32)
        assert all(abs(a - b) <= 1 for a, b in zip(px, expect)), px[:9]


def test_probe_hits_the_ball_and_misses_outside():
    root = _ball_root()
    try:
        with Server(data_root=root) as s:
            c = s.client()
            c.ok("OPEN ball.raw 32 32 32 uint8")
            c.ok("SIZE 64 64")
            c.ok("OPACITY 0 0 100 0 101 0.5 255 0.5")
            st = c.ok("PROBE 32 32")[1].split()
            x, y, z, v = map(float, st)
            # VIEW 0 0 looks along +y: the hit is on the ball's near (-y) side,
            # at the centre in x and z, and the value is the ball's
            assert abs(x - 15.5) < 1.5 and abs(z - 15.5) < 1.5, st
            assert 15.5 - 8 - 1.5 <= y <= 15.5 - 8 + 2.5, st
            assert abs(v - 200) < 1e-3, st
            c.err("PROBE 1 1", 404)                        # a corner ray meets nothing
            c.err("PROBE 64 0", 400)
            c.err("PROBE -1 0", 400)
            c.err("PROBE a 0", 400)
            c.ok("VIEW 0 90")                               # from above: hit near the top
            x, y, z, v = map(float, c.ok("PROBE 32 32")[1].split())
            assert z >= 15.5 + 8 - 2.5, (x, y, z)
    finally:
        shutil.rmtree(root)


def test_workers_and_renderers_agree():
    with Server() as s:
        c = s.client()
        c.ok("OPEN fuel_64x64x64_uint8.raw 64 64 64 uint8")
        c.ok("SIZE 96 96")
        c.ok("VIEW 30 20")
        base = c.render()[1]
        for w in ("WORKERS 2 4", "WORKERS 3 2 INTERLEAVED", "WORKERS 1 1 BALANCED"):
            c.ok(w)
            px = c.render()[1]
            diff = sum((a - b) ** 2 for a, b in zip(px, base)) / len(px)
            assert diff < 2.0, (w, diff)       # PSNR > 45 dB
        c.ok("RENDERER SLICE")
        sl = c.render()[1]
        mse = sum((a - b) ** 2 for a, b in zip(sl, base)) / len(sl)
        assert mse < 65.0, mse                 # PSNR >= 30 dB
        c.ok("RENDERER SPLAT")
        assert c.render()[1] == c.render()[1]  # repeatable


def test_kernels_agree_with_the_reference():
    """KERNEL GAUSS, BOX and TENT each render an image that agrees with SLICE
    (PSNR >= 30 dB) and differ from each other: the setting reaches the
    splatter."""
    with Server() as s:
        c = s.client()
        c.ok("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
        c.ok("SIZE 128 128")
        c.ok("VIEW 40 20")
        c.ok("RENDERER SLICE")
        ref = c.render()[1]
        c.ok("RENDERER SPLAT")
        images = {}
        for k in ("GAUSS", "BOX", "TENT"):
            assert c.cmd("KERNEL " + k.lower())[1] == "OK " + k
            images[k] = c.render()[1]
            mse = sum((a - b) ** 2 for a, b in zip(images[k], ref)) / len(ref)
            assert mse < 65.0, (k, mse)
        assert images["TENT"] != images["GAUSS"] and images["TENT"] != images["BOX"]
