"""Protocol v1 over TCP: grammar, replies, and bad input (every error path
answers ERR <code> <text> and changes nothing else)."""
import os
import shutil
import socket
import tempfile
import threading
import time

from harness import Client, Server, shared

NEGHIP = "OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8"


def test_ping_version_help():
    with Server() as s:
        c = s.client()
        assert c.cmd("PING") == ([], "OK PONG")
        data, st = c.cmd("version")          # case-insensitive
        assert st.startswith("OK splatd ") and st.endswith(" protocol 1"), st
        data, st = c.cmd("HELP")
        names = [d.split()[1] for d in data]
        for required in ("HELP PING VERSION AUTH LIST OPEN INFO DIMS VARS ATTRS VAR TIME RANGE "
                         "HISTOGRAM PROBE STATS STATE QUIT SIZE VIEW ZOOM PAN RESET SPACING COLORMAP "
                         "OPACITY ISO SHADE LIGHT CLIP BACKGROUND QUALITY KERNEL RENDERER "
                         "WORKERS FORMAT RENDER SAVE").split():
            assert required in names, required
        assert st == "OK %d" % len(data)
        data, st = c.cmd("HELP size")
        assert data == ["CMD SIZE SIZE <w 16..4096> <h 16..4096>"] and st == "OK 1"
        assert c.err("HELP nosuch", 400)


def test_crlf_tabs_and_empty_lines_and_case():
    with Server() as s:
        c = s.client()
        c.send("\r\n\n  \t \nping\r\n")
        assert c.reply() == ([], "OK PONG")
        c.send("\tPiNg\t\n")
        assert c.reply() == ([], "OK PONG")


def test_unknown_command():
    with Server() as s:
        c = s.client()
        st = c.err("FROBNICATE 1 2", 400)
        assert "FROBNICATE" in st
        assert c.cmd("PING")[1] == "OK PONG"


def test_arguments_missing_non_numeric_out_of_range_name_the_argument():
    with Server() as s:
        c = s.client()
        cases = [
            ("SIZE", "SIZE"), ("SIZE 100", "SIZE"), ("SIZE abc 100", "width"),
            ("SIZE 100 x1", "height"), ("SIZE 8 100", "width"), ("SIZE 100 5000", "height"),
            ("SIZE 1e3x 10", "width"), ("VIEW 10", "VIEW"), ("VIEW a 0", "azimuth"),
            ("VIEW 0 91", "elevation"), ("VIEW 0 0 nan", "roll"), ("ZOOM 0", "factor"),
            ("ZOOM inf", "factor"), ("PAN 1", "PAN"), ("PAN 0 q", "dy"),
            ("SPACING 1 1", "SPACING"), ("SPACING 1 0 1", "sy"), ("SPACING 1 1 -2", "sz"),
            ("COLORMAP nosuch", "preset"), ("COLORMAP 0 1 1", "4 numbers"),
            ("COLORMAP 0 0 0 2", "blue"), ("COLORMAP 5 0 0 0 1 1 1 1", "below the previous"),
            ("OPACITY 1", "usage"), ("OPACITY 1 0.5 2", "pairs"), ("OPACITY 0 1.5", "opacity"), ("OPACITY x 0.5", "value"),
            ("ISO 1 2", "usage"), ("ISO 1 0 0.5", "width"), ("ISO ON", "usage"),
            ("SHADE maybe", "switch"), ("SHADE ON 2 0 0 1", "ka"), ("SHADE ON 0 0 0 0", "shininess"),
            ("LIGHT 2 0 0 1 1", "index"), ("LIGHT 0 0 0 0 1", "zero"), ("LIGHT 0 1 1 1 -1", "intensity"),
            ("CLIP 1 0 0", "usage"), ("CLIP 0 0 0 5", "zero"), ("CLIP ON", "usage"),
            ("BACKGROUND 0 0 2", "blue"), ("BACKGROUND 0 r 0", "green"),
            ("QUALITY 0.1", "factor"), ("QUALITY 5", "factor"), ("KERNEL SINC", "kernel"),
            ("RENDERER GPU", "renderer"), ("WORKERS 0", "threads"), ("WORKERS 2 0", "blocks"),
            ("WORKERS 100", "threads"), ("WORKERS 2 2 RANDOM", "assignment"), ("FORMAT jpeg", "pixel format"), ("FORMAT rgb8 lz4", "encoding"),
            ("FORMAT rgb8 zlib 10", "level"), ("HISTOGRAM 0", "NO DATASET"),
            ("OPEN a.raw 64 64 uint8", "usage"), ("OPEN a.raw 0 64 64 uint8", "nx"),
            ("OPEN a.raw 4 4 4 int64", "type"), ("TIME x", "NO DATASET"),
("AUTH", "AUTH"), ("PING extra", "too many"),
        ]
        for line, name in cases:
            data, st = c.cmd(line)
            assert data == [], (line, data)
            if name == "NO DATASET":
                assert st.startswith("ERR 409 "), (line, st)
                continue
            assert st.startswith("ERR 400 "), (line, st)
            assert name.lower() in st.lower(), (line, st, name)
        assert c.cmd("PING")[1] == "OK PONG"


def test_needs_dataset_before_open():
    with Server() as s:
        c = s.client()
        for line in ("INFO", "DIMS", "VARS", "ATTRS", "VAR T", "TIME 0", "RANGE", "HISTOGRAM",
                     "PROBE 1 1", "RENDER", "SAVE a.png"):
            st = c.err(line, 409)
            assert "OPEN" in st, st
        # setters work before OPEN (state for later)
        c.ok("SIZE 64 32")
        c.ok("VIEW 30 20")


def test_long_line_closes_connection_server_fine():
    with Server() as s:
        c = s.client()
        c.send("PING " + "x" * 9000 + "\n")
        data, st = c.reply()
        assert st.startswith("ERR 400 ") and "too long" in st, st
        assert c.closed_by_server()
        # a long line without any newline at all
        c2 = s.client()
        c2.send("A" * 9000)
        data, st = c2.reply()
        assert st.startswith("ERR 400 ") and "too long" in st
        assert c2.closed_by_server()
        # exactly 8192 bytes is allowed (unknown command, but not too long)
        c3 = s.client()
        c3.send("Z" * 8192 + "\n")
        st = c3.reply()[1]
        assert st.startswith("ERR 400 unknown command"), st[:80]
        assert s.client().cmd("PING")[1] == "OK PONG"


def test_split_writes_and_pipelining():
    with Server() as s:
        c = s.client()
        msg = "PING\nVERSION\nSIZE 32 32\nBOGUS\nPING\n"
        for ch in msg:                       # one byte per TCP write
            c.send(ch)
            time.sleep(0.001)
        replies = [c.reply()[1] for _ in range(5)]
        assert replies[0] == "OK PONG"
        assert replies[1].startswith("OK splatd")
        assert replies[2] == "OK 32 32"
        assert replies[3].startswith("ERR 400 unknown command")
        assert replies[4] == "OK PONG"
        # 200 pipelined requests in one write, replies in order
        c.send("".join("SIZE %d %d\n" % (16 + i, 16 + i) for i in range(200)))
        for i in range(200):
            assert c.reply()[1] == "OK %d %d" % (16 + i, 16 + i)


def test_pipelined_with_jobs_keeps_order():
    with Server() as s:
        c = s.client()
        c.send(NEGHIP + "\nPING\nRANGE\nVAR value\nPING\nTIME 0\nPING\n")
        st = c.reply()[1]
        assert st.startswith("OK neghip_64x64x64_uint8.raw value 64 64 64 1"), st
        assert c.reply()[1] == "OK PONG"
        assert c.reply()[1].startswith("OK ")
        assert c.reply()[1].startswith("OK value 64 64 64 1")
        assert c.reply()[1] == "OK PONG"
        assert c.reply()[1].startswith("OK 0 ")
        assert c.reply()[1] == "OK PONG"


def test_disconnect_mid_line_and_half_close():
    with Server() as s:
        c = s.client()
        c.send("PIN")
        c.close()
        # half-close: replies to what was sent still arrive (printf ... | nc)
        sock = socket.create_connection(("127.0.0.1", s.port))
        sock.sendall(b"PING\nVERSION\nPIN")
        sock.shutdown(socket.SHUT_WR)
        got = b""
        sock.settimeout(10)
        while True:
            chunk = sock.recv(4096)
            if not chunk:
                break
            got += chunk
        sock.close()
        lines = got.decode().splitlines()
        assert lines[0] == "OK PONG" and lines[1].startswith("OK splatd") and len(lines) == 2
        assert s.client().cmd("PING")[1] == "OK PONG"


def test_half_close_while_a_job_runs_answers_everything_then_closes():
    """The peer half-closes while its RENDER job runs (net.c: BUSY ->
    BUSY_DRAINING): the frame, then the pipelined lines after it (each a job
    again: DRAINING -> BUSY_DRAINING -> DRAINING) are answered in order, a
    partial last line is dropped, and only then the server closes."""
    with Server() as s:
        c = s.client()
        c.send("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8\nSIZE 128 128\nRENDER\n"
               "RENDER\nPING\nPIN")
        c.sock.shutdown(socket.SHUT_WR)
        assert c.reply()[1].startswith("OK")
        assert c.reply()[1].startswith("OK")
        for _ in range(2):
            data, st = c.reply()
            assert st.startswith("OK"), st
            frames = [d for d in data if isinstance(d, tuple)]
            assert len(frames) == 1 and frames[0][1]["width"] == 128, data
        assert c.reply() == ([], "OK PONG")
        assert c.closed_by_server(10)
        assert c.buf == b"", c.buf
        assert s.client().cmd("PING")[1] == "OK PONG"


def test_quit():
    with Server() as s:
        c = s.client()
        assert c.cmd("QUIT")[1] == "OK BYE"
        assert c.closed_by_server()


def test_paths_escaping_root_are_forbidden():
    root = tempfile.mkdtemp(prefix="splatd-root-")
    outside = tempfile.mkdtemp(prefix="splatd-outside-")
    try:
        shutil.copy(shared("bucky_32x32x32_uint8.raw"), os.path.join(root, "bucky.raw"))
        shutil.copy(shared("bucky_32x32x32_uint8.raw"), os.path.join(outside, "secret.raw"))
        os.symlink(os.path.join(outside, "secret.raw"), os.path.join(root, "link_out.raw"))
        os.symlink(outside, os.path.join(root, "dir_out"))
        os.symlink("bucky.raw", os.path.join(root, "link_in.raw"))
        os.mkdir(os.path.join(root, "sub"))
        with Server(data_root=root) as s:
            c = s.client()
            for p in ("../%s/secret.raw" % os.path.basename(outside), "sub/../bucky.raw",
                      os.path.join(outside, "secret.raw"), "/etc/passwd", "link_out.raw",
                      "dir_out/secret.raw"):
                st = c.err("OPEN %s 32 32 32 uint8" % p, 403)
                assert "ERR 403 " in st
            c.err("OPEN nothere.raw 32 32 32 uint8", 404)
            c.err("OPEN nothere.nc", 404)
            st = c.ok("OPEN link_in.raw 32 32 32 uint8")[1]
            assert st.startswith("link_in.raw value 32 32 32 1")
            c.err("LIST ..", 403)
            c.err("LIST dir_out", 403)
            data, st = c.ok("LIST")
            files = [d.split()[1] for d in data]
            assert files == ["bucky.raw", "link_in.raw"], files
            assert st == "2"
    finally:
        shutil.rmtree(root)
        shutil.rmtree(outside)


def test_bad_files():
    root = tempfile.mkdtemp(prefix="splatd-bad-")
    try:
        with open(os.path.join(root, "empty.nc"), "wb"):
            pass
        with open(os.path.join(root, "text.nc"), "w") as f:
            f.write("this is not a netCDF file\n" * 20)
        with open(shared("wrf-python_ci_test_file.nc"), "rb") as f:
            head = f.read(4096)
        with open(os.path.join(root, "truncated.nc"), "wb") as f:
            f.write(head)
        with open(shared("geocat_NCEP_06_climo.nc"), "rb") as f:
            head = f.read(20000)
        with open(os.path.join(root, "truncated_classic.nc"), "wb") as f:
            f.write(head)
        shutil.copy(shared("bucky_32x32x32_uint8.raw"), os.path.join(root, "bucky.raw"))
        with Server(data_root=root) as s:
            c = s.client()
            st = c.err("OPEN empty.nc", 400)
            assert "empty" in st.lower(), st
            st = c.err("OPEN text.nc", 400)
            assert "netcdf" in st.lower(), st
            st = c.err("OPEN truncated.nc", 400)
            st2 = c.cmd("OPEN truncated_classic.nc")[1]
            # a truncated classic file may open (header intact) but must then
            # fail to read with a clear error, never crash
            if st2.startswith("OK"):
                st3 = c.cmd("RANGE")[1]
                assert st3.startswith("OK") or st3.startswith("ERR "), st3
            else:
                assert st2.startswith("ERR 400 ") or st2.startswith("ERR 500 "), st2
            st = c.err("OPEN bucky.raw 32 32 31 uint8", 400)
            assert "32768" in st and "31744" in st, st
            c.err("OPEN bucky.raw 32 32 32 uint16", 400)
            c.err("OPEN sub", 404)
            # the failures opened nothing
            c.err("INFO", 409)
            c.ok("OPEN bucky.raw 32 32 32 uint8")
            # a failed OPEN leaves the open dataset as it was
            c.err("OPEN text.nc", 400)
            data, st = c.ok("INFO")
            assert "DATASET bucky.raw" in data
            assert s.alive()
    finally:
        shutil.rmtree(root)


def test_max_clients_503():
    with Server(args=["--max-clients", "4"]) as s:
        cs = [s.client() for _ in range(4)]
        for c in cs:
            assert c.cmd("PING")[1] == "OK PONG"
        extra = s.client()
        data, st = extra.reply()
        assert st.startswith("ERR 503 "), st
        assert extra.closed_by_server()
        cs[0].cmd("QUIT")
        time.sleep(0.2)
        again = s.client()
        assert again.cmd("PING")[1] == "OK PONG"


def test_65th_client_default_limit():
    with Server() as s:
        cs = [s.client() for _ in range(64)]
        for c in cs:
            assert c.cmd("PING")[1] == "OK PONG"
        extra = s.client()
        assert extra.reply()[1].startswith("ERR 503 ")
        assert extra.closed_by_server()
        assert cs[63].cmd("PING")[1] == "OK PONG"


def test_auth():
    with Server(token="s3cret-token-42") as s:
        c = s.client()
        assert c.cmd("PING")[1] == "OK PONG"          # allowed before AUTH
        assert c.cmd("HELP PING")[1] == "OK 1"
        c.err("LIST", 401)
        c.err("SIZE 32 32", 401)
        c.err("AUTH wrong", 401)
        c.ok("AUTH s3cret-token-42")
        c.ok("LIST")
        # repeated failures close the connection
        d = s.client()
        d.err("AUTH a", 401)
        d.err("AUTH b", 401)
        d.err("AUTH c", 401)
        assert d.closed_by_server()
        assert s.client().cmd("PING")[1] == "OK PONG"


def test_failed_setters_leave_state_unchanged():
    with Server() as s:
        c = s.client()
        c.ok(NEGHIP)
        c.ok("SIZE 96 64")
        c.ok("VIEW 30 20")
        c.ok("FORMAT rgb8 zlib 6")
        h1, px1, _ = c.render()
        for bad in ("SIZE 96 abc", "VIEW 30 200", "ZOOM -1", "COLORMAP 0 1 1 1 -1 0 0 0",
                    "OPACITY 0 0.1 10", "SHADE OFF 1", "LIGHT 0 1 0 0 99", "CLIP 1 0 0 x",
                    "BACKGROUND 1 1 x", "QUALITY 9", "KERNEL x", "RENDERER x", "WORKERS x",
                    "FORMAT gray8 zlib 42", "SPACING 1 1 0", "ISO 5 -1 0.5", "OPEN missing.nc",
                    "VAR nosuch", "TIME 5", "PAN 0 99", "SAVE x.jpg"):
            st = c.cmd(bad)[1]
            assert st.startswith("ERR "), (bad, st)
        for bad in ("SAVE ../x.png", "SAVE /tmp/x.png", "SAVE sub/x.png"):
            st = c.err(bad, 403)
            assert "plain file name" in st
        for bad in ("SAVE .hidden.png", "SAVE x.jpg", "SAVE a*b.png", "SAVE " + "a" * 200 + ".png"):
            c.err(bad, 400)
        assert os.listdir(s.out_dir) == []
        h2, px2, _ = c.render()
        assert (h2["width"], h2["height"], h2["pixfmt"]) == (96, 64, "rgb8")
        assert px1 == px2


def _client_script(port, idx, results):
    try:
        c = Client(port)
        ok = c.cmd("PING")[1] == "OK PONG"
        ok &= c.cmd("SIZE %d %d" % (16 + idx, 32))[1] == "OK %d 32" % (16 + idx)
        st = c.cmd(NEGHIP)[1]
        ok &= st.startswith("OK neghip")
        lo, hi, nvalid, nmiss = c.cmd("RANGE")[1].split()[1:]
        ok &= (float(lo), float(hi), int(nvalid), int(nmiss)) == (0, 255, 64 ** 3, 0) or \
            (float(lo) >= 0 and float(hi) <= 255 and int(nvalid) == 64 ** 3)
        data, st = c.cmd("HISTOGRAM 8")
        ok &= st == "OK 8" and sum(int(d.split()[3]) for d in data) == 64 ** 3
        ok &= c.cmd("BOGUS")[1].startswith("ERR 400")
        ok &= c.cmd("QUIT")[1] == "OK BYE"
        c.close()
        results[idx] = ok
    except Exception as e:  # noqa: BLE001 - recorded as a failure
        results[idx] = repr(e)


def test_64_concurrent_clients_scripts():
    with Server() as s:
        results = [None] * 64
        threads = [threading.Thread(target=_client_script, args=(s.port, i, results))
                   for i in range(64)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(120)
        assert all(r is True for r in results), results
        data, st = s.client().cmd("STATS")
        stats = dict(d.split()[1:3] for d in data)
        # all 64 shared one cached copy of neghip
        assert int(stats["cache_entries"]) == 1, stats
        assert int(stats["cache_bytes"]) == 64 ** 3 * 5, stats


def test_stats_fields():
    with Server() as s:
        c = s.client()
        data, st = c.cmd("STATS")
        assert st == "OK"
        names = [d.split()[1] for d in data]
        for n in ("frames last_ms setup_ms splat_ms splat_imbalance_pct local_composite_ms "
                  "final_composite_ms final_imbalance_pct communication_ms encode_ms splats "
                  "bytes_sent clients uptime_s cache_bytes").split():
            assert n in names, n
        stats = dict(d.split()[1:3] for d in data)
        assert stats["clients"] == "1" and stats["frames"] == "0"


def test_volume_over_cache_budget_is_413():
    """A volume over the budget opens as a preview (test_preview.py); asking
    for the whole of it is 413 and changes nothing."""
    with Server(args=["--cache-mb", "1"]) as s:
        c = s.client()
        c.ok("OPEN bucky_32x32x32_uint8.raw 32 32 32 uint8")
        st = c.ok("OPEN walnut_128x96x114_uint16le.raw 128 96 114 uint16")[1]
        assert st.endswith("PREVIEW 1/3"), st   # 7 MB decoded; 1/3 fits a quarter of 1 MB
        st = c.err("VAR value FULL", 413)
        assert "budget" in st or "cache" in st, st
        data, _ = c.ok("INFO")
        assert "DATASET walnut_128x96x114_uint16le.raw" in data
        assert any(l.startswith("PREVIEW 1/3 43 32 38 of 128 96 114") for l in data), data


def test_many_requests_do_not_grow_memory():
    """Thousands of requests leave no growth (docs/design.md, "What done means")."""
    import os as _os

    def rss_kb(pid):
        with open("/proc/%d/status" % pid) as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
        return 0

    with Server() as s:
        c = s.client()
        c.ok("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
        c.ok("SIZE 32 32")

        def burst(n):
            for i in range(n):
                c.send("VIEW %d 10\nRENDER\nRANGE\nHISTOGRAM 32\nBOGUS\n" % (i % 360))
                c.reply(); c.reply(); c.reply(); c.reply(); c.reply()
            for _ in range(n // 10):
                d = s.client()
                d.cmd("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
                d.cmd("QUIT")
                d.close()
        burst(150)
        before = rss_kb(s.proc.pid)
        burst(450)
        after = rss_kb(s.proc.pid)
        if _os.environ.get("SPLATD_SANITIZED") != "1":
            assert after - before < 4096, (before, after)   # under 4 MiB


# RSS is meaningless under ASan (quarantine); the commands it sends are
# covered there by the other tests.
test_many_requests_do_not_grow_memory.skip_sanitized = True
