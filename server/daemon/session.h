/* A connection's session: what it has open and its view, classification and
 * output state.  Belongs to one connection; touched only on the loop thread,
 * except that a job in flight may read it (the connection processes no
 * command while its job runs, so nothing changes under the job). */
#ifndef SPLATD_SESSION_H
#define SPLATD_SESSION_H

#include <stdbool.h>
#include <stdint.h>

#include "server/data/dataset.h"
#include "server/daemon/encode.h"
#include "server/render/render.h"
#include "server/data/volume.h"

enum stereo_mode { STEREO_OFF = 0, STEREO_PAIR, STEREO_SIDE, STEREO_ANAGLYPH };

typedef struct session {
    bool authed;
    dataset *ds;              /* NULL until OPEN */
    int var;                  /* index into ds->vars, -1 if none renderable */
    size_t t;                 /* time index */
    volume *vol;              /* current decoded volume (one cache reference) */
    render_params rp;         /* view + classification */
    char colormap[32];        /* preset name, or "custom" for control points */
    bool spacing_user;        /* SPACING given: keep it across VAR/TIME */
    bool flip[3];             /* FLIP x/y/z toggles, on top of the file's orientation */
    uint64_t *dim_index;      /* INDEX: per dataset dimension, the extra index (0s), or NULL */
    bool full;                /* VAR ... FULL: the whole variable, never a preview */
    struct prefetch *prefetch; /* reading ahead in time (prefetch.h), NULL until TIME moves */
    struct animation *anim;   /* ANIMATE in progress (cmd_animate.c), else NULL */
    double last_wait_for_data_ms; /* the last ANIMATE frame's wait for its step's volume */
    /* LIGHT and CLIP store normalised vectors; the words as given are kept
     * so that STATE can print a command that stores exactly the same
     * (normalising a normalised vector may change its last bit). */
    bool light_user[2];       /* LIGHT i given since the last RESET */
    double light_in[2][3];    /* its direction as given */
    double clip_in[4];        /* CLIP nx ny nz d as given (when rp.clip.on) */
    int pixfmt, encoding, level;   /* FORMAT (level: zlib's, also of raw and delta) */
    int quality;              /* FORMAT ... jpeg <quality> */
    bool delta;               /* FORMAT ... delta */
    /* The delta reference (server/daemon/encode.h): the last lossless frame sent
     * with delta on, charged to the memory budget.  Written by the
     * connection's render job (one at a time), dropped by FORMAT and
     * session_clear. */
    frame_ref ref;
    int stereo;               /* STEREO_OFF, STEREO_PAIR, STEREO_SIDE, STEREO_ANAGLYPH */
    double stereo_deg;        /* eye separation, degrees (the eyes turn by -/+ half of it) */
    unsigned long frame_id;
    /* last frame, for STATS */
    uint64_t frames;
    uint64_t frames_skipped;      /* RENDER LATEST superseded by a later RENDER */
    render_stats last;
    double last_render_ms, last_encode_ms;
    double last_queue_ms;     /* waiting for a thread and for turns (fair_gate.h) */
    size_t last_frame_raw, last_frame_bytes;
    uint64_t bytes_sent;
} session;

struct server;
void session_init(session *s, struct server *srv);
/* Releases dataset and volume. */
/* The selection the session's volume was loaded with (FLIP toggles, INDEX
 * indices by position of the variable, the preview's stride): what a load
 * of another step of the same variable uses. */
void session_selection(const session *s, ds_selection *sel);
/* The session's volume with its voxels, for a job that reads them (on
 * its thread): s->vol when it has them, else, when the MPI ranks hold
 * them and rank 0 the header only (docs/parallel.md, "Rank 0 holds only
 * its slabs"), the whole read here now through the cache.  *held: what
 * to vcache_release afterwards (NULL: nothing).  Errors: the load's. */
int session_voxels(const session *s, struct vcache *cache, const volume **out, volume **held,
                   sp_err *err);
/* The format the session's frames go out in (FORMAT), with its delta
 * reference: what a RENDER or ANIMATE job encodes with. */
frame_format session_frame_format(session *s);
/* Stops reading ahead (a new file, variable or selection). */
void session_stop_prefetch(session *s);
void session_clear(session *s, struct server *srv);
/* Resets the whole view/classification to defaults for the current volume. */
void session_reset_view(session *s);
/* Resets classification (colour/alpha bands, ISO) and, unless SPACING was
 * set by the user, spacing, for a newly selected variable. */
void session_reset_classification(session *s);

#endif
