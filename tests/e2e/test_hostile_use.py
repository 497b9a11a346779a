"""Hostile use of the protocol (issue 9): slow commands must not hold the
event loop, LIST replies cannot be forged by file names, and the name rules
of LIST, OPEN and SAVE (docs/protocol.md) hold.

The latency tests measure PING round trips on one connection while another
connection pipelines slow commands.  Before HISTOGRAM and LIST ran as jobs a
PING waited behind the whole pipeline: 19.7 s (400 HISTOGRAM 1 on a
600x600x160 brick) and 23.2 s (60 LISTs over symlink loops).  The bound is
50 ms on the 99th percentile; on this shared 2-core machine an unloaded PING
is well under 1 ms, so the margin covers scheduler noise but not a command
that runs on the loop (a single 600x600x160 HISTOGRAM takes ~50 ms, a LIST
over the loops several hundred ms).
"""
import os
import shutil
import tempfile
import threading
import time

from harness import Client, Server, shared

BIG = (600, 600, 160)
# A HISTOGRAM of BIG takes ~0.15 s (~0.5 s under ASan+UBSan): the pipeline
# keeps the server busy for ~10 s, thousands of PINGs at 2 ms intervals, so
# one PING held behind a HISTOGRAM shows in p99 and in the maximum.  (400
# took a minute and measured nothing more.)
SANITIZED = os.environ.get("SPLATD_SANITIZED") == "1"
NHIST = 20 if SANITIZED else 60
PING_P99_MS = 50.0
PING_MAX_MS = 1000.0  # one stall; a command on the loop holds PING for seconds


def p99(samples):
    s = sorted(samples)
    return s[min(len(s) - 1, int(round(0.99 * (len(s) - 1))))]


def ping_while(s, busy_fn):
    """Runs busy_fn(client) on its own connection and thread, PINGs on
    another while it runs (at least 20); -> (PING round trips in ms,
    busy_fn's result).  A PING held behind the busy client shows as one
    huge sample among few (up to 50 samples p99 is the maximum), so p99
    catches it."""
    pinger = s.client()
    busy = s.client(timeout=300)
    pinger.ok("PING")
    result = {}

    def run():
        result["value"] = busy_fn(busy)

    t = threading.Thread(target=run)
    t.start()
    time.sleep(0.2)  # let the pipeline reach the server
    rtts = []
    while t.is_alive() or len(rtts) < 20:
        t0 = time.perf_counter()
        data, st = pinger.cmd("PING")
        rtts.append((time.perf_counter() - t0) * 1000.0)
        assert st == "OK PONG", st
        time.sleep(0.002)
    t.join()
    return rtts, result.get("value")


def pipeline(c, line, n):
    """Sends n copies of line at once, then reads the n replies."""
    c.send((line + "\n") * n)
    return [c.reply() for _ in range(n)]


def make_big_root():
    root = tempfile.mkdtemp(prefix="splatd-big-")
    nx, ny, nz = BIG
    # A ramp (not constant, so the histogram has many filled bins).
    plane = bytes((x * 7 + y) & 0xFF for y in range(ny) for x in range(nx))
    with open(os.path.join(root, "big.raw"), "wb") as f:
        for z in range(nz):
            f.write(plane[z % 3:] + plane[:z % 3])
    return root


def test_histogram_pipeline_does_not_hold_other_clients():
    root = make_big_root()
    try:
        with Server(data_root=root) as s:
            c0 = s.client(timeout=300)
            c0.ok("OPEN big.raw %d %d %d uint8" % BIG)
            c0.close()

            def busy(c):
                c.ok("OPEN big.raw %d %d %d uint8" % BIG)
                replies = pipeline(c, "HISTOGRAM 1", NHIST)
                return replies

            rtts, replies = ping_while(s, busy)
            assert len(replies) == NHIST
            n = BIG[0] * BIG[1] * BIG[2]
            for data, st in replies:
                assert st == "OK 1", st
                assert len(data) == 1 and data[0].split()[3] == str(n), data
            worst = p99(rtts)
            print("HISTOGRAM pipeline: %d PINGs, p99 %.2f ms, max %.2f ms"
                  % (len(rtts), worst, max(rtts)))
            assert worst < PING_P99_MS, "PING p99 %.1f ms" % worst
            assert max(rtts) < PING_MAX_MS, "PING max %.1f ms" % max(rtts)
    finally:
        shutil.rmtree(root)


NLOOPFILES = 300


def make_loop_root():
    root = tempfile.mkdtemp(prefix="splatd-loops-")
    shutil.copy(shared("bucky_32x32x32_uint8.raw"), os.path.join(root, "bucky.raw"))
    for d in ("a", "b", "c"):
        os.mkdir(os.path.join(root, d))
        for i in range(NLOOPFILES):
            with open(os.path.join(root, d, "f%03d.raw" % i), "wb") as f:
                f.write(b"\0" * 8)
        # Every folder links back to the root and to each other folder.
        os.symlink(root, os.path.join(root, d, "up"))
        for e in ("a", "b", "c"):
            os.symlink(os.path.join(root, e), os.path.join(root, d, "to_" + e))
        os.symlink("../bucky.raw", os.path.join(root, d, "bucky_link.raw"))
    os.symlink(".", os.path.join(root, "self"))
    return root


def expected_loop_listing():
    files = ["bucky.raw"]
    for d in ("a", "b", "c"):
        files.append("%s/bucky_link.raw" % d)
        files += ["%s/f%03d.raw" % (d, i) for i in range(NLOOPFILES)]
    return sorted(files)


def test_list_does_not_follow_symlinked_directories():
    root = make_loop_root()
    try:
        with Server(data_root=root) as s:
            c = s.client()
            data, st = c.ok("LIST")
            files = [d.split()[1] for d in data]
            assert files == expected_loop_listing(), files
            assert st == str(len(files))
            assert [d.split()[2] for d in data if d.split()[1] == "a/bucky_link.raw"] == ["32768"]
            # A symlinked folder may be named as LIST's start (it stays inside).
            data, st = c.ok("LIST a/to_b")
            assert [d.split()[1] for d in data][:2] == ["a/to_b/bucky_link.raw", "a/to_b/f000.raw"]
            assert st == str(NLOOPFILES + 1)
    finally:
        shutil.rmtree(root)


def test_list_pipeline_over_symlink_loops_does_not_hold_other_clients():
    root = make_loop_root()
    try:
        with Server(data_root=root) as s:
            want = expected_loop_listing()

            def busy(c):
                return pipeline(c, "LIST", 60)

            rtts, replies = ping_while(s, busy)
            worst = p99(rtts)
            print("LIST pipeline: %d PINGs, p99 %.2f ms, max %.2f ms"
                  % (len(rtts), worst, max(rtts)))
            for data, st in replies:
                assert st == "OK %d" % len(want), st
                assert [d.split()[1] for d in data] == want
            assert worst < PING_P99_MS, "PING p99 %.1f ms" % worst
            assert max(rtts) < PING_MAX_MS, "PING max %.1f ms" % max(rtts)
    finally:
        shutil.rmtree(root)


def test_list_time_budget_truncates_and_says_so():
    root = tempfile.mkdtemp(prefix="splatd-budget-")
    try:
        for i in range(50):
            with open(os.path.join(root, "f%02d.raw" % i), "wb") as f:
                f.write(b"\0")
        os.mkdir(os.path.join(root, "empty"))
        # SPLATD_LIST_BUDGET_MS (a test hook, docs/splatd.1): 0 = stop at
        # the first entry.
        with Server(data_root=root, env={"SPLATD_LIST_BUDGET_MS": "0"}) as s:
            data, st = s.client().ok("LIST")
            assert st == "0 truncated", st
            assert data == []
        with Server(data_root=root) as s:
            c = s.client()
            data, st = c.ok("LIST")
            assert st == "50" and len(data) == 50
            assert c.ok("LIST empty") == ([], "0")
    finally:
        shutil.rmtree(root)


def test_list_count_cap_says_truncated():
    root = tempfile.mkdtemp(prefix="splatd-many-")
    try:
        for i in range(10005):
            open(os.path.join(root, "f%05d.raw" % i), "wb").close()
        with Server(data_root=root) as s:
            data, st = s.client().ok("LIST")
            assert st == "10000 truncated", st
            assert len(data) == 10000
    finally:
        shutil.rmtree(root)


def test_forged_and_unlistable_names():
    root = tempfile.mkdtemp(prefix="splatd-names-")
    try:
        brick = shared("bucky_32x32x32_uint8.raw")
        shutil.copy(brick, os.path.join(root, "bucky.raw"))
        for bad in ("nl\nOK 99 injected.raw", "cr\rx.raw", "esc\x1b[2J.raw", "del\x7f.raw",
                    "tab\tx.raw", ".hidden.raw"):
            shutil.copy(brick, os.path.join(root, bad))
        os.mkdir(os.path.join(root, ".hid"))
        shutil.copy(brick, os.path.join(root, ".hid", "x.raw"))
        os.mkdir(os.path.join(root, "ctl\x01dir"))
        shutil.copy(brick, os.path.join(root, "ctl\x01dir", "y.raw"))
        # A visible link to a hidden file or to a name with a control
        # character is refused like the target's name.
        os.symlink(".hidden.raw", os.path.join(root, "to_hidden.raw"))
        os.symlink("cr\rx.raw", os.path.join(root, "to_cr.raw"))
        with Server(data_root=root) as s:
            c = s.client()
            data, st = c.ok("LIST")
            assert data == ["FILE bucky.raw 32768"], data
            assert st == "1"
            # The connection is still in step: the next reply is PING's.
            assert c.cmd("PING") == ([], "OK PONG")
            # Control characters: 400 naming the reason (the name is not echoed).
            for name in ("cr\rx.raw", "esc\x1b[2J.raw", "del\x7f.raw", "ctl\x01dir/y.raw",
                         "to_cr.raw"):
                st = c.err("OPEN %s 32 32 32 uint8" % name, 400)
                assert "control character" in st, st
                assert "\x1b" not in st and "\r" not in st and "\x7f" not in st
            st = c.err("LIST ctl\x01dir", 400)
            assert "control character" in st, st
            # Hidden components: 403, for OPEN and LIST alike.
            for name in (".hidden.raw", ".hid/x.raw", "to_hidden.raw"):
                st = c.err("OPEN %s 32 32 32 uint8" % name, 403)
                assert "hidden" in st, st
            st = c.err("LIST .hid", 403)
            assert "hidden" in st, st
            # Nothing above changed the session.
            c.err("RANGE", 409)
            st = c.ok("OPEN bucky.raw 32 32 32 uint8")[1]
            assert st.startswith("bucky.raw value 32 32 32 1 ")
            assert c.cmd("PING") == ([], "OK PONG")
    finally:
        shutil.rmtree(root)


def unquote(word):
    """docs/protocol.md "Names", written out independently of the server."""
    if not word.startswith('"'):
        return word
    assert word.endswith('"') and len(word) >= 2, word
    out, i, body = [], 0, word[1:-1]
    while i < len(body):
        if body[i] == "\\":
            assert body[i + 1] in '"\\', word
            i += 1
        out.append(body[i])
        i += 1
    return "".join(out)


def test_names_with_spaces_are_listed_quoted_and_open():
    root = tempfile.mkdtemp(prefix="splatd-spaces-")
    try:
        brick = shared("bucky_32x32x32_uint8.raw")
        names = ["bucky.raw", "my file.raw", 'sp "q" \\.raw', 'q"uo\\te.raw', '"lead.raw',
                 "dir with space/inside.raw"]
        os.mkdir(os.path.join(root, "dir with space"))
        for n in names:
            shutil.copy(brick, os.path.join(root, n))
        with Server(data_root=root) as s:
            c = s.client()
            data, st = c.ok("LIST")
            assert st == "6"
            # Sorted by name; quoted exactly when the name holds a space or
            # starts with a quote.
            assert data == ['FILE "\\"lead.raw" 32768',
                            "FILE bucky.raw 32768",
                            'FILE "dir with space/inside.raw" 32768',
                            'FILE "my file.raw" 32768',
                            'FILE q"uo\\te.raw 32768',
                            'FILE "sp \\"q\\" \\\\.raw" 32768'], data
            listed = []
            for line in data:
                kw, rest = line.split(" ", 1)
                word, size = rest.rsplit(" ", 1)
                listed.append(unquote(word))
            assert sorted(listed) == sorted(names)
            # Every listed word opens as it was listed, and OPEN and INFO
            # name the file with the same word.
            for line in data:
                word = line.split(" ", 1)[1].rsplit(" ", 1)[0]
                st = c.ok("OPEN %s 32 32 32 uint8" % word)[1]
                assert st.startswith(word + " value 32 32 32 1 "), (word, st)
                info = c.ok("INFO")[0]
                assert info[0] == "DATASET " + word, info[:2]
            c.ok("LIST \"dir with space\"")
            assert c.ok("LIST \"dir with space/\"")[0] == ['FILE "dir with space/inside.raw" 32768']
            # A malformed quoted word is 400 and changes nothing.
            for bad in ('OPEN "my file.raw', 'OPEN "my file.raw"x 32 32 32 uint8',
                        'OPEN "my\\x.raw" 32 32 32 uint8', 'LIST "dir'):
                st = c.err(bad, 400)
                assert "quoted" in st, st
            info = c.ok("INFO")[0]
            assert info[0] == "DATASET " + data[-1].split(" ", 1)[1].rsplit(" ", 1)[0]
            # Unquoted, a name with a space is two words.
            c.err("OPEN my file.raw", 400)
    finally:
        shutil.rmtree(root)


NEGHIP = "OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8"


def test_save_names_must_start_with_a_letter_or_digit():
    with Server() as s:
        c = s.client()
        c.ok(NEGHIP)
        c.ok("SIZE 32 32")
        for bad in ("SAVE -rf.png", "SAVE _x.png", "SAVE .x.png", "SAVE --.ppm"):
            st = c.err(bad, 400)
            assert "letter or digit" in st, st
        assert os.listdir(s.out_dir) == []
        st = c.ok("SAVE 9-ok_name.v2.png")[1]
        assert st == "9-ok_name.v2.png %d" % os.path.getsize(os.path.join(s.out_dir,
                                                                          "9-ok_name.v2.png"))
        assert sorted(os.listdir(s.out_dir)) == ["9-ok_name.v2.png"]
