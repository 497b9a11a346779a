#include "shared/growbuf.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>

size_t growbuf_capacity(size_t cap, size_t need, size_t elem, size_t first)
{
    if (elem == 0 || need > SIZE_MAX / elem)
        return 0;
    if (need <= cap)
        return cap;
    const size_t limit = SIZE_MAX / elem; /* the most elements a size_t can measure */
    size_t ncap = need;
    if (cap > 0 && cap <= limit / 2 && 2 * cap > ncap)
        ncap = 2 * cap;
    if (first <= limit && first > ncap)
        ncap = first;
    return ncap;
}

/* Replaces *pp by a buffer of ncap elements (contents kept). */
static int resize(void *pp, size_t *cap, size_t ncap, size_t elem)
{
    void *old;
    memcpy(&old, pp, sizeof old);
    void *p = realloc(old, ncap * elem);
    if (!p)
        return -1;
    memcpy(pp, &p, sizeof p);
    *cap = ncap;
    return 0;
}

int growbuf_reserve_(void *pp, size_t *cap, size_t need, size_t elem, size_t first)
{
    size_t ncap = growbuf_capacity(*cap, need, elem, first);
    if (ncap == 0 && need > 0)
        return -1;
    return ncap <= *cap ? 0 : resize(pp, cap, ncap, elem);
}

int growbuf_fit_(void *pp, size_t *cap, size_t need, size_t elem)
{
    if (need <= *cap)
        return 0;
    if (elem == 0 || need > SIZE_MAX / elem)
        return -1;
    return resize(pp, cap, need, elem);
}
