#include "client/strlist.h"

#include <stdlib.h>
#include <string.h>

#include "shared/growbuf.h"

int strlist_add(strlist *l, const char *text)
{
    if (growbuf_reserve(&l->s, &l->cap, (size_t)l->n + 1, 32) != 0)
        return -1;
    char *copy = strdup(text);
    if (!copy)
        return -1;
    l->s[l->n++] = copy;
    return 0;
}

void strlist_clear(strlist *l)
{
    for (int i = 0; i < l->n; i++)
        free(l->s[i]);
    l->n = 0;
}

void strlist_free(strlist *l)
{
    strlist_clear(l);
    free(l->s);
    l->s = NULL;
    l->cap = 0;
}

void strlist_take(strlist *dst, strlist *src)
{
    strlist_free(dst);
    *dst = *src;
    *src = (strlist){0};
}
