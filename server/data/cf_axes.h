/* Which way a dimension points (docs/data.md, "Orientation"): the
 * coordinate variable of a dimension (CF conventions section 4: a 1-D
 * variable named like its dimension) says what it is (longitude by units
 * degrees_east or axis X or standard_name, latitude by degrees_north or
 * axis Y, vertical by axis Z, a `positive` attribute, pressure units or a
 * depth/pressure standard_name) and whether its values grow with the index.
 * splatd shows data with +x east, +y north and +z up, so an axis whose
 * values run the other way (latitude stored north to south, pressure
 * levels stored top-down...) is flipped when the volume is decoded. */
#ifndef SPLATD_CF_AXES_H
#define SPLATD_CF_AXES_H

#include <stdbool.h>
#include <stddef.h>

enum cf_axis_kind { CF_AXIS_NONE = 0, CF_AXIS_LON, CF_AXIS_LAT, CF_AXIS_VERTICAL, CF_AXIS_OTHER };

typedef struct cf_axis {
    int kind;               /* enum cf_axis_kind; NONE: no coordinate variable */
    int dir;                /* +1 values grow with the index, -1 they fall, 0 unknown */
    int up;                 /* vertical: +1 values grow upward, -1 downward (pressure, depth) */
    double first, last;     /* coordinate values at index 0 and n-1 */
    double *values;         /* all n of them (PROBE's COORD lines), or NULL */
    size_t n;
    char units[64];         /* "" when none */
} cf_axis;

/* Reads dimension dimid's coordinate variable from an open netCDF file;
 * cf_axis_free releases its values. */
void cf_axis_read(int ncid, int dimid, size_t len, cf_axis *out);
void cf_axis_free(cf_axis *a);

/* The coordinate at fractional index g (linear between neighbours, clamped);
 * false without values. */
bool cf_axis_value(const cf_axis *a, double g, double *out);

/* Classifies from the attributes alone (units, axis, positive,
 * standard_name: any may be NULL), for the tests and for cf_axis_read. */
void cf_axis_classify(const char *units, const char *axis, const char *positive,
                      const char *standard_name, cf_axis *out);

/* Whether the data along this axis must be reversed to run +x east, +y
 * north (role 0, 1) or +z up (role 2). */
bool cf_axis_flip(const cf_axis *a, int role);

#endif
