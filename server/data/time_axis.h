/* The time axis of a netCDF file: which dimension is time, its coordinate
 * values and units, and text labels where the file has them.
 *
 * Detection, first match wins:
 *   1. a dimension whose coordinate variable (same name, 1-D on it) has
 *      axis = "T" or units "<unit> since <date>" (CF-1.8 section 4.4);
 *   2. the (first) unlimited dimension (the record dimension of classic
 *      files is almost always time);
 *   3. a dimension named time, Time, TIME or t (WRF's Time, MINC's time).
 * Values: the coordinate variable; else a 1-D numeric variable on that
 * dimension with "since" units (WRF's XTIME); else 0 .. nt-1.  Labels: a
 * 2-D char variable (time, length) - WRF's Times, preferred by name.
 * Dates: the values' "<unit> since <date>" units (read by udunits2) and
 * calendar attribute (CF-1.11 section 4.4.1, default standard) give each
 * step an ISO 8601 date (server/data/cf_calendar.h); months and years as units
 * are not fixed lengths and give none (docs/data.md "The time axis").
 * The caller holds nc_lock(). */
#ifndef SPLATD_TIME_AXIS_H
#define SPLATD_TIME_AXIS_H

#include <stdbool.h>
#include <stddef.h>

#include "server/data/cf_calendar.h"
#include "shared/error.h"

/* How a time value becomes a date: reference date y-m-d in cal, plus
 * ref_ms milliseconds (time of day and time zone), plus value * scale_s
 * seconds.  ok false: no dates, why says which rule refused. */
typedef struct time_ref {
    bool ok;
    cf_calendar cal;
    long y;
    int m, d;
    int64_t ref_ms;
    double scale_s;
    const char *why; /* static text, "" when ok */
} time_ref;

typedef struct time_axis {
    int dimid;             /* netCDF dimension id, -1 when there is no time axis */
    size_t nt;             /* steps; 1 without a time axis */
    double *values;        /* nt values (NULL when nt == 0) */
    char **labels;         /* nt labels, or NULL */
    char units[128];       /* "" when unknown */
    char values_from[257]; /* NC_MAX_NAME + 1: the variable the values came from, "" for 0..nt-1 */
    const char *rule;      /* "coordinate", "unlimited", "name" or "none" */
    char calendar[64];     /* the values' calendar attribute as written, "" when absent */
    time_ref ref;          /* dates of the values, ref.ok false when none */
} time_axis;

/* Detects the time axis of ncid.  Errors: 500 (library failure, memory). */
int time_axis_detect(int ncid, time_axis *ta, sp_err *err);
void time_axis_free(time_axis *ta);

/* "<unit> since <reference>", e.g. "hours since 1970-01-01 00:00:00". */
bool time_units_is_since(const char *units);

/* Reads units (udunits2: "<unit> since <reference date/time [zone]>")
 * and calendar (NULL or "" = standard) into ref.  false (ref->ok false,
 * ref->why set) when no dates can be made: not "since" units, udunits2
 * cannot read them, month/year units, calendar none or unknown, or a
 * reference date that does not exist in the calendar.  Thread-safe. */
bool time_units_decode(const char *units, const char *calendar, time_ref *ref);

/* The ISO 8601 date of time value v ("2026-01-01T06:00:00Z"); false and
 * "" when ref has no dates or the date is out of range (cf_date_iso). */
bool time_ref_date(const time_ref *ref, double v, char *out, size_t cap);

#endif
