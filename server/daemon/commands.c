/* The command table and dispatch.  Adding a command = a row here and a
 * handler in the cmd_*.c file of its concern. */
#include "server/daemon/commands.h"

#include <stdio.h>
#include <string.h>
#include <strings.h>

#include "proto/tokenize.h"
#include "shared/log.h"

#define P CMD_PREAUTH
#define D CMD_NEEDS_DATASET

static const command command_table[] = {
    /* Session and metadata */
    {"HELP", cmd_help, 0, 1, P, "HELP [command]"},
    {"PING", cmd_ping, 0, 0, P, "PING"},
    {"VERSION", cmd_version, 0, 0, 0, "VERSION"},
    {"AUTH", cmd_auth, 1, 1, P, "AUTH <token>"},
    {"LIST", cmd_list, 0, 1, 0, "LIST [dir]"},
    {"OPEN", cmd_open, 1, 5, 0, "OPEN <path> | OPEN <path> <nx> <ny> <nz> <uint8|uint16|int16|float32>"},
    {"INFO", cmd_info, 0, 0, D, "INFO"},
    {"DIMS", cmd_dims, 0, 0, D, "DIMS"},
    {"VARS", cmd_vars, 0, 0, D, "VARS"},
    {"ATTRS", cmd_attrs, 0, 1, D, "ATTRS [var|GLOBAL]"},
    {"VAR", cmd_var, 1, 2, D, "VAR <name> [FULL]  (FULL: the whole variable, never a preview)"},
    {"TIME", cmd_time, 1, 1, D, "TIME <index>"},
    {"INDEX", cmd_index, 2, 2, D, "INDEX <dim> <i>  (an extra dimension's index; INFO lists them)"},
    {"FLIP", cmd_flip, 2, 2, D, "FLIP <x|y|z> ON|OFF  (reverse an axis on top of the file's orientation)"},
    {"RANGE", cmd_range, 0, 1, D, "RANGE [ALL]  (ALL: over every time step)"},
    {"HISTOGRAM", cmd_histogram, 0, 2, D, "HISTOGRAM [ALL] [bins 1..4096, default 64]  (ALL: over every time step)"},
    {"PROBE", cmd_probe, 2, 2, D, "PROBE <px> <py>"},
    {"STATS", cmd_stats, 0, 0, 0, "STATS"},
    {"STATE", cmd_state, 0, 0, 0, "STATE  (the session's settings as SET <command> lines)"},
    {"QUIT", cmd_quit, 0, 0, P, "QUIT"},
    /* View, classification, rendering */
    {"SIZE", cmd_size, 2, 2, 0, "SIZE <w 16..4096> <h 16..4096>"},
    {"VIEW", cmd_view, 2, 3, 0, "VIEW <azimuth> <elevation> [roll]  (degrees)"},
    {"ZOOM", cmd_zoom, 1, 1, 0, "ZOOM <factor 0.01..100>"},
    {"PAN", cmd_pan, 2, 2, 0, "PAN <dx> <dy>  (image fractions, -10..10)"},
    {"RESET", cmd_reset, 0, 0, 0, "RESET"},
    {"SPACING", cmd_spacing, 0, 3, 0, "SPACING [<sx> <sy> <sz>]  (none: the current spacing)"},
    {"COLORMAP", cmd_colormap, 1, -1, 0, "COLORMAP <gray|hot|cool|rainbow|bone> | COLORMAP <v> <r> <g> <b> [...]"},
    {"OPACITY", cmd_opacity, 1, -1, 0, "OPACITY <v> <a> [<v> <a> ...] | OPACITY AUTO [sigma] [width]  (the band from the data's boundaries)"},
    {"ISO", cmd_iso, 1, 3, 0, "ISO <value> <width> <opacity> | ISO OFF"},
    {"SHADE", cmd_shade, 1, 5, 0, "SHADE ON|OFF [ka kd ks shininess]"},
    {"LIGHT", cmd_light, 5, 5, 0, "LIGHT <0|1> <dx> <dy> <dz> <intensity>"},
    {"CLIP", cmd_clip, 1, 7, 0, "CLIP <nx> <ny> <nz> <d> [RAMP <v0> <v1> | RAMP OFF] | CLIP OFF  (RAMP: the cut face in grey)"},
    {"STEREO", cmd_stereo, 1, 2, 0, "STEREO <degrees 0.1..30> PAIR|SIDE|ANAGLYPH | STEREO OFF"},
    {"BACKGROUND", cmd_background, 3, 3, 0, "BACKGROUND <r> <g> <b>  (0..1)"},
    {"QUALITY", cmd_quality, 1, 1, 0, "QUALITY <0.25..4>"},
    {"KERNEL", cmd_kernel, 1, 1, 0, "KERNEL GAUSS|BOX|TENT"},
    {"RENDERER", cmd_renderer, 1, 1, 0, "RENDERER SPLAT|SLICE"},
    {"WORKERS", cmd_workers, 1, 3, 0, "WORKERS <threads 1..64> [blocks_per_thread 1..64] [BALANCED|INTERLEAVED]"},
    {"FORMAT", cmd_format, 1, 4, 0, "FORMAT <rgb8|rgba8|gray8> [zlib|raw|jpeg] [level 0..9|quality 1..100] [delta]"},
    {"RENDER", cmd_render, 0, 1, D, "RENDER [LATEST]  (LATEST: answered OK skipped when another RENDER already waits)"},
    {"ANIMATE", cmd_animate, 2, 4, D, "ANIMATE <t0> <t1> [step] [fps]  (a STEP line and a FRAME per step; any line stops it)"},
    {"STOP", cmd_stop, 0, 0, 0, "STOP  (ends an ANIMATE after its current frame)"},
    {"SAVE", cmd_save, 1, 2, D, "SAVE <name.png|name.ppm> [REPLACE]"},
};

#undef P
#undef D

#define NCOMMANDS (sizeof command_table / sizeof command_table[0])

const command *commands_find(const char *name)
{
    for (size_t i = 0; i < NCOMMANDS; i++)
        if (strcasecmp(name, command_table[i].name) == 0)
            return &command_table[i];
    return NULL;
}

int cmd_help(conn *c, int argc, char **argv, sp_err *err)
{
    if (argc == 2) {
        const command *cmd = commands_find(argv[1]);
        if (!cmd)
            return sp_fail(err, SP_BAD_REQUEST, "HELP: unknown command '%.40s'", argv[1]);
        conn_line(c, "CMD %s %s", cmd->name, cmd->usage);
        conn_ok(c, "1");
        return 0;
    }
    for (size_t i = 0; i < NCOMMANDS; i++)
        conn_line(c, "CMD %s %s", command_table[i].name, command_table[i].usage);
    conn_ok(c, "%zu", NCOMMANDS);
    return 0;
}

void commands_dispatch(conn *c, char *line)
{
    char *words[PROTO_MAX_WORDS];
    int n = proto_tokenize(line, words, PROTO_MAX_WORDS);
    if (n == 0)
        return; /* empty lines are ignored */
    if (n == PROTO_BAD_QUOTE) {
        conn_err(c, SP_BAD_REQUEST, "bad quoted word (close it; only \\\" and \\\\ escapes)");
        return;
    }
    if (n < 0) {
        conn_err(c, SP_BAD_REQUEST, "too many words (limit %d)", PROTO_MAX_WORDS);
        return;
    }
    const command *cmd = commands_find(words[0]);
    if (!cmd) {
        conn_err(c, SP_BAD_REQUEST, "unknown command '%.40s' (HELP lists them)", words[0]);
        return;
    }
    if (c->srv->cfg.token[0] && !c->sess.authed && !(cmd->flags & CMD_PREAUTH)) {
        conn_err(c, SP_UNAUTHORIZED, "%s: authenticate first with AUTH <token>", cmd->name);
        return;
    }
    int nargs = n - 1;
    if (nargs < cmd->min_args || (cmd->max_args >= 0 && nargs > cmd->max_args)) {
        conn_err(c, SP_BAD_REQUEST, "%s: %s argument%s; usage: %s", cmd->name,
                 nargs < cmd->min_args ? "missing" : "too many",
                 nargs < cmd->min_args ? "(s)" : "s", cmd->usage);
        return;
    }
    if ((cmd->flags & CMD_NEEDS_DATASET) && !c->sess.ds) {
        conn_err(c, SP_CONFLICT, "%s: no dataset open (OPEN one first)", cmd->name);
        return;
    }
    sp_err err = {0};
    int rc = cmd->fn(c, n, words, &err);
    if (rc > 0)
        conn_err(c, rc, "%s", err.text[0] ? err.text : "error");
}
