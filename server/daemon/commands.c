/* The command table and dispatch.  Adding a command = a row in
 * proto/vocab.c (name, arity, flags, usage), a handler here, and the
 * handler in the cmd_*.c file of its concern. */
#include "server/daemon/commands.h"

#include <stdio.h>

static const cmd_handler handlers[VC_NCOMMANDS] = {
    /* Session and metadata */
    [VC_HELP] = cmd_help,
    [VC_PING] = cmd_ping,
    [VC_VERSION] = cmd_version,
    [VC_AUTH] = cmd_auth,
    [VC_LIST] = cmd_list,
    [VC_OPEN] = cmd_open,
    [VC_INFO] = cmd_info,
    [VC_DIMS] = cmd_dims,
    [VC_VARS] = cmd_vars,
    [VC_ATTRS] = cmd_attrs,
    [VC_VAR] = cmd_var,
    [VC_TIME] = cmd_time,
    [VC_INDEX] = cmd_index,
    [VC_FLIP] = cmd_flip,
    [VC_RANGE] = cmd_range,
    [VC_HISTOGRAM] = cmd_histogram,
    [VC_PROBE] = cmd_probe,
    [VC_STATS] = cmd_stats,
    [VC_STATE] = cmd_state,
    [VC_QUIT] = cmd_quit,
    /* View, classification, rendering */
    [VC_SIZE] = cmd_size,
    [VC_VIEW] = cmd_view,
    [VC_ZOOM] = cmd_zoom,
    [VC_PAN] = cmd_pan,
    [VC_RESET] = cmd_reset,
    [VC_SPACING] = cmd_spacing,
    [VC_COLORMAP] = cmd_colormap,
    [VC_OPACITY] = cmd_opacity,
    [VC_ISO] = cmd_iso,
    [VC_SHADE] = cmd_shade,
    [VC_LIGHT] = cmd_light,
    [VC_CLIP] = cmd_clip,
    [VC_STEREO] = cmd_stereo,
    [VC_BACKGROUND] = cmd_background,
    [VC_QUALITY] = cmd_quality,
    [VC_KERNEL] = cmd_kernel,
    [VC_RENDERER] = cmd_renderer,
    [VC_WORKERS] = cmd_workers,
    [VC_FORMAT] = cmd_format,
    [VC_RENDER] = cmd_render,
    [VC_ANIMATE] = cmd_animate,
    [VC_STOP] = cmd_stop,
    [VC_SAVE] = cmd_save,
};

cmd_handler commands_handler(int id)
{
    return id >= 0 && id < VC_NCOMMANDS ? handlers[id] : NULL;
}

int cmd_help(conn *c, int argc, char **argv, sp_err *err)
{
    if (argc == 2) {
        const vocab_command *cmd = vocab_find(argv[1]);
        if (!cmd)
            return sp_fail(err, SP_BAD_REQUEST, "HELP: unknown command '%.40s'", argv[1]);
        conn_line(c, "CMD %s %s", cmd->name, cmd->usage);
        conn_ok(c, "1");
        return 0;
    }
    for (int i = 0; i < VC_NCOMMANDS; i++)
        conn_line(c, "CMD %s %s", vocab_commands[i].name, vocab_commands[i].usage);
    conn_ok(c, "%d", VC_NCOMMANDS);
    return 0;
}

void commands_dispatch(conn *c, char *line)
{
    vocab_request rq;
    int st = vocab_parse(line, &rq);
    const vocab_command *cmd = rq.cmd;
    switch (st) {
    case VOCAB_EMPTY:
        return; /* empty lines are ignored */
    case VOCAB_BAD_QUOTE:
        conn_err(c, SP_BAD_REQUEST, "bad quoted word (close it; only \\\" and \\\\ escapes)");
        return;
    case VOCAB_TOO_MANY_WORDS:
        conn_err(c, SP_BAD_REQUEST, "too many words (limit %d)", PROTO_MAX_WORDS);
        return;
    case VOCAB_UNKNOWN:
        conn_err(c, SP_BAD_REQUEST, "unknown command '%.40s' (HELP lists them)", rq.argv[0]);
        return;
    }
    /* Before the arity: until AUTH succeeds every command but the
     * pre-auth ones answers ERR 401 (docs/protocol.md AUTH). */
    if (c->srv->cfg.token[0] && !c->sess.authed && !(cmd->flags & VOCAB_PREAUTH)) {
        conn_err(c, SP_UNAUTHORIZED, "%s: authenticate first with AUTH <token>", cmd->name);
        return;
    }
    if (st == VOCAB_BAD_ARITY) {
        int nargs = rq.argc - 1;
        conn_err(c, SP_BAD_REQUEST, "%s: %s argument%s; usage: %s", cmd->name,
                 nargs < cmd->min_args ? "missing" : "too many",
                 nargs < cmd->min_args ? "(s)" : "s", cmd->usage);
        return;
    }
    if ((cmd->flags & VOCAB_NEEDS_DATASET) && !c->sess.ds) {
        conn_err(c, SP_CONFLICT, "%s: no dataset open (OPEN one first)", cmd->name);
        return;
    }
    sp_err err = {0};
    int rc = handlers[vocab_id(cmd)](c, rq.argc, rq.argv, &err);
    if (rc > 0)
        conn_err(c, rc, "%s", err.text[0] ? err.text : "error");
}
