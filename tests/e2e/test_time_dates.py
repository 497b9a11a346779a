"""Dates of time steps (TIME's DATE line, INFO's CALENDAR line) in every CF
calendar, on files written here from CDL with ncgen, and on the demo and
real datasets.  Expected dates come from Python: datetime for the Gregorian
calendars, a day-by-day count with month lengths written here for the
others (never from splatd)."""
import datetime
import os
import shutil
import subprocess
import tempfile

from harness import BUILD, REPO, Server, shared

CDL = """netcdf %(name)s {
dimensions:
    time = %(nt)d ;
    z = 2 ;
    y = 2 ;
    x = 2 ;
variables:
    double time(time) ;
        time:units = "%(units)s" ;
        %(calendar)s
    float v(time, z, y, x) ;
data:
    time = %(values)s ;
    v = %(v)s ;
}
"""


def write_nc(root, name, units, calendar, values):
    cal = 'time:calendar = "%s" ;' % calendar if calendar is not None else ""
    cdl = CDL % {"name": name, "nt": len(values), "units": units, "calendar": cal,
                 "values": ", ".join(repr(float(v)) for v in values),
                 "v": ", ".join(str(i % 7) for i in range(8 * len(values)))}
    src = os.path.join(root, name + ".cdl")
    with open(src, "w") as f:
        f.write(cdl)
    subprocess.run(["ncgen", "-o", os.path.join(root, name + ".nc"), src], check=True)
    os.unlink(src)


def month_len(cal, y, m):
    if cal == "360_day":
        return 30
    if m != 2:
        return [31, 0, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31][m - 1]
    if cal == "all_leap":
        return 29
    if cal == "noleap":
        return 28
    julian = y % 4 == 0
    gregorian = (y % 4 == 0 and y % 100 != 0) or y % 400 == 0
    if cal == "julian" or (cal == "standard" and y <= 1582):
        return 29 if julian else 28
    return 29 if gregorian else 28


def count_days(cal, ymd, n):
    """The date n whole days (either sign) after ymd, one day at a time."""
    y, m, d = ymd
    for _ in range(abs(n)):
        if n > 0:
            if cal == "standard" and (y, m, d) == (1582, 10, 4):
                d = 15
                continue
            d += 1
            if d > month_len(cal, y, m):
                d, m = 1, m + 1
                if m > 12:
                    m, y = 1, y + 1
        else:
            if cal == "standard" and (y, m, d) == (1582, 10, 15):
                d = 4
                continue
            d -= 1
            if d < 1:
                m -= 1
                if m < 1:
                    m, y = 12, y - 1
                d = month_len(cal, y, m)
    return y, m, d


def iso_days(cal, ymd, days):
    """ISO date of a (possibly fractional) number of days after ymd 00:00."""
    whole = int(days // 1)
    secs = round((days - whole) * 86400)
    y, m, d = count_days(cal, ymd, whole)
    return "%04d-%02d-%02dT%02d:%02d:%02dZ" % (y, m, d, secs // 3600, secs // 60 % 60, secs % 60)


def iso_datetime(t):
    return t.strftime("%Y-%m-%dT%H:%M:%SZ")


def time_reply(c, t):
    data, st = c.ok("TIME %d" % t)
    dates = [d[5:] for d in data if d.startswith("DATE ")]
    assert len(dates) <= 1, data
    return (dates[0] if dates else None), data, st


def calendar_line(c, notes=None):
    data, _ = c.ok("INFO")
    lines = [d for d in data if d.startswith("CALENDAR ")]
    assert len(lines) == 1, data
    if notes is not None:
        notes.extend(d for d in data if d.startswith("NOTE time "))
    return lines[0].split()[1:]


# (file, units, calendar attribute or None, values in days, base date, counting calendar)
CASES = [
    ("std", "days since 1582-10-01", "standard", [0, 3, 4, 10.5], (1582, 10, 1), "standard"),
    ("greg", "days since 1900-02-27", "gregorian", [0, 1, 2, -58], (1900, 2, 27), "standard"),
    ("default", "days since 2000-02-27", None, [0, 2, 366, -0.25], (2000, 2, 27), "standard"),
    ("prolep", "days since 1582-10-01", "proleptic_gregorian", [0, 9, 14, -1], (1582, 10, 1),
     "proleptic_gregorian"),
    ("jul", "days since 1900-02-27", "julian", [0, 2, 3, 365.75], (1900, 2, 27), "julian"),
    ("noleap", "days since 2000-02-27", "noleap", [0, 2, 365, -730], (2000, 2, 27), "noleap"),
    ("d365", "days since 2000-02-27", "365_day", [0, 2], (2000, 2, 27), "noleap"),
    ("allleap", "days since 2001-02-27", "all_leap", [0, 2, 3, 366], (2001, 2, 27), "all_leap"),
    ("d366", "days since 2001-02-27", "366_day", [0, 2], (2001, 2, 27), "all_leap"),
    ("d360", "days since 0001-01-01", "360_day", [0, 59, 359.5, 720, -1], (1, 1, 1), "360_day"),
]


def test_time_dates_every_calendar():
    root = tempfile.mkdtemp(prefix="splatd-cal-")
    try:
        for name, units, cal, values, _, _ in CASES:
            write_nc(root, name, units, cal, values)
        # hours and minutes, with a time zone, in a calendar of their own
        write_nc(root, "hours", "hours since 2000-1-1 0:0:0", "noleap", [0, 1419.5, -1])
        write_nc(root, "zone", "minutes since 1979-01-01T00:00:00-06:00", "360_day", [0, 1440 * 30])
        with Server(data_root=root) as s:
            c = s.client()
            for name, units, cal, values, base, counting in CASES:
                c.ok("OPEN %s.nc" % name)
                for t, v in enumerate(values):
                    want = iso_days(counting, base, v)
                    got, data, st = time_reply(c, t)
                    assert got == want, (name, t, v, got, want, data)
                    assert st.split(" ", 2)[2] == units, st
                notes = []
                cl = calendar_line(c, notes)
                assert notes == [], (name, notes)
                assert cl == [cal or "standard", iso_days(counting, base, values[0]),
                              iso_days(counting, base, values[-1])], (name, cl)
            c.ok("OPEN hours.nc")
            # 1419.5 h = 59 days 3.5 h: March 1st (no Feb 29 in noleap)
            assert time_reply(c, 1)[0] == "2000-03-01T03:30:00Z"
            assert time_reply(c, 2)[0] == "1999-12-31T23:00:00Z"
            c.ok("OPEN zone.nc")
            # 00:00 at -06:00 is 06:00 UTC; 30 days on in 360_day is Feb 1st
            assert time_reply(c, 0)[0] == "1979-01-01T06:00:00Z"
            assert time_reply(c, 1)[0] == "1979-02-01T06:00:00Z"
    finally:
        shutil.rmtree(root, ignore_errors=True)


def test_time_dates_refused():
    """No DATE line where no date is well defined; TIME still answers."""
    root = tempfile.mkdtemp(prefix="splatd-cal-")
    try:
        write_nc(root, "months", "months since 1979-01-01", "standard", [0, 1])
        write_nc(root, "years", "years since 2000-01-01", "360_day", [0, 1])
        write_nc(root, "none", "days since 2000-01-01", "none", [0, 1])
        write_nc(root, "lunar", "days since 2000-01-01", "lunar", [0, 1])
        write_nc(root, "gap", "days since 1582-10-10", "standard", [0, 1])
        write_nc(root, "feb30", "days since 2000-02-30", "noleap", [0, 1])
        write_nc(root, "huge", "days since 2000-01-01", "standard", [0, 1e20])
        write_nc(root, "nodate", "days since Jan 1979", None, [0, 1])
        with Server(data_root=root) as s:
            c = s.client()
            for name, cal, why in (
                    ("months", "standard", "months or years are not fixed lengths"),
                    ("years", "360_day", "months or years are not fixed lengths"),
                    ("none", "none", "calendar none"),
                    ("lunar", "lunar", "unknown calendar"),
                    ("gap", "standard", "reference date not in the calendar"),
                    ("feb30", "noleap", "reference date not in the calendar"),
                    ("nodate", "standard", "udunits2 cannot read the units")):
                c.ok("OPEN %s.nc" % name)
                for t in (0, 1):
                    got, data, st = time_reply(c, t)
                    assert got is None and data == [], (name, data)
                    assert st.split()[:2] == [str(t), str(t)], st
                notes = []
                assert calendar_line(c, notes) == [cal, "-", "-"], name
                assert notes == ["NOTE time no dates (%s)" % why], (name, notes)
            c.ok("OPEN huge.nc")
            assert time_reply(c, 0)[0] == "2000-01-01T00:00:00Z"
            assert time_reply(c, 1)[0] is None
            notes = []
            assert calendar_line(c, notes) == ["standard", "2000-01-01T00:00:00Z", "-"]
            assert notes == [], notes
            c.err("TIME 2", 400)
    finally:
        shutil.rmtree(root, ignore_errors=True)


def demo_path():
    for build in (BUILD, os.path.join(REPO, "build")):
        p = os.path.join(build, "demo", "atmos_demo.nc")
        if os.path.exists(p):
            return p
    raise AssertionError("no demo dataset; run make")


def test_time_dates_demo():
    path = demo_path()
    with Server(data_root=os.path.dirname(path)) as s:
        c = s.client()
        st = c.ok("OPEN atmos_demo.nc")[1].split()
        nt = int(st[5])
        for t in range(nt):
            got, _, st = time_reply(c, t)
            hours = float(st.split()[1])
            want = iso_datetime(datetime.datetime(2026, 1, 1) + datetime.timedelta(hours=hours))
            assert got == want, (t, got, want)
        assert calendar_line(c)[0] == "standard"


def test_time_dates_real_files():
    with Server() as s:
        c = s.client()
        # WRF: the DATE of XTIME ("minutes since 2005-08-28 00:00:00") is the
        # Times label, written the ISO way.
        c.ok("OPEN wrf-python_ci_test_file.nc")
        for t in range(4):
            got, data, _ = time_reply(c, t)
            label = [d[6:] for d in data if d.startswith("LABEL ")]
            assert label and got == label[0].replace("_", "T") + "Z", (t, data)
        assert calendar_line(c) == ["standard", "2005-08-28T12:00:00Z", "2005-08-28T21:00:00Z"]
        # iris: "hours since 1970-01-01 00:00:00", calendar gregorian.
        c.ok("OPEN iris_small_theta_colpex.nc")
        for t in range(6):
            got, _, st = time_reply(c, t)
            hours = float(st.split()[1])
            want = datetime.datetime(1970, 1, 1) + datetime.timedelta(hours=hours)
            want = want.replace(microsecond=0) + datetime.timedelta(
                seconds=round(want.microsecond / 1e6))
            assert got == iso_datetime(want), (t, got, want)
        assert calendar_line(c)[0] == "gregorian"
        # geocat: time has only a long_name ("months since Jan 1979"), no
        # units: no date.  MINC: time without units.
        for name in ("geocat_NCEP_06_climo.nc", "nibabel_minc1_4d.mnc"):
            c.ok("OPEN " + name)
            got, data, _ = time_reply(c, 0)
            assert got is None and not any(d.startswith("DATE") for d in data), (name, data)
            assert calendar_line(c) == ["-", "-", "-"], name
