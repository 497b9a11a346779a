/* The request tokenizer (memcached style): splits one line in place into
 * words separated by spaces or tabs.  A word that starts with a double
 * quote is a quoted word: it runs to the next unescaped quote, may hold
 * spaces, and knows two escapes, \" and \\ (docs/protocol.md, "Names").
 * Any other word is taken as it is (a quote or backslash inside it is an
 * ordinary byte). */
#ifndef SPLATD_TOKENIZE_H
#define SPLATD_TOKENIZE_H

#include <stdbool.h>
#include <stddef.h>

#define PROTO_MAX_LINE 8192   /* bytes, without the newline */
#define PROTO_MAX_WORDS 512   /* COLORMAP with many points needs many */

#define PROTO_TOO_MANY_WORDS (-1)
#define PROTO_BAD_QUOTE (-2)     /* unterminated, an unknown escape, or "a"b */

/* Splits line (NUL-terminated, modified in place) into at most max words.
 * Returns the word count, PROTO_TOO_MANY_WORDS if there are more than max
 * words, or PROTO_BAD_QUOTE for a malformed quoted word. */
int proto_tokenize(char *line, char **words, int max);

/* Writes word as one protocol word into out (n bytes): as it is, or in
 * double quotes with " and \ escaped if it is empty, starts with a quote
 * or holds a space or tab.  proto_tokenize reads it back as word.  False
 * if out is too small. */
bool proto_quote_word(const char *word, char *out, size_t n);

/* Strict number parsing for arguments: the whole word must be a finite
 * number (no trailing junk, no "nan"/"inf"). */
bool proto_parse_double(const char *word, double *out);
bool proto_parse_long(const char *word, long *out);

#endif
