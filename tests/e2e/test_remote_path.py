"""The remote path (docs/design.md "The remote path"): what a plain client
waits for beyond the server's own render and encode time."""
import statistics
import time

from harness import Server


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
