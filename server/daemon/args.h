/* Argument checking for command handlers: every error names the command
 * and the argument and says what was expected ("SIZE: width must be an
 * integer 16..4096, got 'abc'"). */
#ifndef SPLATD_ARGS_H
#define SPLATD_ARGS_H

#include <stdbool.h>

#include "shared/error.h"

int arg_double(const char *cmd, const char *name, const char *word, double lo, double hi,
               double *out, sp_err *err);
int arg_long(const char *cmd, const char *name, const char *word, long lo, long hi, long *out,
             sp_err *err);
/* Case-insensitive choice among a NULL-terminated list; *out = index. */
int arg_choice(const char *cmd, const char *name, const char *word, const char *const *choices,
               int *out, sp_err *err);

#endif
