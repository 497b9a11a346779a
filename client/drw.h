/* Drawing helpers (the dwm/st drw.c idea): rectangles, lines and text in
 * the interface colours, into one drawable (the window's back buffer). */
#ifndef SPLATVIEW_DRW_H
#define SPLATVIEW_DRW_H

#include <X11/Xlib.h>

#include "client/config.h"
#include "client/visual.h"

typedef struct drw {
    Display *dpy;
    Drawable d;
    GC gc;
    XFontStruct *font;
    int ascent, descent, fh;     /* font metrics; fh = line height */
    const sv_visual *vis;
    unsigned long col[NCOLOURS];
} drw;

enum drw_align { ALIGN_LEFT, ALIGN_CENTER, ALIGN_RIGHT };

/* Loads the font and allocates the interface colours.  Returns 0 or -1. */
int drw_init(drw *d, Display *dpy, Drawable target, const sv_visual *vis);
void drw_free(drw *d);
void drw_set_target(drw *d, Drawable target);

void drw_rect(drw *d, int x, int y, int w, int h, int col, int filled);
void drw_rect_rgb(drw *d, int x, int y, int w, int h, unsigned rgb);
void drw_line(drw *d, int x0, int y0, int x1, int y1, int col);
/* A line of width pixels in 0xRRGGBB (the nearest pixel on 8-bit visuals). */
void drw_line_rgb(drw *d, int x0, int y0, int x1, int y1, unsigned rgb, int width);
/* Draws text in the box (x,y,w,h), vertically centred, clipped to w. */
void drw_text(drw *d, int x, int y, int w, int h, int col, int align, const char *text);
int drw_text_width(const drw *d, const char *text);
/* A raised (up) or sunken box with a 1-pixel bevel. */
void drw_bevel(drw *d, int x, int y, int w, int h, int face, int up);

#endif
