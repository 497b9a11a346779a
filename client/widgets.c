#include "client/widgets.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define SB_W 10            /* scrollbar width */
#define KNOB_W 8           /* slider knob */
#define VALUE_W 54         /* slider value column */

bool widget_contains(const widget *w, int x, int y)
{
    return x >= w->x && y >= w->y && x < w->x + w->w && y < w->y + w->h;
}

static void notify(widget *w, int phase)
{
    if (w->changed)
        w->changed(w->ctx, w, phase);
}

/* ---- button, toggle, choice ---- */

static void draw_button(drw *d, widget *w)
{
    drw_bevel(d, w->x, w->y, w->w, w->h, w->pressed ? COL_SELECT : COL_KNOB, !w->pressed);
    drw_text(d, w->x + 2, w->y, w->w - 4, w->h, w->disabled ? COL_DIM : COL_BLACK, ALIGN_CENTER,
             w->label);
}

static void draw_toggle(drw *d, widget *w)
{
    int box = d->fh - 2;
    int by = w->y + (w->h - box) / 2;
    drw_rect(d, w->x, by, box, box, COL_WELL, 1);
    drw_rect(d, w->x, by, box, box, COL_KNOB, 0);
    if (w->on && *w->on)
        drw_rect(d, w->x + 3, by + 3, box - 6, box - 6, COL_BAND, 1);
    drw_text(d, w->x + box + 5, w->y, w->w - box - 5, w->h, w->disabled ? COL_DIM : COL_FG,
             ALIGN_LEFT, w->label);
}

static int choice_x0(const widget *w) { return w->x + w->label_w; }

static void draw_choice(drw *d, widget *w)
{
    if (w->label_w > 0)
        drw_text(d, w->x, w->y, w->label_w - 4, w->h, COL_FG, ALIGN_LEFT, w->label);
    int x0 = choice_x0(w), span = w->w - w->label_w;
    for (int i = 0; i < w->noptions; i++) {
        int a = x0 + span * i / w->noptions, b = x0 + span * (i + 1) / w->noptions;
        bool on = w->sel && *w->sel == i;
        drw_bevel(d, a, w->y, b - a - 1, w->h, on ? COL_SELECT : COL_KNOB, !on);
        drw_text(d, a + 1, w->y, b - a - 3, w->h,
                 w->disabled ? COL_DIM : on ? COL_WHITE : COL_BLACK, ALIGN_CENTER, w->options[i]);
    }
}

static bool press_choice(widget *w, int x)
{
    int x0 = choice_x0(w), span = w->w - w->label_w;
    if (x < x0 || span <= 0 || !w->sel)
        return false;
    int i = (x - x0) * w->noptions / span;
    if (i < 0 || i >= w->noptions)
        return false;
    *w->sel = i;
    notify(w, WP_DONE);
    return false;
}

/* ---- slider ---- */

static int value_w(const widget *w) { return w->value_w > 0 ? w->value_w : VALUE_W; }

static void slider_track(const widget *w, int *tx, int *tw)
{
    *tx = w->x + w->label_w + KNOB_W / 2;
    *tw = w->w - w->label_w - value_w(w) - KNOB_W;
    if (*tw < 2)
        *tw = 2;
}

static double slider_frac(const widget *w)
{
    if (!w->value || w->max <= w->min)
        return 0;
    double f = (*w->value - w->min) / (w->max - w->min);
    return f < 0 ? 0 : f > 1 ? 1 : f;
}

static void draw_slider(drw *d, widget *w)
{
    int fg = w->disabled ? COL_DIM : COL_FG;
    drw_text(d, w->x, w->y, w->label_w - 4, w->h, fg, ALIGN_LEFT, w->label);
    int tx, tw;
    slider_track(w, &tx, &tw);
    int cy = w->y + w->h / 2;
    drw_rect(d, tx, cy - 2, tw, 4, COL_WELL, 1);
    int kx = tx + (int)lround(slider_frac(w) * (tw - 1));
    if (!w->disabled)
        drw_bevel(d, kx - KNOB_W / 2, w->y + 2, KNOB_W, w->h - 4, COL_KNOB, 1);
    char text[64];
    if (!w->value)
        text[0] = '\0';
    else if (w->value_text && w->value_text[0])
        snprintf(text, sizeof text, "%s", w->value_text);
    else if (w->zero_text && *w->value == 0)
        snprintf(text, sizeof text, "%s", w->zero_text);
    else
        snprintf(text, sizeof text, "%.*f", w->integer ? 0 : w->decimals, *w->value);
    drw_text(d, w->x + w->w - value_w(w), w->y, value_w(w), w->h, fg, ALIGN_RIGHT, text);
}

static void slider_set_from_x(widget *w, int x)
{
    int tx, tw;
    slider_track(w, &tx, &tw);
    double f = (double)(x - tx) / (double)(tw - 1);
    f = f < 0 ? 0 : f > 1 ? 1 : f;
    double v = w->min + f * (w->max - w->min);
    if (w->integer)
        v = round(v);
    *w->value = v;
}

static void slider_step(widget *w, int dir)
{
    double step = w->integer ? 1 : (w->max - w->min) / 100;
    double v = *w->value + dir * step;
    *w->value = v < w->min ? w->min : v > w->max ? w->max : v;
    notify(w, WP_DONE);
}

/* ---- list and text view ---- */

static int row_h(const drw *d) { return d->fh + 1; }
static int rows_visible(const widget *w, const drw *d) { return (w->h - 4) / row_h(d); }
static int item_count(const widget *w) { return w->items ? w->items->n : 0; }

static void clamp_top(widget *w, const drw *d)
{
    int maxtop = item_count(w) - rows_visible(w, d);
    if (w->top > maxtop)
        w->top = maxtop;
    if (w->top < 0)
        w->top = 0;
}

/* Scrollbar thumb in pixels (y and height) when the content overflows. */
static bool thumb(const widget *w, const drw *d, int *ty, int *th)
{
    int n = item_count(w), vis = rows_visible(w, d);
    if (n <= vis || vis <= 0)
        return false;
    int track = w->h - 2;
    *th = track * vis / n;
    if (*th < 8)
        *th = 8;
    *ty = w->y + 1 + (track - *th) * w->top / (n - vis);
    return true;
}

static void draw_rows(drw *d, widget *w)
{
    clamp_top(w, d);
    drw_rect(d, w->x, w->y, w->w, w->h, COL_WELL, 1);
    drw_rect(d, w->x, w->y, w->w, w->h, COL_DIM, 0);
    int ty, th;
    bool sb = thumb(w, d, &ty, &th);
    int textw = w->w - 6 - (sb ? SB_W : 0);
    int vis = rows_visible(w, d), rh = row_h(d);
    for (int r = 0; r < vis && w->top + r < item_count(w); r++) {
        int i = w->top + r, y = w->y + 2 + r * rh;
        bool sel = w->type == W_LIST && w->selected && *w->selected == i;
        if (sel)
            drw_rect(d, w->x + 1, y, w->w - 2 - (sb ? SB_W : 0), rh, COL_SELECT, 1);
        drw_text(d, w->x + 3, y, textw, rh, COL_FG, ALIGN_LEFT, w->items->s[i]);
    }
    if (sb) {
        int sx = w->x + w->w - SB_W - 1;
        drw_rect(d, sx, w->y + 1, SB_W, w->h - 2, COL_PANEL, 1);
        drw_bevel(d, sx, ty, SB_W, th, COL_KNOB, 1);
    }
}

static bool press_rows(widget *w, drw *d, int x, int y, int button)
{
    if (button == Button4 || button == Button5) {
        w->top += button == Button4 ? -3 : 3;
        clamp_top(w, d);
        notify(w, WP_DRAG); /* redraw only */
        return false;
    }
    int ty, th;
    if (thumb(w, d, &ty, &th) && x >= w->x + w->w - SB_W - 1) {
        if (y >= ty && y < ty + th) {
            w->sb_grab = y - ty;
            return true;
        }
        w->top += y < ty ? -rows_visible(w, d) : rows_visible(w, d);
        clamp_top(w, d);
        notify(w, WP_DRAG);
        return false;
    }
    if (w->type == W_LIST && button == Button1) {
        int i = w->top + (y - w->y - 2) / row_h(d);
        if (i >= 0 && i < item_count(w) && w->selected) {
            *w->selected = i;
            notify(w, WP_DONE);
        }
    }
    return false;
}

static void drag_scrollbar(widget *w, drw *d, int y)
{
    int ty, th;
    if (w->sb_grab < 0 || !thumb(w, d, &ty, &th))
        return;
    int n = item_count(w), vis = rows_visible(w, d), track = w->h - 2 - th;
    if (track <= 0)
        return;
    int want = y - w->sb_grab - (w->y + 1);
    w->top = (int)lround((double)want * (n - vis) / track);
    clamp_top(w, d);
    notify(w, WP_DRAG);
}

/* ---- dispatch ---- */

void widget_draw(drw *d, widget *w)
{
    switch (w->type) {
    case W_BUTTON: draw_button(d, w); break;
    case W_TOGGLE: draw_toggle(d, w); break;
    case W_CHOICE: draw_choice(d, w); break;
    case W_SLIDER: draw_slider(d, w); break;
    case W_LIST:
    case W_TEXT: draw_rows(d, w); break;
    case W_TF: tf_draw(d, w); break;
    }
}

bool widget_press(widget *w, drw *d, int x, int y, int button)
{
    if (w->disabled)
        return false;
    switch (w->type) {
    case W_BUTTON:
        if (button != Button1)
            return false;
        w->pressed = true;
        notify(w, WP_DRAG);
        return true;
    case W_TOGGLE:
        if (button == Button1 && w->on) {
            *w->on = !*w->on;
            notify(w, WP_DONE);
        }
        return false;
    case W_CHOICE:
        return button == Button1 && press_choice(w, x);
    case W_SLIDER:
        if (!w->value)
            return false;
        if (button == Button4 || button == Button5) {
            slider_step(w, button == Button4 ? 1 : -1);
            return false;
        }
        if (button != Button1 || x < w->x + w->label_w)
            return false;
        slider_set_from_x(w, x);
        notify(w, WP_DRAG);
        return true;
    case W_LIST:
    case W_TEXT:
        w->sb_grab = -1;
        return press_rows(w, d, x, y, button);
    case W_TF:
        return tf_press(w, x, y, button);
    }
    return false;
}

void widget_motion(widget *w, drw *d, int x, int y)
{
    switch (w->type) {
    case W_BUTTON: {
        bool in = widget_contains(w, x, y);
        if (in != w->pressed) {
            w->pressed = in;
            notify(w, WP_DRAG);
        }
        break;
    }
    case W_SLIDER:
        slider_set_from_x(w, x);
        notify(w, WP_DRAG);
        break;
    case W_LIST:
    case W_TEXT: drag_scrollbar(w, d, y); break;
    case W_TF: tf_motion(w, x, y); break;
    default: break;
    }
}

void widget_release(widget *w, drw *d, int x, int y, int button)
{
    switch (w->type) {
    case W_BUTTON: {
        bool fire = w->pressed && widget_contains(w, x, y);
        w->pressed = false;
        if (fire)
            notify(w, WP_DONE);
        else
            notify(w, WP_DRAG);
        break;
    }
    case W_SLIDER:
        slider_set_from_x(w, x);
        notify(w, WP_DONE);
        break;
    case W_LIST:
    case W_TEXT: w->sb_grab = -1; break;
    case W_TF: tf_release(w, x, y, button); break;
    default: break;
    }
}
