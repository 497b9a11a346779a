#include "server/render/colormap.h"

#include "proto/vocab.h"

/* The presets' names and points are the protocol's (proto/vocab.c), so the
 * client draws the same colours it asks for. */
int colormap_preset(const char *name, float lo, float hi, tf_color_point *out, int max)
{
    int i = vocab_lookup(&vocab_colormaps, name);
    if (i < 0)
        return 0;
    const vocab_cmap_preset *pr = &vocab_cmap_presets[i];
    int n = pr->n < max ? pr->n : max;
    for (int k = 0; k < n; k++) {
        out[k].v = lo + pr->p[k][0] * (hi - lo);
        out[k].r = pr->p[k][1];
        out[k].g = pr->p[k][2];
        out[k].b = pr->p[k][3];
    }
    return n;
}
