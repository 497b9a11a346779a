/* The HDF5 guard: data only from the file itself (docs/data.md, "Data only
 * from the data root").
 *
 * An HDF5 file (every netCDF-4 file is one) can make the library read bytes
 * of other files: a dataset in external storage (H5Pset_external: its raw
 * data is a list of other files), a virtual dataset (H5D_VIRTUAL: a mapping
 * of datasets in other files), an external link (H5Lcreate_external: an
 * object of another file appears in this one) or a user-defined link type.
 * libnetcdf follows the first three (an unregistered user-defined link
 * type makes its open fail, but a registered one's traversal code could
 * open anything), so a file inside the data root could serve
 * /etc/passwd, or any file the daemon can read, through RANGE, HISTOGRAM or
 * a rendering.  The guard opens the file with HDF5 itself, read-only, walks
 * every link and every object reachable from the root group, and refuses
 * the file (403) when any of them uses one of these features, before
 * libnetcdf reads anything.  It runs in the reader process (nc_reader.c):
 * HDF5 parses hostile bytes here, too. */
#ifndef SPLATD_HDF5_GUARD_H
#define SPLATD_HDF5_GUARD_H

#include <stdbool.h>

#include "shared/error.h"

/* True when the file open as fd starts with the HDF5 signature at offset 0
 * or at a user-block offset (512, 1024, 2048, ... below its size), as HDF5
 * and libnetcdf look for it.  A read error counts as HDF5 (the check then
 * runs and fails), so no file escapes the check by being hard to read. */
bool hdf5_guard_is_hdf5(int fd);

/* Checks the HDF5 file open as fd (opened by HDF5 through /proc/self/fd/<fd>,
 * so the file checked is the one the caller holds, whatever its name names
 * meanwhile).  0 when no object in it refers to another file, and for a
 * file that is not HDF5.  Errors:
 *   403 "<relpath>: dataset 'g/T' uses external storage (its data would be
 *       read from another file)"; likewise "is a virtual dataset (...)",
 *       "link 'g/L' is an external link (...)", "link 'g/L' is of a
 *       user-defined type (...)";
 *   400 "cannot open <relpath> as netCDF (truncated or damaged?): HDF5
 *       cannot open it" (or "cannot read its links", "cannot open dataset
 *       'x'"): a file the guard cannot walk is refused, not passed on
 *       unchecked (the text of the nc_open failure it would meet next);
 *   503 when HDF5 cannot open it for lack of descriptors or memory.
 * HDF5's error stack printing is off during the call. */
int hdf5_guard_check(int fd, const char *relpath, sp_err *err);

#endif
