/* Path policy: datasets are read only from under the data root, outputs are
 * written only into the output folder.  (docs/design.md, "Bad input and faults":
 * paths that escape the data root by "..", absolute paths or symlinks.) */
#ifndef SPLATD_PATHS_H
#define SPLATD_PATHS_H

#include <stdbool.h>
#include <stddef.h>

#include "shared/error.h"

/* Resolves rel (relative to root, which is itself a realpath) to an
 * absolute path without symlinks in out.  403 for an absolute path, a ".."
 * component, a hidden component (leading '.'; "." itself is allowed) or a
 * resolved path outside root (symlink escape); 404 if it does not exist;
 * 400 for an empty or overlong path or a name with a control character
 * (byte < 0x20 or 0x7f).  The name rules apply to rel and to the
 * resolved path below root (a symlink to ".x.nc" is hidden too); see
 * docs/protocol.md, "Names".  Error texts never echo a control character. */
int path_resolve_under(const char *root, const char *rel, char *out, size_t outsize, sp_err *err);

/* One directory entry's name as LIST may show it: not hidden, no control
 * character, no '/' (spaces are fine: LIST quotes such names). */
bool path_name_listable(const char *name);
bool path_byte_is_control(unsigned char ch);

/* Checks an output file name for SAVE: a plain name (no '/'), starting
 * with a letter or digit, of [A-Za-z0-9._-], at most 128 bytes, ending in
 * one of the allowed extensions (".png", ".ppm", in any case).  403 for a
 * path, 400 otherwise. */
int path_check_output_name(const char *name, sp_err *err);

#endif
