/* A dataset's metadata as one message: the reader process (nc_reader.h)
 * reads a netCDF file's header once and sends the daemon everything the
 * daemon keeps of it - the format, dimensions, variables and their
 * attributes, axes and sizes, global attributes, the time axis (values,
 * labels, units, calendar, reference date), each dimension's uniform step
 * and coordinate (cf_axes.h) - so the daemon parses nothing of the file
 * itself (docs/data.md, "Hostile files: the reader process").
 *
 * The message comes from the process that parsed hostile bytes, so the
 * decoder trusts nothing in it: every count is bounded by what is left of
 * the message before anything is allocated, every text fits its field,
 * and every index (a variable's dimensions, its time and x/y/z positions,
 * the time dimension) is in range and every size agrees with the
 * dimension it comes from, as the rest of the daemon assumes.  Native
 * byte order: both ends are the same executable. */
#ifndef SPLATD_DS_META_H
#define SPLATD_DS_META_H

#include <stddef.h>

#include "server/data/dataset.h"
#include "shared/error.h"

/* Larger messages are refused (a header this large is not a real file's). */
#define DS_META_MAX_BYTES ((size_t)256 << 20)

/* The metadata of ds as a message in *buf (malloc'ed, *len bytes).
 * -1 when out of memory. */
int ds_meta_encode(const dataset *ds, unsigned char **buf, size_t *len);

/* Fills ds (from ds_new: no dims, vars or attributes yet) from a message.
 * 500 "<file>: the reader sent damaged metadata (<what>)" for one that is
 * not a well-formed, consistent message (what the decoder has set in ds
 * is left for dataset_close to free); 500 out of memory. */
int ds_meta_decode(dataset *ds, const unsigned char *buf, size_t len, sp_err *err);

#endif
