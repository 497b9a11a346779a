/* Truncation check for the classic formats (CDF-1, CDF-2, CDF-5).
 *
 * libnetcdf opens a truncated classic file without complaint and reads
 * zeros past its end (its POSIX I/O layer pads short reads), so a file cut
 * in half would render as garbage.  The header layout is fully determined
 * by the metadata (NetCDF Classic Format Specification: magic, numrecs,
 * dim_list, gatt_list, var_list, with 4-byte padded names and values and
 * 4- or 8-byte counts and offsets), so its exact length is computed from
 * what the library reports, without reading a byte of the file ourselves;
 * the data needs at least the sum of the variable sizes after it (all
 * numrecs records: a record a NOFILL writer left short past the end of the
 * file would read as zeros, so it counts as truncated too).  The result is a lower bound: a file shorter than it is certainly
 * truncated.  netCDF-4 (HDF5) files need no such check: HDF5 compares its
 * stored end-of-file address with the file size when it opens them.
 * The caller holds nc_lock(). */
#ifndef SPLATD_NC_CLASSIC_SIZE_H
#define SPLATD_NC_CLASSIC_SIZE_H

#include <stddef.h>
#include <stdint.h>

/* Smallest size in bytes a complete file of this classic-format (format =
 * NC_FORMAT_CLASSIC, _64BIT_OFFSET or _CDF5) ncid can have, in *min_size.
 * Returns 0, or a netCDF error status. */
int nc_classic_min_size(int ncid, int format, uint64_t *min_size, uint64_t *header_size);

#endif
