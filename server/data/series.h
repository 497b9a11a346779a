/* Statistics over every time step of a variable (RANGE ALL, HISTOGRAM
 * ALL, docs/protocol.md): so that one transfer function fits a whole time
 * series and a colour means the same value at every step (TRex's use).
 * Reading every step is slow, so results are kept, shared by every session
 * of the daemon, keyed by the file's identity (dataset.cache_id: path,
 * size, mtime), the variable and the selection (extra indices, preview
 * stride).  A small fixed table, oldest replaced first; thread-safe. */
#ifndef SPLATD_SERIES_H
#define SPLATD_SERIES_H

#include <stdbool.h>
#include <stddef.h>

#define SERIES_CACHE_ENTRIES 64
#define SERIES_MAX_BINS 4096

typedef struct series_range {
    bool any;              /* some value valid at some step (else min, max are undefined) */
    double min, max;
    size_t nvalid, nmissing;
    size_t nt;             /* steps counted */
} series_range;

typedef struct series_cache series_cache;

series_cache *series_cache_new(void);
void series_cache_free(series_cache *sc);

/* The range of key, if computed before. */
bool series_get_range(series_cache *sc, const char *key, series_range *out);
void series_put_range(series_cache *sc, const char *key, const series_range *r);
/* A histogram of bins counts over the range of key (copied into count). */
bool series_get_histogram(series_cache *sc, const char *key, int bins, size_t *count);
void series_put_histogram(series_cache *sc, const char *key, int bins, const size_t *count);

#endif
