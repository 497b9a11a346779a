#include "client/drw.h"

#include <string.h>

int drw_init(drw *d, Display *dpy, Drawable target, const sv_visual *vis)
{
    memset(d, 0, sizeof *d);
    d->dpy = dpy;
    d->d = target;
    d->vis = vis;
    d->font = XLoadQueryFont(dpy, SV_FONT);
    if (!d->font)
        d->font = XLoadQueryFont(dpy, SV_FONT_FALLBACK);
    if (!d->font)
        return -1;
    d->ascent = d->font->ascent;
    d->descent = d->font->descent;
    d->fh = d->ascent + d->descent;
    d->gc = XCreateGC(dpy, target, 0, NULL);
    XSetFont(dpy, d->gc, d->font->fid);
    XSetGraphicsExposures(dpy, d->gc, False);
    for (int i = 0; i < NCOLOURS; i++)
        d->col[i] = i < vis->n_ui ? vis->ui[i] : visual_pixel(vis, 0xffffff);
    return 0;
}

void drw_free(drw *d)
{
    if (d->gc)
        XFreeGC(d->dpy, d->gc);
    if (d->font)
        XFreeFont(d->dpy, d->font);
    d->gc = NULL;
    d->font = NULL;
}

void drw_set_target(drw *d, Drawable target) { d->d = target; }

void drw_rect(drw *d, int x, int y, int w, int h, int col, int filled)
{
    if (w <= 0 || h <= 0)
        return;
    XSetForeground(d->dpy, d->gc, d->col[col]);
    if (filled)
        XFillRectangle(d->dpy, d->d, d->gc, x, y, (unsigned)w, (unsigned)h);
    else
        XDrawRectangle(d->dpy, d->d, d->gc, x, y, (unsigned)w - 1, (unsigned)h - 1);
}

void drw_rect_rgb(drw *d, int x, int y, int w, int h, unsigned rgb)
{
    if (w <= 0 || h <= 0)
        return;
    XSetForeground(d->dpy, d->gc, visual_pixel(d->vis, rgb));
    XFillRectangle(d->dpy, d->d, d->gc, x, y, (unsigned)w, (unsigned)h);
}

void drw_line(drw *d, int x0, int y0, int x1, int y1, int col)
{
    XSetForeground(d->dpy, d->gc, d->col[col]);
    XDrawLine(d->dpy, d->d, d->gc, x0, y0, x1, y1);
}

void drw_line_rgb(drw *d, int x0, int y0, int x1, int y1, unsigned rgb, int width)
{
    XSetForeground(d->dpy, d->gc, visual_pixel(d->vis, rgb));
    XSetLineAttributes(d->dpy, d->gc, (unsigned)width, LineSolid, CapButt, JoinMiter);
    XDrawLine(d->dpy, d->d, d->gc, x0, y0, x1, y1);
    XSetLineAttributes(d->dpy, d->gc, 0, LineSolid, CapButt, JoinMiter);
}

int drw_text_width(const drw *d, const char *text)
{
    return XTextWidth(d->font, text, (int)strlen(text));
}

void drw_text(drw *d, int x, int y, int w, int h, int col, int align, const char *text)
{
    int len = (int)strlen(text);
    /* Clip by characters so nothing spills into the next widget. */
    while (len > 0 && XTextWidth(d->font, text, len) > w)
        len--;
    if (len == 0)
        return;
    int tw = XTextWidth(d->font, text, len);
    int tx = align == ALIGN_CENTER ? x + (w - tw) / 2 : align == ALIGN_RIGHT ? x + w - tw : x;
    int ty = y + (h - d->fh) / 2 + d->ascent;
    XSetForeground(d->dpy, d->gc, d->col[col]);
    XDrawString(d->dpy, d->d, d->gc, tx, ty, text, len);
}

void drw_bevel(drw *d, int x, int y, int w, int h, int face, int up)
{
    drw_rect(d, x, y, w, h, face, 1);
    int hi = up ? COL_WHITE : COL_BLACK, lo = up ? COL_BLACK : COL_DIM;
    drw_line(d, x, y, x + w - 1, y, hi);
    drw_line(d, x, y, x, y + h - 1, hi);
    drw_line(d, x, y + h - 1, x + w - 1, y + h - 1, lo);
    drw_line(d, x + w - 1, y, x + w - 1, y + h - 1, lo);
}
