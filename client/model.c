#include "client/model.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "client/config.h"
#include "proto/frame.h"
#include "proto/tokenize.h"

const char *const cmap_names[NPRESETS] = {"gray", "hot", "cool", "rainbow", "bone"};

/* server/render/colormap.c's presets on t in [0,1]: t r g b. */
static const struct {
    int n;
    double p[5][4];
} presets[NPRESETS] = {
    {2, {{0, 0, 0, 0}, {1, 1, 1, 1}}},
    {4, {{0, 0.0416, 0, 0}, {0.375, 1, 0, 0}, {0.75, 1, 1, 0}, {1, 1, 1, 1}}},
    {2, {{0, 0, 1, 1}, {1, 1, 0, 1}}},
    {5, {{0, 0, 0, 1}, {0.25, 0, 1, 1}, {0.5, 0, 1, 0}, {0.75, 1, 1, 0}, {1, 1, 0, 0}}},
    {4, {{0, 0, 0, 0}, {0.375, 0.319, 0.319, 0.444}, {0.75, 0.652, 0.777, 0.777}, {1, 1, 1, 1}}},
};

void model_reset_view(model *m)
{
    m->azimuth = m->elevation = m->roll = 0;
    m->zoom = 1;
}

void model_defaults(model *m)
{
    memset(m, 0, sizeof *m);
    m->colormap = CMAP_GRAY;
    m->iso_width = 1;
    m->iso_opacity = 0.8;
    m->shade_on = true;
    /* Two lights on opposite sides: key light from the upper left front,
     * a weaker fill light exactly opposite. */
    m->light[0] = (sv_light){-45, 30, 0.8};
    m->light[1] = (sv_light){135, -30, 0.4};
    m->renderer = REN_SPLAT;
    m->kernel = KER_GAUSS;
    m->quality = 1;
    model_reset_view(m);
    m->width = m->height = 512;
    m->pixfmt = PIX_RGB8;
    m->zlevel = 1; /* loopback and LANs: speed over the last 10% of bytes */
    m->exag = 1;
    m->stereo_deg = 4;
}

void alpha_default(alpha_band *b, double lo, double hi)
{
    double r = hi > lo ? hi - lo : 1;
    b->n = 3;
    b->v[0] = lo;
    b->a[0] = 0;
    b->v[1] = lo + 0.3 * r;
    b->a[1] = 0;
    b->v[2] = lo + r;
    b->a[2] = 0.3;
}

int alpha_insert(alpha_band *b, double v, double a)
{
    if (b->n >= ALPHA_MAX_POINTS)
        return -1;
    int i = 0;
    while (i < b->n && b->v[i] < v)
        i++;
    memmove(&b->v[i + 1], &b->v[i], sizeof(double) * (size_t)(b->n - i));
    memmove(&b->a[i + 1], &b->a[i], sizeof(double) * (size_t)(b->n - i));
    b->v[i] = v;
    b->a[i] = a;
    b->n++;
    return i;
}

void alpha_delete(alpha_band *b, int i)
{
    if (i < 0 || i >= b->n)
        return;
    memmove(&b->v[i], &b->v[i + 1], sizeof(double) * (size_t)(b->n - i - 1));
    memmove(&b->a[i], &b->a[i + 1], sizeof(double) * (size_t)(b->n - i - 1));
    b->n--;
}

double model_drag_quality(const model *m)
{
    double q = m->quality * SV_DRAG_QUALITY_FACTOR;
    return q < 0.25 ? 0.25 : q;
}

void model_colour_at(const model *m, double x, double lo, double hi, double rgb[3])
{
    double pts[COLOR_MAX_POINTS][4] = {{0}};
    int n;
    if (m->colormap == CMAP_CUSTOM && m->ncolor > 0) {
        n = m->ncolor;
        memcpy(pts, m->color, sizeof(double) * 4 * (size_t)n);
    } else {
        int c = m->colormap >= 0 && m->colormap < NPRESETS ? m->colormap : 0;
        n = presets[c].n;
        for (int i = 0; i < n; i++) {
            pts[i][0] = lo + presets[c].p[i][0] * (hi - lo);
            for (int k = 1; k < 4; k++)
                pts[i][k] = presets[c].p[i][k];
        }
    }
    if (x <= pts[0][0] || n == 1) {
        memcpy(rgb, &pts[0][1], sizeof(double) * 3);
        return;
    }
    for (int i = 1; i < n; i++)
        if (x <= pts[i][0]) {
            double span = pts[i][0] - pts[i - 1][0];
            double f = span > 0 ? (x - pts[i - 1][0]) / span : 1;
            for (int k = 0; k < 3; k++)
                rgb[k] = pts[i - 1][k + 1] + f * (pts[i][k + 1] - pts[i - 1][k + 1]);
            return;
        }
    memcpy(rgb, &pts[n - 1][1], sizeof(double) * 3);
}

/* Light direction in view space (x right, y up, z toward the viewer). */
static void light_dir(const sv_light *l, double d[3])
{
    double az = l->azimuth * M_PI / 180, el = l->elevation * M_PI / 180;
    d[0] = cos(el) * sin(az);
    d[1] = sin(el);
    d[2] = cos(el) * cos(az);
}

/* Appends printf output to buf at *pos; false when it does not fit. */
static bool append(char *buf, size_t n, size_t *pos, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
static bool append(char *buf, size_t n, size_t *pos, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    int k = vsnprintf(buf + *pos, n - *pos, fmt, ap);
    va_end(ap);
    if (k < 0 || (size_t)k >= n - *pos)
        return false;
    *pos += (size_t)k;
    return true;
}

bool model_format(const model *m, int ch, bool dragging, char *buf, size_t n)
{
    size_t pos = 0;
    buf[0] = '\0';
    switch (ch) {
    case CH_FORMAT:
        /* JPEG while the camera moves, lossless (delta when the server
         * has it) otherwise: docs/protocol.md FORMAT, "Delta frames". */
        if (m->jpeg_now && m->jpeg_quality > 0 && m->pixfmt != PIX_RGBA8)
            return append(buf, n, &pos, "FORMAT %s jpeg %d", frame_pixfmt_name(m->pixfmt),
                          m->jpeg_quality);
        return append(buf, n, &pos, "FORMAT %s zlib %d%s", frame_pixfmt_name(m->pixfmt),
                      (int)lround(m->zlevel), m->delta ? " delta" : "");
    case CH_CLIP: {
        if (!m->clip_on)
            return append(buf, n, &pos, "CLIP OFF");
        int nv[3] = {0, 0, 0};
        int k = m->clip_axis >= 0 && m->clip_axis < 3 ? m->clip_axis : 0;
        nv[k] = m->clip_flip ? -1 : 1;
        double d = m->clip_flip ? -m->clip_pos : m->clip_pos;
        if (!append(buf, n, &pos, "CLIP %d %d %d %.6g", nv[0], nv[1], nv[2], d == 0 ? 0.0 : d))
            return false;
        return !m->clip_ramp || append(buf, n, &pos, " RAMP %.6g %.6g", m->ramp_v0, m->ramp_v1);
    }
    case CH_STEREO:
        if (!m->stereo_on)
            return append(buf, n, &pos, "STEREO OFF");
        return append(buf, n, &pos, "STEREO %.3g ANAGLYPH", m->stereo_deg);
    case CH_SIZE:
        return append(buf, n, &pos, "SIZE %d %d", m->width, m->height);
    case CH_OPEN:
        return m->open[0] && append(buf, n, &pos, "%s", m->open);
    case CH_VAR:
        return m->var[0] && append(buf, n, &pos, "VAR %s", m->var);
    case CH_TIME:
        return append(buf, n, &pos, "TIME %ld", lround(m->time));
    case CH_COLORMAP:
        if (m->colormap != CMAP_CUSTOM && m->range_all && m->range_hi > m->range_lo) {
            /* The preset over the series' range (RANGE ALL), as points. */
            int c = m->colormap >= 0 && m->colormap < NPRESETS ? m->colormap : 0;
            if (!append(buf, n, &pos, "COLORMAP"))
                return false;
            for (int i = 0; i < presets[c].n; i++)
                if (!append(buf, n, &pos, " %.9g %.4g %.4g %.4g",
                            m->range_lo + presets[c].p[i][0] * (m->range_hi - m->range_lo),
                            presets[c].p[i][1], presets[c].p[i][2], presets[c].p[i][3]))
                    return false;
            return true;
        }
        if (m->colormap != CMAP_CUSTOM)
            return append(buf, n, &pos, "COLORMAP %s", cmap_names[m->colormap]);
        if (!append(buf, n, &pos, "COLORMAP"))
            return false;
        for (int i = 0; i < m->ncolor; i++)
            if (!append(buf, n, &pos, " %.6g %.4g %.4g %.4g", m->color[i][0], m->color[i][1],
                        m->color[i][2], m->color[i][3]))
                return false;
        return m->ncolor > 0;
    case CH_OPACITY:
        if (m->alpha.n == 0 || !append(buf, n, &pos, "OPACITY"))
            return false;
        for (int i = 0; i < m->alpha.n; i++)
            if (!append(buf, n, &pos, " %.6g %.4g", m->alpha.v[i], m->alpha.a[i]))
                return false;
        return true;
    case CH_ISO:
        if (!m->iso_on)
            return append(buf, n, &pos, "ISO OFF");
        return append(buf, n, &pos, "ISO %.6g %.6g %.4g", m->iso_value, m->iso_width,
                      m->iso_opacity);
    case CH_SHADE:
        if (!append(buf, n, &pos, "SHADE %s", m->shade_on ? "ON" : "OFF"))
            return false;
        return !m->shade_coeffs || append(buf, n, &pos, " %.4g %.4g %.4g %.4g", m->ka, m->kd,
                                          m->ks, m->shininess);
    case CH_LIGHT0:
    case CH_LIGHT1: {
        int i = ch - CH_LIGHT0;
        double d[3];
        light_dir(&m->light[i], d);
        return append(buf, n, &pos, "LIGHT %d %.4f %.4f %.4f %.3g", i, d[0], d[1], d[2],
                      m->light[i].intensity);
    }
    case CH_RENDERER:
        return append(buf, n, &pos, "RENDERER %s", m->renderer == REN_SLICE ? "SLICE" : "SPLAT");
    case CH_KERNEL:
        return append(buf, n, &pos, "KERNEL %s",
                      m->kernel == KER_BOX ? "BOX" : m->kernel == KER_TENT ? "TENT" : "GAUSS");
    case CH_WORKERS: {
        long w = lround(m->workers);
        if (w < 1)
            return false;
        if (m->blocks > 0)
            return append(buf, n, &pos, "WORKERS %ld %d", w, m->blocks);
        return append(buf, n, &pos, "WORKERS %ld", w);
    }
    case CH_QUALITY:
        return append(buf, n, &pos, "QUALITY %.3g", dragging ? model_drag_quality(m) : m->quality);
    case CH_VIEW:
        if (m->roll != 0)
            return append(buf, n, &pos, "VIEW %.2f %.2f %.2f", m->azimuth, m->elevation, m->roll);
        return append(buf, n, &pos, "VIEW %.2f %.2f", m->azimuth, m->elevation);
    case CH_ZOOM:
        return append(buf, n, &pos, "ZOOM %.4g", m->zoom);
    case CH_FLIPX:
    case CH_FLIPY:
    case CH_FLIPZ:
        return append(buf, n, &pos, "FLIP %c %s", "xyz"[ch - CH_FLIPX],
                      m->flip[ch - CH_FLIPX] ? "ON" : "OFF");
    case CH_SPACING:
        /* Nothing until the server said what the spacing is (the file's
         * coordinates or the geographic default, docs/protocol.md). */
        return m->have_spacing && append(buf, n, &pos, "SPACING %.9g %.9g %.9g", m->spacing[0],
                                         m->spacing[1], m->spacing[2] * m->exag);
    }
    return false;
}

static bool num(const char *w, double *out) { return proto_parse_double(w, out); }

static int find_name(const char *w, const char *const *names, int n)
{
    for (int i = 0; i < n; i++)
        if (strcasecmp(w, names[i]) == 0)
            return i;
    return -1;
}

long long model_apply(model *m, const char *line)
{
    char copy[PROTO_MAX_LINE + 1];
    char *w[PROTO_MAX_WORDS];
    snprintf(copy, sizeof copy, "%s", line);
    int nw = proto_tokenize(copy, w, PROTO_MAX_WORDS);
    if (nw <= 0)
        return 0;
    const char *c = w[0];
    double x[8];
    if (!strcasecmp(c, "OPEN")) {
        if (nw < 2)
            return -1;
        size_t pos = 0;
        m->open[0] = '\0';
        append(m->open, sizeof m->open, &pos, "OPEN");
        for (int i = 1; i < nw; i++) {
            /* back to one protocol word each (a quoted path stays quoted) */
            char word[2 * 1024 + 3];
            if (!proto_quote_word(w[i], word, sizeof word))
                return -1;
            append(m->open, sizeof m->open, &pos, " %s", word);
        }
        m->var[0] = '\0';
        m->time = 0;
        /* A new file starts unflipped, at index 0, at its own spacing. */
        memset(m->flip, 0, sizeof m->flip);
        m->nextra = 0;
        m->extra_sel = 0;
        m->have_spacing = false;
        m->exag = 1;
        return CHBIT(CH_OPEN) | CHBIT(CH_VAR) | CHBIT(CH_TIME) | CHBIT(CH_FLIPX) |
               CHBIT(CH_FLIPY) | CHBIT(CH_FLIPZ);
    }
    if (!strcasecmp(c, "VAR")) {
        if (nw != 2 || strlen(w[1]) >= sizeof m->var)
            return -1;
        snprintf(m->var, sizeof m->var, "%s", w[1]);
        m->time = 0;
        return CHBIT(CH_VAR);
    }
    if (!strcasecmp(c, "TIME")) {
        long t;
        if (nw != 2 || !proto_parse_long(w[1], &t) || t < 0)
            return -1;
        m->time = (double)t;
        return CHBIT(CH_TIME);
    }
    if (!strcasecmp(c, "VIEW")) {
        if ((nw != 3 && nw != 4) || !num(w[1], &x[0]) || !num(w[2], &x[1]) ||
            (nw == 4 && !num(w[3], &x[2])))
            return -1;
        m->azimuth = x[0];
        m->elevation = x[1];
        m->roll = nw == 4 ? x[2] : 0;
        return CHBIT(CH_VIEW);
    }
    if (!strcasecmp(c, "ZOOM")) {
        if (nw != 2 || !num(w[1], &x[0]) || x[0] <= 0)
            return -1;
        m->zoom = x[0];
        return CHBIT(CH_ZOOM);
    }
    if (!strcasecmp(c, "COLORMAP")) {
        if (nw == 2) {
            int k = find_name(w[1], cmap_names, NPRESETS);
            if (k < 0)
                return -1;
            m->colormap = k;
            return CHBIT(CH_COLORMAP);
        }
        if (nw < 5 || (nw - 1) % 4 != 0 || (nw - 1) / 4 > COLOR_MAX_POINTS)
            return -1;
        double pts[COLOR_MAX_POINTS][4];
        for (int i = 1; i < nw; i++)
            if (!num(w[i], &pts[(i - 1) / 4][(i - 1) % 4]))
                return -1;
        m->ncolor = (nw - 1) / 4;
        memcpy(m->color, pts, sizeof(double) * 4 * (size_t)m->ncolor);
        m->colormap = CMAP_CUSTOM;
        return CHBIT(CH_COLORMAP);
    }
    if (!strcasecmp(c, "OPACITY")) {
        if (nw < 3 || (nw - 1) % 2 != 0 || (nw - 1) / 2 > ALPHA_MAX_POINTS)
            return -1;
        alpha_band b = {.n = (nw - 1) / 2};
        for (int i = 0; i < b.n; i++)
            if (!num(w[1 + 2 * i], &b.v[i]) || !num(w[2 + 2 * i], &b.a[i]))
                return -1;
        m->alpha = b;
        return CHBIT(CH_OPACITY);
    }
    if (!strcasecmp(c, "ISO")) {
        if (nw == 2 && !strcasecmp(w[1], "OFF")) {
            m->iso_on = false;
            return CHBIT(CH_ISO);
        }
        if (nw != 4 || !num(w[1], &x[0]) || !num(w[2], &x[1]) || !num(w[3], &x[2]))
            return -1;
        m->iso_on = true;
        m->iso_value = x[0];
        m->iso_width = x[1];
        m->iso_opacity = x[2];
        return CHBIT(CH_ISO);
    }
    if (!strcasecmp(c, "SHADE")) {
        if (nw < 2 || (strcasecmp(w[1], "ON") && strcasecmp(w[1], "OFF")))
            return -1;
        if (nw == 6) {
            for (int i = 0; i < 4; i++)
                if (!num(w[2 + i], &x[i]))
                    return -1;
            m->shade_coeffs = true;
            m->ka = x[0];
            m->kd = x[1];
            m->ks = x[2];
            m->shininess = x[3];
        } else if (nw != 2) {
            return -1;
        }
        m->shade_on = !strcasecmp(w[1], "ON");
        return CHBIT(CH_SHADE);
    }
    if (!strcasecmp(c, "LIGHT")) {
        long i;
        if (nw != 6 || !proto_parse_long(w[1], &i) || i < 0 || i > 1)
            return -1;
        for (int k = 0; k < 4; k++)
            if (!num(w[2 + k], &x[k]))
                return -1;
        if (x[0] == 0 && x[1] == 0 && x[2] == 0)
            return -1;
        m->light[i].azimuth = atan2(x[0], x[2]) * 180 / M_PI;
        m->light[i].elevation = atan2(x[1], hypot(x[0], x[2])) * 180 / M_PI;
        m->light[i].intensity = x[3];
        return CHBIT(CH_LIGHT0 + (int)i);
    }
    if (!strcasecmp(c, "RENDERER")) {
        static const char *const names[] = {"SPLAT", "SLICE"};
        int k = nw == 2 ? find_name(w[1], names, 2) : -1;
        if (k < 0)
            return -1;
        m->renderer = k;
        return CHBIT(CH_RENDERER);
    }
    if (!strcasecmp(c, "KERNEL")) {
        static const char *const names[] = {"GAUSS", "BOX", "TENT"};
        int k = nw == 2 ? find_name(w[1], names, 3) : -1;
        if (k < 0)
            return -1;
        m->kernel = k;
        return CHBIT(CH_KERNEL);
    }
    if (!strcasecmp(c, "WORKERS")) {
        long t, b = 0;
        if ((nw != 2 && nw != 3) || !proto_parse_long(w[1], &t) || t < 1 ||
            (nw == 3 && (!proto_parse_long(w[2], &b) || b < 1)))
            return -1;
        m->workers = (double)t;
        m->blocks = (int)b;
        return CHBIT(CH_WORKERS);
    }
    if (!strcasecmp(c, "QUALITY")) {
        if (nw != 2 || !num(w[1], &x[0]))
            return -1;
        m->quality = x[0];
        return CHBIT(CH_QUALITY);
    }
    if (!strcasecmp(c, "FORMAT")) {
        int pf = nw >= 2 ? frame_pixfmt_parse(w[1]) : -1;
        if (nw == 5 && !strcasecmp(w[4], "delta"))
            nw = 4; /* delta is the client's own choice (m->delta) */
        if (pf < 0 || nw > 4 || (nw >= 3 && strcasecmp(w[2], "zlib")) ||
            (nw == 4 && !num(w[3], &x[0])))
            return 0; /* raw, jpeg or odd formats: sent as they are, the client decodes any */
        m->pixfmt = pf;
        if (nw == 4)
            m->zlevel = x[0];
        return CHBIT(CH_FORMAT);
    }
    if (!strcasecmp(c, "FLIP")) {
        static const char *const axes[] = {"x", "y", "z"};
        int axis = nw == 3 ? find_name(w[1], axes, 3) : -1;
        if (axis < 0 || (strcasecmp(w[2], "ON") && strcasecmp(w[2], "OFF")))
            return -1;
        m->flip[axis] = !strcasecmp(w[2], "ON");
        return CHBIT(CH_FLIPX + axis);
    }
    if (!strcasecmp(c, "RESET")) {
        model_reset_view(m);
        return (long long)APPLY_RESET | CH_VIEW_BITS;
    }
    return 0;
}
