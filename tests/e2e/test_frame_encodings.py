"""Frame encodings (docs/protocol.md: FRAME, FORMAT, "Delta frames";
docs/daemon.md, "The remote path"): JPEG frames decoded by djpeg against
the lossless frame, the parallel zlib payload inflated by python's zlib,
delta frames reconstructed on the client against full frames of the same
state on a second connection, FORMAT errors and STATE."""
import math
import zlib

from harness import Server, decode_jpeg

NEGHIP = "OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8"
WALNUT = "OPEN walnut_128x96x114_uint16le.raw 128 96 114 uint16"
BUCKY = "OPEN bucky_32x32x32_uint8.raw 32 32 32 uint8"
# netCDF files with time steps (docs/protocol.md, TIME)
IRIS = "OPEN iris_small_theta_colpex.nc"   # 6 steps
WRF = "OPEN wrf-python_ci_test_file.nc"    # 4 steps


def psnr(a, b):
    assert len(a) == len(b) and len(a) > 0
    se = sum((x - y) * (x - y) for x, y in zip(a, b)) / len(a)
    return 99.0 if se == 0 else 10 * math.log10(255.0 * 255.0 / se)


def render_payload(c):
    """RENDER -> (header dict, the payload bytes as sent, status)."""
    c.send("RENDER\n")
    line = c.readline()
    assert line.startswith("FRAME "), line
    p = line.split()
    hdr = dict(width=int(p[2]), height=int(p[3]), pixfmt=p[4], encoding=p[5], nbytes=int(p[6]))
    payload = c.readexact(hdr["nbytes"])
    status = c.readline()
    assert status.startswith("OK"), status
    return hdr, payload, status


def test_jpeg_psnr_against_lossless():
    """Quality 75 on neghip and the walnut CT at 512x512: >= 30 dB of the
    lossless frame (rgb8 and gray8), decoded by djpeg; one JFIF image."""
    with Server(args=["--threads", "2"]) as s:
        c = s.client()
        for open_cmd in (NEGHIP, WALNUT):
            c.ok(open_cmd)
            c.ok("VIEW 30 20")
            for pixfmt, workers in (("rgb8", 2), ("gray8", 2), ("rgb8", 1)):
                c.ok("WORKERS %d" % workers)
                c.ok("FORMAT %s zlib 1" % pixfmt)
                h0, lossless, _ = c.render()
                assert h0["encoding"] == "zlib"
                _, status = c.ok("FORMAT %s jpeg 75" % pixfmt)
                assert status == "%s jpeg 75" % pixfmt
                hdr, payload, st = render_payload(c)
                assert hdr["encoding"] == "jpeg" and hdr["pixfmt"] == pixfmt, hdr
                assert payload[:2] == b"\xff\xd8" and payload[-2:] == b"\xff\xd9"
                assert payload[6:10] == b"JFIF"
                w, h, ch, pixels = decode_jpeg(payload)
                assert (w, h, ch) == (512, 512, 3 if pixfmt == "rgb8" else 1)
                q = psnr(pixels, lossless)
                assert q >= 30.0, (open_cmd, pixfmt, q)
                # much smaller than the lossless frame
                assert hdr["nbytes"] * 3 < h0["nbytes"], (hdr["nbytes"], h0["nbytes"])
                # the harness decodes it the same way
                h2, px2, _ = c.render()
                assert h2["encoding"] == "jpeg" and px2 == pixels
        # a lower quality is a smaller, worse frame
        c.ok("WORKERS 2")
        c.ok("FORMAT rgb8 zlib 1")
        _, lossless, _ = c.render()
        c.ok("FORMAT rgb8 jpeg 10")
        h10, px10, _ = c.render()
        c.ok("FORMAT rgb8 jpeg 95")
        h95, px95, _ = c.render()
        assert h10["nbytes"] < h95["nbytes"]
        assert psnr(px10, lossless) < psnr(px95, lossless)


def test_parallel_zlib_inflates_to_the_raw_frame():
    """The banded zlib payload is one RFC 1950 stream that python's zlib
    inflates to exactly the raw frame: odd sizes, levels 0..9, every pixel
    format, the parallel splatter (WORKERS 2) and the one-thread paths."""
    with Server(args=["--threads", "2"]) as s:
        c = s.client()
        c.ok(BUCKY)
        c.ok("VIEW 25 35")
        cases = [(17, 4096, "rgb8"), (4096, 17, "rgb8"), (513, 511, "rgb8"), (513, 511, "rgba8"),
                 (512, 512, "gray8")]
        for w, h, pixfmt in cases:
            c.ok("SIZE %d %d" % (w, h))
            c.ok("WORKERS 2")
            c.ok("FORMAT %s raw" % pixfmt)
            hr, raw, _ = render_payload(c)
            assert hr["encoding"] == "raw"
            channels = {"rgb8": 3, "rgba8": 4, "gray8": 1}[pixfmt]
            assert len(raw) == w * h * channels
            assert len(set(raw)) > 8, "the frame is not blank"
            levels = range(10) if pixfmt == "rgb8" else (0, 1, 6, 9)
            for level in levels:
                c.ok("FORMAT %s zlib %d" % (pixfmt, level))
                hz, payload, _ = render_payload(c)
                assert hz["encoding"] == "zlib"
                assert payload[0] == 0x78 and (payload[0] * 256 + payload[1]) % 31 == 0
                d = zlib.decompressobj()
                out = d.decompress(payload)
                assert d.eof and d.unused_data == b"", (w, h, level)
                assert out == raw, (w, h, pixfmt, level)
                if level >= 1 and w * h >= 513 * 511:
                    # cut in bands: each but the last ends with Z_SYNC_FLUSH's
                    # empty stored block, 00 00 ff ff
                    assert b"\x00\x00\xff\xff" in payload, (w, h, level)
        # one thread (WORKERS 1, SLICE): the same stream format
        c.ok("SIZE 513 511")
        for setup in ("WORKERS 1", "RENDERER SLICE"):
            c.ok(setup)
            c.ok("FORMAT rgb8 raw")
            _, raw, _ = render_payload(c)
            c.ok("FORMAT rgb8 zlib 1")
            _, payload, _ = render_payload(c)
            assert zlib.decompress(payload) == raw


def both(conns, line):
    for c in conns:
        c.ok(line)


def check_delta_sequence(s, open_cmd, steps, fmt="rgb8 zlib 1"):
    """Client a in delta mode, client b with full raw frames of the same
    state: after every step a's reconstruction equals b's frame bit for bit.
    Returns a's headers."""
    a, b = s.client(), s.client()
    pixfmt = fmt.split()[0]
    both((a, b), open_cmd)
    both((a, b), "SIZE 256 192")
    both((a, b), "VIEW 30 20")
    a.ok("FORMAT %s delta" % fmt)
    b.ok("FORMAT %s raw" % pixfmt)
    headers = []
    for step in [None] + steps:
        if step:
            both((a, b), step)
        ha, pa, _ = a.render()
        hb, pb, _ = b.render()
        assert hb["encoding"] == "raw"
        assert pa == pb, (open_cmd, step, ha)
        headers.append((step, ha))
    a.close()
    b.close()
    return headers


def test_delta_reconstruction_over_tf_edits_time_and_views():
    with Server(args=["--threads", "2"]) as s:
        # TF edits, views and an unchanged frame on neghip
        hs = check_delta_sequence(s, NEGHIP, [
            None, "COLORMAP hot", "OPACITY 0 0 100 0.02 255 0.3", "OPACITY 0 0 150 0.02 255 0.3",
            "COLORMAP 0 0 0 0 120 1 0 0 255 1 1 1", "VIEW 32 20", "VIEW 32 21", "ZOOM 1.5",
            "BACKGROUND 0.2 0.2 0.2", "CLIP 1 0 0 32", None])
        assert hs[0][1]["encoding"] == "zlib"   # no reference yet: full
        assert hs[1][1]["encoding"] == "delta" and hs[1][1]["tiles"] == 0
        assert hs[-1][1]["encoding"] == "delta" and hs[-1][1]["tiles"] == 0
        ntiles = ((256 + 31) // 32) * ((192 + 31) // 32)
        partial = [h for _, h in hs if h["encoding"] == "delta" and 0 < h["tiles"] < ntiles]
        assert partial, hs
        # time steps with a fixed camera (netCDF files with a time axis)
        for open_cmd, nt in ((IRIS, 6), (WRF, 4)):
            hs = check_delta_sequence(s, open_cmd, ["TIME %d" % t for t in range(1, nt)] +
                                      ["TIME 0", "TIME 0", "OPACITY 0 0 400 0.5"])
            assert [h["encoding"] for _, h in hs][0] == "zlib"
            assert hs[-2][1]["encoding"] == "delta" and hs[-2][1]["tiles"] == 0
        # raw deltas, other pixel formats, a level other than 1
        for fmt in ("rgb8 raw", "gray8 zlib 6", "rgba8 zlib 1", "rgba8 raw"):
            hs = check_delta_sequence(s, NEGHIP, [None, "COLORMAP hot", "VIEW 31 20", None], fmt)
            assert hs[1][1]["encoding"] == "delta" and hs[1][1]["tiles"] == 0, fmt


def test_unchanged_frame_reply_is_under_100_bytes():
    with Server() as s:
        c = s.client()
        c.ok(NEGHIP)
        c.ok("FORMAT rgb8 zlib 1 delta")
        h0, p0, _ = c.render()
        assert h0["encoding"] == "zlib" and h0["nbytes"] > 1000
        for _ in range(3):
            data, status = c.cmd("RENDER")
            (_, hdr, px), = data
            assert hdr["encoding"] == "delta" and hdr["tiles"] == 0
            reply = hdr["header_bytes"] + hdr["nbytes"] + len(status) + 1
            assert reply < 100, (reply, hdr, status)
            assert px == p0
            stats, _ = c.ok("STATS")
            assert "STAT frame_bytes %d" % hdr["nbytes"] in stats


def test_delta_starts_over_after_size_format_and_jpeg():
    """No reference after SIZE, FORMAT or a JPEG frame: the next frame is
    full (docs/protocol.md, "Delta frames"); SAVE does not count."""
    with Server() as s:
        c = s.client()
        c.ok(NEGHIP)
        c.ok("SIZE 128 128")
        c.ok("FORMAT rgb8 zlib 1 delta")

        def enc():
            h, _, _ = c.render()
            return h["encoding"]
        assert enc() == "zlib"
        assert enc() == "delta"
        c.ok("SAVE d.png")
        assert enc() == "delta"
        c.ok("SIZE 128 96")
        assert enc() == "zlib"
        assert enc() == "delta"
        c.ok("FORMAT rgb8 zlib 1 delta")
        assert enc() == "zlib"
        c.ok("FORMAT gray8 zlib 1 delta")
        assert enc() == "zlib"
        c.ok("FORMAT rgb8 jpeg 75")
        assert enc() == "jpeg"
        assert enc() == "jpeg"
        c.ok("FORMAT rgb8 zlib 1 delta")
        assert enc() == "zlib"
        c.ok("FORMAT rgb8 zlib 1")
        assert enc() == "zlib"
        assert enc() == "zlib"     # delta is off unless asked for


def test_format_errors_change_nothing():
    with Server() as s:
        c = s.client()
        c.ok(NEGHIP)
        c.ok("FORMAT gray8 zlib 6 delta")
        c.render()
        before, _ = c.ok("STATE")
        bad = [("FORMAT rgba8 jpeg", "rgba8"), ("FORMAT rgba8 jpeg 75", "rgba8"),
               ("FORMAT rgb8 jpeg 0", "quality"), ("FORMAT rgb8 jpeg 101", "quality"),
               ("FORMAT rgb8 jpeg x", "quality"), ("FORMAT gray8 jpeg 75 delta", "delta"),
               ("FORMAT rgb8 zlib 10", "level"), ("FORMAT rgb8 zlib 1 2", "delta"),
               ("FORMAT rgb8 zlib delta x", "delta"), ("FORMAT rgb8 lz4", "encoding"),
               ("FORMAT rgb8 zlib 1 delta x", "FORMAT"), ("FORMAT rgb8 zlib 1 delta delta", "delta")]
        for line, word in bad:
            st = c.err(line, 400)
            assert word in st, (line, st)
        after, _ = c.ok("STATE")
        assert after == before
        # the reference survived the errors: the next frame is still a delta
        h, _, _ = c.render()
        assert h["encoding"] == "delta" and h["tiles"] == 0
        # rgba8 with the session's encoding jpeg is refused too
        c.ok("FORMAT rgb8 jpeg 50")
        assert "rgba8" in c.err("FORMAT rgba8", 400)
        assert c.ok("FORMAT gray8")[1] == "gray8 jpeg 50"


def test_state_replays_jpeg_quality_and_delta():
    with Server() as s:
        c = s.client()
        c.ok(NEGHIP)
        for fmt, line in (("gray8 jpeg 42", "SET FORMAT gray8 jpeg 42"),
                          ("rgb8 jpeg", "SET FORMAT rgb8 jpeg 42"),
                          ("rgba8 raw 3 delta", "SET FORMAT rgba8 raw 3 delta"),
                          ("rgb8 zlib delta", "SET FORMAT rgb8 zlib 3 delta"),
                          ("rgb8 zlib 9", "SET FORMAT rgb8 zlib 9")):
            c.ok("FORMAT " + fmt)
            state, _ = c.ok("STATE")
            assert [l for l in state if l.startswith("SET FORMAT")] == [line], (fmt, state)
            d = s.client()
            for l in state:
                d.ok(l[len("SET "):])
            assert d.ok("STATE")[0] == state
            ha, pa, _ = c.render()
            hb, pb, _ = d.render()
            assert (ha["encoding"], ha["nbytes"], pa) == (hb["encoding"], hb["nbytes"], pb)
            d.close()
