"""STATS `culled` (docs/protocol.md, STATS; docs/render.md "Splatting"): the
voxels of the last frame skipped behind pixels already opaque.  An opaque
band over the walnut CT culls most of the voxels behind its surface; a
faint band never reaches the opaque threshold, so nothing is culled; and
splats + culled is the same in both, since the faint band has the same
non-transparent voxels (its opacity is scaled, not its support)."""
from harness import Server

WALNUT = "OPEN walnut_128x96x114_uint16le.raw 128 96 114 uint16"


def _stats(c):
    return dict(l.split()[1:3] for l in c.ok("STATS")[0])


def test_stats_count_the_voxels_culled():
    with Server() as s:
        c = s.client()
        c.ok(WALNUT)
        c.ok("SIZE 256 256")
        c.ok("WORKERS 1 1")
        hi = 65535
        c.ok("OPACITY 0 0 %d 1 %d 1" % (3000, hi))
        c.render()
        opaque = _stats(c)
        c.ok("OPACITY 0 0 %d 0.001 %d 0.001" % (3000, hi))
        c.render()
        faint = _stats(c)
        assert int(opaque["culled"]) > int(opaque["splats"]) // 4, opaque
        assert int(faint["culled"]) == 0, faint
        assert (int(opaque["splats"]) + int(opaque["culled"]) ==
                int(faint["splats"]) + int(faint["culled"])), (opaque, faint)
