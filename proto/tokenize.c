#include "proto/tokenize.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

int proto_tokenize(char *line, char **words, int max)
{
    int n = 0;
    char *p = line;
    for (;;) {
        while (*p == ' ' || *p == '\t')
            p++;
        if (*p == '\0')
            return n;
        if (n == max)
            return PROTO_TOO_MANY_WORDS;
        if (*p == '"') {
            /* A quoted word, unescaped in place (the output never runs
             * ahead of the input). */
            char *out = ++p;
            words[n++] = out;
            for (;;) {
                if (*p == '\0')
                    return PROTO_BAD_QUOTE; /* unterminated */
                if (*p == '"')
                    break;
                if (*p == '\\') {
                    if (p[1] != '"' && p[1] != '\\')
                        return PROTO_BAD_QUOTE; /* only \" and \\ */
                    p++;
                }
                *out++ = *p++;
            }
            p++; /* the closing quote */
            if (*p != '\0' && *p != ' ' && *p != '\t')
                return PROTO_BAD_QUOTE; /* "ab"cd */
            *out = '\0';
            if (*p == '\0')
                return n;
            p++;
            continue;
        }
        words[n++] = p;
        while (*p && *p != ' ' && *p != '\t')
            p++;
        if (*p == '\0')
            return n;
        *p++ = '\0';
    }
}

static bool needs_quotes(const char *word)
{
    if (!word[0] || word[0] == '"')
        return true;
    for (const char *p = word; *p; p++)
        if (*p == ' ' || *p == '\t')
            return true;
    return false;
}

bool proto_quote_word(const char *word, char *out, size_t n)
{
    if (n == 0)
        return false;
    size_t k = 0;
    if (!needs_quotes(word)) {
        size_t len = strlen(word);
        if (len + 1 > n)
            return false;
        memcpy(out, word, len + 1);
        return true;
    }
    if (k + 1 >= n)
        return false;
    out[k++] = '"';
    for (const char *p = word; *p; p++) {
        if (*p == '"' || *p == '\\') {
            if (k + 1 >= n)
                return false;
            out[k++] = '\\';
        }
        if (k + 1 >= n)
            return false;
        out[k++] = *p;
    }
    if (k + 2 > n)
        return false;
    out[k++] = '"';
    out[k] = '\0';
    return true;
}

bool proto_parse_double(const char *word, double *out)
{
    if (!word || !*word)
        return false;
    char *end;
    errno = 0;
    double v = strtod(word, &end);
    if (*end != '\0' || errno == ERANGE || !isfinite(v))
        return false;
    *out = v;
    return true;
}

bool proto_parse_long(const char *word, long *out)
{
    if (!word || !*word)
        return false;
    char *end;
    errno = 0;
    long v = strtol(word, &end, 10);
    if (*end != '\0' || errno == ERANGE)
        return false;
    *out = v;
    return true;
}
