"""Any aspect ratio up to 1:100 renders (vertical exaggeration of a thin
atmosphere, a regional grid at its natural spacing): no ERR 413 for an
elongated footprint, and the splatter stays within 30 dB of the SLICE
reference at every view."""
import math

from harness import Server


def frame(c):
    data, status = c.cmd("RENDER")
    assert status.startswith("OK"), status
    return [d for d in data if isinstance(d, tuple)][0][2]


def psnr(a, b):
    se = sum((x - y) ** 2 for x, y in zip(a, b)) / len(a)
    return 99.0 if se == 0 else 10 * math.log10(255.0 * 255.0 / se)


def test_aspect_ratios_up_to_1_to_100_render_and_agree_with_slice():
    worst = {}
    # SLICE along the long axis of a 1:100 box samples every ray ~12,000
    # times: the reference needs more than the default frame work.
    with Server(args=["--max-frame-work", "1e10"]) as s:
        c = s.client()
        for f in ("geocat_NCEP_06_climo.nc", "neghip_64x64x64_uint8.raw 64 64 64 uint8"):
            c.ok("OPEN " + f)
            c.ok("SIZE 192 192")
            c.ok("FORMAT rgb8 raw")
            for sp in ("1 1 30", "1 1 100", "1 30 1", "100 1 1"):
                c.ok("SPACING " + sp)
                for view in ("VIEW 0 0", "VIEW 30 20", "VIEW 0 90"):
                    c.ok(view)
                    c.ok("RENDERER SPLAT")
                    a = frame(c)
                    c.ok("RENDERER SLICE")
                    b = frame(c)
                    db = psnr(a, b)
                    key = (f.split()[0], sp)
                    worst[key] = min(worst.get(key, 99.0), db)
    for key, db in sorted(worst.items()):
        print("%s SPACING %s: worst SPLAT vs SLICE %.1f dB" % (key[0], key[1], db))
    assert min(worst.values()) >= 30.0, worst
