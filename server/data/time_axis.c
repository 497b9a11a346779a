#include "server/data/time_axis.h"

#include <ctype.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include <netcdf.h>
#include <udunits2.h>

#include "server/data/cf_decode.h"

bool time_units_is_since(const char *units)
{
    const char *p = units;
    while (isspace((unsigned char)*p))
        p++;
    const char *unit = p;
    while (isalpha((unsigned char)*p))
        p++;
    if (p == unit || !isspace((unsigned char)*p))
        return false;
    while (isspace((unsigned char)*p))
        p++;
    if (strncasecmp(p, "since", 5) != 0 || !isspace((unsigned char)p[5]))
        return false;
    p += 5;
    while (isspace((unsigned char)*p))
        p++;
    return *p != '\0';
}

/* ---- units and dates (udunits2 + server/data/cf_calendar.c) ---------------- */

/* udunits2 is not thread-safe: its unit system is loaded once and every
 * call into it holds ut_mutex.  The system stays loaded for the life of
 * the process.  This file's state, named: process-wide because the unit
 * database is one read-only table for every file and session, loaded once
 * (~10 ms) rather than per caller. */
static pthread_once_t ut_once = PTHREAD_ONCE_INIT;
static pthread_mutex_t ut_mutex = PTHREAD_MUTEX_INITIALIZER;
static ut_system *ut_sys;
static ut_unit *ut_epoch_s; /* seconds since udunits2's epoch, 2001-01-01 UTC */
static double ut_month_s;   /* udunits2's month (a 12th of its year) in seconds */

static void ut_load(void)
{
    ut_set_error_message_handler(ut_ignore);
    ut_sys = ut_read_xml(NULL); /* UDUNITS2_XML_PATH, else the installed database */
    if (!ut_sys)
        return;
    ut_unit *sec = ut_get_unit_by_name(ut_sys, "second");
    ut_unit *month = ut_parse(ut_sys, "month", UT_ASCII);
    if (sec)
        ut_epoch_s = ut_offset_by_time(sec, ut_encode_time(2001, 1, 1, 0, 0, 0.0));
    cv_converter *cv = sec && month ? ut_get_converter(month, sec) : NULL;
    if (cv)
        ut_month_s = cv_convert_double(cv, 1.0);
    cv_free(cv);
    ut_free(month);
    ut_free(sec);
}

static bool refuse(time_ref *ref, const char *why)
{
    ref->ok = false;
    ref->why = why;
    return false;
}

/* The leading "[-+]Y-M-D" of text, as written (a date udunits2's calendar
 * lacks, 2000-02-30, stays so); false if it is not written so (then
 * udunits2's own reading of the date is used). */
static bool parse_ymd(const char *p, long *y, int *m, int *d)
{
    char *end;
    if (!isdigit((unsigned char)p[*p == '-' || *p == '+']))
        return false;
    long yy = strtol(p, &end, 10);
    if (*end != '-' || !isdigit((unsigned char)end[1]))
        return false;
    long mm = strtol(end + 1, &end, 10);
    if (*end != '-' || !isdigit((unsigned char)end[1]))
        return false;
    long dd = strtol(end + 1, &end, 10);
    /* Out-of-range months and days are kept: the calendar refuses them. */
    if (isdigit((unsigned char)*end) || yy < -100000 || yy > 100000 || mm < 0 || mm > 99 || dd < 0 ||
        dd > 99)
        return false;
    *y = yy;
    *m = (int)mm;
    *d = (int)dd;
    return true;
}

bool time_units_decode(const char *units, const char *calendar, time_ref *ref)
{
    memset(ref, 0, sizeof *ref);
    ref->why = "";
    ref->cal = cf_calendar_from_name(calendar);
    if (!units || !time_units_is_since(units))
        return refuse(ref, "units are not <unit> since <date>");
    if (ref->cal == CF_CAL_NONE)
        return refuse(ref, "calendar none");
    if (ref->cal == CF_CAL_UNKNOWN)
        return refuse(ref, "unknown calendar");
    char text[512];
    while (isspace((unsigned char)*units))
        units++;
    size_t n = strlen(units);
    while (n > 0 && isspace((unsigned char)units[n - 1]))
        n--;
    if (n >= sizeof text)
        return refuse(ref, "units too long");
    memcpy(text, units, n);
    text[n] = '\0';
    /* The text after "since" (time_units_is_since checked the shape). */
    const char *date = text;
    while (isalpha((unsigned char)*date))
        date++;
    while (isspace((unsigned char)*date))
        date++;
    date += 5;
    while (isspace((unsigned char)*date))
        date++;

    pthread_once(&ut_once, ut_load);
    pthread_mutex_lock(&ut_mutex);
    const char *why = NULL;
    double t0 = 0, t1 = 0, delta = 0;
    long y = 0;
    int m = 0, d = 0;
    ut_unit *u = NULL;
    cv_converter *cv = NULL;
    if (!ut_sys || !ut_epoch_s || !(ut_month_s > 0))
        why = "udunits2 unit database not loaded";
    else if (!(u = ut_parse(ut_sys, text, UT_ASCII)))
        why = "udunits2 cannot read the units";
    else if (!(cv = ut_get_converter(u, ut_epoch_s)))
        why = "not a time unit";
    else {
        t0 = cv_convert_double(cv, 0.0);
        t1 = cv_convert_double(cv, 1.0);
        ref->scale_s = t1 - t0;
        double months = ref->scale_s / ut_month_s;
        if (!isfinite(t0) || !isfinite(ref->scale_s) || !(ref->scale_s > 0))
            why = "not a time unit";
        else if (months > 0.5 && fabs(months - nearbyint(months)) < 1e-6 * months)
            /* CF-1.11 4.4: udunits2's month and year are fractions of a
             * tropical year, not calendar months or years. */
            why = "months or years are not fixed lengths";
        else {
            if (!parse_ymd(date, &y, &m, &d)) {
                int hh, mi;
                double ss, res;
                int yi;
                ut_decode_time(t0, &yi, &m, &d, &hh, &mi, &ss, &res);
                y = yi;
            }
            /* What follows the date (time of day, zone) as udunits2 read
             * it: the origin less midnight of the written date.  Both go
             * through udunits2's own (mixed) calendar, so a date that
             * calendar lacks (2000-02-30, 1900-02-29) cancels out. */
            delta = t0 - ut_encode_date((int)y, m, d);
            if (!(fabs(delta) <= 2 * 86400.0))
                why = "udunits2 read the reference date differently";
        }
    }
    cv_free(cv);
    ut_free(u);
    pthread_mutex_unlock(&ut_mutex);
    if (why)
        return refuse(ref, why);
    if (!cf_date_valid(ref->cal, y, m, d))
        return refuse(ref, "reference date not in the calendar");
    if (y < cf_calendar_first_year(ref->cal) || y > 9999)
        return refuse(ref, "reference year out of range");
    ref->y = y;
    ref->m = m;
    ref->d = d;
    ref->ref_ms = (int64_t)llround(delta * 1000.0);
    ref->ok = true;
    return true;
}

bool time_ref_date(const time_ref *ref, double v, char *out, size_t cap)
{
    if (cap)
        out[0] = '\0';
    if (!ref->ok)
        return false;
    return cf_date_iso(ref->cal, ref->y, ref->m, ref->d, ref->ref_ms, v * ref->scale_s, out, cap);
}

/* A text attribute into out (trailing NULs trimmed); false if absent. */
static bool text_att(int ncid, int varid, const char *name, char *out, size_t cap)
{
    nc_type t;
    size_t len;
    out[0] = '\0';
    if (nc_inq_att(ncid, varid, name, &t, &len) != NC_NOERR || t != NC_CHAR)
        return false;
    if (len >= cap) {
        /* Too long for the buffer: read it whole, keep the head. */
        char *tmp = malloc(len + 1);
        if (!tmp || nc_get_att_text(ncid, varid, name, tmp) != NC_NOERR) {
            free(tmp);
            return false;
        }
        memcpy(out, tmp, cap - 1);
        out[cap - 1] = '\0';
        free(tmp);
    } else {
        if (len && nc_get_att_text(ncid, varid, name, out) != NC_NOERR)
            return false;
        out[len] = '\0';
    }
    for (size_t n = strlen(out); n > 0 && isspace((unsigned char)out[n - 1]); n--)
        out[n - 1] = '\0';
    return true;
}

/* The 1-D variable on dimid named like the dimension, or -1. */
static int coordinate_var(int ncid, int dimid)
{
    char name[NC_MAX_NAME + 1];
    int varid, ndims, dimids[NC_MAX_VAR_DIMS];
    if (nc_inq_dimname(ncid, dimid, name) != NC_NOERR || nc_inq_varid(ncid, name, &varid) != NC_NOERR)
        return -1;
    if (nc_inq_varndims(ncid, varid, &ndims) != NC_NOERR || ndims != 1)
        return -1;
    if (nc_inq_vardimid(ncid, varid, dimids) != NC_NOERR || dimids[0] != dimid)
        return -1;
    return varid;
}

static bool is_numeric_var(int ncid, int varid)
{
    nc_type t;
    return nc_inq_vartype(ncid, varid, &t) == NC_NOERR && cf_type_is_numeric(t);
}

/* Rule 1: a coordinate variable that says it is time. */
static bool coordinate_says_time(int ncid, int dimid)
{
    int varid = coordinate_var(ncid, dimid);
    if (varid < 0)
        return false;
    char text[256];
    if (text_att(ncid, varid, "axis", text, sizeof text) && strcasecmp(text, "T") == 0)
        return true;
    return text_att(ncid, varid, "units", text, sizeof text) && time_units_is_since(text);
}

/* The variable to take time values from: the coordinate variable, else a
 * 1-D numeric variable on the dimension whose units are "... since ...". */
static int values_var(int ncid, int dimid, int nvars)
{
    int varid = coordinate_var(ncid, dimid);
    if (varid >= 0 && is_numeric_var(ncid, varid))
        return varid;
    for (int v = 0; v < nvars; v++) {
        int ndims, d;
        char units[256];
        if (nc_inq_varndims(ncid, v, &ndims) != NC_NOERR || ndims != 1)
            continue;
        if (nc_inq_vardimid(ncid, v, &d) != NC_NOERR || d != dimid || !is_numeric_var(ncid, v))
            continue;
        if (text_att(ncid, v, "units", units, sizeof units) && time_units_is_since(units))
            return v;
    }
    return -1;
}

/* A 2-D char variable (time, strlen): "Times" first (WRF), else the first. */
static int labels_var(int ncid, int dimid, int nvars)
{
    int found = -1;
    for (int v = 0; v < nvars; v++) {
        nc_type t;
        int ndims, d[2];
        char name[NC_MAX_NAME + 1];
        if (nc_inq_vartype(ncid, v, &t) != NC_NOERR || t != NC_CHAR)
            continue;
        if (nc_inq_varndims(ncid, v, &ndims) != NC_NOERR || ndims != 2)
            continue;
        if (nc_inq_vardimid(ncid, v, d) != NC_NOERR || d[0] != dimid)
            continue;
        if (nc_inq_varname(ncid, v, name) == NC_NOERR && strcmp(name, "Times") == 0)
            return v;
        if (found < 0)
            found = v;
    }
    return found;
}

static int read_labels(int ncid, int varid, time_axis *ta, sp_err *err)
{
    int d[2];
    size_t len;
    if (nc_inq_vardimid(ncid, varid, d) != NC_NOERR || nc_inq_dimlen(ncid, d[1], &len) != NC_NOERR)
        return sp_fail(err, SP_INTERNAL, "cannot read time labels");
    if (ta->nt == 0 || len == 0)
        return 0;
    char *text = malloc(ta->nt * len);
    char **labels = calloc(ta->nt, sizeof *labels);
    int status = text && labels ? nc_get_var_text(ncid, varid, text) : NC_ENOMEM;
    if (status != NC_NOERR) {
        free(text);
        free(labels);
        return sp_fail(err, SP_INTERNAL, "cannot read time labels: %s", nc_strerror(status));
    }
    for (size_t i = 0; i < ta->nt; i++) {
        labels[i] = malloc(len + 1);
        if (!labels[i]) {
            for (size_t j = 0; j < i; j++)
                free(labels[j]);
            free(labels);
            free(text);
            return sp_fail(err, SP_INTERNAL, "out of memory");
        }
        memcpy(labels[i], text + i * len, len);
        labels[i][len] = '\0';
        size_t n = strlen(labels[i]);
        while (n > 0 && isspace((unsigned char)labels[i][n - 1]))
            labels[i][--n] = '\0';
        for (size_t k = 0; k < n; k++)
            if ((unsigned char)labels[i][k] < 0x20)
                labels[i][k] = ' ';
    }
    free(text);
    ta->labels = labels;
    return 0;
}

int time_axis_detect(int ncid, time_axis *ta, sp_err *err)
{
    memset(ta, 0, sizeof *ta);
    ta->dimid = -1;
    ta->nt = 1;
    ta->rule = "none";

    int ndims = 0, nvars = 0;
    int status = nc_inq_dimids(ncid, &ndims, NULL, 0);
    if (status == NC_NOERR)
        status = nc_inq_nvars(ncid, &nvars);
    if (status != NC_NOERR)
        return sp_fail(err, SP_INTERNAL, "cannot list dimensions: %s", nc_strerror(status));
    int *dimids = malloc((size_t)(ndims ? ndims : 1) * sizeof *dimids);
    if (!dimids)
        return sp_fail(err, SP_INTERNAL, "out of memory");
    if (ndims)
        nc_inq_dimids(ncid, &ndims, dimids, 0);

    int time_dim = -1;
    for (int i = 0; i < ndims && time_dim < 0; i++)
        if (coordinate_says_time(ncid, dimids[i])) {
            time_dim = dimids[i];
            ta->rule = "coordinate";
        }
    if (time_dim < 0) {
        int nunlim = 0;
        if (nc_inq_unlimdims(ncid, &nunlim, NULL) == NC_NOERR && nunlim > 0) {
            int *unlim = malloc((size_t)nunlim * sizeof *unlim);
            if (unlim && nc_inq_unlimdims(ncid, &nunlim, unlim) == NC_NOERR && nunlim > 0) {
                time_dim = unlim[0];
                ta->rule = "unlimited";
            }
            free(unlim);
        }
    }
    static const char *const time_names[] = {"time", "Time", "TIME", "t"};
    for (size_t k = 0; k < sizeof time_names / sizeof time_names[0] && time_dim < 0; k++)
        for (int i = 0; i < ndims; i++) {
            char name[NC_MAX_NAME + 1];
            if (nc_inq_dimname(ncid, dimids[i], name) == NC_NOERR && strcmp(name, time_names[k]) == 0) {
                time_dim = dimids[i];
                ta->rule = "name";
                break;
            }
        }
    free(dimids);
    if (time_dim < 0)
        return 0;

    size_t nt = 0;
    status = nc_inq_dimlen(ncid, time_dim, &nt);
    if (status != NC_NOERR)
        return sp_fail(err, SP_INTERNAL, "cannot read time dimension: %s", nc_strerror(status));
    ta->dimid = time_dim;
    ta->nt = nt;
    if (nt == 0)
        return 0;

    ta->values = malloc(nt * sizeof *ta->values);
    if (!ta->values)
        return sp_fail(err, SP_INTERNAL, "out of memory");
    int vv = values_var(ncid, time_dim, nvars);
    if (vv >= 0 && nc_get_var_double(ncid, vv, ta->values) == NC_NOERR) {
        text_att(ncid, vv, "units", ta->units, sizeof ta->units);
        nc_inq_varname(ncid, vv, ta->values_from);
        text_att(ncid, vv, "calendar", ta->calendar, sizeof ta->calendar);
        char units[512];
        if (text_att(ncid, vv, "units", units, sizeof units) && strlen(units) < sizeof units - 1)
            time_units_decode(units, ta->calendar, &ta->ref);
        else
            refuse(&ta->ref, "no units");
    } else {
        for (size_t i = 0; i < nt; i++)
            ta->values[i] = (double)i;
        ta->units[0] = '\0';
        refuse(&ta->ref, "no time coordinate");
    }
    for (char *p = ta->units; *p; p++)
        if ((unsigned char)*p < 0x20)
            *p = ' ';
    /* One word on the protocol (INFO's CALENDAR line). */
    for (char *p = ta->calendar; *p; p++)
        if ((unsigned char)*p <= 0x20 || (unsigned char)*p >= 0x7f)
            *p = '_';

    int lv = labels_var(ncid, time_dim, nvars);
    if (lv >= 0) {
        int rc = read_labels(ncid, lv, ta, err);
        if (rc) {
            time_axis_free(ta);
            return rc;
        }
    }
    return 0;
}

void time_axis_free(time_axis *ta)
{
    if (!ta)
        return;
    if (ta->labels)
        for (size_t i = 0; i < ta->nt; i++)
            free(ta->labels[i]);
    free(ta->labels);
    free(ta->values);
    ta->labels = NULL;
    ta->values = NULL;
}
