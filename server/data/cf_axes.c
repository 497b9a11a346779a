/* Coordinate variables and which way they point; see cf_axes.h. */
#include "server/data/cf_axes.h"

#include <math.h>
#include <netcdf.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

static bool text_att(int ncid, int varid, const char *name, char *out, size_t cap)
{
    nc_type t;
    size_t len;
    out[0] = '\0';
    if (nc_inq_att(ncid, varid, name, &t, &len) != NC_NOERR || t != NC_CHAR || len >= cap)
        return false;
    if (nc_get_att_text(ncid, varid, name, out) != NC_NOERR)
        return false;
    out[len] = '\0';
    return true;
}

static bool equals_ci(const char *s, const char *t)
{
    return s && strcasecmp(s, t) == 0;
}

/* CF 4.1/4.2: the units that mark longitude and latitude, with the
 * spellings files use ("degrees north" with a space: the NCEP file). */
static bool lon_units(const char *u)
{
    static const char *const names[] = {"degrees_east", "degree_east", "degree_E", "degrees_E",
                                        "degreeE", "degreesE", "degrees east", "degree east", NULL};
    for (int i = 0; u && names[i]; i++)
        if (equals_ci(u, names[i]))
            return true;
    return false;
}

static bool lat_units(const char *u)
{
    static const char *const names[] = {"degrees_north", "degree_north", "degree_N", "degrees_N",
                                        "degreeN", "degreesN", "degrees north", "degree north", NULL};
    for (int i = 0; u && names[i]; i++)
        if (equals_ci(u, names[i]))
            return true;
    return false;
}

/* CF 4.3: a vertical coordinate in units of pressure grows downward. */
static bool pressure_units(const char *u)
{
    static const char *const names[] = {"Pa", "hPa", "kPa", "mb", "mbar", "millibar", "millibars",
                                        "bar", "bars", "atm", "Pascal", "Pascals", "dbar",
                                        "decibar", NULL};
    for (int i = 0; u && names[i]; i++)
        if (equals_ci(u, names[i]))
            return true;
    return false;
}

void cf_axis_classify(const char *units, const char *axis, const char *positive,
                      const char *standard_name, cf_axis *out)
{
    out->kind = CF_AXIS_OTHER;
    out->up = 0;
    if (lon_units(units) || equals_ci(axis, "X") || equals_ci(standard_name, "longitude") ||
        equals_ci(standard_name, "grid_longitude"))
        out->kind = CF_AXIS_LON;
    else if (lat_units(units) || equals_ci(axis, "Y") || equals_ci(standard_name, "latitude") ||
             equals_ci(standard_name, "grid_latitude"))
        out->kind = CF_AXIS_LAT;
    bool vertical = equals_ci(axis, "Z") || (positive && positive[0]) || pressure_units(units) ||
                    (standard_name && (strstr(standard_name, "depth") ||
                                       strstr(standard_name, "pressure") ||
                                       strstr(standard_name, "height") ||
                                       strstr(standard_name, "altitude") ||
                                       strstr(standard_name, "sigma") ||
                                       strstr(standard_name, "hybrid")));
    if (out->kind == CF_AXIS_OTHER && vertical) {
        out->kind = CF_AXIS_VERTICAL;
        if (equals_ci(positive, "up"))
            out->up = 1;
        else if (equals_ci(positive, "down"))
            out->up = -1;
        else if (pressure_units(units) ||
                 (standard_name && (strstr(standard_name, "depth") ||
                                    strstr(standard_name, "pressure") ||
                                    strstr(standard_name, "sigma") ||
                                    strstr(standard_name, "hybrid"))))
            out->up = -1; /* CF 4.3: pressure, depth and sigma-like levels grow downward */
        else
            out->up = 1;
    }
}

void cf_axis_read(int ncid, int dimid, size_t len, cf_axis *out)
{
    memset(out, 0, sizeof *out);
    char name[NC_MAX_NAME + 1];
    int varid, ndims, vd;
    nc_type t;
    if (nc_inq_dimname(ncid, dimid, name) != NC_NOERR || nc_inq_varid(ncid, name, &varid) != NC_NOERR ||
        nc_inq_varndims(ncid, varid, &ndims) != NC_NOERR || ndims != 1 ||
        nc_inq_vartype(ncid, varid, &t) != NC_NOERR || t == NC_CHAR || t == NC_STRING ||
        nc_inq_vardimid(ncid, varid, &vd) != NC_NOERR || vd != dimid || len < 1)
        return;
    char units[64], axis[16], positive[16], standard[128];
    text_att(ncid, varid, "units", units, sizeof units);
    text_att(ncid, varid, "axis", axis, sizeof axis);
    text_att(ncid, varid, "positive", positive, sizeof positive);
    text_att(ncid, varid, "standard_name", standard, sizeof standard);
    cf_axis_classify(units, axis, positive, standard, out);
    snprintf(out->units, sizeof out->units, "%s", units);
    size_t first = 0, last = len - 1;
    double a, b;
    if (nc_get_var1_double(ncid, varid, &first, &a) != NC_NOERR ||
        nc_get_var1_double(ncid, varid, &last, &b) != NC_NOERR || !isfinite(a) || !isfinite(b)) {
        out->kind = CF_AXIS_NONE;
        return;
    }
    out->first = a;
    out->last = b;
    out->dir = b > a ? 1 : b < a ? -1 : 0;
    /* Coordinate variables are short (one value per grid line). */
    out->values = malloc(len * sizeof *out->values);
    if (out->values && nc_get_var_double(ncid, varid, out->values) == NC_NOERR)
        out->n = len;
    else {
        free(out->values);
        out->values = NULL;
    }
}

void cf_axis_free(cf_axis *a)
{
    free(a->values);
    a->values = NULL;
    a->n = 0;
}

bool cf_axis_value(const cf_axis *a, double g, double *out)
{
    if (!a->values || a->n == 0 || !isfinite(g))
        return false;
    if (g <= 0 || a->n == 1) {
        *out = a->values[0];
        return true;
    }
    if (g >= (double)(a->n - 1)) {
        *out = a->values[a->n - 1];
        return true;
    }
    size_t i = (size_t)g;
    double f = g - (double)i;
    *out = a->values[i] * (1 - f) + a->values[i + 1] * f;
    return true;
}

bool cf_axis_flip(const cf_axis *a, int role)
{
    if (a->kind == CF_AXIS_NONE || a->dir == 0)
        return false;
    if (role == 2) {
        int up = a->kind == CF_AXIS_VERTICAL ? a->up : 1;
        return a->dir * up < 0;
    }
    return a->dir < 0;
}
