#include "server/daemon/paths.h"

#include <errno.h>
#include <limits.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

static bool has_dotdot_component(const char *p)
{
    const char *s = p;
    while (*s) {
        const char *e = strchr(s, '/');
        size_t len = e ? (size_t)(e - s) : strlen(s);
        if (len == 2 && s[0] == '.' && s[1] == '.')
            return true;
        if (!e)
            break;
        s = e + 1;
    }
    return false;
}

bool path_byte_is_control(unsigned char ch)
{
    return ch < 0x20 || ch == 0x7f;
}

/* The name rules of docs/protocol.md ("Names"), for every component of p:
 * 400 for a control character, 403 for a hidden component (a
 * leading '.', except "." and ".." which the caller handles). */
static int check_components(const char *p, const char *shown, sp_err *err)
{
    for (const unsigned char *u = (const unsigned char *)p; *u; u++)
        if (path_byte_is_control(*u))
            return sp_fail(err, SP_BAD_REQUEST,
                           "names with control characters are not served");
    for (const char *s = p; *s;) {
        const char *e = strchr(s, '/');
        size_t len = e ? (size_t)(e - s) : strlen(s);
        bool dot = len == 1 && s[0] == '.', dotdot = len == 2 && s[0] == '.' && s[1] == '.';
        if (len > 0 && s[0] == '.' && !dot && !dotdot)
            return sp_fail(err, SP_FORBIDDEN, "hidden files are not served: %s", shown);
        if (!e)
            break;
        s = e + 1;
    }
    return 0;
}

bool path_name_listable(const char *name)
{
    if (!name[0] || name[0] == '.')
        return false;
    for (const unsigned char *u = (const unsigned char *)name; *u; u++)
        if (path_byte_is_control(*u) || *u == '/')
            return false;
    return true;
}

int path_resolve_under(const char *root, const char *rel, char *out, size_t outsize, sp_err *err)
{
    if (!rel || !*rel)
        return sp_fail(err, SP_BAD_REQUEST, "empty path");
    if (strlen(rel) >= 1024)
        return sp_fail(err, SP_BAD_REQUEST, "path too long");
    int rc = check_components(rel, rel, err);
    if (rc)
        return rc;
    if (rel[0] == '/')
        return sp_fail(err, SP_FORBIDDEN, "absolute paths are not allowed: %s", rel);
    if (has_dotdot_component(rel))
        return sp_fail(err, SP_FORBIDDEN, "'..' is not allowed in paths: %s", rel);
    char joined[PATH_MAX + 1100];
    snprintf(joined, sizeof joined, "%s/%s", root, rel);
    char real[PATH_MAX];
    if (!realpath(joined, real)) {
        if (errno == ENOENT || errno == ENOTDIR)
            return sp_fail(err, SP_NOT_FOUND, "no such file: %s", rel);
        if (errno == EACCES)
            return sp_fail(err, SP_FORBIDDEN, "permission denied: %s", rel);
        return sp_fail(err, SP_BAD_REQUEST, "cannot resolve %s: %s", rel, strerror(errno));
    }
    size_t rl = strlen(root);
    /* Inside means root itself or root + "/" + something (so "/data2" is not under "/data"). */
    bool inside = strncmp(real, root, rl) == 0 && (real[rl] == '/' || real[rl] == '\0' ||
                                                   (rl == 1 && root[0] == '/'));
    if (!inside)
        return sp_fail(err, SP_FORBIDDEN, "path leaves the data root: %s", rel);
    /* A symlink inside the root leads to a name the same rules apply to. */
    if ((rc = check_components(real + rl, rel, err)))
        return rc;
    if (strlen(real) >= outsize)
        return sp_fail(err, SP_BAD_REQUEST, "path too long");
    strcpy(out, real);
    return 0;
}

int path_check_output_name(const char *name, sp_err *err)
{
    if (!name || !*name)
        return sp_fail(err, SP_BAD_REQUEST, "empty output name");
    for (const unsigned char *u = (const unsigned char *)name; *u; u++)
        if (path_byte_is_control(*u))
            return sp_fail(err, SP_BAD_REQUEST, "output name has a control character");
    if (strchr(name, '/'))
        return sp_fail(err, SP_FORBIDDEN, "output name must be a plain file name, not a path: %s",
                       name);
    size_t n = strlen(name);
    if (n > 128)
        return sp_fail(err, SP_BAD_REQUEST, "output name longer than 128 bytes");
    /* "-rf.png" would read as an option to a shell command run on the
     * folder, ".x.png" would be hidden. */
    bool alnum0 = (name[0] >= 'a' && name[0] <= 'z') || (name[0] >= 'A' && name[0] <= 'Z') ||
                  (name[0] >= '0' && name[0] <= '9');
    if (!alnum0)
        return sp_fail(err, SP_BAD_REQUEST, "output name must start with a letter or digit: %s",
                       name);
    for (size_t i = 0; i < n; i++) {
        char ch = name[i];
        bool ok = (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') ||
                  ch == '.' || ch == '_' || ch == '-';
        if (!ok)
            return sp_fail(err, SP_BAD_REQUEST, "output name may use only A-Z a-z 0-9 . _ -: %s",
                           name);
    }
    /* The extension in any case: "x.PNG" is a PNG. */
    if (n < 5 || (strcasecmp(name + n - 4, ".png") != 0 && strcasecmp(name + n - 4, ".ppm") != 0))
        return sp_fail(err, SP_BAD_REQUEST, "output name must end in .png or .ppm (any case): %s",
                       name);
    return 0;
}
