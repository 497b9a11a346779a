/* Calendar arithmetic for CF time coordinates: the calendars of the CF
 * conventions section 4.4.1 ("Calendar"), dates turned into day numbers and
 * back, and "reference date + offset" written as an ISO 8601 date.
 *
 *   standard, gregorian   mixed: Julian before 1582-10-15, Gregorian from it
 *                         (1582-10-05 .. 1582-10-14 do not exist)
 *   proleptic_gregorian   Gregorian rules for every year
 *   julian                a leap year every 4 years (1900-02-29 exists)
 *   noleap, 365_day       every year 365 days
 *   all_leap, 366_day     every year 366 days
 *   360_day               12 months of 30 days
 *   none                  no calendar: no dates
 *
 * Years are astronomical (year 0 is 1 BC).  Dates are made only for years
 * 1 .. 9999 in standard and julian (which have no year 0) and 0 .. 9999 in
 * the others; outside that nothing is produced (docs/data.md "The time axis").
 * Pure arithmetic, no library, thread-safe. */
#ifndef SPLATD_CF_CALENDAR_H
#define SPLATD_CF_CALENDAR_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef enum {
    CF_CAL_UNKNOWN = 0, /* a name this file does not know: no dates */
    CF_CAL_NONE,
    CF_CAL_STANDARD,
    CF_CAL_PROLEPTIC_GREGORIAN,
    CF_CAL_JULIAN,
    CF_CAL_NOLEAP,
    CF_CAL_ALL_LEAP,
    CF_CAL_360_DAY,
} cf_calendar;

#define CF_MS_PER_DAY INT64_C(86400000)

/* The calendar named by a CF calendar attribute (case-insensitive, spaces
 * around ignored); NULL or "" is the CF default, standard. */
cf_calendar cf_calendar_from_name(const char *name);
/* The canonical name: "standard", "proleptic_gregorian", ..., "unknown". */
const char *cf_calendar_name(cf_calendar cal);
/* true for the calendars dates can be made in (not none, not unknown). */
bool cf_calendar_has_dates(cf_calendar cal);

/* The smallest year dates are made for: 1 in standard and julian, else 0. */
long cf_calendar_first_year(cf_calendar cal);

/* Whether y-m-d exists in cal. */
bool cf_date_valid(cf_calendar cal, long y, int m, int d);

/* The day number of y-m-d in cal (consecutive days have consecutive
 * numbers; standard, julian and proleptic_gregorian count Julian Day
 * Numbers).  false when the date does not exist or |y| > 100000. */
bool cf_date_to_day(cf_calendar cal, long y, int m, int d, int64_t *day);

/* The date of day number day in cal (the inverse of cf_date_to_day);
 * false when it is outside |year| <= 100000. */
bool cf_day_to_date(cf_calendar cal, int64_t day, long *y, int *m, int *d);

/* The ISO 8601 text ("2026-01-01T06:00:00Z", with ".mmm" when the
 * milliseconds are not 0) of the instant ref_ms milliseconds (any sign)
 * after midnight of y-m-d plus offset_s seconds, in cal, rounded to the
 * millisecond.  false (and out = "") when cal has no dates, the reference
 * date does not exist in cal or is outside the years dates are made for,
 * offset_s is not finite or more than 1e12 s, or the result is outside
 * the years dates are made for. */
bool cf_date_iso(cf_calendar cal, long y, int m, int d, int64_t ref_ms, double offset_s, char *out,
                 size_t cap);

#endif
