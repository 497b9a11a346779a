/* CF calendars (server/data/cf_calendar.c) and CF time units (udunits2, in
 * server/data/time_axis.c): dates checked against values from independent
 * sources - Python's datetime (proleptic Gregorian), Julian Day Numbers
 * from the astronomical almanac, the CF conventions' own units example,
 * udunits2's mixed calendar, hand counts written out beside each value -
 * and against a day-by-day walk through every calendar, written here with
 * its own month-length rule. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>
#include <udunits2.h>

#include "server/data/cf_calendar.h"
#include "server/data/time_axis.h"

/* The date offset_s seconds after y-m-d 00:00 in cal, "" if none. */
static const char *iso(cf_calendar cal, long y, int m, int d, double offset_s)
{
    static char buf[64];
    if (!cf_date_iso(cal, y, m, d, 0, offset_s, buf, sizeof buf))
        assert_string_equal(buf, "");
    return buf;
}

#define DAY 86400.0

static void test_names(void **state)
{
    (void)state;
    assert_int_equal(cf_calendar_from_name(NULL), CF_CAL_STANDARD);
    assert_int_equal(cf_calendar_from_name(""), CF_CAL_STANDARD);
    assert_int_equal(cf_calendar_from_name("gregorian"), CF_CAL_STANDARD);
    assert_int_equal(cf_calendar_from_name(" Standard "), CF_CAL_STANDARD);
    assert_int_equal(cf_calendar_from_name("proleptic_gregorian"), CF_CAL_PROLEPTIC_GREGORIAN);
    assert_int_equal(cf_calendar_from_name("JULIAN"), CF_CAL_JULIAN);
    assert_int_equal(cf_calendar_from_name("noleap"), CF_CAL_NOLEAP);
    assert_int_equal(cf_calendar_from_name("365_day"), CF_CAL_NOLEAP);
    assert_int_equal(cf_calendar_from_name("all_leap"), CF_CAL_ALL_LEAP);
    assert_int_equal(cf_calendar_from_name("366_day"), CF_CAL_ALL_LEAP);
    assert_int_equal(cf_calendar_from_name("360_day"), CF_CAL_360_DAY);
    assert_int_equal(cf_calendar_from_name("none"), CF_CAL_NONE);
    assert_int_equal(cf_calendar_from_name("360"), CF_CAL_UNKNOWN);
    assert_int_equal(cf_calendar_from_name("gregorian_x"), CF_CAL_UNKNOWN);
    assert_string_equal(cf_calendar_name(CF_CAL_NOLEAP), "noleap");
    assert_string_equal(cf_calendar_name(CF_CAL_UNKNOWN), "unknown");
    assert_false(cf_calendar_has_dates(CF_CAL_NONE));
    assert_false(cf_calendar_has_dates(CF_CAL_UNKNOWN));
    assert_string_equal(iso(CF_CAL_NONE, 2000, 1, 1, 0), "");
    assert_string_equal(iso(CF_CAL_UNKNOWN, 2000, 1, 1, 0), "");
}

/* Julian Day Numbers: JDN 0 is -4712-01-01 Julian (year 4713 BC), JDN
 * 2451545 is 2000-01-01 (the J2000 epoch's day), 2299161 is 1582-10-15. */
static void test_julian_day_numbers(void **state)
{
    (void)state;
    int64_t day;
    assert_true(cf_date_to_day(CF_CAL_JULIAN, -4712, 1, 1, &day));
    assert_int_equal(day, 0);
    assert_true(cf_date_to_day(CF_CAL_PROLEPTIC_GREGORIAN, 2000, 1, 1, &day));
    assert_int_equal(day, 2451545);
    /* 13 days apart in 2000: Julian 1999-12-19 is Gregorian 2000-01-01. */
    assert_true(cf_date_to_day(CF_CAL_JULIAN, 1999, 12, 19, &day));
    assert_int_equal(day, 2451545);
    assert_true(cf_date_to_day(CF_CAL_STANDARD, 1582, 10, 15, &day));
    assert_int_equal(day, 2299161);
    assert_true(cf_date_to_day(CF_CAL_STANDARD, 1582, 10, 4, &day));
    assert_int_equal(day, 2299160);
    long y;
    int m, d;
    assert_true(cf_day_to_date(CF_CAL_STANDARD, 2299160, &y, &m, &d));
    assert_true(y == 1582 && m == 10 && d == 4);
    assert_true(cf_day_to_date(CF_CAL_PROLEPTIC_GREGORIAN, 2299160, &y, &m, &d));
    assert_true(y == 1582 && m == 10 && d == 14);
}

/* Proleptic Gregorian against Python's datetime (values in comments). */
static void test_proleptic_gregorian(void **state)
{
    (void)state;
    cf_calendar c = CF_CAL_PROLEPTIC_GREGORIAN;
    /* datetime(1970,1,1) + timedelta(days=19723.25) = 2024-01-01 06:00 */
    assert_string_equal(iso(c, 1970, 1, 1, 19723.25 * DAY), "2024-01-01T06:00:00Z");
    /* datetime(2000,1,1) + timedelta(days=-366) = 1998-12-31 */
    assert_string_equal(iso(c, 2000, 1, 1, -366 * DAY), "1998-12-31T00:00:00Z");
    /* datetime(2000,1,1) + timedelta(days=-730118.5) = 0001-01-01 12:00 */
    assert_string_equal(iso(c, 2000, 1, 1, -730118.5 * DAY), "0001-01-01T12:00:00Z");
    /* datetime(1582,10,1) + timedelta(days=9) = 1582-10-10: no gap */
    assert_string_equal(iso(c, 1582, 10, 1, 9 * DAY), "1582-10-10T00:00:00Z");
    /* datetime(1,1,1) + timedelta(days=730000) = 1999-09-04 */
    assert_string_equal(iso(c, 1, 1, 1, 730000 * DAY), "1999-09-04T00:00:00Z");
    /* datetime(1900,1,1) + timedelta(days=59) = 1900-03-01: 1900 not leap */
    assert_string_equal(iso(c, 1900, 1, 1, 59 * DAY), "1900-03-01T00:00:00Z");
    /* datetime(1970,1,1) + timedelta(seconds=1.7e9 + 0.25) = 2023-11-14 22:13:20.25 */
    assert_string_equal(iso(c, 1970, 1, 1, 1.7e9 + 0.25), "2023-11-14T22:13:20.250Z");
    /* datetime(1500,2,28) + timedelta(days=1) = 1500-03-01 */
    assert_string_equal(iso(c, 1500, 2, 28, DAY), "1500-03-01T00:00:00Z");
    /* (datetime(9999,12,31) - datetime(1,1,1)).days = 3652058 */
    assert_string_equal(iso(c, 1, 1, 1, 3652058 * DAY), "9999-12-31T00:00:00Z");
    /* Year 0 exists (ISO 8601): 0001-01-01 less a day, 0000 is a leap year. */
    assert_string_equal(iso(c, 1, 1, 1, -DAY), "0000-12-31T00:00:00Z");
    assert_true(cf_date_valid(c, 0, 2, 29));
    assert_string_equal(iso(c, 1, 1, 1, -367 * DAY), "");  /* year -1 */
    assert_string_equal(iso(c, 9999, 12, 31, DAY), ""); /* year 10000 */
    assert_false(cf_date_valid(c, 1900, 2, 29));
    assert_true(cf_date_valid(c, 2000, 2, 29));
}

/* standard = gregorian: Julian to 1582-10-04, Gregorian from 1582-10-15. */
static void test_standard_switch(void **state)
{
    (void)state;
    cf_calendar c = CF_CAL_STANDARD;
    assert_string_equal(iso(c, 1582, 10, 4, DAY), "1582-10-15T00:00:00Z");
    assert_string_equal(iso(c, 1582, 10, 15, -DAY), "1582-10-04T00:00:00Z");
    assert_string_equal(iso(c, 1582, 10, 4, 1.5 * DAY), "1582-10-15T12:00:00Z");
    assert_string_equal(iso(c, 1582, 10, 15, -0.25 * DAY), "1582-10-04T18:00:00Z");
    for (int d = 5; d <= 14; d++)
        assert_false(cf_date_valid(c, 1582, 10, d));
    assert_string_equal(iso(c, 1582, 10, 10, 0), "");
    /* 1500 is a Julian leap year, 1700 not a Gregorian one. */
    assert_string_equal(iso(c, 1500, 2, 28, DAY), "1500-02-29T00:00:00Z");
    assert_string_equal(iso(c, 1700, 2, 28, DAY), "1700-03-01T00:00:00Z");
    /* JDN 2299161 - 1721424 (0001-01-01 Julian) = 577737 days. */
    assert_string_equal(iso(c, 1, 1, 1, 577737 * DAY), "1582-10-15T00:00:00Z");
    /* No year 0: nothing before 0001-01-01. */
    assert_string_equal(iso(c, 1, 1, 1, -1), "");
    assert_string_equal(iso(c, 1, 1, 1, 0), "0001-01-01T00:00:00Z");
}

static void test_julian(void **state)
{
    (void)state;
    cf_calendar c = CF_CAL_JULIAN;
    assert_true(cf_date_valid(c, 1900, 2, 29));
    assert_string_equal(iso(c, 1900, 2, 28, DAY), "1900-02-29T00:00:00Z");
    assert_string_equal(iso(c, 1900, 2, 29, DAY), "1900-03-01T00:00:00Z");
    /* 1900 has 366 days. */
    assert_string_equal(iso(c, 1900, 1, 1, 365 * DAY), "1900-12-31T00:00:00Z");
    assert_string_equal(iso(c, 1900, 1, 1, 366 * DAY), "1901-01-01T00:00:00Z");
    /* No gap in 1582. */
    assert_string_equal(iso(c, 1582, 10, 4, DAY), "1582-10-05T00:00:00Z");
    assert_string_equal(iso(c, 2000, 3, 1, -DAY / 2), "2000-02-29T12:00:00Z");
    assert_false(cf_date_valid(c, 1901, 2, 29));
}

static void test_noleap(void **state)
{
    (void)state;
    cf_calendar c = CF_CAL_NOLEAP;
    assert_false(cf_date_valid(c, 2000, 2, 29));
    /* Jan 31 + Feb 28 = 59 days to March 1st, in any year. */
    assert_string_equal(iso(c, 2000, 1, 1, 59 * DAY), "2000-03-01T00:00:00Z");
    assert_string_equal(iso(c, 2000, 1, 1, 365 * DAY), "2001-01-01T00:00:00Z");
    assert_string_equal(iso(c, 2000, 1, 1, -DAY), "1999-12-31T00:00:00Z");
    /* 10 years are exactly 3650 days. */
    assert_string_equal(iso(c, 1850, 1, 1, 3650 * DAY + 3600), "1860-01-01T01:00:00Z");
    assert_string_equal(iso(c, 1, 1, 1, -365 * DAY), "0000-01-01T00:00:00Z");
}

static void test_all_leap(void **state)
{
    (void)state;
    cf_calendar c = CF_CAL_ALL_LEAP;
    assert_true(cf_date_valid(c, 2001, 2, 29));
    assert_true(cf_date_valid(c, 1900, 2, 29));
    assert_string_equal(iso(c, 2001, 1, 1, 59 * DAY), "2001-02-29T00:00:00Z");
    assert_string_equal(iso(c, 2001, 1, 1, 60 * DAY), "2001-03-01T00:00:00Z");
    assert_string_equal(iso(c, 2001, 1, 1, 366 * DAY), "2002-01-01T00:00:00Z");
    assert_string_equal(iso(c, 2001, 3, 1, -DAY / 4), "2001-02-29T18:00:00Z");
    assert_false(cf_date_valid(c, 2001, 2, 30));
}

static void test_360_day(void **state)
{
    (void)state;
    cf_calendar c = CF_CAL_360_DAY;
    assert_true(cf_date_valid(c, 2001, 2, 30));
    assert_false(cf_date_valid(c, 2001, 1, 31));
    /* days since 0001-01-01: 30 days a month, 360 a year. */
    assert_string_equal(iso(c, 1, 1, 1, 0), "0001-01-01T00:00:00Z");
    assert_string_equal(iso(c, 1, 1, 1, 59 * DAY), "0001-02-30T00:00:00Z");
    assert_string_equal(iso(c, 1, 1, 1, 359 * DAY), "0001-12-30T00:00:00Z");
    assert_string_equal(iso(c, 1, 1, 1, 360 * DAY), "0002-01-01T00:00:00Z");
    assert_string_equal(iso(c, 1, 1, 1, 720.5 * DAY), "0003-01-01T12:00:00Z");
    /* 2000 years later: 2000 * 360 = 720000 days. */
    assert_string_equal(iso(c, 1, 1, 1, 720000 * DAY), "2001-01-01T00:00:00Z");
    assert_string_equal(iso(c, 1, 1, 1, -DAY), "0000-12-30T00:00:00Z");
    assert_string_equal(iso(c, 1, 1, 1, -361 * DAY), ""); /* year -1 */
}

static void test_rounding_and_limits(void **state)
{
    (void)state;
    cf_calendar c = CF_CAL_PROLEPTIC_GREGORIAN;
    /* One third of a day is 08:00:00 after rounding to the millisecond. */
    assert_string_equal(iso(c, 2000, 1, 1, DAY / 3), "2000-01-01T08:00:00Z");
    assert_string_equal(iso(c, 2000, 1, 1, 0.0004), "2000-01-01T00:00:00Z");
    assert_string_equal(iso(c, 2000, 1, 1, -0.001), "1999-12-31T23:59:59.999Z");
    assert_string_equal(iso(c, 2000, 1, 1, 1.0 / 0.0), "");
    assert_string_equal(iso(c, 2000, 1, 1, 0.0 / 0.0), "");
    assert_string_equal(iso(c, 2000, 1, 1, 1e300), "");
    assert_string_equal(iso(c, 2000, 1, 1, -1e13), "");
    char buf[64];
    /* ref_ms: a reference at 19:00 the day before (a +05:00 zone). */
    assert_true(cf_date_iso(c, 1979, 1, 1, -5 * 3600000, 0, buf, sizeof buf));
    assert_string_equal(buf, "1978-12-31T19:00:00Z");
    /* Too small a buffer: nothing. */
    assert_false(cf_date_iso(c, 1979, 1, 1, 0, 0, buf, 10));
    assert_string_equal(buf, "");
    assert_false(cf_date_iso(c, 2000, 2, 30, 0, 0, buf, sizeof buf));
    assert_false(cf_date_iso(c, 10000, 1, 1, 0, 0, buf, sizeof buf));
}

/* ---- the day-by-day walk ------------------------------------------------ */

/* Month lengths written out again, independently of server/data/cf_calendar.c. */
static int walk_month_len(cf_calendar c, long y, int m)
{
    static const int len[13] = {0, 31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
    if (c == CF_CAL_360_DAY)
        return 30;
    if (m != 2)
        return len[m];
    switch (c) {
    case CF_CAL_ALL_LEAP: return 29;
    case CF_CAL_NOLEAP: return 28;
    case CF_CAL_JULIAN: return y % 4 == 0 ? 29 : 28;
    case CF_CAL_PROLEPTIC_GREGORIAN: return (y % 4 == 0 && y % 100 != 0) || y % 400 == 0 ? 29 : 28;
    default: return y <= 1582 ? (y % 4 == 0 ? 29 : 28) : (y % 4 == 0 && y % 100 != 0) || y % 400 == 0 ? 29 : 28;
    }
}

static void walk_next(cf_calendar c, long *y, int *m, int *d)
{
    if (c == CF_CAL_STANDARD && *y == 1582 && *m == 10 && *d == 4) {
        *d = 15;
        return;
    }
    if (++*d > walk_month_len(c, *y, *m)) {
        *d = 1;
        if (++*m > 12) {
            *m = 1;
            ++*y;
        }
    }
}

/* Every day from the first year dates are made for to 9999-12-31: day
 * numbers consecutive both ways; every 997th day also as an offset from
 * the start (with a time of day) through cf_date_iso. */
static void walk(cf_calendar c)
{
    long y = cf_calendar_first_year(c), y0 = y;
    int m = 1, d = 1;
    int64_t first;
    assert_true(cf_date_to_day(c, y, m, d, &first));
    for (int64_t k = 0; y <= 9999; k++) {
        int64_t day;
        long yy;
        int mm, dd;
        if (!cf_date_to_day(c, y, m, d, &day) || day != first + k)
            fail_msg("%s: %ld-%d-%d is not day %lld", cf_calendar_name(c), y, m, d,
                     (long long)(first + k));
        if (!cf_day_to_date(c, first + k, &yy, &mm, &dd) || yy != y || mm != m || dd != d)
            fail_msg("%s: day %lld is %ld-%d-%d, not %ld-%d-%d", cf_calendar_name(c),
                     (long long)(first + k), yy, mm, dd, y, m, d);
        if (k % 997 == 0) {
            char want[64], got[64];
            snprintf(want, sizeof want, "%04ld-%02d-%02dT01:02:03.500Z", y, m, d);
            assert_true(cf_date_iso(c, y0, 1, 1, 0, (double)k * DAY + 3723.5, got, sizeof got));
            assert_string_equal(got, want);
        }
        walk_next(c, &y, &m, &d);
    }
    assert_int_equal(y, 10000);
}

static void test_walk_every_calendar(void **state)
{
    (void)state;
    const cf_calendar cals[] = {CF_CAL_STANDARD, CF_CAL_PROLEPTIC_GREGORIAN, CF_CAL_JULIAN,
                                CF_CAL_NOLEAP,   CF_CAL_ALL_LEAP,            CF_CAL_360_DAY};
    for (size_t i = 0; i < sizeof cals / sizeof cals[0]; i++)
        walk(cals[i]);
}

/* ---- units through udunits2 --------------------------------------------- */

static const char *date_of(const char *units, const char *calendar, double v)
{
    static char buf[64];
    time_ref ref;
    buf[0] = 'x';
    buf[1] = '\0';
    if (!time_units_decode(units, calendar, &ref)) {
        assert_false(ref.ok);
        assert_true(ref.why && ref.why[0]);
        return "";
    }
    assert_true(ref.ok);
    if (!time_ref_date(&ref, v, buf, sizeof buf))
        assert_string_equal(buf, "");
    return buf;
}

static void test_units_spellings(void **state)
{
    (void)state;
    assert_string_equal(date_of("hours since 2026-01-01 00:00:00", NULL, 6), "2026-01-01T06:00:00Z");
    assert_string_equal(date_of("hours since 2000-1-1 0:0:0", "standard", 30), "2000-01-02T06:00:00Z");
    assert_string_equal(date_of("days since 1979-01-01T00:00:00Z", "", 0.5), "1979-01-01T12:00:00Z");
    assert_string_equal(date_of("  Days Since 1979-1-1  ", "gregorian", 31), "1979-02-01T00:00:00Z");
    assert_string_equal(date_of("minutes since 2005-08-28 00:00:00", NULL, 720), "2005-08-28T12:00:00Z");
    assert_string_equal(date_of("seconds since 1970-01-01", "proleptic_gregorian", 1.7e9 + 0.25),
                        "2023-11-14T22:13:20.250Z");
    assert_string_equal(date_of("d since 1979-1-1", NULL, -1), "1978-12-31T00:00:00Z");
    assert_string_equal(date_of("weeks since 2000-01-01", NULL, 2), "2000-01-15T00:00:00Z");
    /* The CF conventions' own example (section 4.4): a -6 hour zone. */
    assert_string_equal(date_of("seconds since 1992-10-8 15:15:42.5 -6:00", NULL, 0),
                        "1992-10-08T21:15:42.500Z");
    assert_string_equal(date_of("days since 1979-01-01 00:00:00 +05:00", "noleap", 0),
                        "1978-12-31T19:00:00Z");
    /* A compact date udunits2 reads (the fallback path). */
    assert_string_equal(date_of("days since 19790101", NULL, 1), "1979-01-02T00:00:00Z");
}

static void test_units_calendars(void **state)
{
    (void)state;
    /* Reference dates only the calendar has. */
    assert_string_equal(date_of("days since 2000-02-30", "360_day", 1), "2000-03-01T00:00:00Z");
    assert_string_equal(date_of("days since 2000-02-30", "standard", 1), "");
    assert_string_equal(date_of("days since 1900-02-29", "julian", 1), "1900-03-01T00:00:00Z");
    assert_string_equal(date_of("days since 1900-02-29", "standard", 1), "");
    assert_string_equal(date_of("days since 2001-02-29 12:00", "all_leap", 0), "2001-02-29T12:00:00Z");
    assert_string_equal(date_of("days since 2000-02-29", "noleap", 0), "");
    assert_string_equal(date_of("days since 1582-10-10", "standard", 0), "");
    assert_string_equal(date_of("days since 1582-10-10", "proleptic_gregorian", 5), "1582-10-15T00:00:00Z");
    assert_string_equal(date_of("days since 1582-10-04", "gregorian", 1), "1582-10-15T00:00:00Z");
    /* The same offset, six answers. */
    assert_string_equal(date_of("days since 2000-01-01", "standard", 400), "2001-02-04T00:00:00Z");
    assert_string_equal(date_of("days since 2000-01-01", "noleap", 400), "2001-02-05T00:00:00Z");
    assert_string_equal(date_of("days since 2000-01-01", "all_leap", 400), "2001-02-04T00:00:00Z");
    assert_string_equal(date_of("days since 2000-01-01", "360_day", 400), "2001-02-11T00:00:00Z");
    assert_string_equal(date_of("days since 2000-01-01", "julian", 400), "2001-02-04T00:00:00Z");
    assert_string_equal(date_of("days since 1900-01-01", "julian", 400), "1901-02-04T00:00:00Z");
    assert_string_equal(date_of("days since 1900-01-01", "standard", 400), "1901-02-05T00:00:00Z");
    assert_string_equal(date_of("days since 0001-01-01", "360_day", 0.25), "0001-01-01T06:00:00Z");
    assert_string_equal(date_of("days since 0000-01-01", "noleap", 365), "0001-01-01T00:00:00Z");
    assert_string_equal(date_of("days since 0000-01-01", "standard", 365), ""); /* no year 0 */
}

static void test_units_refused(void **state)
{
    (void)state;
    time_ref ref;
    assert_false(time_units_decode("months since 1979-01-01", NULL, &ref));
    assert_non_null(strstr(ref.why, "months"));
    assert_false(time_units_decode("years since 2000-01-01", "360_day", &ref));
    assert_non_null(strstr(ref.why, "months"));
    assert_false(time_units_decode("hours", NULL, &ref));
    assert_false(time_units_decode("", NULL, &ref));
    assert_false(time_units_decode(NULL, NULL, &ref));
    assert_false(time_units_decode("days since Jan 1979", NULL, &ref));
    assert_false(time_units_decode("kelvin since 2000-01-01", NULL, &ref));
    assert_false(time_units_decode("days since 2000-01-01", "none", &ref));
    assert_string_equal(ref.why, "calendar none");
    assert_false(time_units_decode("days since 2000-01-01", "lunar", &ref));
    assert_string_equal(ref.why, "unknown calendar");
    assert_false(time_units_decode("days since 2000-13-01", NULL, &ref));
    assert_string_equal(date_of("days since 2000-01-01", NULL, 1e300), "");
    assert_string_equal(date_of("days since 2000-01-01", NULL, -1.0 / 0.0), "");
    ref.ok = false;
    char buf[8] = "x";
    assert_false(time_ref_date(&ref, 0, buf, sizeof buf));
    assert_string_equal(buf, "");
}

/* standard against udunits2's own mixed calendar (ut_decode_time), every
 * 7.3 days from 1000-01-01 for about 1400 years. */
static void test_standard_matches_udunits(void **state)
{
    (void)state;
    ut_set_error_message_handler(ut_ignore);
    time_ref ref;
    assert_true(time_units_decode("days since 1000-01-01", "standard", &ref));
    double origin = ut_encode_date(1000, 1, 1);
    for (int k = 0; k < 70000; k++) {
        double days = 7.3 * k;
        int y, m, d, hh, mi;
        double ss, res;
        ut_decode_time(origin + days * 86400.0, &y, &m, &d, &hh, &mi, &ss, &res);
        char got[64], want[64];
        assert_true(time_ref_date(&ref, days, got, sizeof got));
        int sec = (int)(ss + 0.5); /* udunits2 gives 1e-6 s digits */
        if (sec == 60)
            continue; /* a rounding edge: skip rather than carry */
        snprintf(want, sizeof want, "%04d-%02d-%02dT%02d:%02d:%02dZ", y, m, d, hh, mi, sec);
        if (strcmp(got, want) != 0)
            fail_msg("days %.1f: %s, udunits2 %s", days, got, want);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_names),
        cmocka_unit_test(test_julian_day_numbers),
        cmocka_unit_test(test_proleptic_gregorian),
        cmocka_unit_test(test_standard_switch),
        cmocka_unit_test(test_julian),
        cmocka_unit_test(test_noleap),
        cmocka_unit_test(test_all_leap),
        cmocka_unit_test(test_360_day),
        cmocka_unit_test(test_rounding_and_limits),
        cmocka_unit_test(test_walk_every_calendar),
        cmocka_unit_test(test_units_spellings),
        cmocka_unit_test(test_units_calendars),
        cmocka_unit_test(test_units_refused),
        cmocka_unit_test(test_standard_matches_udunits),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
