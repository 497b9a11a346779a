"""The remote path (docs/daemon.md "The remote path"): what a plain client
waits for beyond the server's own render and encode time."""
import statistics
import time

from harness import Client, Server


def test_plain_client_waits_no_nagle_delay():
    """A python client with default sockets sends RENDER and reads the FRAME
    unit and its OK.  Beyond render_ms + encode_ms, what it waits for is the
    loop and the copy: a few ms.  With Nagle left on, the small OK line
    after the large FRAME waits for the client's delayed ACK, ~40 ms a frame
    on Linux; 10 ms leaves a loaded 2-core machine room without letting
    that through."""
    with Server() as s:
        c = s.client()
        c.ok("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
        c.ok("SIZE 256 256")
        c.render()
        extra = []
        for i in range(30):
            c.ok("VIEW %d 20" % (i * 12))
            t0 = time.perf_counter()
            _, _, status = c.render()
            wall = (time.perf_counter() - t0) * 1000.0
            parts = status.split()
            render_ms, encode_ms = float(parts[2]), float(parts[3])
            extra.append(wall - render_ms - encode_ms)
        med = statistics.median(extra)
        assert med <= 10.0, "median wait beyond render+encode %.1f ms: %s" % (
            med, sorted(round(e, 1) for e in extra))


def _replies(c, n):
    return [c.reply() for _ in range(n)]


def test_render_latest_skips_superseded_frames():
    """Three VIEW + RENDER LATEST pairs arrive at once: the first two are
    answered `OK skipped` with no frame (a later RENDER waits behind them),
    every VIEW still applies in order, and the one frame drawn is the last
    view's, equal to a plain RENDER of it."""
    with Server() as s:
        c = s.client()
        c.ok("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
        c.ok("SIZE 128 96")
        c.ok("VIEW 70 -20")
        _, want, _ = c.render()
        c.ok("VIEW 0 0")
        _, other, _ = c.render()
        assert other != want
        c.send("VIEW 10 10\nRENDER LATEST\nVIEW 40 5\nRENDER LATEST\nVIEW 70 -20\nRENDER LATEST\n")
        got = _replies(c, 6)
        statuses = [st for _, st in got]
        assert statuses[1] == "OK skipped" and statuses[3] == "OK skipped", statuses
        assert not got[1][0] and not got[3][0]
        frames = [d for d in got[5][0] if isinstance(d, tuple)]
        assert len(frames) == 1 and statuses[5].startswith("OK ")
        assert frames[0][2] == want
        data, _ = c.ok("STATS")
        assert "STAT frames_skipped 2" in data, data


def test_render_latest_renders_when_nothing_waits():
    """RENDER LATEST with no later RENDER queued draws its frame, also when a
    RENDERER command (not a RENDER) follows it in the same packet."""
    with Server() as s:
        c = s.client()
        c.ok("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
        c.ok("SIZE 64 64")
        c.send("RENDER LATEST\nRENDERER SPLAT\n")
        (data, st), (_, st2) = _replies(c, 2)
        assert st.startswith("OK ") and st != "OK skipped"
        assert len([d for d in data if isinstance(d, tuple)]) == 1
        assert st2.startswith("OK")
        data, _ = c.ok("STATS")
        assert "STAT frames_skipped 0" in data, data


def test_render_latest_errors():
    with Server() as s:
        c = s.client()
        c.err("RENDER LATEST", 409)
        c.ok("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
        st = c.err("RENDER SOON", 400)
        assert "LATEST" in st
        c.err("RENDER LATEST NOW", 400)
        data, _ = c.ok("STATS")
        assert "STAT frames 0" in data and "STAT frames_skipped 0" in data, data


def _proxy():
    import os
    import sys
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tools"))
    import pace_proxy
    return pace_proxy.PaceProxy


def test_pace_proxy_paces_the_link():
    """The link emulator the remote-path tests and make bench use: a PING
    takes at least the round trip, and a 786 KB raw frame at least its
    serialisation time at the rate (and not much more on an idle link)."""
    PaceProxy = _proxy()
    with Server() as s, PaceProxy(s.port, mbit=20, rtt_ms=20) as p:
        c = Client(p.port)
        c.ok("PING")
        pings = []
        for _ in range(5):
            t0 = time.perf_counter()
            c.ok("PING")
            pings.append((time.perf_counter() - t0) * 1000)
        assert 19.0 <= statistics.median(pings) <= 60.0, pings
        c.ok("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
        c.ok("SIZE 512 512")
        c.ok("FORMAT rgb8 raw")
        t0 = time.perf_counter()
        hdr, px, _ = c.render()
        ms = (time.perf_counter() - t0) * 1000
        assert len(px) == 512 * 512 * 3
        wire_ms = len(px) * 8 / 20e6 * 1000  # 315 ms
        assert ms >= wire_ms + 10, (ms, wire_ms)
        c.close()


def _rotating_fps(port, fmt, frames=16, in_flight=2):
    """A rotating client with requests in flight: frames per second it
    receives (payloads read, not decoded: the link is what is measured)."""
    c = Client(port, timeout=120)
    for cmd in ("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8", "SIZE 512 512", "ZOOM 2", fmt):
        c.send(cmd + "\n")
        assert c.readline().startswith("OK")

    def read_frame():
        while True:
            line = c.readline()
            if line.startswith("FRAME "):
                c.readexact(int(line.split()[6]))
            elif line.startswith("OK") or line.startswith("ERR"):
                return line

    sent = 0

    def send():
        nonlocal sent
        c.send("VIEW %d 20\nRENDER\n" % (sent * 7))
        sent += 1

    for _ in range(in_flight):
        send()
    t0 = None
    for i in range(frames + 2):
        assert c.readline().startswith("OK")  # VIEW
        st = read_frame()
        assert st.startswith("OK "), st
        if i == 1:
            t0 = time.perf_counter()  # after two frames: the pipe is full
        if sent < frames + 2:
            send()
    fps = frames / (time.perf_counter() - t0)
    c.close()
    return fps


def test_jpeg_doubles_the_frame_rate_over_a_slow_link():
    """Over 20 Mbit/s with a 20 ms round trip, two requests in flight, 512 x
    512 filled by neghip at ZOOM 2: a zlib 1 frame (~135 KB) takes ~55 ms
    on the wire, a quality-75 JPEG (~11 KB) ~5 ms, so the zlib client is
    held by the link (~18 fps) and the JPEG one by the round trip and the
    render ((20 + r + 5) / 2 ms a frame: ~60 fps with r = 5 ms, still ~45
    with the ASan build's slower render): at least twice the frames per
    second (measured ~3x)."""
    PaceProxy = _proxy()
    with Server() as s, PaceProxy(s.port, mbit=20, rtt_ms=20) as p:
        zlib_fps = _rotating_fps(p.port, "FORMAT rgb8 zlib 1")
        jpeg_fps = _rotating_fps(p.port, "FORMAT rgb8 jpeg 75")
        assert jpeg_fps >= 2 * zlib_fps, (jpeg_fps, zlib_fps)
