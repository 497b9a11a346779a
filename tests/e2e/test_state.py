"""STATE: the connection's settings as SET lines that, replayed in order on
a fresh connection, give the same session: the same STATE and the same
frame, bit for bit (docs/protocol.md, STATE)."""
import os
import shutil
import tempfile

from harness import Server, shared


def state(c):
    data, status = c.cmd("STATE")
    assert status.startswith("OK "), status
    assert int(status.split()[1]) == len(data), (status, data)
    for line in data:
        assert line.startswith("SET "), line
    return data


def replay(s, lines):
    """A new connection that sends every SET line's command; all must succeed."""
    c = s.client()
    for line in lines:
        c.ok(line[4:])
    return c


def line_for(lines, cmd):
    found = [l for l in lines if l.split()[1] == cmd]
    assert len(found) <= 1, found
    return found[0] if found else None


# A rich state: every setter away from its default, numbers that need many
# digits (0.1 is not a binary fraction; 1.0000000000000002 is 1 + one ulp),
# a light direction that is not normalised, a clip plane not of unit length.
RICH = [
    "SIZE 96 80",
    "VIEW 31.7 -22.25 12.5",
    "ZOOM 1.0000000000000002",
    "PAN 0.1 -0.07",
    "SHADE ON 0.2 0.7 0.45 33",
    "LIGHT 0 0.3 0.4 1 0.9",
    "LIGHT 1 -1 0.2 0.5 0.35",
    "BACKGROUND 0.1 0.2 0.3",
    "QUALITY 0.8",
    "KERNEL TENT",
    "WORKERS 3 2 INTERLEAVED",
    "FORMAT rgba8 raw",
]


def check_replay(s, c, lines, fresh_setup):
    """Replays lines on a new connection: same STATE, same frame; and the
    state matters (a connection with only fresh_setup renders otherwise)."""
    c2 = replay(s, lines)
    assert state(c2) == lines
    h1, px1, _ = c.render()
    h2, px2, _ = c2.render()
    assert (h1["width"], h1["height"], h1["pixfmt"]) == (h2["width"], h2["height"], h2["pixfmt"])
    assert px1 == px2, "replayed session renders a different frame"
    c3 = s.client()
    for cmd in fresh_setup:
        c3.ok(cmd)
    c3.ok("SIZE %d %d" % (h1["width"], h1["height"]))
    c3.ok("FORMAT %s" % h1["pixfmt"])
    _, px3, _ = c3.render()
    assert px3 != px1, "the state made no difference to the frame: the test would not see a bad replay"
    return c2


def test_state_replays_a_wrf_session_exactly():
    with Server() as s:
        c = s.client()
        c.ok("OPEN wrf-python_ci_test_file.nc")
        c.ok("VAR T")
        c.ok("TIME 2")
        for cmd in RICH:
            c.ok(cmd)
        c.ok("SPACING 1 1.5 0.75")
        c.ok("COLORMAP 0 0 0 0.2 20.5 0.9 0.1 0.1 45.3 1 1 0.7")
        c.ok("OPACITY 0 0 10.1 0.05 45 0.6")
        c.ok("CLIP 0.2 1 0.1 5.5")
        lines = state(c)
        # What was set, in the order that replays it: OPEN, VAR, TIME first.
        assert lines[:3] == ["SET OPEN wrf-python_ci_test_file.nc", "SET VAR T", "SET TIME 2"]
        for want in ("SET SIZE 96 80", "SET VIEW 31.7 -22.25 12.5", "SET ZOOM 1.0000000000000002",
                     "SET PAN 0.1 -0.07", "SET SPACING 1 1.5 0.75",
                     "SET COLORMAP 0 0 0 0.2 20.5 0.9 0.1 0.1 45.3 1 1 0.7",
                     "SET OPACITY 0 0 10.1 0.05 45 0.6", "SET ISO OFF",
                     "SET SHADE ON 0.2 0.7 0.45 33", "SET LIGHT 0 0.3 0.4 1 0.9",
                     "SET LIGHT 1 -1 0.2 0.5 0.35", "SET CLIP 0.2 1 0.1 5.5",
                     "SET BACKGROUND 0.1 0.2 0.3", "SET QUALITY 0.8", "SET KERNEL TENT",
                     "SET RENDERER SPLAT", "SET WORKERS 3 2 INTERLEAVED", "SET FORMAT rgba8 raw 1"):
            assert want in lines, (want, lines)
        check_replay(s, c, lines, ["OPEN wrf-python_ci_test_file.nc", "VAR T", "TIME 2"])


def test_state_replays_a_raw_brick_with_iso_and_slice():
    with Server() as s:
        c = s.client()
        c.ok("OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8")
        c.ok("COLORMAP hot")
        c.ok("ISO 101.5 2.25 0.7")
        c.ok("RENDERER SLICE")
        c.ok("SHADE OFF")
        c.ok("SIZE 64 72")
        c.ok("VIEW 200.125 45 -3")
        c.ok("CLIP 1 0 0 10")
        c.ok("CLIP OFF")
        c.ok("FORMAT gray8 zlib 6")
        lines = state(c)
        assert lines[:3] == ["SET OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8", "SET VAR value",
                             "SET TIME 0"]
        # hot over the volume's own range is named, not spelled out
        assert line_for(lines, "COLORMAP") == "SET COLORMAP hot"
        assert line_for(lines, "ISO") == "SET ISO 101.5 2.25 0.7"
        assert line_for(lines, "CLIP") == "SET CLIP OFF"
        assert line_for(lines, "SHADE").startswith("SET SHADE OFF ")
        assert line_for(lines, "FORMAT") == "SET FORMAT gray8 zlib 6"
        assert line_for(lines, "SPACING") is None     # never set: not replayed
        assert line_for(lines, "LIGHT") is None       # default lights
        check_replay(s, c, lines, ["OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8"])


def test_state_preset_stretched_over_another_step_is_spelled_out():
    """A preset follows the range of the step VAR loaded; after TIME the
    current step's range differs, so naming the preset would replay other
    points: STATE gives the points themselves."""
    with Server() as s:
        c = s.client()
        c.ok("OPEN wrf-python_ci_test_file.nc")
        c.ok("VAR QVAPOR")
        c.ok("COLORMAP rainbow")
        c.ok("TIME 3")
        c.ok("SIZE 64 64")
        lines = state(c)
        cm = line_for(lines, "COLORMAP").split()[2:]
        assert len(cm) == 5 * 4, cm                    # rainbow's 5 points
        assert [float(x) for x in cm[1:4]] == [0, 0, 1]  # starts blue
        c2 = replay(s, lines)
        assert c.render()[1] == c2.render()[1]
        # and right after COLORMAP at the current step the name is enough
        c.ok("COLORMAP rainbow")
        assert line_for(state(c), "COLORMAP") == "SET COLORMAP rainbow"


def test_state_before_open_has_only_setters():
    with Server() as s:
        c = s.client()
        c.ok("SIZE 64 48")
        c.ok("VIEW 10 20")
        c.ok("BACKGROUND 1 0.5 0")
        c.ok("PAN -0 1e-7")                 # negative zero and a tiny number stay exact
        lines = state(c)
        assert "SET PAN -0 1e-07" in lines, lines
        assert not [l for l in lines if l.split()[1] in ("OPEN", "VAR", "TIME")], lines
        assert lines[0] == "SET SIZE 64 48"
        assert "SET VIEW 10 20 0" in lines and "SET BACKGROUND 1 0.5 0" in lines
        c2 = replay(s, lines)
        assert state(c2) == lines
        # the view survives OPEN on both connections alike
        for x in (c, c2):
            x.ok("OPEN bucky_32x32x32_uint8.raw 32 32 32 uint8")
        assert c.render()[1] == c2.render()[1]


def test_state_after_reset_forgets_lights_and_user_spacing():
    with Server() as s:
        c = s.client()
        c.ok("LIGHT 1 0 0 1 2")
        c.ok("SPACING 2 2 2")
        lines = state(c)
        assert "SET LIGHT 1 0 0 1 2" in lines and "SET SPACING 2 2 2" in lines
        c.ok("RESET")
        lines = state(c)
        assert line_for(lines, "LIGHT") is None and line_for(lines, "SPACING") is None


def test_state_quotes_a_name_with_spaces():
    root = tempfile.mkdtemp(prefix="splatd-state-")
    try:
        os.mkdir(os.path.join(root, "my run"))
        name = 'my run/bucky "x".raw'
        shutil.copy(shared("bucky_32x32x32_uint8.raw"), os.path.join(root, name))
        with Server(data_root=root) as s:
            c = s.client()
            c.ok('OPEN "my run/bucky \\"x\\".raw" 32 32 32 uint8')
            c.ok("VIEW 40 30")
            c.ok("SIZE 48 48")
            lines = state(c)
            assert lines[0] == 'SET OPEN "my run/bucky \\"x\\".raw" 32 32 32 uint8', lines[0]
            check_replay(s, c, lines, ['OPEN "my run/bucky \\"x\\".raw" 32 32 32 uint8'])
    finally:
        shutil.rmtree(root)


def test_state_takes_no_arguments():
    with Server() as s:
        c = s.client()
        assert "STATE" in c.err("STATE now", 400)
        assert c.cmd("PING")[1] == "OK PONG"


def test_state_needs_auth():
    with Server(token="s3cret-token") as s:
        c = s.client()
        c.err("STATE", 401)
        c.ok("AUTH s3cret-token")
        assert state(c)
