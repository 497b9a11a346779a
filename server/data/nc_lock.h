/* One process-wide lock around every libnetcdf call.
 *
 * libnetcdf (and the HDF5 library below it, as Debian builds it) keeps
 * global state and is not thread-safe, while splatd decodes volumes on job
 * threads and answers metadata on the event loop.  Every function that calls
 * nc_* takes this lock for the duration of the calls; helpers that take an
 * ncid (cf_decode, time_axis, minc_scale, nc_classic_size) expect the caller
 * to hold it. */
#ifndef SPLATD_NC_LOCK_H
#define SPLATD_NC_LOCK_H

void nc_lock(void);
void nc_unlock(void);

#endif
