"""Hostile netCDF files (docs/design.md, "Bad input and faults"): corrupted and
truncated copies of the WRF (netCDF-4), NCEP (classic) and MINC files from
../shared/data, written into a temporary data root.  Each is OPENed, then
VARS, and VAR / TIME / RENDER on its renderable variables; every reply must
be OK or ERR with a code, the server must answer PING after each file and
exit 0 at the end.

The copies are deterministic: a few bytes replaced at positions drawn with
random.Random(seed), in the header region or anywhere.  Some seeds crash or
hang libnetcdf 4.9 / HDF5 1.10 (they killed splatd before its reader
processes, server/data/nc_reader.c): the test asserts that they were answered
"reader crashed" / "did not finish", so it cannot pass without isolation."""
import os
import random
import re
import shutil
import tempfile
import time

from harness import Server, shared

SANITIZED = os.environ.get("SPLATD_SANITIZED") == "1"

# kind -> (file in ../shared/data, bytes of its header region)
SOURCES = {
    "wrf": ("wrf-python_ci_test_file.nc", 16384),   # HDF5 superblock, object headers, B-trees
    "ncep": ("geocat_NCEP_06_climo.nc", 5600),      # the classic header is 5532 bytes
    "minc": ("nibabel_minc1_4d.mnc", 4096),
}

# (kind, "h" = header region / "a" = anywhere, seed)
CRASHING = [("wrf", "h", 4), ("wrf", "h", 35), ("wrf", "h", 52), ("wrf", "h", 160)]
HANGING = [("minc", "a", 42)]
OTHERS = ([("wrf", "h", s) for s in (0, 1, 2, 3, 5, 6, 7, 8, 9, 10)] +
          [("wrf", "a", s) for s in (0, 1, 2, 3)] +
          [("ncep", "h", s) for s in (0, 2, 3, 4, 5, 6, 7, 8)] +
          [("ncep", "a", s) for s in (0, 1)] +
          [("minc", "h", s) for s in (0, 1, 2, 3, 4, 5)] +
          [("minc", "a", s) for s in (0, 1)])
# (kind, fraction of the file kept)
TRUNCATIONS = [("wrf", 0.002), ("wrf", 0.5), ("wrf", 0.999), ("ncep", 0.001), ("ncep", 0.6),
               ("minc", 0.3), ("minc", 0.99)]
# Under ASan+UBSan every reader start costs ~0.1 s more: a subset there.
ASAN_OTHERS = [("wrf", "h", 0), ("wrf", "h", 2), ("ncep", "h", 0), ("ncep", "h", 3), ("minc", "h", 1)]
ASAN_TRUNCATIONS = [("wrf", 0.5), ("ncep", 0.6)]

READER_TIMEOUT_S = 2


def mutate(data, seed, region, nbytes):
    """data with nbytes bytes in [0, region) replaced, drawn from Random(seed)."""
    r = random.Random(seed)
    b = bytearray(data)
    for _ in range(nbytes):
        b[r.randrange(region)] = r.randrange(256)
    return bytes(b)


def write_variants(root, mutations, truncations):
    """Writes the variants into root; -> [(file name, tag)]."""
    originals = {k: open(shared(name), "rb").read() for k, (name, _) in SOURCES.items()}
    out = []
    for kind, mode, seed in mutations:
        data = originals[kind]
        region = SOURCES[kind][1] if mode == "h" else len(data)
        name = "%s_%s_%d.nc" % (kind, mode, seed)
        with open(os.path.join(root, name), "wb") as f:
            f.write(mutate(data, seed, region, 1 + seed % 16))
        out.append((name, (kind, mode, seed)))
    for kind, frac in truncations:
        data = originals[kind]
        name = "%s_cut_%g.nc" % (kind, frac)
        with open(os.path.join(root, name), "wb") as f:
            f.write(data[:max(1, int(len(data) * frac))])
        out.append((name, (kind, "cut", frac)))
    return out


REPLY = re.compile(r"^(OK( .*)?|ERR [1-5]\d\d \S.*)$")


def check(line, what):
    assert REPLY.match(line), "%s: not OK or ERR <code>: %r" % (what, line)
    return line


def exercise(c, name):
    """OPEN, VARS, then VAR/TIME/RENDER on up to three renderable variables;
    -> every status line."""
    replies = [check(c.cmd("OPEN " + name)[1], "OPEN " + name)]
    if not replies[0].startswith("OK"):
        return replies
    lines, status = c.cmd("VARS")
    replies.append(check(status, name + " VARS"))
    renderable = [l.split()[1] for l in lines
                  if isinstance(l, str) and len(l.split()) > 5 and l.split()[5] == "RENDERABLE"]
    for var in renderable[:3]:
        st = check(c.cmd("VAR " + var)[1], "%s VAR %s" % (name, var))
        replies.append(st)
        if not st.startswith("OK"):
            continue
        nt = int(st.split()[5])
        replies.append(check(c.cmd("TIME %d" % (nt - 1))[1], "%s TIME" % name))
        replies.append(check(c.cmd("RENDER")[1], "%s RENDER %s" % (name, var)))
    return replies


def test_hostile_files_get_errors_and_the_server_lives():
    mutations = CRASHING + HANGING + (ASAN_OTHERS if SANITIZED else OTHERS)
    truncations = ASAN_TRUNCATIONS if SANITIZED else TRUNCATIONS
    root = tempfile.mkdtemp(prefix="splatd-hostile-")
    try:
        variants = write_variants(root, mutations, truncations)
        env = {"SPLATD_READER_TIMEOUT": str(READER_TIMEOUT_S)}
        with Server(data_root=root, env=env) as s:
            crashed, hung, opened = [], [], 0
            for name, tag in variants:
                c = s.client()
                replies = exercise(c, name)
                opened += replies[0].startswith("OK")
                if any("(the reader crashed" in r for r in replies):
                    crashed.append(tag)
                if any("the reader did not finish" in r for r in replies):
                    hung.append(tag)
                assert c.cmd("PING")[1] == "OK PONG", name
                c.close()
                assert s.alive(), "splatd died on " + name
                # A fresh connection is served too.
                p = s.client()
                assert p.cmd("PING")[1] == "OK PONG", name
                p.close()
            assert crashed, "no variant crashed the reader (libnetcdf fixed?)"
            assert set(CRASHING) <= set(crashed), (CRASHING, crashed)
            assert set(HANGING) <= set(hung), (HANGING, hung)
            assert opened > 0  # damaged but readable files got VAR/TIME/RENDER too
            # The real files still work, on the same server.
            c = s.client()
            shutil.copy(shared("wrf-python_ci_test_file.nc"), os.path.join(root, "wrf.nc"))
            assert c.cmd("OPEN wrf.nc")[1].startswith("OK wrf.nc U 49 48 14 4 ")
            assert c.cmd("VAR QVAPOR")[1].startswith("OK QVAPOR 48 48 14 4 ")
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_a_hanging_file_blocks_only_its_client():
    """While one client's OPEN waits on a reader that loops, another client
    opens and renders a real file and gets PING answers at once."""
    root = tempfile.mkdtemp(prefix="splatd-hostile-")
    try:
        (name, _), = write_variants(root, HANGING, [])
        shutil.copy(shared("geocat_NCEP_06_climo.nc"), os.path.join(root, "ncep.nc"))
        with Server(data_root=root, env={"SPLATD_READER_TIMEOUT": "3"}) as s:
            a, b = s.client(), s.client()
            t0 = time.time()
            a.send("OPEN %s\n" % name)
            time.sleep(0.3)  # a's reader is now looping
            t1 = time.time()
            assert b.cmd("PING")[1] == "OK PONG"
            assert b.cmd("OPEN ncep.nc")[1].startswith("OK ncep.nc OMEGA 128 64 12 1 ")
            assert b.cmd("RENDER")[1].startswith("OK")
            assert time.time() - t1 < 2.5, "b waited for a's reader"
            st = a.reply()[1]
            assert st.startswith("ERR 400 %s: the reader did not finish within 3 s" % name), st
            assert time.time() - t0 >= 3
    finally:
        shutil.rmtree(root, ignore_errors=True)
