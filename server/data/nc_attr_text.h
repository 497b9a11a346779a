/* netCDF attributes as one line of text each (the ATTR reply) and CDL
 * type names (the VAR reply).
 *
 * Values: text attributes as they are (trailing NULs trimmed); string
 * attributes and numbers joined by ","; numbers in the shortest form that
 * reads back to the same value ("0.1", not "0.100000001"); any control
 * character (newline, tab, ...) becomes a space, since a value ends a
 * protocol line.  The caller holds nc_lock(). */
#ifndef SPLATD_NC_ATTR_TEXT_H
#define SPLATD_NC_ATTR_TEXT_H

#include <stddef.h>

#include <netcdf.h>

#include "server/data/dataset.h"
#include "shared/error.h"

/* CDL name of a type ("byte" ... "string"); for a netCDF-4 user-defined
 * type its name, truncated to cap - 1 characters. */
void nc_type_cdl_name(int ncid, nc_type t, char *out, size_t cap);

/* Reads every attribute of varid (NC_GLOBAL for the file's) into a new
 * array.  Errors: 500 (library error or out of memory); nothing leaks. */
int nc_attrs_read(int ncid, int varid, ds_attr **out, int *count, sp_err *err);

/* Formats one attribute; returns a malloc'd string or NULL (500 in err). */
char *nc_attr_text(int ncid, int varid, const char *name, sp_err *err);

void ds_attrs_free(ds_attr *attrs, int count);

/* Shortest "%.*g" text of x that reads back to the same float / double. */
void format_float_shortest(float x, char *out, size_t cap);
void format_double_shortest(double x, char *out, size_t cap);

#endif
