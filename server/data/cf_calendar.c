/* Calendar arithmetic for the calendars of the CF conventions (CF-1.11,
 * section 4.4.1 "Calendar"): see server/data/cf_calendar.h.  udunits2 knows only
 * the mixed Julian/Gregorian calendar, so the calendars are counted here;
 * server/data/time_axis.c uses udunits2 for the units and the reference date. */
#include "server/data/cf_calendar.h"

#include <ctype.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <strings.h>

#define YEAR_LIMIT 100000L

static const struct {
    const char *name;
    cf_calendar cal;
} calendar_names[] = {
    {"standard", CF_CAL_STANDARD},   {"gregorian", CF_CAL_STANDARD},
    {"proleptic_gregorian", CF_CAL_PROLEPTIC_GREGORIAN},
    {"julian", CF_CAL_JULIAN},       {"noleap", CF_CAL_NOLEAP},
    {"365_day", CF_CAL_NOLEAP},      {"all_leap", CF_CAL_ALL_LEAP},
    {"366_day", CF_CAL_ALL_LEAP},    {"360_day", CF_CAL_360_DAY},
    {"none", CF_CAL_NONE},
};

cf_calendar cf_calendar_from_name(const char *name)
{
    if (!name)
        return CF_CAL_STANDARD;
    while (isspace((unsigned char)*name))
        name++;
    size_t n = strlen(name);
    while (n > 0 && isspace((unsigned char)name[n - 1]))
        n--;
    if (n == 0)
        return CF_CAL_STANDARD;
    for (size_t i = 0; i < sizeof calendar_names / sizeof calendar_names[0]; i++)
        if (strlen(calendar_names[i].name) == n && strncasecmp(calendar_names[i].name, name, n) == 0)
            return calendar_names[i].cal;
    return CF_CAL_UNKNOWN;
}

const char *cf_calendar_name(cf_calendar cal)
{
    switch (cal) {
    case CF_CAL_NONE: return "none";
    case CF_CAL_STANDARD: return "standard";
    case CF_CAL_PROLEPTIC_GREGORIAN: return "proleptic_gregorian";
    case CF_CAL_JULIAN: return "julian";
    case CF_CAL_NOLEAP: return "noleap";
    case CF_CAL_ALL_LEAP: return "all_leap";
    case CF_CAL_360_DAY: return "360_day";
    case CF_CAL_UNKNOWN: break;
    }
    return "unknown";
}

bool cf_calendar_has_dates(cf_calendar cal)
{
    return cal != CF_CAL_UNKNOWN && cal != CF_CAL_NONE;
}

long cf_calendar_first_year(cf_calendar cal)
{
    return cal == CF_CAL_STANDARD || cal == CF_CAL_JULIAN ? 1 : 0;
}

/* Floor division and its remainder, for negative day numbers. */
static int64_t fdiv(int64_t a, int64_t b)
{
    int64_t q = a / b;
    return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}

static int64_t fmod64(int64_t a, int64_t b)
{
    return a - fdiv(a, b) * b;
}

static bool gregorian_leap(long y)
{
    return (y % 4 == 0 && y % 100 != 0) || y % 400 == 0;
}

static bool julian_leap(long y)
{
    return y % 4 == 0;
}

static int month_days(cf_calendar cal, long y, int m)
{
    static const int common[12] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
    if (cal == CF_CAL_360_DAY)
        return 30;
    if (m != 2)
        return common[m - 1];
    bool leap;
    switch (cal) {
    case CF_CAL_PROLEPTIC_GREGORIAN: leap = gregorian_leap(y); break;
    case CF_CAL_JULIAN: leap = julian_leap(y); break;
    case CF_CAL_STANDARD: leap = y < 1582 ? julian_leap(y) : gregorian_leap(y); break;
    case CF_CAL_ALL_LEAP: leap = true; break;
    default: leap = false; break;
    }
    return leap ? 29 : 28;
}

bool cf_date_valid(cf_calendar cal, long y, int m, int d)
{
    if (!cf_calendar_has_dates(cal) || y < -YEAR_LIMIT || y > YEAR_LIMIT || m < 1 || m > 12 || d < 1)
        return false;
    if (cal == CF_CAL_STANDARD && y == 1582 && m == 10 && d > 4 && d < 15)
        return false; /* the ten days the Gregorian reform dropped */
    return d <= month_days(cal, y, m);
}

/* Days before month m (1-based) in a 365- or 366-day year. */
static int days_before_month(int m, bool leap)
{
    static const int before[12] = {0, 31, 59, 90, 120, 151, 181, 212, 243, 273, 304, 334};
    return before[m - 1] + (leap && m > 2 ? 1 : 0);
}

/* Julian Day Number of a proleptic Gregorian date (H. Hinnant's
 * days_from_civil, shifted from 1970-01-01 = 0 to JDN 2440588). */
static int64_t gregorian_jdn(int64_t y, int m, int d)
{
    y -= m <= 2;
    int64_t era = fdiv(y, 400);
    int64_t yoe = y - era * 400;
    int64_t doy = (153 * (m + (m > 2 ? -3 : 9)) + 2) / 5 + d - 1;
    int64_t doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    return era * 146097 + doe - 719468 + 2440588;
}

static void gregorian_from_jdn(int64_t jdn, long *y, int *m, int *d)
{
    int64_t z = jdn - 2440588 + 719468;
    int64_t era = fdiv(z, 146097);
    int64_t doe = z - era * 146097;
    int64_t yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
    int64_t doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    int64_t mp = (5 * doy + 2) / 153;
    *d = (int)(doy - (153 * mp + 2) / 5 + 1);
    *m = (int)(mp < 10 ? mp + 3 : mp - 9);
    *y = (long)(yoe + era * 400 + (*m <= 2));
}

/* Julian calendar: the same with 4-year cycles of 1461 days, counted from
 * March of year 0 (JDN 1721118 is 0000-03-01 Julian). */
static int64_t julian_jdn(int64_t y, int m, int d)
{
    y -= m <= 2;
    int64_t doy = (153 * (m + (m > 2 ? -3 : 9)) + 2) / 5 + d - 1;
    return 365 * y + fdiv(y, 4) + doy + 1721118;
}

static void julian_from_jdn(int64_t jdn, long *y, int *m, int *d)
{
    int64_t z = jdn - 1721118;
    int64_t cycle = fdiv(z, 1461);
    int64_t doc = z - cycle * 1461;
    int64_t yoc = (doc - doc / 1460) / 365; /* 0..3: the 4th year (yoc 3) ends with Feb 29 */
    int64_t doy = doc - 365 * yoc;
    int64_t mp = (5 * doy + 2) / 153;
    *d = (int)(doy - (153 * mp + 2) / 5 + 1);
    *m = (int)(mp < 10 ? mp + 3 : mp - 9);
    *y = (long)(cycle * 4 + yoc + (*m <= 2));
}

#define GREGORIAN_START_JDN 2299161 /* 1582-10-15 Gregorian = the day after 1582-10-04 Julian */

bool cf_date_to_day(cf_calendar cal, long y, int m, int d, int64_t *day)
{
    if (!cf_date_valid(cal, y, m, d))
        return false;
    switch (cal) {
    case CF_CAL_PROLEPTIC_GREGORIAN: *day = gregorian_jdn(y, m, d); break;
    case CF_CAL_JULIAN: *day = julian_jdn(y, m, d); break;
    case CF_CAL_STANDARD:
        *day = (y > 1582 || (y == 1582 && (m > 10 || (m == 10 && d >= 15)))) ? gregorian_jdn(y, m, d)
                                                                              : julian_jdn(y, m, d);
        break;
    case CF_CAL_NOLEAP: *day = (int64_t)y * 365 + days_before_month(m, false) + d - 1; break;
    case CF_CAL_ALL_LEAP: *day = (int64_t)y * 366 + days_before_month(m, true) + d - 1; break;
    case CF_CAL_360_DAY: *day = (int64_t)y * 360 + (m - 1) * 30 + d - 1; break;
    default: return false;
    }
    return true;
}

/* Month and day of day-of-year doy (0-based) in a 365/366-day year. */
static void month_of_doy(int doy, bool leap, int *m, int *d)
{
    int k = 12;
    while (k > 1 && days_before_month(k, leap) > doy)
        k--;
    *m = k;
    *d = doy - days_before_month(k, leap) + 1;
}

bool cf_day_to_date(cf_calendar cal, int64_t day, long *y, int *m, int *d)
{
    /* Bound the day first so nothing below overflows. */
    const int64_t bound = (int64_t)(YEAR_LIMIT + 1) * 366 + 1721118 + 2440588;
    if (!cf_calendar_has_dates(cal) || day < -bound || day > bound)
        return false;
    int64_t yy, doy;
    switch (cal) {
    case CF_CAL_PROLEPTIC_GREGORIAN: gregorian_from_jdn(day, y, m, d); break;
    case CF_CAL_JULIAN: julian_from_jdn(day, y, m, d); break;
    case CF_CAL_STANDARD:
        if (day >= GREGORIAN_START_JDN)
            gregorian_from_jdn(day, y, m, d);
        else
            julian_from_jdn(day, y, m, d);
        break;
    case CF_CAL_NOLEAP:
    case CF_CAL_ALL_LEAP: {
        int64_t len = cal == CF_CAL_NOLEAP ? 365 : 366;
        yy = fdiv(day, len);
        doy = fmod64(day, len);
        *y = (long)yy;
        month_of_doy((int)doy, len == 366, m, d);
        break;
    }
    case CF_CAL_360_DAY:
        yy = fdiv(day, 360);
        doy = fmod64(day, 360);
        *y = (long)yy;
        *m = (int)(doy / 30) + 1;
        *d = (int)(doy % 30) + 1;
        break;
    default: return false;
    }
    return *y >= -YEAR_LIMIT && *y <= YEAR_LIMIT;
}

bool cf_date_iso(cf_calendar cal, long y, int m, int d, int64_t ref_ms, double offset_s, char *out,
                 size_t cap)
{
    if (cap)
        out[0] = '\0';
    int64_t day;
    long first = cf_calendar_first_year(cal);
    if (y < first || y > 9999 || !cf_date_to_day(cal, y, m, d, &day))
        return false;
    if (!isfinite(offset_s) || fabs(offset_s) > 1e12 || ref_ms < -1000 * CF_MS_PER_DAY ||
        ref_ms > 1000 * CF_MS_PER_DAY)
        return false;
    /* |offset| <= 1e15 ms and |day| < 1e8: the sum fits int64 easily. */
    int64_t ms = day * CF_MS_PER_DAY + ref_ms + (int64_t)llround(offset_s * 1000.0);
    int64_t oday = fdiv(ms, CF_MS_PER_DAY);
    int64_t msd = ms - oday * CF_MS_PER_DAY;
    long oy;
    int om, od;
    if (!cf_day_to_date(cal, oday, &oy, &om, &od) || oy < first || oy > 9999)
        return false;
    int hh = (int)(msd / 3600000), mi = (int)(msd / 60000 % 60), ss = (int)(msd / 1000 % 60);
    int frac = (int)(msd % 1000);
    int n;
    if (frac)
        n = snprintf(out, cap, "%04ld-%02d-%02dT%02d:%02d:%02d.%03dZ", oy, om, od, hh, mi, ss, frac);
    else
        n = snprintf(out, cap, "%04ld-%02d-%02dT%02d:%02d:%02dZ", oy, om, od, hh, mi, ss);
    if (n < 0 || (size_t)n >= cap) {
        if (cap)
            out[0] = '\0';
        return false;
    }
    return true;
}
