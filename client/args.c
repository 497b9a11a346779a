#include "client/args.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "client/config.h"

void args_usage(const char *prog)
{
    fprintf(stderr,
            "usage: %s [-display D] [-geometry WxH[+X+Y]] [-host H] [-port P]\n"
            "          [-token-file F] [-visual auto|24|8] [-private] [-noshm] [-e \"CMD; CMD; ...\"] [-v]\n"
            "          [-jpeg Q] [-cbar] [-save-dir DIR]\n",
            prog);
}

/* X programs take single-dash long options; accept "--x" as well. */
static const char *optname(const char *arg)
{
    if (arg[0] == '-' && arg[1] == '-')
        return arg + 1;
    return arg;
}

int args_parse(int argc, char **argv, sv_args *a, char *err, size_t errlen)
{
    memset(a, 0, sizeof *a);
    a->geometry = SV_DEFAULT_GEOMETRY;
    a->host = SV_DEFAULT_HOST;
    a->port = SV_DEFAULT_PORT;
    a->visual_mode = VISUAL_AUTO;
    a->save_dir = ".";
    a->jpeg_quality = SV_DEFAULT_JPEG_QUALITY;
    for (int i = 1; i < argc; i++) {
        const char *o = optname(argv[i]);
        const char *val = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(o, "-h") || !strcmp(o, "-help"))
            return 1;
        if (!strcmp(o, "-v")) {
            a->verbose = true;
            continue;
        }
        if (!strcmp(o, "-noshm")) {
            a->no_shm = true;
            continue;
        }
        if (!strcmp(o, "-cbar")) {
            a->save_cbar = true;
            continue;
        }
        if (!strcmp(o, "-private")) {
            a->private_cmap = true;
            continue;
        }
        if (!val) {
            snprintf(err, errlen, "option %s needs a value", argv[i]);
            return -1;
        }
        i++;
        if (!strcmp(o, "-display"))
            a->display = val;
        else if (!strcmp(o, "-geometry"))
            a->geometry = val;
        else if (!strcmp(o, "-host"))
            a->host = val;
        else if (!strcmp(o, "-token-file"))
            a->token_file = val;
        else if (!strcmp(o, "-e"))
            a->exec = val;
        else if (!strcmp(o, "-save-dir"))
            a->save_dir = val;
        else if (!strcmp(o, "-jpeg")) {
            char *end;
            long q = strtol(val, &end, 10);
            if (*end || q < 0 || q > 100) {
                snprintf(err, errlen, "-jpeg takes a quality 1..100 (0: never JPEG), not '%s'", val);
                return -1;
            }
            a->jpeg_quality = (int)q;
        } else if (!strcmp(o, "-port")) {
            char *end;
            long p = strtol(val, &end, 10);
            if (*end || p < 1 || p > 65535) {
                snprintf(err, errlen, "bad port '%s'", val);
                return -1;
            }
            a->port = (int)p;
        } else if (!strcmp(o, "-visual")) {
            if (!strcmp(val, "auto"))
                a->visual_mode = VISUAL_AUTO;
            else if (!strcmp(val, "24"))
                a->visual_mode = VISUAL_24;
            else if (!strcmp(val, "8"))
                a->visual_mode = VISUAL_8;
            else {
                snprintf(err, errlen, "-visual takes auto, 24 or 8, not '%s'", val);
                return -1;
            }
        } else {
            snprintf(err, errlen, "unknown option %s", argv[i - 1]);
            return -1;
        }
    }
    return 0;
}
