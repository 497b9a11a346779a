/* Widgets drawn by the client itself: button, toggle, choice (radio row),
 * slider, list, scrollable text view and the transfer-function editor.
 * A widget is a plain struct bound to the value it shows (a pointer into
 * the model), so that panels always draw the current state; a callback
 * reports a change while dragging (WP_DRAG) and when it is complete
 * (WP_DONE).  No toolkit: event handling is press / motion / release. */
#ifndef SPLATVIEW_WIDGETS_H
#define SPLATVIEW_WIDGETS_H

#include <stdbool.h>

#include "client/drw.h"
#include "client/model.h"
#include "client/strlist.h"

enum widget_type { W_BUTTON, W_TOGGLE, W_CHOICE, W_SLIDER, W_LIST, W_TEXT, W_TF };
enum widget_phase { WP_DRAG, WP_DONE };

typedef struct widget widget;
typedef void (*widget_cb)(void *ctx, widget *w, int phase);

/* What the transfer-function editor shows: the alpha band (edited in
 * place), the variable's histogram behind it and the colour band under it. */
typedef struct tf_view {
    alpha_band *band;
    const model *m;
    double lo, hi;                /* data range of the axis */
    bool have_range;
    int nbins;
    double bin_lo[256], bin_hi[256], count[256];
} tf_view;

struct widget {
    int type;
    const char *name;             /* stable id: -v layout lines, tests */
    const char *label;
    int panel;                    /* redraw region (client/panels.h) */
    int x, y, w, h;
    int label_w;                  /* label column of sliders and choices */
    bool disabled;
    widget_cb changed;
    void *ctx;
    /* W_SLIDER */
    double *value;
    double min, max;
    int decimals;
    bool integer;
    const char *zero_text;        /* shown instead of 0 ("auto") */
    const char *value_text;       /* shown instead of the number (a date), if set and non-empty */
    int value_w;                  /* value column width; 0 for the default */
    /* W_TOGGLE */
    bool *on;
    /* W_CHOICE */
    const char *const *options;
    int noptions;
    int *sel;
    /* W_LIST, W_TEXT */
    strlist *items;
    int *selected;                /* W_LIST: index or -1 */
    int top;                      /* first visible row */
    int sb_grab;                  /* scrollbar drag: -1 none, else offset */
    /* W_TF */
    tf_view *tf;
    int drag_point;               /* -1 none */
    /* W_BUTTON */
    bool pressed;
};

void widget_draw(drw *d, widget *w);
bool widget_contains(const widget *w, int x, int y);
/* Returns true when the widget takes the pointer until release. */
bool widget_press(widget *w, drw *d, int x, int y, int button);
void widget_motion(widget *w, drw *d, int x, int y);
void widget_release(widget *w, drw *d, int x, int y, int button);

/* The transfer-function editor (client/tfedit.c). */
void tf_draw(drw *d, widget *w);
bool tf_press(widget *w, int x, int y, int button);
void tf_motion(widget *w, int x, int y);
void tf_release(widget *w, int x, int y, int button);
/* Screen position of control point i (for the -v log and tests). */
void tf_point_xy(const widget *w, int i, int *px, int *py);

#endif
