#include "server/render/colormap.h"

#include <strings.h>

typedef struct preset {
    const char *name;
    int n;
    float p[6][4]; /* t, r, g, b */
} preset;

/* hot, cool and bone follow MATLAB's definitions (piecewise linear);
 * rainbow is the blue-cyan-green-yellow-red "jet"-like ramp without the
 * dark ends. */
static const preset presets[] = {
    {"gray", 2, {{0, 0, 0, 0}, {1, 1, 1, 1}}},
    {"hot", 4, {{0, 0.0416f, 0, 0}, {0.375f, 1, 0, 0}, {0.75f, 1, 1, 0}, {1, 1, 1, 1}}},
    {"cool", 2, {{0, 0, 1, 1}, {1, 1, 0, 1}}},
    {"rainbow", 5, {{0, 0, 0, 1}, {0.25f, 0, 1, 1}, {0.5f, 0, 1, 0}, {0.75f, 1, 1, 0}, {1, 1, 0, 0}}},
    {"bone", 4, {{0, 0, 0, 0}, {0.375f, 0.319f, 0.319f, 0.444f}, {0.75f, 0.652f, 0.777f, 0.777f},
                 {1, 1, 1, 1}}},
};

int colormap_preset(const char *name, float lo, float hi, tf_color_point *out, int max)
{
    for (unsigned i = 0; i < sizeof presets / sizeof presets[0]; i++) {
        const preset *pr = &presets[i];
        if (strcasecmp(name, pr->name) != 0)
            continue;
        int n = pr->n < max ? pr->n : max;
        for (int k = 0; k < n; k++) {
            out[k].v = lo + pr->p[k][0] * (hi - lo);
            out[k].r = pr->p[k][1];
            out[k].g = pr->p[k][2];
            out[k].b = pr->p[k][3];
        }
        return n;
    }
    return 0;
}

const char *colormap_preset_names(void) { return "gray|hot|cool|rainbow|bone"; }
