#include "client/model.h"

#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "client/config.h"
#include "proto/frame.h"
#include "proto/tokenize.h"
#include "proto/vocab.h"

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
        const vocab_cmap_preset *pr = &vocab_cmap_presets[c];
        n = pr->n;
        for (int i = 0; i < n; i++) {
            pts[i][0] = lo + pr->p[i][0] * (hi - lo);
            for (int k = 1; k < 4; k++)
                pts[i][k] = pr->p[i][k];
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
        int k = m->clip_axis >= 0 && m->clip_axis < 3 ? m->clip_axis : 0;
        if (m->clip_tilt[0] == 0 && m->clip_tilt[1] == 0) {
            int nv[3] = {0, 0, 0};
            nv[k] = m->clip_flip ? -1 : 1;
            double d = m->clip_flip ? -m->clip_pos : m->clip_pos;
            if (!append(buf, n, &pos, "CLIP %d %d %d %.6g", nv[0], nv[1], nv[2], d == 0 ? 0.0 : d))
                return false;
        } else {
            /* n = e_k + tan(a) e_k+1 + tan(b) e_k+2, normalised, through
             * p0 = the centre with p0[k] = clip_pos: d = n.p0. */
            const double deg = 3.14159265358979323846 / 180.0;
            double nv[3] = {0, 0, 0}, p0[3];
            nv[k] = 1;
            nv[(k + 1) % 3] = tan(m->clip_tilt[0] * deg);
            nv[(k + 2) % 3] = tan(m->clip_tilt[1] * deg);
            double len = sqrt(nv[0] * nv[0] + nv[1] * nv[1] + nv[2] * nv[2]);
            double d = 0;
            for (int i = 0; i < 3; i++) {
                nv[i] = (m->clip_flip ? -nv[i] : nv[i]) / len;
                p0[i] = i == k ? m->clip_pos : m->clip_centre[i];
                d += nv[i] * p0[i];
            }
            for (int i = 0; i < 3; i++)
                nv[i] = nv[i] == 0 ? 0.0 : nv[i]; /* never "-0" */
            if (!append(buf, n, &pos, "CLIP %.6g %.6g %.6g %.6g", nv[0], nv[1], nv[2],
                        d == 0 ? 0.0 : d))
                return false;
        }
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
            const vocab_cmap_preset *pr = &vocab_cmap_presets[c];
            if (!append(buf, n, &pos, "COLORMAP"))
                return false;
            for (int i = 0; i < pr->n; i++)
                if (!append(buf, n, &pos, " %.9g %.4g %.4g %.4g",
                            m->range_lo + pr->p[i][0] * (m->range_hi - m->range_lo),
                            (double)pr->p[i][1], (double)pr->p[i][2], (double)pr->p[i][3]))
                    return false;
            return true;
        }
        if (m->colormap != CMAP_CUSTOM)
            return append(buf, n, &pos, "COLORMAP %s", vocab_colormaps.names[m->colormap]);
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
        return append(buf, n, &pos, "RENDERER %s",
                      vocab_renderers.names[m->renderer == REN_SLICE ? REN_SLICE : REN_SPLAT]);
    case CH_KERNEL:
        return append(buf, n, &pos, "KERNEL %s",
                      vocab_kernels.names[m->kernel >= 0 && m->kernel < vocab_kernels.n ? m->kernel
                                                                                      : KER_GAUSS]);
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

/* model_apply: the line is parsed once by the vocabulary (vocab_parse: the
 * command, its arity), then one function per modeled command reads its
 * arguments against the vocabulary's names and limits.  Each parses into
 * locals and stores only when every argument is good. */

typedef long long (*apply_fn)(model *m, int argc, char **argv);

/* A number in lo..hi, as the server's arg_double reads it. */
static bool num_in(const char *w, double lo, double hi, double *out)
{
    double v;
    if (!proto_parse_double(w, &v) || v < lo || v > hi)
        return false;
    *out = v;
    return true;
}

static bool long_in(const char *w, long lo, long hi, long *out)
{
    long v;
    if (!proto_parse_long(w, &v) || v < lo || v > hi)
        return false;
    *out = v;
    return true;
}

/* Data values: any finite number a float holds (the server's -3e38..3e38). */
#define DATA_MAX 3e38

static long long apply_open(model *m, int argc, char **argv)
{
    if (argc == 6) {
        long d;
        for (int i = 2; i < 5; i++)
            if (!long_in(argv[i], 1, VOCAB_RAW_DIM_MAX, &d))
                return -1;
        if (vocab_lookup(&vocab_raw_types, argv[5]) < 0)
            return -1;
    } else if (argc != 2) {
        return -1;
    }
    char open[sizeof m->open];
    size_t pos = 0;
    append(open, sizeof open, &pos, "OPEN");
    for (int i = 1; i < argc; i++) {
        /* back to one protocol word each (a quoted path stays quoted) */
        char word[2 * 1024 + 3];
        if (!proto_quote_word(argv[i], word, sizeof word) ||
            !append(open, sizeof open, &pos, " %s", word))
            return -1;
    }
    memcpy(m->open, open, pos + 1);
    m->var[0] = '\0';
    m->time = 0;
    /* A new file starts unflipped, at index 0, at its own spacing. */
    memset(m->flip, 0, sizeof m->flip);
    m->nextra = 0;
    m->extra_sel = 0;
    m->have_spacing = false;
    m->exag = 1;
    return CHBIT(CH_OPEN) | CHBIT(CH_VAR) | CHBIT(CH_TIME) | CHBIT(CH_FLIPX) | CHBIT(CH_FLIPY) |
           CHBIT(CH_FLIPZ);
}

static long long apply_var(model *m, int argc, char **argv)
{
    if (argc == 3) /* VAR <name> FULL: sent as it is (the channel has no FULL) */
        return strcasecmp(argv[2], "FULL") == 0 ? 0 : -1;
    if (strlen(argv[1]) >= sizeof m->var)
        return -1;
    snprintf(m->var, sizeof m->var, "%s", argv[1]);
    m->time = 0;
    return CHBIT(CH_VAR);
}

static long long apply_time(model *m, int argc, char **argv)
{
    long t;
    if (!long_in(argv[1], 0, LONG_MAX, &t))
        return -1;
    m->time = (double)t;
    return CHBIT(CH_TIME);
}

static long long apply_view(model *m, int argc, char **argv)
{
    double az, el, roll = 0;
    if (!num_in(argv[1], -VOCAB_AZIMUTH_MAX, VOCAB_AZIMUTH_MAX, &az) ||
        !num_in(argv[2], -VOCAB_ELEVATION_MAX, VOCAB_ELEVATION_MAX, &el) ||
        (argc == 4 && !num_in(argv[3], -VOCAB_AZIMUTH_MAX, VOCAB_AZIMUTH_MAX, &roll)))
        return -1;
    m->azimuth = az;
    m->elevation = el;
    m->roll = roll;
    return CHBIT(CH_VIEW);
}

static long long apply_zoom(model *m, int argc, char **argv)
{
    /* num_in stores only a number in range: a refused ZOOM changes nothing */
    if (!num_in(argv[1], VOCAB_ZOOM_MIN, VOCAB_ZOOM_MAX, &m->zoom))
        return -1;
    return CHBIT(CH_ZOOM);
}

/* Control points in non-decreasing data order, compared as the 32-bit
 * floats the server stores. */
static bool increasing(const double *v, int n, int stride)
{
    for (int i = 1; i < n; i++)
        if ((float)v[i * stride] < (float)v[(i - 1) * stride])
            return false;
    return true;
}

static long long apply_colormap(model *m, int argc, char **argv)
{
    if (argc == 2) {
        int k = vocab_lookup(&vocab_colormaps, argv[1]);
        if (k < 0)
            return -1;
        m->colormap = k;
        return CHBIT(CH_COLORMAP);
    }
    int nargs = argc - 1;
    if (nargs % 4 != 0 || nargs / 4 > COLOR_MAX_POINTS)
        return -1;
    double pts[COLOR_MAX_POINTS][4];
    for (int i = 0; i < nargs; i++)
        if (!num_in(argv[1 + i], i % 4 ? 0 : -DATA_MAX, i % 4 ? 1 : DATA_MAX, &pts[i / 4][i % 4]))
            return -1;
    if (!increasing(&pts[0][0], nargs / 4, 4))
        return -1;
    m->ncolor = nargs / 4;
    memcpy(m->color, pts, sizeof(double) * 4 * (size_t)m->ncolor);
    m->colormap = CMAP_CUSTOM;
    return CHBIT(CH_COLORMAP);
}

static long long apply_opacity(model *m, int argc, char **argv)
{
    if (strcasecmp(argv[1], "AUTO") == 0) /* the server measures the band (STATE brings it) */
        return 0;
    int nargs = argc - 1;
    if (nargs % 2 != 0 || nargs / 2 > ALPHA_MAX_POINTS)
        return -1;
    alpha_band b = {.n = nargs / 2};
    double va[2 * ALPHA_MAX_POINTS];
    for (int i = 0; i < nargs; i++)
        if (!num_in(argv[1 + i], i % 2 ? 0 : -DATA_MAX, i % 2 ? 1 : DATA_MAX, &va[i]))
            return -1;
    if (!increasing(va, b.n, 2))
        return -1;
    for (int i = 0; i < b.n; i++) {
        b.v[i] = va[2 * i];
        b.a[i] = va[2 * i + 1];
    }
    m->alpha = b;
    return CHBIT(CH_OPACITY);
}

static long long apply_iso(model *m, int argc, char **argv)
{
    if (argc == 2) {
        if (strcasecmp(argv[1], "OFF") != 0)
            return -1;
        m->iso_on = false;
        return CHBIT(CH_ISO);
    }
    double v, w, a;
    if (argc != 4 || !num_in(argv[1], -DATA_MAX, DATA_MAX, &v) ||
        !num_in(argv[2], 1e-30, DATA_MAX, &w) || !num_in(argv[3], 0, 1, &a))
        return -1;
    m->iso_on = true;
    m->iso_value = v;
    m->iso_width = w;
    m->iso_opacity = a;
    return CHBIT(CH_ISO);
}

static long long apply_shade(model *m, int argc, char **argv)
{
    int on = vocab_lookup(&vocab_switch, argv[1]);
    double x[4];
    if (on < 0 || (argc != 2 && argc != 6))
        return -1;
    if (argc == 6) {
        for (int i = 0; i < 3; i++)
            if (!num_in(argv[2 + i], 0, 1, &x[i]))
                return -1;
        if (!num_in(argv[5], VOCAB_SHININESS_MIN, VOCAB_SHININESS_MAX, &x[3]))
            return -1;
        m->shade_coeffs = true;
        m->ka = x[0];
        m->kd = x[1];
        m->ks = x[2];
        m->shininess = x[3];
    }
    m->shade_on = on == 1;
    return CHBIT(CH_SHADE);
}

static long long apply_light(model *m, int argc, char **argv)
{
    long i;
    double d[3], inten;
    if (!long_in(argv[1], 0, VOCAB_LIGHTS - 1, &i))
        return -1;
    for (int k = 0; k < 3; k++)
        if (!num_in(argv[2 + k], -1e6, 1e6, &d[k]))
            return -1;
    if (!num_in(argv[5], 0, VOCAB_LIGHT_INTENSITY_MAX, &inten) ||
        sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) < 1e-9) /* the server's zero direction */
        return -1;
    m->light[i].azimuth = atan2(d[0], d[2]) * 180 / M_PI;
    m->light[i].elevation = atan2(d[1], hypot(d[0], d[2])) * 180 / M_PI;
    m->light[i].intensity = inten;
    return CHBIT(CH_LIGHT0 + (int)i);
}

static long long apply_renderer(model *m, int argc, char **argv)
{
    int k = vocab_lookup(&vocab_renderers, argv[1]);
    if (k < 0)
        return -1;
    m->renderer = k;
    return CHBIT(CH_RENDERER);
}

static long long apply_kernel(model *m, int argc, char **argv)
{
    int k = vocab_lookup(&vocab_kernels, argv[1]);
    if (k < 0)
        return -1;
    m->kernel = k;
    return CHBIT(CH_KERNEL);
}

static long long apply_workers(model *m, int argc, char **argv)
{
    long t, b = 0;
    if (!long_in(argv[1], 1, VOCAB_WORKERS_MAX, &t) ||
        (argc >= 3 && !long_in(argv[2], 1, VOCAB_BLOCKS_MAX, &b)))
        return -1;
    if (argc == 4) /* an assignment: sent as it is (the channel has none) */
        return vocab_lookup(&vocab_assigns, argv[3]) < 0 ? -1 : 0;
    m->workers = (double)t;
    m->blocks = (int)b;
    return CHBIT(CH_WORKERS);
}

static long long apply_quality(model *m, int argc, char **argv)
{
    if (!num_in(argv[1], VOCAB_QUALITY_MIN, VOCAB_QUALITY_MAX, &m->quality))
        return -1;
    return CHBIT(CH_QUALITY);
}

/* FORMAT <pixfmt> [encoding] [level|quality] [delta] (docs/protocol.md):
 * checked as the server checks it; zlib is modeled (delta is the client's
 * own choice, m->delta), raw and jpeg are sent as they are (the client
 * decodes any). */
static long long apply_format(model *m, int argc, char **argv)
{
    int pf = vocab_lookup(&vocab_pixfmts, argv[1]);
    int n = argc - 2;
    bool delta = n > 0 && strcasecmp(argv[argc - 1], "delta") == 0;
    if (delta)
        n--;
    int enc = ENC_ZLIB;
    if (pf < 0 || n > 2 || (n >= 1 && (enc = vocab_lookup(&vocab_encodings, argv[2])) < 0))
        return -1;
    long level = -1;
    if (n == 2 && !(enc == ENC_JPEG
                        ? long_in(argv[3], VOCAB_JPEG_QUALITY_MIN, VOCAB_JPEG_QUALITY_MAX, &level)
                        : long_in(argv[3], 0, VOCAB_ZLIB_LEVEL_MAX, &level)))
        return -1;
    if (enc == ENC_JPEG && (pf == PIX_RGBA8 || delta))
        return -1;
    if (enc != ENC_ZLIB)
        return 0;
    m->pixfmt = pf;
    if (level >= 0)
        m->zlevel = (double)level;
    return CHBIT(CH_FORMAT);
}

static long long apply_flip(model *m, int argc, char **argv)
{
    int axis = vocab_lookup(&vocab_axes, argv[1]), on = vocab_lookup(&vocab_switch, argv[2]);
    if (axis < 0 || on < 0)
        return -1;
    m->flip[axis] = on == 1;
    return CHBIT(CH_FLIPX + axis);
}

static long long apply_reset(model *m, int argc, char **argv)
{
    model_reset_view(m);
    return (long long)APPLY_RESET | CH_VIEW_BITS;
}

/* Commands the model does not hold, checked against the vocabulary's
 * limits and names all the same (a line the server refuses is -1). */
static long long check_size(model *m, int argc, char **argv)
{
    long w, h;
    return long_in(argv[1], VOCAB_IMAGE_MIN, VOCAB_IMAGE_MAX, &w) &&
                   long_in(argv[2], VOCAB_IMAGE_MIN, VOCAB_IMAGE_MAX, &h)
               ? 0
               : -1;
}

static long long check_pan(model *m, int argc, char **argv)
{
    double dx, dy;
    return num_in(argv[1], -VOCAB_PAN_MAX, VOCAB_PAN_MAX, &dx) &&
                   num_in(argv[2], -VOCAB_PAN_MAX, VOCAB_PAN_MAX, &dy)
               ? 0
               : -1;
}

static long long check_stereo(model *m, int argc, char **argv)
{
    double deg;
    if (argc == 2)
        return strcasecmp(argv[1], "OFF") == 0 ? 0 : -1;
    return num_in(argv[1], VOCAB_STEREO_MIN_DEG, VOCAB_STEREO_MAX_DEG, &deg) &&
                   vocab_lookup(&vocab_stereo_modes, argv[2]) >= 0
               ? 0
               : -1;
}

/* The commands the model holds (and checks); the others are sent as they
 * are. */
static const apply_fn apply_table[VC_NCOMMANDS] = {
    [VC_OPEN] = apply_open,
    [VC_VAR] = apply_var,
    [VC_TIME] = apply_time,
    [VC_FLIP] = apply_flip,
    [VC_SIZE] = check_size,
    [VC_VIEW] = apply_view,
    [VC_ZOOM] = apply_zoom,
    [VC_PAN] = check_pan,
    [VC_RESET] = apply_reset,
    [VC_COLORMAP] = apply_colormap,
    [VC_OPACITY] = apply_opacity,
    [VC_ISO] = apply_iso,
    [VC_SHADE] = apply_shade,
    [VC_LIGHT] = apply_light,
    [VC_STEREO] = check_stereo,
    [VC_QUALITY] = apply_quality,
    [VC_KERNEL] = apply_kernel,
    [VC_RENDERER] = apply_renderer,
    [VC_WORKERS] = apply_workers,
    [VC_FORMAT] = apply_format,
};

long long model_apply(model *m, const char *line)
{
    char copy[PROTO_MAX_LINE + 1];
    snprintf(copy, sizeof copy, "%s", line);
    vocab_request rq;
    switch (vocab_parse(copy, &rq)) {
    case VOCAB_OK:
        break;
    case VOCAB_EMPTY:
        return 0;
    default:
        return -1; /* the server answers ERR 400 */
    }
    if (!vocab_has_form(rq.cmd, rq.argc - 1))
        return -1; /* the handler's usage error */
    apply_fn fn = apply_table[vocab_id(rq.cmd)];
    return fn ? fn(m, rq.argc, rq.argv) : 0;
}
