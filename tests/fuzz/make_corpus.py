#!/usr/bin/env python3
"""Regenerates the fuzz seed corpus in tests/fuzz/corpus/ (docs/testing.md,
"Fuzzing").  Nothing here is hand-written binary:

  netcdf/    small netCDF files made with ncgen from the headers (ncdump -h)
             of the real files in ../shared/data, every dimension shrunk to
             a few entries and every variable filled with generated values,
             in each on-disk format (classic, 64-bit offset, 64-bit data,
             netCDF-4 with chunks and deflate, netCDF-4 classic model), plus
             truncated copies (a damaged file is an input too).
  frame/     the bytes a real splatd sends: a running daemon (bin/splatd)
             renders small frames of a real volume in every pixel format and
             encoding (JPEG and delta included); each seed is the raw reply
             stream of a few commands.
  commands/  protocol scripts: every command of the table with good and bad
             arguments, against the data root the harness builds.

    python3 tests/fuzz/make_corpus.py [netcdf|frame|commands ...]
"""
import os
import re
import socket
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
DATA = os.path.normpath(os.path.join(REPO, "..", "shared", "data"))
CORPUS = os.path.join(HERE, "corpus")
sys.path.insert(0, os.path.join(REPO, "tests", "e2e"))

INT_TYPES = {"byte": (0, 100), "ubyte": (0, 250), "short": (-1000, 1000), "ushort": (0, 60000),
             "int": (-100000, 100000), "uint": (0, 100000), "int64": (-100000, 100000),
             "uint64": (0, 100000)}
FLOAT_TYPES = ("float", "double")


def parse_header(cdl):
    """(dims [(name, size|None)], vars [(type, name, [dims], [attr lines])], gattrs)"""
    dims, variables, gattrs = [], [], []
    section = None
    for line in cdl.splitlines():
        s = line.strip()
        if s == "dimensions:":
            section = "dims"
            continue
        if s == "variables:":
            section = "vars"
            continue
        if s.startswith("// global attributes"):
            section = "global"
            continue
        if s.startswith("}") or s.startswith("netcdf ") or not s:
            continue
        if section == "dims":
            m = re.match(r"(\S+) = (UNLIMITED|\d+) ;", s)
            dims.append((m.group(1), None if m.group(2) == "UNLIMITED" else int(m.group(2))))
        elif section == "vars":
            if line.startswith("\t\t"):
                if ":_" not in s.split("=")[0] or ":_FillValue" in s:
                    variables[-1][3].append(s)
                continue
            m = re.match(r"(\S+) (\S+?)(?:\((.*)\))? ;", s)
            vdims = [d.strip() for d in m.group(3).split(",")] if m.group(3) else []
            variables.append((m.group(1), m.group(2), vdims, []))
        elif section == "global":
            gattrs.append(s)
    return dims, variables, gattrs


def values(vtype, name, shape, k):
    n = 1
    for d in shape:
        n *= d
    if vtype == "char":
        strlen = shape[-1] if shape else 1
        count = n // strlen if strlen else 0
        out = []
        for i in range(count):
            if strlen == 19:
                text = "2005-08-28_%02d:00:00" % (3 * i % 24)
            else:
                text = ("%s%d" % (name, i))[:strlen]
            out.append('"%s"' % text)
        return ", ".join(out) if out else '""'
    if vtype in INT_TYPES:
        lo, hi = INT_TYPES[vtype]
        span = hi - lo
        return ", ".join(str(lo + (i * 37 + k * 11) % span) for i in range(n))
    return ", ".join("%.3f" % (((i * 37 + k * 11) % 97) * 0.5 - 10.0) for i in range(n))


def shrink(cdl_header, sizes, default=3, unlimited=2, chunked=False, keep=None):
    dims, variables, gattrs = parse_header(cdl_header)
    size_of = {}
    out = ["netcdf seed {", "dimensions:"]
    for name, size in dims:
        new = unlimited if size is None else min(size, sizes.get(name, default))
        size_of[name] = new
        out.append("\t%s = %s ;" % (name, "UNLIMITED" if size is None else new))
    out.append("variables:")
    kept = []
    for vtype, name, vdims, attrs in variables:
        if keep is not None and name not in keep:
            continue
        kept.append((vtype, name, vdims))
        out.append("\t%s %s%s ;" % (vtype, name, "(%s)" % ", ".join(vdims) if vdims else ""))
        for a in attrs:
            out.append("\t\t" + a)
        if chunked and len(vdims) >= 3 and vtype != "char":
            out.append('\t\t%s:_Storage = "chunked" ;' % name)
            out.append("\t\t%s:_ChunkSizes = %s ;" % (
                name, ", ".join(["1"] + [str(size_of[d]) for d in vdims[1:]])))
            out.append("\t\t%s:_DeflateLevel = 1 ;" % name)
    if gattrs:
        out.append("")
        out.append("// global attributes:")
        out.extend("\t\t" + g for g in gattrs)
    out.append("data:")
    for k, (vtype, name, vdims) in enumerate(kept):
        out.append(" %s = %s ;" % (name, values(vtype, name, [size_of[d] for d in vdims], k)))
    out.append("}")
    return "\n".join(out) + "\n"


def ncgen(cdl, kind, dest):
    with tempfile.TemporaryDirectory() as tmp:
        src = os.path.join(tmp, "seed.cdl")
        with open(src, "w") as f:
            f.write(cdl)
        subprocess.run(["ncgen", "-k", kind, "-o", dest, src], check=True)
    size = os.path.getsize(dest)
    assert size < 100 * 1024, "%s is %d bytes" % (dest, size)
    return size


CDF5_TYPES = """netcdf cdf5_types {
dimensions:
	t = UNLIMITED ;
	z = 3 ;
	y = 4 ;
	x = 5 ;
variables:
	double t(t) ;
		t:units = "days since 2000-01-01" ;
	float z(z) ;
		z:units = "m" ;
	float y(y) ;
	float x(x) ;
	ubyte u8(t, z, y, x) ;
		u8:_FillValue = 255UB ;
		u8:valid_range = 0UB, 200UB ;
	ushort u16(t, z, y, x) ;
		u16:scale_factor = 0.5f ;
		u16:add_offset = -3.f ;
		u16:missing_value = 60000US ;
	uint u32(z, y, x) ;
		u32:valid_min = 10U ;
	int64 i64(z, y, x) ;
		i64:units = "count" ;
	uint64 u64(t, z, y, x) ;
	short packed(t, z, y, x) ;
		packed:scale_factor = 0.01 ;
		packed:add_offset = 273.15 ;
		packed:_FillValue = -32767s ;
		packed:valid_max = 900s ;
	double flat(y, x) ;

// global attributes:
		:title = "every CDF-5 integer type" ;
		:Conventions = "CF-1.8" ;
}
"""


def make_netcdf():
    out = os.path.join(CORPUS, "netcdf")
    os.makedirs(out, exist_ok=True)

    def header(name, special=False):
        return subprocess.run(["ncdump", "-h", os.path.join(DATA, name)], check=True,
                              capture_output=True, text=True).stdout

    made = []
    made.append(("classic_minc.nc", shrink(header("nibabel_minc1_4d.mnc"),
                                           {"time": 2, "zspace": 3, "yspace": 4, "xspace": 5}),
                 "classic"))
    made.append(("offset64_geocat.nc", shrink(header("geocat_NCEP_06_climo.nc"),
                                              {"time": 1, "lev": 3, "lat": 4, "lon": 5}),
                 "64-bit offset"))
    made.append(("nc4_wrf.nc", shrink(header("wrf-python_ci_test_file.nc"),
                                      {"Time": 2, "DateStrLen": 19}, default=3, chunked=True,
                                      keep={"Times", "XLAT", "XLONG", "U", "V", "W", "T",
                                            "QVAPOR", "HGT", "ZNU"}),
                 "netCDF-4"))
    made.append(("nc4classic_iris.nc", shrink(header("iris_small_theta_colpex.nc"),
                                              {"model_level_number": 3, "grid_latitude": 4,
                                               "grid_longitude": 5}),
                 "netCDF-4 classic model"))
    made.append(("cdf5_types.nc", shrink(CDF5_TYPES, {}, default=5), "64-bit data"))
    for name, cdl, kind in made:
        size = ncgen(cdl, kind, os.path.join(out, name))
        print("netcdf/%s: %d bytes (%s)" % (name, size, kind))
    # Damaged files: the same bytes cut short.
    for name, frac in (("classic_minc.nc", 0.5), ("nc4_wrf.nc", 0.6)):
        with open(os.path.join(out, name), "rb") as f:
            data = f.read()
        cut = "truncated_" + name
        with open(os.path.join(out, cut), "wb") as f:
            f.write(data[: int(len(data) * frac)])
        print("netcdf/%s: %d bytes" % (cut, int(len(data) * frac)))


def frame_seed(port, cmds):
    sock = socket.create_connection(("127.0.0.1", port), timeout=30)
    sock.sendall(b"OPEN bucky_32x32x32_uint8.raw 32 32 32 uint8\n")
    buf = b""
    while b"\n" not in buf:
        buf += sock.recv(65536)
    # The seed is everything after OPEN's reply, up to PING's.
    sock.sendall(("\n".join(cmds) + "\nPING\n").encode())
    buf = b""
    while not buf.endswith(b"OK PONG\n"):
        chunk = sock.recv(65536)
        if not chunk:
            break
        buf += chunk
    sock.close()
    return buf


def make_frame_encoded():
    """JPEG and delta frames (docs/protocol.md), as splatd sends them."""
    from harness import Server

    out = os.path.join(CORPUS, "frame")
    scripts = {
        "rgb8_jpeg": ["SIZE 16 16", "FORMAT rgb8 jpeg 75", "RENDER"],
        "gray8_jpeg": ["SIZE 24 16", "FORMAT gray8 jpeg 40", "RENDER"],
        "rgb8_delta": ["SIZE 40 33", "FORMAT rgb8 zlib 1 delta", "RENDER", "OPACITY 0 0 255 0.6",
                       "RENDER", "RENDER", "FORMAT rgb8 jpeg 50", "RENDER",
                       "FORMAT rgb8 zlib 1 delta", "RENDER", "CLIP 1 0 0 20", "RENDER",
                       "VIEW 10 0", "RENDER"],
    }
    with Server() as s:
        for name, cmds in scripts.items():
            buf = frame_seed(s.port, cmds)
            assert b"FRAME " in buf, (name, buf[:200])
            with open(os.path.join(out, name), "wb") as f:
                f.write(buf)
            print("frame/%s: %d bytes" % (name, len(buf)))


def make_frame():
    from harness import Server

    out = os.path.join(CORPUS, "frame")
    os.makedirs(out, exist_ok=True)
    scripts = {
        "rgb8_zlib": ["SIZE 16 16", "FORMAT rgb8 zlib 6", "RENDER"],
        "rgba8_zlib": ["SIZE 24 16", "FORMAT rgba8 zlib 1", "VIEW 30 20", "RENDER"],
        "gray8_zlib": ["SIZE 16 24", "FORMAT gray8 zlib 9", "RENDER"],
        "rgb8_raw": ["SIZE 16 16", "FORMAT rgb8 raw", "RENDER"],
        "rgba8_raw": ["SIZE 16 16", "FORMAT rgba8 raw", "ZOOM 2", "RENDER"],
        "gray8_raw": ["SIZE 20 16", "FORMAT gray8 raw", "RENDER"],
        "two_frames": ["SIZE 16 16", "FORMAT rgb8 zlib 0", "RENDER", "VIEW 90 0", "RENDER"],
        "lines_and_frame": ["HELP PING", "STATS", "SIZE 16 16", "FORMAT gray8 zlib", "RENDER",
                            "RANGE", "BOGUS"],
    }
    with Server() as s:
        for name, cmds in scripts.items():
            buf = frame_seed(s.port, cmds)
            assert b"FRAME " in buf, (name, buf[:200])
            with open(os.path.join(out, name), "wb") as f:
                f.write(buf)
            print("frame/%s: %d bytes" % (name, len(buf)))
    make_frame_encoded()


# Every command of the table (server/daemon/commands.c), good and bad arguments.
RAW = "OPEN bucky_32x32x32_uint8.raw 32 32 32 uint8"
SMALL = "SIZE 16 16"
COMMANDS = {
    "session": ["HELP", "HELP open", "HELP NOSUCH", "HELP a b", "PING", "PING x", "VERSION",
                "VERSION 1", "AUTH", "AUTH sometoken", "STATS", "STATS x", "NOSUCH", "",
                "   \t ", "QUIT x", "QUIT", "PING"],
    "auth": ["#token sekret-token-1", "PING", "LIST", "AUTH wrong-token", "AUTH a b", "OPEN x",
             "AUTH sekret-token-1", "LIST", "VERSION", "QUIT"],
    "list": ["LIST", "LIST sub", "LIST .", "LIST ..", "LIST /etc", "LIST nosuch",
             "LIST bucky_32x32x32_uint8.raw", "LIST sub/../..", "LIST a b"],
    "open_raw": [RAW, "INFO", "DIMS", "VARS", "ATTRS", "ATTRS value", "ATTRS GLOBAL",
                 "ATTRS nosuch", "VAR value", "VAR nosuch", "TIME 0", "TIME 1", "TIME -1",
                 "TIME x", "RANGE", "HISTOGRAM", "HISTOGRAM 16", "HISTOGRAM 0", "HISTOGRAM 4097",
                 "HISTOGRAM x", "PROBE 8 8", "PROBE -1 5", "PROBE x y", SMALL, "PROBE 8 8",
                 "PROBE 15 15", "PROBE 16 0"],
    "open_bad": ["INFO", "DIMS", "VARS", "ATTRS", "VAR x", "TIME 0", "RANGE", "HISTOGRAM",
                 "PROBE 1 1", "RENDER", "SAVE a.png", "OPEN", "OPEN nosuch.nc",
                 "OPEN ../etc/passwd", "OPEN /etc/passwd", "OPEN sub", "OPEN not_netcdf.nc",
                 "OPEN bucky_32x32x32_uint8.raw", "OPEN bucky_32x32x32_uint8.raw 32 32 31 uint8",
                 "OPEN bucky_32x32x32_uint8.raw 32 32 32 int8",
                 "OPEN bucky_32x32x32_uint8.raw 0 32 32 uint8",
                 "OPEN bucky_32x32x32_uint8.raw 1048577 1 1 uint8",
                 "OPEN bucky_32x32x32_uint8.raw 16 16 64 UINT8",
                 "OPEN bucky_32x32x32_uint8.raw 32 32 16 uint16", "OPEN a b c",
                 "OPEN sub/bucky.raw 32 32 32 uint8", "INFO"],
    "open_netcdf": ["OPEN nibabel_minc1_4d.mnc", "INFO", "DIMS", "VARS", "ATTRS image",
                    "ATTRS GLOBAL", "TIME 1", "TIME 2", "VAR image", "VAR image-min", "RANGE",
                    SMALL, "RENDER", "OPEN classic_minc.nc", "VARS", "TIME 1", "RENDER"],
    "open_geocat": ["OPEN geocat_NCEP_06_climo.nc", "INFO", "VARS", "VAR T", "VAR PS",
                    "VAR OMEGA", "ATTRS T", "HISTOGRAM 8", "SIZE 24 16", "RENDER"],
    "open_wrf": ["OPEN wrf-python_ci_test_file.nc", "INFO", "VAR QVAPOR", "TIME 3", "TIME 4",
                 "VAR Times", "VAR XLAT", "ATTRS GLOBAL", SMALL, "RENDER"],
    "open_seeds": ["OPEN nc4_wrf.nc", "VARS", "TIME 1", "OPEN offset64_geocat.nc", "VARS",
                   "OPEN nc4classic_iris.nc", "INFO", "RANGE", "OPEN cdf5_types.nc", "VARS",
                   "VAR u16", "VAR packed", "VAR u32", "VAR i64", "VAR u64", "VAR flat", "TIME 1",
                   "RANGE", SMALL, "RENDER", "OPEN atmos_demo.nc", "INFO"],
    "view": [SMALL, "SIZE 15 16", "SIZE 16 4097", "SIZE x 16", "SIZE 16", "VIEW 30 40",
             "VIEW 30 40 10", "VIEW nan 0", "VIEW 1e400 0", "VIEW 1 2 3 4", "ZOOM 2", "ZOOM 0",
             "ZOOM 101", "ZOOM 0.01", "PAN 0.1 -0.2", "PAN 11 0", "PAN x y", "RESET", "RESET 1",
             "SPACING 1 1 2", "SPACING 0 1 1", "SPACING -1 1 1", "SPACING 1 1", RAW, "RENDER"],
    "classify": [RAW, SMALL, "COLORMAP hot", "COLORMAP cool", "COLORMAP rainbow", "COLORMAP bone",
                 "COLORMAP gray", "COLORMAP nosuch", "COLORMAP 0 1 0 0 255 0 0 1",
                 "COLORMAP 0 1 0", "COLORMAP 0 2 0 0", "COLORMAP 10 1 0 0 5 0 1 0",
                 "OPACITY 0 0 255 1", "OPACITY 0 0 255", "OPACITY 0 2", "OPACITY 5 0.5 1 0.5",
                 "ISO 100 10 0.8", "ISO OFF", "ISO 100", "ISO 100 -1 0.5", "ISO 1 1 2", "RENDER",
                 "SHADE ON", "SHADE OFF", "SHADE ON 0.1 0.6 0.3 20", "SHADE ON 0.1 0.6",
                 "SHADE MAYBE", "SHADE ON -1 0 0 1", "LIGHT 0 1 1 1 1", "LIGHT 1 0 0 -1 0.5",
                 "LIGHT 2 0 0 1 1", "LIGHT 0 0 0 0 1", "LIGHT 0 1 1 1", "RENDER"],
    "render_opts": [RAW, SMALL, "CLIP 1 0 0 0.5", "CLIP OFF", "CLIP 0 0 0 1", "CLIP 1 0 0",
                    "BACKGROUND 0 0 0.5", "BACKGROUND 2 0 0", "BACKGROUND 0 0", "QUALITY 0.25",
                    "QUALITY 4", "QUALITY 5", "QUALITY x", "KERNEL BOX", "KERNEL TENT",
                    "KERNEL GAUSS", "KERNEL CUBIC", "RENDERER SLICE", "RENDER", "RENDERER SPLAT",
                    "RENDERER RAY", "WORKERS 2", "WORKERS 1 4 INTERLEAVED", "WORKERS 2 2 BALANCED",
                    "WORKERS 0", "WORKERS 65", "WORKERS 2 2 SIDEWAYS", "RENDER"],
    "format_save": [RAW, SMALL, "FORMAT rgb8", "FORMAT rgba8 raw", "FORMAT gray8 zlib 9",
                    "FORMAT rgb8 zlib 10", "FORMAT bgr8", "FORMAT rgb8 lzma", "RENDER",
                    "SAVE out.png", "SAVE out.ppm", "SAVE out.jpg", "SAVE ../out.png",
                    "SAVE /tmp/x.png", "SAVE sub/x.png", "SAVE .png", "SAVE out.png",
                    "SAVE out.png REPLACE", "SAVE out.png FORCE", "SAVE x.PNG", "STATE",
                    "STATE x", "STATS"],
    "format_remote": [RAW, SMALL, "FORMAT rgb8 jpeg 75", "RENDER", "FORMAT gray8 jpeg 5", "RENDER",
                      "FORMAT rgba8 jpeg", "FORMAT rgb8 jpeg 0", "FORMAT rgb8 jpeg 75 delta",
                      "FORMAT rgb8 zlib 1 delta", "RENDER", "RENDER", "VIEW 30 0", "RENDER",
                      "FORMAT rgba8 raw delta", "RENDER", "RENDER", "FORMAT gray8 zlib delta x",
                      "SIZE 17 19", "RENDER", "STATE"],
    "long_line": ["PING", "PING " + "x" * 8200, "PING"],
    "many_words": ["COLORMAP" + " 1" * 600, "OPACITY" + " 0 1" * 200, "PING"],
    "crlf": ["PING\r", "HELP\r", RAW + "\r", "INFO\r"],
}


def make_commands():
    out = os.path.join(CORPUS, "commands")
    os.makedirs(out, exist_ok=True)
    for name, lines in COMMANDS.items():
        data = ("\n".join(lines) + "\n").encode()
        with open(os.path.join(out, name), "wb") as f:
            f.write(data)
        print("commands/%s: %d lines" % (name, len(lines)))
    # A partial last line (no newline) is dropped, as at EOF.
    with open(os.path.join(out, "partial_last_line"), "wb") as f:
        f.write(b"PING\nPING")


def main():
    which = sys.argv[1:] or ["netcdf", "frame", "commands"]
    for w in which:
        {"netcdf": make_netcdf, "frame": make_frame, "commands": make_commands}[w]()


if __name__ == "__main__":
    main()
