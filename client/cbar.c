/* Beside the image: the colour bar (the colour band over the variable's
 * range, with data values and the variable's units) and under it the
 * orientation triad (the data's x, y and z axes as the camera sees them,
 * named from INFO's AXIS lines: lon, lat, level, else x, y, z).  And the
 * local PNG of the frame with its colour bar (Save with "with colour bar";
 * docs/splatview.1). */
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <png.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <X11/Xutil.h>

#include "client/app.h"
#include "client/config.h"
#include "client/trace.h"

#define TRIAD_H 64          /* the triad's square at the bottom of the column */
#define TRIAD_LEN 16        /* axis length in pixels */
#define STRIP_W 12
#define TICKS 5

static const unsigned axis_rgb[3] = {0xff4040, 0x40e040, 0x4080ff};

static unsigned rgb_word(const double c[3])
{
    unsigned v = 0;
    for (int k = 0; k < 3; k++) {
        double x = c[k] < 0 ? 0 : c[k] > 1 ? 1 : c[k];
        v = (v << 8) | (unsigned)lround(x * 255);
    }
    return v;
}

/* The colour band's value at row j of n (row 0 at the top is the
 * maximum). */
static double row_value(const app *a, int j, int n)
{
    return a->tf.hi - (a->tf.hi - a->tf.lo) * (n > 1 ? (double)j / (n - 1) : 0);
}

static void tick_label(double v, double span, char *buf, size_t n)
{
    /* Enough digits to tell the ticks apart, no more. */
    if (fabs(v) < span * 1e-9)
        v = 0;
    snprintf(buf, n, "%.3g", v);
}

/* The strip's rows in the column: [*y0, *y1). */
static void strip_rows(const rect *r, int fh, int *y0, int *y1)
{
    *y0 = r->y + fh + 8;
    *y1 = r->y + r->h - TRIAD_H - fh / 2 - 4;
}

/* The screen direction of data axis k (server/render/view.c's camera: the eye at
 * azimuth 0, elevation 0 is on -y, up is +z; roll turns right and up). */
static void axis_screen(const model *m, int k, double *dx, double *dy, double *depth)
{
    const double D = M_PI / 180;
    double az = m->azimuth * D, el = m->elevation * D, roll = m->roll * D;
    double eye[3] = {cos(el) * sin(az), -cos(el) * cos(az), sin(el)};
    double up[3] = {-sin(el) * sin(az), sin(el) * cos(az), cos(el)};
    double right[3] = {cos(az), sin(az), 0.0};
    double cr = cos(roll), sr = sin(roll);
    double s = m->flip[k] ? -1 : 1; /* a user FLIP turns the data's axis round */
    *dx = s * (cr * right[k] - sr * up[k]);
    *dy = -s * (sr * right[k] + cr * up[k]);
    *depth = s * eye[k];
}

void triad_draw(app *a)
{
    rect r = a->region[RG_CBAR];
    drw *d = &a->d;
    int cx = r.x + r.w / 2, cy = r.y + r.h - TRIAD_H / 2;
    drw_rect(d, r.x, r.y + r.h - TRIAD_H, r.w, TRIAD_H, COL_BG, 1);
    double dx[3], dy[3], depth[3];
    int order[3] = {0, 1, 2};
    for (int k = 0; k < 3; k++)
        axis_screen(&a->m, k, &dx[k], &dy[k], &depth[k]);
    /* Farthest first, so that the axis toward the viewer is on top. */
    for (int i = 0; i < 3; i++)
        for (int j = i + 1; j < 3; j++)
            if (depth[order[j]] < depth[order[i]]) {
                int t = order[i];
                order[i] = order[j];
                order[j] = t;
            }
    char line[256];
    size_t pos = 0;
    for (int i = 0; i < 3; i++) {
        int k = order[i];
        int x1 = cx + (int)lround(dx[k] * TRIAD_LEN), y1 = cy + (int)lround(dy[k] * TRIAD_LEN);
        drw_line_rgb(d, cx, cy, x1, y1, axis_rgb[k], 2);
        /* The name just beyond the tip. */
        int lx = cx + (int)lround(dx[k] * (TRIAD_LEN + 9)), ly = cy + (int)lround(dy[k] * (TRIAD_LEN + 7));
        if (fabs(dx[k]) + fabs(dy[k]) < 0.2) {
            /* Along the line of sight: a dot, the name beside it. */
            drw_rect_rgb(d, cx - 2, cy - 2, 5, 5, axis_rgb[k]);
            lx = cx - 14;
            ly = cy + 12;
        }
        int tw = drw_text_width(d, a->axis_name[k]);
        if (lx - tw / 2 < r.x + 1)
            lx = r.x + 1 + tw / 2;
        if (lx + tw / 2 > r.x + r.w - 1)
            lx = r.x + r.w - 1 - tw / 2;
        drw_text(d, lx - tw / 2 - 1, ly - d->fh / 2, tw + 2, d->fh, COL_WHITE, ALIGN_CENTER,
                 a->axis_name[k]);
        if (pos < sizeof line)
            pos += (size_t)snprintf(line + pos, sizeof line - pos, " %c %s %d %d %d %d", "xyz"[k],
                                    a->axis_name[k], cx, cy, x1, y1);
    }
    if (trace_enabled && strcmp(line, a->triad_logged) != 0) {
        snprintf(a->triad_logged, sizeof a->triad_logged, "%s", line);
        trace("triad%s", line);
    }
}

void cbar_draw(app *a)
{
    rect r = a->region[RG_CBAR];
    drw *d = &a->d;
    drw_rect(d, r.x, r.y, r.w, r.h, COL_BG, 1);
    int y0, y1;
    strip_rows(&r, d->fh, &y0, &y1);
    int sx = r.x + 4;
    if (a->tf.have_range && y1 - y0 >= 8) {
        drw_text(d, r.x + 2, r.y + 2, r.w - 4, d->fh, COL_FG, ALIGN_LEFT,
                 a->units[0] ? a->units : "-");
        int n = y1 - y0;
        for (int j = 0; j < n; j++) {
            double rgb[3];
            model_colour_at(&a->m, row_value(a, j, n), a->tf.lo, a->tf.hi, rgb);
            drw_rect_rgb(d, sx, y0 + j, STRIP_W, 1, rgb_word(rgb));
        }
        drw_rect(d, sx - 1, y0 - 1, STRIP_W + 2, n + 2, COL_DIM, 0);
        for (int t = 0; t < TICKS; t++) {
            int j = (n - 1) * t / (TICKS - 1);
            char text[32];
            tick_label(row_value(a, j, n), a->tf.hi - a->tf.lo, text, sizeof text);
            drw_line(d, sx + STRIP_W, y0 + j, sx + STRIP_W + 3, y0 + j, COL_FG);
            drw_text(d, sx + STRIP_W + 5, y0 + j - d->fh / 2, r.x + r.w - (sx + STRIP_W + 5),
                     d->fh, COL_FG, ALIGN_LEFT, text);
        }
        char line[400];
        snprintf(line, sizeof line, "colorbar strip %d %d %d %d %.9g %.9g %s", sx, y0, STRIP_W, n,
                 a->tf.lo, a->tf.hi, a->units[0] ? a->units : "-");
        if (trace_enabled && strcmp(line, a->cbar_logged) != 0) {
            snprintf(a->cbar_logged, sizeof a->cbar_logged, "%s", line);
            trace("%s", line);
        }
    }
    triad_draw(a);
}

/* ---- the local PNG: frame, then the colour bar column ---- */

#define PNG_BAR_W 84

/* Text as a mask: drawn with the interface font into a depth-1 pixmap and
 * read back, so that the PNG's labels are the window's, on any visual. */
static void stamp_text(app *a, uint8_t *rgb, int W, int H, int x, int y, const char *text)
{
    int tw = drw_text_width(&a->d, text), th = a->d.fh;
    if (tw <= 0 || th <= 0)
        return;
    Pixmap pm = XCreatePixmap(a->dpy, a->win, (unsigned)tw, (unsigned)th, 1);
    GC gc = XCreateGC(a->dpy, pm, 0, NULL);
    XSetForeground(a->dpy, gc, 0);
    XFillRectangle(a->dpy, pm, gc, 0, 0, (unsigned)tw, (unsigned)th);
    XSetForeground(a->dpy, gc, 1);
    XSetFont(a->dpy, gc, a->d.font->fid);
    XDrawString(a->dpy, pm, gc, 0, a->d.ascent, text, (int)strlen(text));
    XImage *xi = XGetImage(a->dpy, pm, 0, 0, (unsigned)tw, (unsigned)th, 1, XYPixmap);
    if (xi) {
        for (int j = 0; j < th; j++)
            for (int i = 0; i < tw; i++)
                if (XGetPixel(xi, i, j) && x + i >= 0 && x + i < W && y + j >= 0 && y + j < H)
                    memset(rgb + ((size_t)(y + j) * (size_t)W + (size_t)(x + i)) * 3, 0xff, 3);
        XDestroyImage(xi);
    }
    XFreeGC(a->dpy, gc);
    XFreePixmap(a->dpy, pm);
}

static int write_png(FILE *f, const uint8_t *rgb, int w, int h)
{
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, NULL, NULL, NULL);
    png_infop info = png ? png_create_info_struct(png) : NULL;
    if (!info) {
        png_destroy_write_struct(&png, NULL);
        return -1;
    }
    if (setjmp(png_jmpbuf(png))) {
        png_destroy_write_struct(&png, &info);
        return -1;
    }
    png_init_io(png, f);
    png_set_IHDR(png, info, (png_uint_32)w, (png_uint_32)h, 8, PNG_COLOR_TYPE_RGB,
                 PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_write_info(png, info);
    for (int y = 0; y < h; y++)
        png_write_row(png, (png_const_bytep)(rgb + (size_t)y * (size_t)w * 3));
    png_write_end(png, NULL);
    png_destroy_write_struct(&png, &info);
    return 0;
}

int cbar_save_png(app *a, char *path, size_t pathlen, char *err, size_t errlen)
{
    if (!a->have_frame || !a->tf.have_range) {
        snprintf(err, errlen, "no frame to save yet");
        return -1;
    }
    int fw = a->fw, fh = a->fh;
    int W = fw + PNG_BAR_W, H = fh < 120 ? 120 : fh;
    uint8_t *rgb = calloc((size_t)W * (size_t)H, 3);
    if (!rgb) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    int ch = frame_pixfmt_channels(a->fpix);
    for (int y = 0; y < fh; y++)
        for (int x = 0; x < fw; x++) {
            const uint8_t *s = a->frame + ((size_t)y * (size_t)fw + (size_t)x) * (size_t)ch;
            uint8_t *o = rgb + ((size_t)y * (size_t)W + (size_t)x) * 3;
            o[0] = s[0];
            o[1] = ch >= 3 ? s[1] : s[0];
            o[2] = ch >= 3 ? s[2] : s[0];
        }
    int fhh = a->d.fh;
    int sx = fw + 6, y0 = fhh + 8, y1 = H - fhh / 2 - 4, n = y1 - y0;
    stamp_text(a, rgb, W, H, sx, 2, a->units[0] ? a->units : "-");
    for (int j = 0; j < n; j++) {
        double c[3];
        model_colour_at(&a->m, row_value(a, j, n), a->tf.lo, a->tf.hi, c);
        for (int i = 0; i < 16; i++) {
            uint8_t *o = rgb + ((size_t)(y0 + j) * (size_t)W + (size_t)(sx + i)) * 3;
            for (int k = 0; k < 3; k++)
                o[k] = (uint8_t)lround((c[k] < 0 ? 0 : c[k] > 1 ? 1 : c[k]) * 255);
        }
    }
    for (int t = 0; t < TICKS; t++) {
        int j = (n - 1) * t / (TICKS - 1);
        char text[32];
        tick_label(row_value(a, j, n), a->tf.hi - a->tf.lo, text, sizeof text);
        for (int i = 16; i < 20; i++)
            memset(rgb + ((size_t)(y0 + j) * (size_t)W + (size_t)(sx + i)) * 3, 0xff, 3);
        stamp_text(a, rgb, W, H, sx + 22, y0 + j - fhh / 2, text);
    }
    /* A new name every time: never over an earlier file. */
    int fd = -1;
    for (int tries = 0; tries < 1000 && fd < 0; tries++) {
        snprintf(path, pathlen, "%s/splatview-cbar-%03d.png", a->args.save_dir,
                 ++a->local_save_count);
        fd = open(path, O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
        if (fd < 0 && errno != EEXIST)
            break;
    }
    if (fd < 0) {
        snprintf(err, errlen, "cannot create %s: %s", path, strerror(errno));
        free(rgb);
        return -1;
    }
    FILE *f = fdopen(fd, "wb");
    int rc = f ? write_png(f, rgb, W, H) : -1;
    if (f ? fclose(f) != 0 : close(fd) != 0)
        rc = -1;
    free(rgb);
    if (rc != 0) {
        snprintf(err, errlen, "cannot write %s", path);
        return -1;
    }
    trace("saved locally %s %dx%d frame %dx%d strip %d %d 16 %d %.9g %.9g", path, W, H, fw, fh, sx,
          y0, n, a->tf.lo, a->tf.hi);
    return 0;
}
