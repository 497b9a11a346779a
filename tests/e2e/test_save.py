"""SAVE: the image lands in the output folder only, atomically, and holds
the same pixels RENDER streams for the same state."""
import os
import stat
import threading

from harness import Server, read_png, read_ppm


def test_save_png_and_ppm_match_render():
    with Server() as s:
        c = s.client()
        c.ok("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
        c.ok("SIZE 80 60")
        c.ok("VIEW 20 30")
        hdr, px, _ = c.render()
        st = c.ok("SAVE view.png")[1].split()
        path = os.path.join(s.out_dir, "view.png")
        assert st[0] == "view.png" and int(st[1]) == os.path.getsize(path)
        w, h, ch, data = read_png(path)
        assert (w, h, ch) == (80, 60, 3) and data == px
        assert stat.S_IMODE(os.stat(path).st_mode) & 0o044 == 0o044   # readable by others
        c.ok("SAVE view.ppm")
        assert read_ppm(os.path.join(s.out_dir, "view.ppm")) == (80, 60, 3, px)
        c.ok("FORMAT gray8")
        hdr, gpx, _ = c.render()
        c.ok("SAVE grey.png")
        w, h, ch, data = read_png(os.path.join(s.out_dir, "grey.png"))
        assert ch == 1 and data == gpx
        c.ok("SAVE grey.ppm")
        # PPM is always P6: grey is written as r = g = b
        w, h, ch, data = read_ppm(os.path.join(s.out_dir, "grey.ppm"))
        assert (w, h, ch) == (80, 60, 3) and data[0::3] == gpx and data[1::3] == gpx
        c.ok("FORMAT rgba8 raw")
        hdr, rgba, _ = c.render()
        assert hdr["encoding"] == "raw" and len(rgba) == 80 * 60 * 4
        c.ok("SAVE alpha.png")
        assert read_png(os.path.join(s.out_dir, "alpha.png"))[3] == rgba
        # REPLACE overwrites the file whole; no temporary files are left
        c.ok("SAVE view.png REPLACE")
        assert sorted(os.listdir(s.out_dir)) == ["alpha.png", "grey.png", "grey.ppm",
                                                  "view.png", "view.ppm"]


def test_save_into_unwritable_folder_is_an_error_not_a_crash():
    if os.geteuid() == 0:
        # root ignores directory permissions: use a folder that vanished instead
        with Server() as s:
            c = s.client()
            c.ok("OPEN bucky_32x32x32_uint8.raw 32 32 32 uint8")
            os.rmdir(s.out_dir)
            st = c.err("SAVE x.png", 500)
            assert "output folder" in st
            os.mkdir(s.out_dir)
            c.ok("SAVE x.png")
        return
    with Server() as s:
        c = s.client()
        c.ok("OPEN bucky_32x32x32_uint8.raw 32 32 32 uint8")
        os.chmod(s.out_dir, 0o500)
        c.err("SAVE x.png", 500)
        os.chmod(s.out_dir, 0o700)


def test_save_never_replaces_silently():
    with Server() as s:
        c = s.client()
        c.ok("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
        c.ok("SIZE 40 30")
        _, first, _ = c.render()
        c.ok("SAVE a.png")
        path = os.path.join(s.out_dir, "a.png")
        before = open(path, "rb").read()
        c.ok("VIEW 90 10")
        _, second, _ = c.render()
        assert second != first
        st = c.err("SAVE a.png", 409)
        assert "a.png" in st and "REPLACE" in st, st
        assert open(path, "rb").read() == before          # unchanged
        assert read_png(path)[3] == first
        # any existing entry counts: a folder, a dangling symlink
        os.mkdir(os.path.join(s.out_dir, "d.png"))
        os.symlink("nowhere", os.path.join(s.out_dir, "l.ppm"))
        c.err("SAVE d.png", 409)
        c.err("SAVE l.ppm", 409)
        assert os.readlink(os.path.join(s.out_dir, "l.ppm")) == "nowhere"
        # REPLACE (any case) replaces
        st = c.ok("SAVE a.png REPLACE")[1].split()
        assert st[0] == "a.png" and int(st[1]) == os.path.getsize(path)
        assert read_png(path)[3] == second
        c.ok("VIEW 0 0")
        c.ok("SAVE a.png replace")
        assert read_png(path)[3] == first
        # only REPLACE may follow the name
        assert "REPLACE" in c.err("SAVE a.png FORCE", 400)
        c.err("SAVE a.png REPLACE now", 400)
        assert sorted(os.listdir(s.out_dir)) == ["a.png", "d.png", "l.ppm"]   # no temporaries


def test_save_extension_in_any_case():
    with Server() as s:
        c = s.client()
        c.ok("OPEN bucky_32x32x32_uint8.raw 32 32 32 uint8")
        c.ok("SIZE 32 24")
        _, px, _ = c.render()
        c.ok("SAVE x.PNG")
        assert read_png(os.path.join(s.out_dir, "x.PNG")) == (32, 24, 3, px)
        c.ok("SAVE y.Ppm")
        assert read_ppm(os.path.join(s.out_dir, "y.Ppm")) == (32, 24, 3, px)
        c.err("SAVE z.JPG", 400)


def test_save_same_name_from_two_clients_at_once_one_wins():
    """Both SAVEs are sent before either is answered; the frames take long
    enough (SLICE, 256x256, tenths of a second) that both are usually rendering at once, so the
    name is claimed by link(2) after rendering, not by the check before.
    Whichever way, exactly one succeeds and the file is the winner's."""
    with Server(args=["--threads", "2"]) as s:
        clients = [s.client(), s.client()]
        frames = []
        for i, c in enumerate(clients):
            c.ok("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
            c.ok("RENDERER SLICE")
            c.ok("SIZE 256 256")
            c.ok("VIEW %d 20" % (40 * i))
            frames.append(c.render()[1])
        assert frames[0] != frames[1]
        for round_ in range(3):
            name = "race%d.png" % round_
            replies = [None, None]

            def save(i):
                replies[i] = clients[i].cmd("SAVE " + name)[1]
            threads = [threading.Thread(target=save, args=(i,)) for i in range(2)]
            for t in threads:
                t.start()
            for t in threads:
                t.join(120)
            ok = [i for i in range(2) if replies[i].startswith("OK")]
            assert len(ok) == 1, replies
            other = 1 - ok[0]
            assert replies[other].startswith("ERR 409 ") and "REPLACE" in replies[other], replies
            assert read_png(os.path.join(s.out_dir, name))[3] == frames[ok[0]]
        assert sorted(os.listdir(s.out_dir)) == ["race0.png", "race1.png", "race2.png"]


def test_save_name_taken_while_rendering_is_409_and_kept():
    """The name appears after SAVE was accepted, while its frame renders:
    the final link refuses it, the intruder's file stays, and the
    temporary file is removed."""
    with Server() as s:
        c = s.client()
        c.ok("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
        c.ok("RENDERER SLICE")
        c.ok("QUALITY 2")
        c.ok("SIZE 512 512")
        path = os.path.join(s.out_dir, "late.png")
        c.send("SAVE late.png\n")
        # The check before rendering runs as soon as the line arrives; the
        # frame takes about a second (more under the sanitizers).  If the file lands first anyway (a very
        # slow machine), the answer is the same 409: the test cannot pass
        # by a replaced file either way.
        import time
        time.sleep(0.3)
        with open(path, "wb") as f:
            f.write(b"mine")
        _, st = c.reply()
        assert st.startswith("ERR 409 ") and "REPLACE" in st, st
        assert open(path, "rb").read() == b"mine"
        assert os.listdir(s.out_dir) == ["late.png"]
