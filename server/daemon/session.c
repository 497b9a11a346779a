#include "server/daemon/session.h"

#include <stdlib.h>
#include <string.h>

#include "proto/frame.h"
#include "server/render/colormap.h"
#include "server/daemon/prefetch.h"
#include "server/daemon/server.h"
#include "server/data/vcache.h"

/* The classification and spacing defaults for a session without a volume:
 * a unit range, unit spacing. */
static void defaults_for(render_params *p, const volume *v)
{
    static const volume unit_volume = {.nx = 1, .ny = 1, .nz = 1, .min = 0.0f, .max = 1.0f,
                                       .spacing = {1, 1, 1}};
    render_params_default(p, v ? v : &unit_volume);
}

void session_init(session *s, struct server *srv)
{
    memset(s, 0, sizeof *s);
    s->var = -1;
    defaults_for(&s->rp, NULL);
    s->rp.decomp.workers = srv->cfg.threads;
    strcpy(s->colormap, "gray");
    s->pixfmt = PIX_RGB8;
    s->encoding = ENC_ZLIB;
    s->level = 1; /* a fast level: frames are mostly flat, level 1 gets most of the gain */
    s->quality = 75;
    s->ref.budget = srv->cache;
}

void session_selection(const session *s, ds_selection *sel)
{
    memset(sel, 0, sizeof *sel);
    memcpy(sel->flip, s->flip, sizeof sel->flip);
    if (s->ds && s->var >= 0 && s->dim_index) {
        const ds_var *v = &s->ds->vars[s->var];
        for (int p = 0; p < v->ndims; p++)
            if (dataset_is_extra(v, p))
                sel->extra[p] = s->dim_index[v->dimids[p]];
    }
    sel->stride = s->vol && s->vol->stride > 1 ? s->vol->stride : 1;
}

int session_voxels(const session *s, vcache *cache, const volume **out, volume **held,
                   sp_err *err)
{
    *held = NULL;
    *out = s->vol;
    if (!s->vol || volume_has_voxels(s->vol))
        return 0;
    ds_selection sel;
    session_selection(s, &sel);
    sel.voxels_here = true;
    int rc = dataset_load_sel(s->ds, s->var, s->t, &sel, cache, held, err);
    if (rc)
        return rc;
    *out = *held;
    return 0;
}

frame_format session_frame_format(session *s)
{
    return (frame_format){.pixfmt = s->pixfmt,
                          .encoding = s->encoding,
                          .level = s->level,
                          .quality = s->quality,
                          .delta = s->delta,
                          .ref = &s->ref};
}

void session_stop_prefetch(session *s)
{
    prefetch_free(s->prefetch);
    s->prefetch = NULL;
}

void session_clear(session *s, struct server *srv)
{
    session_stop_prefetch(s);
    if (s->vol)
        vcache_release(srv->cache, s->vol);
    s->vol = NULL;
    if (s->ds)
        dataset_close(s->ds);
    s->ds = NULL;
    free(s->dim_index);
    s->dim_index = NULL;
    frame_ref_drop(&s->ref);
}

void session_reset_view(session *s)
{
    /* RESET is about the picture: the decomposition (WORKERS) stays. */
    decomp_params decomp = s->rp.decomp;
    defaults_for(&s->rp, s->vol);
    s->rp.decomp = decomp;
    s->spacing_user = false;
    s->light_user[0] = s->light_user[1] = false;
    strcpy(s->colormap, "gray");
}

void session_reset_classification(session *s)
{
    render_params d;
    defaults_for(&d, s->vol);
    memcpy(s->rp.tf.alpha, d.tf.alpha, sizeof d.tf.alpha);
    s->rp.tf.nalpha = d.tf.nalpha;
    s->rp.tf.iso_on = false;
    s->rp.tf.iso_value = d.tf.iso_value;
    s->rp.tf.iso_width = d.tf.iso_width;
    s->rp.tf.iso_opacity = d.tf.iso_opacity;
    if (!s->spacing_user)
        memcpy(s->rp.view.spacing, d.view.spacing, sizeof d.view.spacing);
    /* A preset colour band follows the new variable's range; custom
     * control points (in the old variable's units) are replaced by gray. */
    if (strcmp(s->colormap, "custom") == 0)
        strcpy(s->colormap, "gray");
    float lo = s->vol ? s->vol->min : 0.0f, hi = s->vol ? s->vol->max : 1.0f;
    s->rp.tf.ncolor = colormap_preset(s->colormap, lo, hi, s->rp.tf.color, TF_MAX_POINTS);
}
