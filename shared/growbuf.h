/* Growable arrays: a pointer and its capacity (in elements), grown on demand
 * to hold a needed count.  One helper for what each buffer owner used to
 * write out itself (compare, double, multiply, realloc, check, store), with
 * the size arithmetic checked for overflow once, here.
 *
 *     uint8_t *buf = NULL; size_t cap = 0;
 *     if (growbuf_reserve(&buf, &cap, len + n, 4096) != 0)
 *         return -1;                      (buf, cap unchanged and still valid)
 *     memcpy(buf + len, src, n);
 *
 * growbuf_reserve doubles (n appends cost O(n) copying in all): for buffers
 * that fill piece by piece.  growbuf_fit allocates exactly what is needed:
 * for buffers rewritten whole each time (a frame of the current size).
 * Neither shrinks, and neither allocates for need <= capacity (so need 0
 * leaves a NULL buffer NULL). */
#ifndef SPLATD_GROWBUF_H
#define SPLATD_GROWBUF_H

#include <stddef.h>

/* The capacity growbuf_reserve grows cap to for need elements of elem
 * bytes: cap if need <= cap, else the largest of need, 2 * cap and first
 * whose byte size fits in a size_t (need's own, if doubling would not).
 * 0 if need * elem overflows size_t (or elem is 0). */
size_t growbuf_capacity(size_t cap, size_t need, size_t elem, size_t first);

/* pp is the address of the buffer pointer (any object pointer type: it is
 * read and written with memcpy, so no pointer is accessed through another
 * type).  0 on success, -1 on overflow or when realloc fails; on failure
 * neither *pp nor *cap changes. */
int growbuf_reserve_(void *pp, size_t *cap, size_t need, size_t elem, size_t first);
int growbuf_fit_(void *pp, size_t *cap, size_t need, size_t elem);

/* The element size comes from the pointer's type. */
#define growbuf_reserve(pp, cap, need, first) \
    growbuf_reserve_((pp), (cap), (need), sizeof **(pp), (first))
#define growbuf_fit(pp, cap, need) growbuf_fit_((pp), (cap), (need), sizeof **(pp))

#endif
