"""One vocabulary (proto/vocab.h): splatd accepts exactly the commands,
arities, names and limits the vocabulary lists, and docs/protocol.md
documents the same commands.  The vocabulary is read from the
vocab_dump tool (tests/tools/vocab_dump.c); the doc's command list is
parsed out of the doc itself, an independent reference.  The client's
model is held to the same vocabulary by tests/unit/test_vocab.c."""
import os
import re
import subprocess

from harness import Server, tool

DOC = os.path.join(os.path.dirname(__file__), "..", "..", "docs", "protocol.md")
NEGHIP = "OPEN neghip_64x64x64_uint8.raw 64 64 64 uint8"


def vocab():
    out = subprocess.run([tool("vocab_dump")], check=True, capture_output=True,
                         text=True).stdout
    cmds, names, limits = {}, {}, {}
    order = []
    for line in out.splitlines():
        kind, rest = line.split(" ", 1)
        if kind == "CMD":
            name, lo, hi, pre, ds, forms, usage = rest.split(" ", 6)
            cmds[name] = dict(min=int(lo), max=int(hi), preauth=pre == "PREAUTH",
                              dataset=ds == "DATASET", usage=usage,
                              forms=None if forms == "-" else {int(k) for k in forms.split(",")})
            order.append(name)
        elif kind == "NAMES":
            what, *words = rest.split()
            names[what] = words
        elif kind == "LIMIT":
            key, value = rest.split()
            limits[key[len("VOCAB_"):]] = float(value)
    return order, cmds, names, limits


def num(x):
    """x as the protocol writes a number (no needless .0)."""
    return ("%d" % x) if x == int(x) else repr(x)


def doc_commands(doc):
    """The commands docs/protocol.md defines: the requests of its examples
    (`> CMD`), the first column of its setter table, the commands STATE
    prints (`SET CMD`), spans `CMD ...` followed by `->` (a reply), and spans
    starting a paragraph unless the word is a data line of some example
    reply (AXIS)."""
    lines = doc.split("\n")
    found, para = set(), set()
    reply_words = set()
    prev = ""
    for ln in lines:
        m = re.match(r"\s{4}> (\S+)", ln)
        if m:
            found.add(m.group(1).upper())
        else:
            m = re.match(r"\s{4}([A-Z]{2,})\b", ln)
            if m:
                reply_words.add(m.group(1))
        m = re.match(r"\s{4}SET ([A-Z]+)", ln)
        if m:
            found.add(m.group(1))
        m = re.match(r"\| `([A-Z]{2,})[ `]", ln)
        if m:
            found.add(m.group(1))
        for m in re.finditer(r"`([A-Z]{2,})(?: [^`]*)?` ->", ln):
            found.add(m.group(1))
        if not prev.strip():
            m = re.match(r"`([A-Z]{2,})[ `]", ln)
            if m:
                para.add(m.group(1))
        prev = ln
    reply_words -= {"SET"}
    return found | (para - reply_words)


def doc_mentions(doc):
    """Every word that starts a backtick span."""
    return set(re.findall(r"`([A-Z]{2,})[ `]", doc))


def test_doc_and_vocabulary_list_the_same_commands():
    order, cmds, _, _ = vocab()
    doc = open(DOC).read()
    defined = doc_commands(doc)
    # Sanity of the parse: it finds most of the commands by itself.
    assert len(defined) >= 0.9 * len(cmds), sorted(defined)
    assert defined <= set(cmds), "in docs/protocol.md, not in proto/vocab.c: %s" % \
        sorted(defined - set(cmds))
    missing = set(cmds) - doc_mentions(doc)
    assert not missing, "in proto/vocab.c, not in docs/protocol.md: %s" % sorted(missing)


def test_doc_documents_every_name():
    _, _, names, _ = vocab()
    doc = open(DOC).read()
    for what, words in names.items():
        for w in words:
            assert re.search(r"(?<![A-Za-z0-9_])%s(?![A-Za-z0-9_])" % re.escape(w), doc), \
                "%s %r is not in docs/protocol.md" % (what, w)


def test_help_is_the_vocabulary():
    order, cmds, _, _ = vocab()
    with Server() as s:
        c = s.client()
        data, st = c.cmd("HELP")
        assert st == "OK %d" % len(order)
        assert data == ["CMD %s %s" % (n, cmds[n]["usage"]) for n in order]
        for n in order:
            assert c.cmd("HELP %s" % n.lower()) == (["CMD %s %s" % (n, cmds[n]["usage"])], "OK 1")
        c.err("HELP NOSUCH", 400)


def test_every_command_is_known_with_its_arity_and_flags():
    order, cmds, _, _ = vocab()
    with Server() as s:
        c = s.client()
        for n in order:
            spec = cmds[n]
            if n in ("QUIT", "STOP"):
                continue
            for name in (n, n.lower(), n.capitalize()):
                if spec["min"] > 0:
                    st = c.err(" ".join([name] + ["1"] * (spec["min"] - 1)), 400)
                    assert st == "ERR 400 %s: missing argument(s); usage: %s" % (n, spec["usage"])
                if spec["max"] >= 0:
                    st = c.err(" ".join([name] + ["1"] * (spec["max"] + 1)), 400)
                    assert st == "ERR 400 %s: too many arguments; usage: %s" % (n, spec["usage"])
                else:  # unbounded: the line's word limit is the bound
                    st = c.err(" ".join([name] + ["1"] * 600), 400)
                    assert st.startswith("ERR 400 too many words"), st
            if spec["dataset"]:
                st = c.err(" ".join([n] + ["1"] * spec["min"]), 409)
                assert st == "ERR 409 %s: no dataset open (OPEN one first)" % n, st
            # counts within the bounds that make no form: the handler's usage
            for k in range(spec["min"], spec["max"] + 1) if spec["forms"] else ():
                if k not in spec["forms"]:
                    st = c.err(" ".join([n] + ["1"] * k), 400)
                    assert st.startswith("ERR 400 %s: usage: %s " % (n, n)), st
        c.err("NOSUCH", 400)
        assert c.cmd("STOP") == ([], "OK")
        assert c.cmd("quit") == ([], "OK BYE")


def test_preauth_flag():
    order, cmds, _, _ = vocab()
    with Server(token="vocab-token") as s:
        c = s.client()
        for n in order:
            if n in ("AUTH", "QUIT"):
                continue
            st = c.cmd(" ".join([n] + ["1"] * cmds[n]["min"]))[1]
            refused = st == "ERR 401 %s: authenticate first with AUTH <token>" % n
            assert refused != cmds[n]["preauth"], (n, st)
        assert cmds["AUTH"]["preauth"] and cmds["QUIT"]["preauth"]
        assert c.ok("AUTH vocab-token")
        assert c.cmd("QUIT") == ([], "OK BYE")


def name_requests(what, name):
    """Requests that use name from the vocabulary set what, each answered
    OK by a session on neghip; a set without an entry here fails the test."""
    return {
        "kernel": ["KERNEL %s" % name],
        "renderer": ["RENDERER %s" % name],
        "colour_map": ["COLORMAP %s" % name],
        "pixel_format": ["FORMAT %s" % name],
        "encoding": ["FORMAT rgb8 %s" % name],
        "frame_encoding": ["FORMAT rgb8 zlib 1 %s" % name if name.lower() == "delta" else
                           "FORMAT rgb8 %s" % name],
        "stereo_mode": ["STEREO 4 %s" % name, "STEREO OFF"],
        "assignment": ["WORKERS 1 1 %s" % name],
        "axis": ["FLIP %s ON" % name, "FLIP %s OFF" % name],
        "switch": ["SHADE %s" % name],
        "type": None,  # OPEN's raw types: below
    }[what]


def test_every_name_is_accepted_and_others_refused():
    _, _, names, _ = vocab()
    with Server() as s:
        c = s.client()
        c.ok(NEGHIP)
        for what, words in names.items():
            for w in words:
                for spelled in {w, w.lower(), w.upper()}:
                    reqs = name_requests(what, spelled)
                    if reqs is None:  # a type: the file is uint8, others are the wrong size
                        st = c.cmd("OPEN neghip_64x64x64_uint8.raw 64 64 64 %s" % spelled)[1]
                        assert "type must be one of" not in st, st
                        continue
                    for r in reqs:
                        st = c.cmd(r)[1]
                        assert st.startswith("OK"), (r, st)
            reqs = name_requests(what, "nosuch")
            if reqs is None:
                c.err("OPEN neghip_64x64x64_uint8.raw 64 64 64 nosuch", 400)
            else:
                c.err(reqs[0], 400)
        # The FRAME header names come from the same sets.
        c.ok(NEGHIP)
        c.ok("SIZE 16 16")
        for enc in ("zlib", "raw", "jpeg"):
            c.ok("FORMAT rgb8 %s" % enc)
            hdr, _, _ = c.render()
            assert hdr["encoding"] == enc and hdr["pixfmt"] in names["pixel_format"]


def test_limits_at_and_beyond():
    _, _, _, L = vocab()
    IM, PTS = L["IMAGE_MAX"], int(L["MAX_POINTS"])
    at = ["SIZE %s %s" % (num(L["IMAGE_MIN"]), num(IM)),
          "ZOOM %s" % num(L["ZOOM_MIN"]), "ZOOM %s" % num(L["ZOOM_MAX"]),
          "PAN %s -%s" % (num(L["PAN_MAX"]), num(L["PAN_MAX"])),
          "VIEW %s %s -%s" % (num(L["AZIMUTH_MAX"]), num(L["ELEVATION_MAX"]),
                              num(L["AZIMUTH_MAX"])),
          "QUALITY %s" % num(L["QUALITY_MIN"]), "QUALITY %s" % num(L["QUALITY_MAX"]),
          "SHADE ON 0 1 1 %s" % num(L["SHININESS_MAX"]),
          "SHADE ON 0 1 1 %s" % num(L["SHININESS_MIN"]),
          "LIGHT %d 0 0 1 %s" % (L["LIGHTS"] - 1, num(L["LIGHT_INTENSITY_MAX"])),
          "STEREO %s PAIR" % num(L["STEREO_MIN_DEG"]),
          "STEREO %s ANAGLYPH" % num(L["STEREO_MAX_DEG"]),
          "STEREO OFF",
          "WORKERS %s %s" % (num(L["WORKERS_MAX"]), num(L["BLOCKS_MAX"])), "WORKERS 1 1",
          "FORMAT rgb8 zlib %s" % num(L["ZLIB_LEVEL_MAX"]),
          "FORMAT rgb8 jpeg %s" % num(L["JPEG_QUALITY_MIN"]),
          "FORMAT rgb8 jpeg %s" % num(L["JPEG_QUALITY_MAX"]),
          "HISTOGRAM %s" % num(L["HISTOGRAM_MAX_BINS"]),
          "COLORMAP " + " ".join("%d 1 0.5 0" % i for i in range(PTS)),
          "OPACITY " + " ".join("%d 0.5" % i for i in range(PTS)),
          "SIZE 16 16", "FORMAT rgb8 raw",
          "ANIMATE 0 0 1 %s" % num(L["FPS_MAX"]), "ANIMATE 0 0 1 %s" % num(L["FPS_MIN"])]
    beyond = ["SIZE %s 64" % num(L["IMAGE_MIN"] - 1), "SIZE 64 %s" % num(IM + 1),
              "ZOOM %s" % num(L["ZOOM_MIN"] / 2), "ZOOM %s" % num(L["ZOOM_MAX"] * 1.01),
              "PAN %s 0" % num(L["PAN_MAX"] * 1.01),
              "VIEW %s 0" % num(L["AZIMUTH_MAX"] + 1), "VIEW 0 %s" % num(L["ELEVATION_MAX"] + 0.5),
              "QUALITY %s" % num(L["QUALITY_MIN"] / 2), "QUALITY %s" % num(L["QUALITY_MAX"] * 1.01),
              "SHADE ON 0 1 1 %s" % num(L["SHININESS_MAX"] + 1),
              "SHADE ON 0 1 1 %s" % num(L["SHININESS_MIN"] / 2),
              "LIGHT %d 0 0 1 1" % L["LIGHTS"],
              "LIGHT 0 0 0 1 %s" % num(L["LIGHT_INTENSITY_MAX"] * 1.01),
              "STEREO %s PAIR" % num(L["STEREO_MIN_DEG"] / 2),
              "STEREO %s PAIR" % num(L["STEREO_MAX_DEG"] + 1),
              "WORKERS %s" % num(L["WORKERS_MAX"] + 1), "WORKERS 1 %s" % num(L["BLOCKS_MAX"] + 1),
              "FORMAT rgb8 zlib %s" % num(L["ZLIB_LEVEL_MAX"] + 1),
              "FORMAT rgb8 jpeg %s" % num(L["JPEG_QUALITY_MIN"] - 1),
              "FORMAT rgb8 jpeg %s" % num(L["JPEG_QUALITY_MAX"] + 1),
              "HISTOGRAM %s" % num(L["HISTOGRAM_MAX_BINS"] + 1),
              "COLORMAP " + " ".join("%d 1 0.5 0" % i for i in range(PTS + 1)),
              "OPACITY " + " ".join("%d 0.5" % i for i in range(PTS + 1)),
              "ANIMATE 0 0 1 %s" % num(L["FPS_MAX"] + 1),
              "ANIMATE 0 0 1 %s" % num(L["FPS_MIN"] / 2),
              "OPEN neghip_64x64x64_uint8.raw %s 1 1 uint8" % num(L["RAW_DIM_MAX"] + 1)]
    with Server() as s:
        c = s.client()
        c.ok(NEGHIP)
        for r in at:
            st = c.cmd(r)[1]
            assert st.startswith("OK"), (r, st)
        for r in beyond:
            c.err(r, 400)
        # a raw brick as wide as the limit is refused for its size, not its width
        st = c.cmd("OPEN neghip_64x64x64_uint8.raw %s 1 1 uint8" % num(L["RAW_DIM_MAX"]))[1]
        assert st.startswith("ERR 400") and "nx must be" not in st, st
        # STEREO SIDE: two eyes side by side within the image limit
        c.ok("SIZE %s 16" % num(IM / 2))
        c.ok("STEREO 4 SIDE")
        c.ok("STEREO OFF")
        c.ok("SIZE %s 16" % num(IM / 2 + 1))
        c.err("STEREO 4 SIDE", 413)
