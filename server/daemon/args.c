#include "server/daemon/args.h"

#include <stdio.h>
#include <string.h>
#include <strings.h>

#include "proto/tokenize.h"

int arg_double(const char *cmd, const char *name, const char *word, double lo, double hi,
               double *out, sp_err *err)
{
    double v;
    if (!proto_parse_double(word, &v))
        return sp_fail(err, SP_BAD_REQUEST, "%s: %s must be a number, got '%.40s'", cmd, name, word);
    if (v < lo || v > hi)
        return sp_fail(err, SP_BAD_REQUEST, "%s: %s must be in %g..%g, got %g", cmd, name, lo, hi, v);
    *out = v;
    return 0;
}

int arg_long(const char *cmd, const char *name, const char *word, long lo, long hi, long *out,
             sp_err *err)
{
    long v;
    if (!proto_parse_long(word, &v))
        return sp_fail(err, SP_BAD_REQUEST, "%s: %s must be an integer, got '%.40s'", cmd, name,
                       word);
    if (v < lo || v > hi)
        return sp_fail(err, SP_BAD_REQUEST, "%s: %s must be in %ld..%ld, got %ld", cmd, name, lo, hi,
                       v);
    *out = v;
    return 0;
}

int arg_choice(const char *cmd, const char *name, const char *word, const char *const *choices,
               int *out, sp_err *err)
{
    char list[256] = "";
    for (int i = 0; choices[i]; i++) {
        if (strcasecmp(word, choices[i]) == 0) {
            *out = i;
            return 0;
        }
        size_t n = strlen(list);
        snprintf(list + n, sizeof list - n, "%s%s", i ? "|" : "", choices[i]);
    }
    return sp_fail(err, SP_BAD_REQUEST, "%s: %s must be one of %s, got '%.40s'", cmd, name, list,
                   word);
}
