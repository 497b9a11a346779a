/* A growable list of owned strings (file names, variables, INFO lines). */
#ifndef SPLATVIEW_STRLIST_H
#define SPLATVIEW_STRLIST_H

#include <stddef.h>

typedef struct strlist {
    char **s;
    int n;
    size_t cap;
} strlist;

int strlist_add(strlist *l, const char *text);   /* 0 or -1 (out of memory) */
void strlist_clear(strlist *l);
void strlist_free(strlist *l);
/* Moves src's strings into dst (dst's old ones are freed); src ends empty. */
void strlist_take(strlist *dst, strlist *src);

#endif
