"""The golden set: SHA-256 hashes of the pixels of a few dozen scenes (every
renderer, kernel, decomposition, pixel format; shading, ISO, clip, zoom
and pan, orientation of real geoscience files, a preview), recorded in
tests/golden/frames.sha256 from the daemon before a refactoring, so that
the refactoring is proved to change no pixel.

A hash is of the frame's decoded pixel bytes (rows top first, pixfmt
channels), not of the compressed payload: encodings may change, pixels
may not.  When a change is meant to change pixels, record again and say in
the commit which scenes changed and why:

    python3 tests/e2e/test_golden.py --record

(which rewrites tests/golden/frames.sha256 from bin/splatd)."""
import hashlib
import os
import sys

from harness import Server

HERE = os.path.dirname(os.path.abspath(__file__))
GOLDEN = os.path.join(HERE, "..", "golden", "frames.sha256")

NEGHIP = "OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8"
WALNUT = "OPEN walnut_128x96x114_uint16le.raw 128 96 114 uint16"
FUEL = "OPEN fuel_64x64x64_uint8.raw 64 64 64 uint8"
GEOCAT = "OPEN geocat_NCEP_06_climo.nc"
WRF = "OPEN wrf-python_ci_test_file.nc"

# name -> commands (each must answer OK), then RENDER.  Sizes are small and
# odd on purpose (edges of tiles and footprints), views oblique.
SCENES = {}


def scene(name, *cmds):
    assert name not in SCENES
    SCENES[name] = list(cmds)


for kern in ("GAUSS", "BOX", "TENT"):
    for w in ("1 1", "2 1", "2 4", "4 4 INTERLEAVED", "5 1"):
        scene("neghip-%s-w%s" % (kern.lower(), w.replace(" ", "-").lower()), NEGHIP,
              "SIZE 131 97", "VIEW 33 21", "KERNEL " + kern, "WORKERS " + w)
for w in ("1 1", "2 1", "3 2"):
    scene("neghip-slice-w%s" % w.replace(" ", "-"), NEGHIP, "SIZE 131 97", "VIEW 33 21",
          "RENDERER SLICE", "WORKERS " + w)
for fmt in ("rgba8", "gray8"):
    scene("neghip-%s" % fmt, NEGHIP, "SIZE 96 80", "VIEW -40 10", "FORMAT %s zlib 1" % fmt)
scene("neghip-shade-hot", NEGHIP, "SIZE 120 120", "VIEW 200 -35", "SHADE ON", "COLORMAP hot",
      "OPACITY 0 0 60 0 255 0.5")
scene("neghip-noshade-quality", NEGHIP, "SIZE 120 120", "SHADE OFF", "QUALITY 0.5")
scene("neghip-quality2-slice", NEGHIP, "SIZE 90 70", "RENDERER SLICE", "QUALITY 2")
scene("neghip-iso", NEGHIP, "SIZE 128 128", "VIEW 45 30", "ISO 120 20 1")
scene("neghip-iso-slice", NEGHIP, "SIZE 128 128", "VIEW 45 30", "ISO 120 20 1", "RENDERER SLICE")
scene("neghip-clip", NEGHIP, "SIZE 128 100", "VIEW 60 15", "CLIP 1 0.2 0 30")
scene("neghip-zoom-pan-bg", NEGHIP, "SIZE 140 90", "ZOOM 2.5", "PAN 0.1 -0.2",
      "BACKGROUND 0.2 0.3 0.4", "VIEW 10 80 30")
scene("neghip-lights", NEGHIP, "SIZE 100 100", "LIGHT 0 0.3 0.4 1 0.9", "LIGHT 1 -1 0 0.2 0.5",
      "SHADE ON 0.2 0.5 0.6 40")
scene("neghip-spacing", NEGHIP, "SIZE 160 60", "SPACING 1 1 3", "VIEW 0 0")
scene("fuel-bone-w2", FUEL, "SIZE 111 111", "COLORMAP bone", "VIEW 120 40", "WORKERS 2 2")
scene("walnut-w1", WALNUT, "SIZE 150 120", "VIEW 30 20", "WORKERS 1 1")
scene("walnut-w2", WALNUT, "SIZE 150 120", "VIEW 30 20", "WORKERS 2 1")
scene("walnut-tent-w4", WALNUT, "SIZE 150 120", "VIEW 30 20", "KERNEL TENT",
      "WORKERS 4 2 INTERLEAVED")
scene("walnut-slice", WALNUT, "SIZE 150 120", "VIEW 30 20", "RENDERER SLICE")
scene("geocat-top", GEOCAT, "VAR T", "SIZE 160 100", "VIEW 0 90", "COLORMAP rainbow")
scene("geocat-side-flip", GEOCAT, "VAR U", "SIZE 160 100", "VIEW 0 0", "FLIP z ON")
scene("geocat-exaggerated", GEOCAT, "VAR Z3", "SIZE 160 100", "VIEW 20 30",
      "SPACING 2.8125 2.78932699 40")
scene("geocat-slice", GEOCAT, "VAR T", "SIZE 160 100", "VIEW 20 60", "RENDERER SLICE")
scene("wrf-qvapor-t2", WRF, "VAR QVAPOR", "TIME 2", "SIZE 120 120", "VIEW 20 30",
      "COLORMAP cool")
scene("wrf-u-w2-4", WRF, "SIZE 120 120", "VIEW 200 50", "WORKERS 2 4")

# The sheared splat image (docs/render.md): frames whose output is finer
# than the data; the scenes above are all minified or at other qualities.
for kern, w in (("GAUSS", "1 1"), ("TENT", "2 1 SCREEN"), ("BOX", "3 2")):
    scene("sheared-neghip-%s-w%s" % (kern.lower(), w.replace(" ", "-").lower()), NEGHIP,
          "SIZE 211 173", "VIEW 33 21", "KERNEL " + kern, "WORKERS " + w)
scene("sheared-neghip-opaque-w2", NEGHIP, "SIZE 211 173", "VIEW 150 -30", "WORKERS 2 1",
      "OPACITY 0 0 20 0.9 255 0.9")
scene("sheared-neghip-clip-iso", NEGHIP, "SIZE 200 200", "VIEW 60 15", "CLIP 1 0.2 0 30",
      "ISO 120 20 1")
scene("sheared-neghip-quality-half", NEGHIP, "SIZE 240 200", "VIEW 80 50", "QUALITY 0.5")
scene("sheared-fuel-spacing", FUEL, "SIZE 230 230", "SPACING 1 1 2", "VIEW 5 3")
scene("sheared-geocat-top", GEOCAT, "VAR T", "SIZE 420 260", "VIEW 0 90", "COLORMAP rainbow")
scene("sheared-wrf-w2-screen", WRF, "VAR QVAPOR", "SIZE 300 300", "VIEW 200 50",
      "WORKERS 2 1 SCREEN")


def render_hash(c, cmds):
    for cmd in cmds:
        c.ok(cmd)
    _, pixels, _ = c.render()
    return hashlib.sha256(pixels).hexdigest()


def compute(binary=None):
    out = {}
    with Server(binary=binary) as s:
        for name, cmds in SCENES.items():
            c = s.client()
            out[name] = render_hash(c, cmds)
            c.close()
    return out


def load():
    golden = {}
    with open(GOLDEN) as f:
        for line in f:
            if line.strip() and not line.startswith("#"):
                h, name = line.split()
                golden[name] = h
    return golden


def test_golden_frames_unchanged():
    golden = load()
    assert set(golden) == set(SCENES), "scenes and recorded hashes differ: %s" % sorted(
        set(golden) ^ set(SCENES))
    got = compute()
    changed = sorted(n for n in SCENES if got[n] != golden[n])
    assert not changed, "pixels changed in %d of %d scenes: %s" % (len(changed), len(SCENES),
                                                                   changed)


def test_sheared_scenes_are_sheared():
    """The sheared-* scenes take the sheared splat image (STATS sheared),
    and most of the other SPLAT scenes (minified, other qualities) splat on
    the screen's grid, so that the set checks both paths."""
    screen = 0
    with Server() as s:
        for name, cmds in SCENES.items():
            if any(cmd == "RENDERER SLICE" for cmd in cmds):
                continue
            c = s.client()
            render_hash(c, cmds)
            st = dict(l.split()[1:3] for l in c.ok("STATS")[0])
            if name.startswith("sheared-"):
                assert st["sheared"] == "1", name
            screen += st["sheared"] == "0"
            c.close()
    assert screen >= 20, screen


def test_golden_scenes_are_distinct():
    """A scene that renders the same pixels as another checks nothing more:
    each must differ (except what is meant to be equal: P = 1 layouts)."""
    golden = load()
    by_hash = {}
    for name, h in golden.items():
        by_hash.setdefault(h, []).append(name)
    dup = [names for names in by_hash.values() if len(names) > 1]
    assert len(dup) <= 3, dup


if __name__ == "__main__" and "--record" in sys.argv:
    hashes = compute()
    with open(GOLDEN, "w") as f:
        f.write("# sha256 of decoded frame pixels per scene of tests/e2e/test_golden.py\n")
        for name in SCENES:
            f.write("%s %s\n" % (hashes[name], name))
    print("recorded %d scenes in %s" % (len(hashes), GOLDEN))
