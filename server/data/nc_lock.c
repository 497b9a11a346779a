#include "server/data/nc_lock.h"

#include <pthread.h>
#include <stdbool.h>

#if __has_include(<hdf5.h>)
#include <dlfcn.h>
#include <hdf5.h>
#define HAVE_HDF5_HEADERS 1
#endif

/* This file's one state, process-wide because what it guards is:
 * libnetcdf's and HDF5's global state belongs to the process (nc_lock.h). */
static pthread_mutex_t netcdf_mutex = PTHREAD_MUTEX_INITIALIZER;

#ifdef HAVE_HDF5_HEADERS
/* HDF5 prints its error stack to stderr whenever a call fails, including
 * the failures libnetcdf provokes on purpose (netCDF 4.9 looks up the
 * _Quantize* attributes of every variable at open): dozens of HDF5-DIAG
 * lines per OPEN.  libnetcdf switches the printing off, but HDF5 keeps that
 * setting per thread (its thread-safe build), so only on the thread that
 * first initialised libnetcdf.  Every thread that calls libnetcdf takes
 * this lock first, so here each one switches it off once for itself.
 * splatd links libnetcdf, not libhdf5: the function is looked up in the
 * libraries already loaded (absent, e.g. without netCDF-4: nothing to do). */
static void hdf5_quiet_this_thread(void)
{
    static _Thread_local bool quiet;
    if (quiet)
        return;
    quiet = true;
    void *self = dlopen(NULL, RTLD_LAZY);
    if (!self)
        return;
    herr_t (*set_auto)(hid_t, H5E_auto2_t, void *);
    *(void **)&set_auto = dlsym(self, "H5Eset_auto2");
    if (set_auto)
        set_auto(H5E_DEFAULT, NULL, NULL);
    dlclose(self);
}
#endif

void nc_lock(void)
{
    pthread_mutex_lock(&netcdf_mutex);
#ifdef HAVE_HDF5_HEADERS
    hdf5_quiet_this_thread();
#endif
}

void nc_unlock(void)
{
    pthread_mutex_unlock(&netcdf_mutex);
}
