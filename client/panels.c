/* The control panels (the T3D GUI's Data, View, Classification, Lighting,
 * Render and Output panels) and the status line: which widget shows which
 * part of the model, where it sits, and what a change does. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "client/app.h"
#include "client/config.h"
#include "client/trace.h"
#include "proto/vocab.h"

static const char *const region_titles[NREGIONS] = {
    [RG_DATA] = "Data", [RG_VIEW] = "View", [RG_CLASS] = "Classification",
    [RG_LIGHT] = "Lighting", [RG_RENDER] = "Render", [RG_OUTPUT] = "Output",
};

/* ---- callbacks ---- */

static void cb_redraw(void *ctx, widget *w, int phase)
{
    app_dirty(ctx, RGBIT(w->panel));
}

static void cb_model(void *ctx, widget *w, int phase)
{
    app *a = ctx;
    /* The View panel's sliders move the camera (JPEG frames while they drag). */
    a->camera_moving = w->panel == RG_VIEW;
    app_dirty(a, RGBIT(w->panel));
    session_changed(a, phase);
}

static void cb_tf(void *ctx, widget *w, int phase)
{
    app *a = ctx;
    a->tf_auto = false;
    cb_model(ctx, w, phase);
}

static void cb_files(void *ctx, widget *w, int phase)
{
    app *a = ctx;
    app_dirty(a, RGBIT(RG_DATA));
    if (phase == WP_DONE)
        session_open_file(a, a->file_sel);
}

static void cb_vars(void *ctx, widget *w, int phase)
{
    app *a = ctx;
    app_dirty(a, RGBIT(RG_DATA));
    if (phase == WP_DONE)
        session_select_var(a, a->var_sel);
}

/* The extra-dimension button: the selector shows the next one. */
static void cb_extra_dim(void *ctx, widget *w, int phase)
{
    app *a = ctx;
    app_dirty(a, RGBIT(RG_DATA));
    if (phase == WP_DONE && a->m.nextra > 1)
        a->m.extra_sel = (a->m.extra_sel + 1) % a->m.nextra;
}

static void cb_cbar_toggle(void *ctx, widget *w, int phase)
{
    app_dirty(ctx, RGBIT(w->panel));
}

static void cb_reset(void *ctx, widget *w, int phase)
{
    app *a = ctx;
    app_dirty(a, RGBIT(RG_VIEW));
    if (phase == WP_DONE) {
        model_reset_view(&a->m);
        session_changed(a, WP_DONE);
    }
}

static void cb_save(void *ctx, widget *w, int phase)
{
    app_dirty(ctx, RGBIT(w->panel));
    if (phase == WP_DONE)
        session_save(ctx);
}

static void cb_stats(void *ctx, widget *w, int phase)
{
    app_dirty(ctx, RGBIT(w->panel));
    if (phase == WP_DONE)
        session_stats(ctx);
}

static void cb_time(void *ctx, widget *w, int phase)
{
    app *a = ctx;
    /* The user takes the time slider: playback pauses at their step. */
    if (a->playing)
        session_play(a, false);
    a->time_moved = true;
    cb_model(ctx, w, phase);
}

static void cb_play(void *ctx, widget *w, int phase)
{
    app *a = ctx;
    app_dirty(a, RGBIT(w->panel));
    if (phase == WP_DONE)
        session_play(a, !a->playing);
}

static void cb_step(void *ctx, widget *w, int phase)
{
    app_dirty(ctx, RGBIT(w->panel));
    if (phase == WP_DONE)
        session_step(ctx, +1);
}

/* A new speed while playing: STOP, then ANIMATE again at it. */
static void cb_fps(void *ctx, widget *w, int phase)
{
    app *a = ctx;
    app_dirty(a, RGBIT(w->panel));
    if (phase == WP_DONE && a->playing) {
        a->want_render = true;
        session_flush(a);
    }
}

static void cb_range_all(void *ctx, widget *w, int phase)
{
    app_dirty(ctx, RGBIT(w->panel));
    session_range_all(ctx);
}

static void cb_auto(void *ctx, widget *w, int phase)
{
    app_dirty(ctx, RGBIT(w->panel));
    if (phase == WP_DONE)
        session_auto_opacity(ctx);
}

/* Another axis for the clip plane: it starts in the middle of that axis. */
static void cb_clip_axis(void *ctx, widget *w, int phase)
{
    app *a = ctx;
    long n[3] = {a->nx, a->ny, a->nz};
    a->m.clip_pos = n[a->m.clip_axis] > 1 ? 0.5 * (double)(n[a->m.clip_axis] - 1) : 0;
    cb_model(ctx, w, phase);
}

static void cb_reconnect(void *ctx, widget *w, int phase)
{
    app *a = ctx;
    app_dirty(a, RGBIT(RG_STATUS));
    if (phase == WP_DONE && a->net.state == NET_DOWN)
        session_connect(a);
}

/* ---- building ---- */

static widget *mk(app *a, int id, int type, const char *name, const char *label, int panel,
                  widget_cb cb)
{
    widget *w = &a->widgets[id];
    memset(w, 0, sizeof *w);
    w->type = type;
    w->name = name;
    w->label = label;
    w->panel = panel;
    w->changed = cb;
    w->ctx = a;
    w->drag_point = -1;
    w->sb_grab = -1;
    return w;
}

static widget *slider(app *a, int id, const char *name, const char *label, int panel,
                      double *value, double lo, double hi, int decimals, widget_cb cb)
{
    widget *w = mk(a, id, W_SLIDER, name, label, panel, cb);
    w->value = value;
    w->min = lo;
    w->max = hi;
    w->decimals = decimals;
    return w;
}

void panels_build(app *a)
{
    model *m = &a->m;
    widget *w;
    w = mk(a, WID_FILES, W_LIST, "files", "files", RG_DATA, cb_files);
    w->items = &a->files;
    w->selected = &a->file_sel;
    w = mk(a, WID_VARS, W_LIST, "vars", "variables", RG_DATA, cb_vars);
    w->items = &a->vars;
    w->selected = &a->var_sel;
    w = slider(a, WID_TIME, "time", "time", RG_DATA, &m->time, 0, 0, 0, cb_time);
    w->integer = true;
    w->value_text = a->time_date;
    w->value_w = 120;
    w = mk(a, WID_EXTRA_DIM, W_BUTTON, "extra_dim", a->extra_label, RG_DATA, cb_extra_dim);
    w = slider(a, WID_EXTRA_IDX, "extra_index", "index", RG_DATA, &m->extra_index[0], 0, 0, 0,
               cb_model);
    w->integer = true;
    w = mk(a, WID_INFO, W_TEXT, "info", "INFO", RG_DATA, cb_redraw);
    w->items = &a->info;
    /* Playback (ANIMATE): play/pause, one step, loop, speed. */
    mk(a, WID_PLAY, W_BUTTON, "play", a->play_label, RG_DATA, cb_play);
    mk(a, WID_STEP, W_BUTTON, "step", "Step", RG_DATA, cb_step);
    w = mk(a, WID_LOOP, W_TOGGLE, "loop", "loop", RG_DATA, cb_redraw);
    w->on = &a->loop;
    w = slider(a, WID_FPS, "fps", "fps", RG_DATA, &a->play_fps, 0, 50, 0, cb_fps);
    w->integer = true;
    w->zero_text = "max";
    w->value_w = 30;

    slider(a, WID_AZ, "azimuth", "azimuth", RG_VIEW, &m->azimuth, -180, 180, 1, cb_model);
    slider(a, WID_EL, "elevation", "elevation", RG_VIEW, &m->elevation, -90, 90, 1, cb_model);
    slider(a, WID_ZOOM, "zoom", "zoom", RG_VIEW, &m->zoom, 0.25, 8, 2, cb_model);
    mk(a, WID_RESET, W_BUTTON, "reset", "Reset", RG_VIEW, cb_reset);
    /* Vertical exaggeration: a factor on the z spacing the server had. */
    slider(a, WID_EXAG, "exaggeration", "vert. x", RG_VIEW, &m->exag, 0.25, 10, 2, cb_model);
    static const char *const flip_names[3] = {"flip_x", "flip_y", "flip_z"};
    static const char *const flip_labels[3] = {"x", "y", "z"};
    for (int i = 0; i < 3; i++) {
        w = mk(a, WID_FLIPX + i, W_TOGGLE, flip_names[i], flip_labels[i], RG_VIEW, cb_model);
        w->on = &m->flip[i];
    }

    /* Clip plane: axis, side, position; the cut face as a grey ramp. */
    w = mk(a, WID_CLIP, W_TOGGLE, "clip", "clip", RG_VIEW, cb_model);
    w->on = &m->clip_on;
    w = mk(a, WID_CLIP_AXIS, W_CHOICE, "clip_axis", "", RG_VIEW, cb_clip_axis);
    w->options = vocab_axes.names;
    w->noptions = vocab_axes.n;
    w->sel = &m->clip_axis;
    w = mk(a, WID_CLIP_FLIP, W_TOGGLE, "clip_flip", "-n", RG_VIEW, cb_model);
    w->on = &m->clip_flip;
    w = slider(a, WID_CLIP_POS, "clip_offset", "at", RG_VIEW, &m->clip_pos, 0, 1, 1, cb_model);
    w->value_w = 40;
    w = mk(a, WID_CLIP_RAMP, W_TOGGLE, "clip_ramp", "ramp", RG_VIEW, cb_model);
    w->on = &m->clip_ramp;
    w = slider(a, WID_RAMP_V0, "ramp_v0", "v0", RG_VIEW, &m->ramp_v0, 0, 1, 3, cb_model);
    w->value_w = 48;
    w = slider(a, WID_RAMP_V1, "ramp_v1", "v1", RG_VIEW, &m->ramp_v1, 0, 1, 3, cb_model);
    w->value_w = 48;

    w = mk(a, WID_CMAP, W_CHOICE, "colormap", "colours", RG_CLASS, cb_model);
    w->options = vocab_colormaps.names;
    w->noptions = NPRESETS;
    w->sel = &m->colormap;
    w = mk(a, WID_TF, W_TF, "alpha", "alpha band", RG_CLASS, cb_tf);
    w->tf = &a->tf;
    w = mk(a, WID_ISO, W_TOGGLE, "iso", "ISO surface", RG_CLASS, cb_model);
    w->on = &m->iso_on;
    slider(a, WID_ISO_VALUE, "iso_value", "value", RG_CLASS, &m->iso_value, 0, 1, 3, cb_model);
    w = mk(a, WID_RANGE_ALL, W_TOGGLE, "range_all", "all steps", RG_CLASS, cb_range_all);
    w->on = &m->range_all;
    mk(a, WID_AUTO, W_BUTTON, "auto", "auto", RG_CLASS, cb_auto);

    w = mk(a, WID_SHADE, W_TOGGLE, "shade", "shading (two lights, view space)", RG_LIGHT, cb_model);
    w->on = &m->shade_on;
    static const char *const lnames[2][3] = {
        {"light0_azimuth", "light0_elevation", "light0_intensity"},
        {"light1_azimuth", "light1_elevation", "light1_intensity"}};
    for (int i = 0; i < 2; i++) {
        slider(a, WID_L0AZ + 3 * i, lnames[i][0], i ? "1 azimuth" : "0 azimuth", RG_LIGHT,
               &m->light[i].azimuth, -180, 180, 0, cb_model);
        slider(a, WID_L0EL + 3 * i, lnames[i][1], i ? "1 elev." : "0 elev.", RG_LIGHT,
               &m->light[i].elevation, -90, 90, 0, cb_model);
        slider(a, WID_L0I + 3 * i, lnames[i][2], i ? "1 intens." : "0 intens.", RG_LIGHT,
               &m->light[i].intensity, 0, 1.5, 2, cb_model);
    }

    w = mk(a, WID_RENDERER, W_CHOICE, "renderer", "renderer", RG_RENDER, cb_model);
    w->options = vocab_renderers.names;
    w->noptions = vocab_renderers.n;
    w->sel = &m->renderer;
    w = mk(a, WID_KERNEL, W_CHOICE, "kernel", "kernel", RG_RENDER, cb_model);
    w->options = vocab_kernels.names;
    w->noptions = vocab_kernels.n;
    w->sel = &m->kernel;
    slider(a, WID_QUALITY, "quality", "quality", RG_RENDER, &m->quality, VOCAB_QUALITY_MIN,
           VOCAB_QUALITY_MAX, 2, cb_model);
    w = slider(a, WID_WORKERS, "workers", "workers", RG_RENDER, &m->workers, 0, 16, 0, cb_model);
    w->integer = true;
    w->zero_text = "auto";
    w = slider(a, WID_LEVEL, "zlib_level", "zlib", RG_RENDER, &m->zlevel, 0, 9, 0, cb_model);
    w->integer = true;
    w->value_w = 24;
    w = mk(a, WID_STEREO, W_TOGGLE, "stereo", "stereo", RG_RENDER, cb_model);
    w->on = &m->stereo_on;
    w = slider(a, WID_STEREO_DEG, "stereo_sep", "sep", RG_RENDER, &m->stereo_deg, 0.5, 30, 1, cb_model);
    w->value_w = 36;

    mk(a, WID_SAVE, W_BUTTON, "save", "Save PNG", RG_OUTPUT, cb_save);
    w = mk(a, WID_SAVE_CBAR, W_TOGGLE, "save_cbar", "with colour bar", RG_OUTPUT, cb_cbar_toggle);
    w->on = &a->save_cbar;
    mk(a, WID_STATS_BTN, W_BUTTON, "stats", "STATS", RG_OUTPUT, cb_stats);
    w = mk(a, WID_STATS, W_TEXT, "stats_text", "stats", RG_OUTPUT, cb_redraw);
    w->items = &a->stats;
    mk(a, WID_RECONNECT, W_BUTTON, "reconnect", "Reconnect", RG_STATUS, cb_reconnect);
}

/* ---- layout ---- */

static void place(widget *w, int x, int y, int wd, int ht, int label_w)
{
    w->x = x;
    w->y = y;
    w->w = wd;
    w->h = ht;
    w->label_w = label_w;
}

static void trace_layout(app *a)
{
    if (!trace_enabled)
        return;
    trace("layout window 0x%lx %d %d", (unsigned long)a->win, a->win_w, a->win_h);
    static const char *const rnames[NREGIONS] = {"image",  "data",   "view",   "classification",
                                                 "lighting", "render", "output", "status",
                                                 "colorbar"};
    for (int r = 0; r < NREGIONS; r++)
        trace("layout %s %d %d %d %d", rnames[r], a->region[r].x, a->region[r].y,
              a->region[r].w, a->region[r].h);
    for (int i = 0; i < NWIDGETS; i++) {
        const widget *w = &a->widgets[i];
        trace("layout %s %d %d %d %d", w->name, w->x, w->y, w->w, w->h);
    }
    a->tf_logged[0] = '\0';
}

static int clampi(int v, int lo, int hi) { return v < lo ? lo : v > hi ? hi : v; }

/* The layout stays whole from 800x600 up (docs/splatview.1, "PANELS"):
 * the right column narrows to SV_RIGHT_W_MIN and the Data panel's lists
 * and INFO view shrink before anything leaves the window. */
void panels_layout(app *a)
{
    const int P = SV_PAD, W = a->win_w, H = a->win_h, R = SV_ROW - 2;
    rect *rg = a->region;
    int rw = clampi(W * 2 / 5 + 6, SV_RIGHT_W_MIN, SV_RIGHT_W_MAX);
    int left_w = W - rw - 3 * P;
    if (left_w < 64 + SV_CBAR_W)
        left_w = 64 + SV_CBAR_W;
    rg[RG_STATUS] = (rect){0, H - SV_STATUS_H, W, SV_STATUS_H};
    int bottom = H - SV_STATUS_H - P;
    int class_h = H < 700 ? SV_CLASS_H_SMALL : SV_CLASS_H;
    rg[RG_CLASS] = (rect){P, bottom - class_h, left_w, class_h};
    int img_h = rg[RG_CLASS].y - 2 * P;
    img_h = img_h < 16 ? 16 : img_h;
    rg[RG_IMAGE] = (rect){P, P, left_w - SV_CBAR_W, img_h};
    rg[RG_CBAR] = (rect){P + left_w - SV_CBAR_W, P, SV_CBAR_W, img_h};
    int rx = P + left_w + P;
    /* View, Lighting, Render have fixed rows; Output keeps at least a
     * button row and two lines of STATS; Data takes what is left (up to
     * 270). */
    const int view_h = 144, light_h = 104, render_h = 82, out_min = 60;
    int column = bottom - P;
    int data_h = clampi(column - (view_h + light_h + render_h + out_min + 4 * P), 150, 270);
    const int heights[] = {data_h, view_h, light_h, render_h};
    int y = P;
    static const int order[] = {RG_DATA, RG_VIEW, RG_LIGHT, RG_RENDER};
    for (int i = 0; i < 4; i++) {
        rg[order[i]] = (rect){rx, y, rw, heights[i]};
        y += heights[i] + P;
    }
    int out_h = bottom - y;
    rg[RG_OUTPUT] = (rect){rx, y, rw, out_h < 40 ? 40 : out_h};

    widget *w = a->widgets;
    const int in = 4;     /* inner margin */
    const int top = SV_TITLE_H + 4;
    /* Data: lists, time slider (dates), a line of text, the extra
     * dimension selector, INFO. */
    rect r = rg[RG_DATA];
    int list_h = clampi((r.h - top - 4 - SV_ROW - 16 - 2 * SV_ROW - in) / 2, 30, 74);
    int lw = (r.w - 3 * in) * 3 / 5;
    place(&w[WID_FILES], r.x + in, r.y + top, lw, list_h, 0);
    place(&w[WID_VARS], r.x + 2 * in + lw, r.y + top, r.w - 3 * in - lw, list_h, 0);
    int ty = r.y + top + list_h + 4;
    place(&w[WID_TIME], r.x + in, ty, r.w - 2 * in, R, 40);
    int py = ty + R + 16;   /* playback: Play, Step, loop, fps */
    place(&w[WID_PLAY], r.x + in, py, 56, R, 0);
    place(&w[WID_STEP], r.x + 2 * in + 56, py, 48, R, 0);
    place(&w[WID_LOOP], r.x + 3 * in + 104, py, 52, R, 0);
    int fps_x = r.x + 4 * in + 156;
    place(&w[WID_FPS], fps_x, py, r.x + r.w - in - fps_x, R, 28);
    int ey = py + SV_ROW;
    int bw = (r.w - 3 * in) * 2 / 5;
    place(&w[WID_EXTRA_DIM], r.x + in, ey, bw, R, 0);
    place(&w[WID_EXTRA_IDX], r.x + 2 * in + bw, ey, r.w - 3 * in - bw, R, 40);
    int info_y = ey + SV_ROW;
    place(&w[WID_INFO], r.x + in, info_y, r.w - 2 * in, r.y + r.h - in - info_y, 0);
    /* View */
    r = rg[RG_VIEW];
    place(&w[WID_AZ], r.x + in, r.y + top, r.w - 2 * in, R, 72);
    place(&w[WID_EL], r.x + in, r.y + top + SV_ROW, r.w - 2 * in, R, 72);
    place(&w[WID_ZOOM], r.x + in, r.y + top + 2 * SV_ROW, r.w - 3 * in - 70, R, 72);
    place(&w[WID_RESET], r.x + r.w - in - 70, r.y + top + 2 * SV_ROW, 70, R, 0);
    int ex_w = (r.w - 2 * in) * 11 / 20;
    place(&w[WID_EXAG], r.x + in, r.y + top + 3 * SV_ROW, ex_w, R, 72);
    int fx = r.x + in + ex_w + 40, fw = (r.x + r.w - in - fx) / 3;   /* after "flip" */
    for (int i = 0; i < 3; i++)
        place(&w[WID_FLIPX + i], fx + i * fw, r.y + top + 3 * SV_ROW, fw - 2, R, 0);
    /* clip: on, axis, side, position; ramp v0 v1 */
    int cy = r.y + top + 4 * SV_ROW;
    place(&w[WID_CLIP], r.x + in, cy, 46, R, 0);
    place(&w[WID_CLIP_AXIS], r.x + in + 48, cy, 66, R, 0);
    place(&w[WID_CLIP_FLIP], r.x + in + 118, cy, 40, R, 0);
    place(&w[WID_CLIP_POS], r.x + in + 160, cy, r.w - 2 * in - 160, R, 20);
    cy += SV_ROW;
    place(&w[WID_CLIP_RAMP], r.x + in, cy, 56, R, 0);
    int rmw = (r.w - 2 * in - 60 - in) / 2;
    place(&w[WID_RAMP_V0], r.x + in + 60, cy, rmw, R, 20);
    place(&w[WID_RAMP_V1], r.x + 2 * in + 60 + rmw, cy, rmw, R, 20);
    /* Classification */
    r = rg[RG_CLASS];
    place(&w[WID_CMAP], r.x + in, r.y + top, r.w - 4 * in - 136, R, 60);
    place(&w[WID_RANGE_ALL], r.x + r.w - 2 * in - 132, r.y + top, 82, R, 0);
    place(&w[WID_AUTO], r.x + r.w - in - 48, r.y + top, 48, R, 0);
    int tf_y = r.y + top + SV_ROW;
    int tf_h = r.y + r.h - in - SV_ROW - tf_y;
    place(&w[WID_TF], r.x + in, tf_y, r.w - 2 * in, tf_h, 0);
    place(&w[WID_ISO], r.x + in, r.y + r.h - in - R, 100, R, 0);
    place(&w[WID_ISO_VALUE], r.x + 2 * in + 100, r.y + r.h - in - R, r.w - 3 * in - 100, R, 40);
    /* Lighting */
    r = rg[RG_LIGHT];
    place(&w[WID_SHADE], r.x + in, r.y + top, r.w - 2 * in, R, 0);
    int half = (r.w - 3 * in) / 2;
    for (int i = 0; i < 2; i++)
        for (int k = 0; k < 3; k++)
            place(&w[WID_L0AZ + 3 * i + k], r.x + in + i * (half + in),
                  r.y + top + SV_ROW * (k + 1), half, R, rw < 400 ? 58 : 66);
    /* Render */
    r = rg[RG_RENDER];
    half = (r.w - 3 * in) / 2;
    place(&w[WID_RENDERER], r.x + in, r.y + top, half, R, 60);
    place(&w[WID_KERNEL], r.x + 2 * in + half, r.y + top, half, R, 44);
    place(&w[WID_QUALITY], r.x + in, r.y + top + SV_ROW, half, R, 60);
    place(&w[WID_WORKERS], r.x + 2 * in + half, r.y + top + SV_ROW, half, R, 50);
    int lv_w = (r.w - 3 * in) / 3;
    place(&w[WID_LEVEL], r.x + in, r.y + top + 2 * SV_ROW, lv_w, R, 36);
    place(&w[WID_STEREO], r.x + 2 * in + lv_w, r.y + top + 2 * SV_ROW, 64, R, 0);
    int sd_x = r.x + 3 * in + lv_w + 64;
    place(&w[WID_STEREO_DEG], sd_x, r.y + top + 2 * SV_ROW, r.x + r.w - in - sd_x, R, 26);
    /* Output */
    r = rg[RG_OUTPUT];
    place(&w[WID_SAVE], r.x + in, r.y + top, 90, R, 0);
    place(&w[WID_SAVE_CBAR], r.x + 2 * in + 90, r.y + top, 120, R, 0);
    place(&w[WID_STATS_BTN], r.x + 3 * in + 210, r.y + top, 90, R, 0);
    int st_y = r.y + top + SV_ROW;
    place(&w[WID_STATS], r.x + in, st_y, r.w - 2 * in, r.y + r.h - in - st_y, 0);
    /* Status */
    r = rg[RG_STATUS];
    place(&w[WID_RECONNECT], r.x + r.w - 94, r.y + 1, 90, r.h - 2, 0);
    trace_layout(a);
}

widget *panels_widget_at(app *a, int x, int y)
{
    for (int i = 0; i < NWIDGETS; i++)
        if (widget_contains(&a->widgets[i], x, y))
            return &a->widgets[i];
    return NULL;
}

/* ---- drawing ---- */

static int decimals_for(double span)
{
    if (span <= 0)
        return 2;
    int d = 3 - (int)floor(log10(span));
    return d < 0 ? 0 : d > 5 ? 5 : d;
}

/* Enabled states and ranges that follow the server's answers. */
static void sync_widgets(app *a)
{
    widget *w = a->widgets;
    w[WID_TIME].max = a->nt > 1 ? (double)(a->nt - 1) : 0;
    w[WID_TIME].disabled = !a->have_var || a->nt <= 1;
    /* The step's date once TIME answered for the step the slider is at. */
    w[WID_TIME].value_text = lround(a->m.time) == a->time_ok ? a->time_date : NULL;
    model *m = &a->m;
    if (m->extra_sel < 0 || m->extra_sel >= m->nextra)
        m->extra_sel = 0;
    w[WID_EXTRA_DIM].disabled = m->nextra <= 1;
    w[WID_EXTRA_IDX].disabled = m->nextra == 0;
    w[WID_EXTRA_IDX].value = &m->extra_index[m->extra_sel];
    w[WID_EXTRA_IDX].max = m->nextra ? (double)(m->extra_size[m->extra_sel] - 1) : 0;
    if (m->nextra == 0)
        snprintf(a->extra_label, sizeof a->extra_label, "no extra dims");
    else
        snprintf(a->extra_label, sizeof a->extra_label, "%.40s (%d/%d)", m->extra_name[m->extra_sel],
                 m->extra_sel + 1, m->nextra);
    w[WID_EXAG].disabled = !m->have_spacing;
    for (int i = 0; i < 3; i++)
        w[WID_FLIPX + i].disabled = !a->have_var;
    w[WID_ISO_VALUE].min = a->tf.lo;
    w[WID_ISO_VALUE].max = a->tf.hi;
    w[WID_ISO_VALUE].decimals = decimals_for(a->tf.hi - a->tf.lo);
    w[WID_ISO_VALUE].disabled = !a->m.iso_on || !a->tf.have_range;
    w[WID_RECONNECT].disabled = a->net.state != NET_DOWN;
    bool series = a->have_var && a->nt > 1;
    w[WID_PLAY].disabled = w[WID_STEP].disabled = !series;
    w[WID_RANGE_ALL].disabled = !a->have_var;
    w[WID_AUTO].disabled = !a->have_var;
    long axis_n[3] = {a->nx, a->ny, a->nz};
    int ax = m->clip_axis >= 0 && m->clip_axis < 3 ? m->clip_axis : 0;
    w[WID_CLIP].disabled = !a->have_var;
    w[WID_CLIP_AXIS].disabled = w[WID_CLIP_FLIP].disabled = w[WID_CLIP_RAMP].disabled =
        !a->have_var || !m->clip_on;
    w[WID_CLIP_POS].max = axis_n[ax] > 1 ? (double)(axis_n[ax] - 1) : 1;
    w[WID_CLIP_POS].disabled = !a->have_var || !m->clip_on;
    for (int i = WID_RAMP_V0; i <= WID_RAMP_V1; i++) {
        w[i].min = a->tf.lo;
        w[i].max = a->tf.hi;
        w[i].decimals = decimals_for(a->tf.hi - a->tf.lo);
        w[i].disabled = !a->have_var || !m->clip_on || !m->clip_ramp || !a->tf.have_range;
    }
    w[WID_STEREO_DEG].disabled = !m->stereo_on;
    for (int i = WID_L0AZ; i <= WID_L1I; i++)
        w[i].disabled = !a->m.shade_on;
}

static void trace_tf_points(app *a)
{
    if (!trace_enabled || !a->tf.have_range)
        return;
    char line[2048];
    size_t pos = 0;
    line[0] = '\0';
    for (int i = 0; i < a->m.alpha.n && pos + 24 < sizeof line; i++) {
        int x, y;
        tf_point_xy(&a->widgets[WID_TF], i, &x, &y);
        pos += (size_t)snprintf(line + pos, sizeof line - pos, " %d,%d", x, y);
    }
    if (strcmp(line, a->tf_logged) != 0) {
        snprintf(a->tf_logged, sizeof a->tf_logged, "%s", line);
        trace("tf points%s", line);
    }
}

static void format_bytes(char *buf, size_t n, double b)
{
    if (b >= 1 << 20)
        snprintf(buf, n, "%.2f MB", b / (1 << 20));
    else
        snprintf(buf, n, "%.1f KB", b / 1024);
}

/* Frames per second over the last burst of frames (gaps under a second),
 * and the bytes a second the socket received over that burst (the link
 * throughput the frames get: payloads, headers and replies). */
static double recent_fps(const app *a, double *bytes_per_s)
{
    *bytes_per_s = 0;
    int n = a->nframe_times < FRAME_TIMES ? a->nframe_times : FRAME_TIMES;
    if (n < 2)
        return 0;
    int last = (a->nframe_times - 1) % FRAME_TIMES;
    int k = 1;
    double t_last = a->frame_times[last], t_first = t_last;
    for (; k < n; k++) {
        double t = a->frame_times[(last - k + FRAME_TIMES) % FRAME_TIMES];
        if (t_first - t > 1000)
            break;
        t_first = t;
    }
    if (k < 2 || t_last <= t_first)
        return 0;
    int first = (last - (k - 1) + FRAME_TIMES) % FRAME_TIMES;
    *bytes_per_s = (double)(a->frame_bytes_in[last] - a->frame_bytes_in[first]) * 1000.0 /
                   (t_last - t_first);
    return (k - 1) * 1000.0 / (t_last - t_first);
}

static void draw_status(app *a)
{
    rect r = a->region[RG_STATUS];
    drw *d = &a->d;
    drw_rect(d, r.x, r.y, r.w, r.h, COL_TITLE, 1);
    char left[256], bytes[32], link[32], enc[32];
    if (a->have_frame) {
        double bps;
        double fps = recent_fps(a, &bps);
        format_bytes(bytes, sizeof bytes, (double)a->frame_bytes);
        format_bytes(link, sizeof link, bps);
        if (a->frame_enc == ENC_DELTA)
            snprintf(enc, sizeof enc, "delta %d tiles", a->frame_tiles);
        else
            snprintf(enc, sizeof enc, "%s %.1f:1", frame_encoding_name(a->frame_enc),
                     a->frame_bytes ? (double)a->frame_raw / (double)a->frame_bytes : 0.0);
        char dropped[32] = "";
        if (a->frames_dropped)
            snprintf(dropped, sizeof dropped, " | %ld dropped", a->frames_dropped);
        snprintf(left, sizeof left, "%.1f fps | %s/frame | link %s/s | %s | render %.1f ms | %dx%d%s%s",
                 fps, bytes, link, enc, a->render_ms, a->fw, a->fh,
                 a->shown_low ? " (drag)" : "", dropped);
        if (trace_enabled && strcmp(left, a->status_logged) != 0) {
            snprintf(a->status_logged, sizeof a->status_logged, "%s", left);
            trace("status %s", left);
        }
    } else {
        snprintf(left, sizeof left, "no frame yet");
    }
    int x = r.x + 4, avail = a->widgets[WID_RECONNECT].x - 8 - x;
    if (a->progress_on) {
        /* PROGRESS <done> <total> <what>: a bar with its numbers, first. */
        const int bar_w = 180;
        int fill = (int)((double)bar_w * (double)a->progress_done / (double)a->progress_total);
        fill = fill < 0 ? 0 : fill > bar_w ? bar_w : fill;
        drw_rect(d, x, r.y + 3, bar_w, r.h - 6, COL_WELL, 1);
        drw_rect(d, x, r.y + 3, fill, r.h - 6, COL_OK, 1);
        drw_rect(d, x, r.y + 3, bar_w, r.h - 6, COL_KNOB, 0);
        char ptext[64];
        snprintf(ptext, sizeof ptext, "%s %ld/%ld", a->progress_what, a->progress_done,
                 a->progress_total);
        drw_text(d, x + 4, r.y, bar_w - 8, r.h, COL_BLACK, ALIGN_LEFT, ptext);
        trace("progress bar %ld %ld %d %d %d %d %d %s", a->progress_done, a->progress_total, x,
              r.y + 3, bar_w, r.h - 6, fill, a->progress_what);
        x += bar_w + 8;
        avail -= bar_w + 8;
    }
    int lw = drw_text_width(d, left);
    drw_text(d, x, r.y, avail, r.h, COL_WHITE, ALIGN_LEFT, left);
    if (a->message[0] && lw + 20 < avail)
        drw_text(d, x + lw + 16, r.y, avail - lw - 16, r.h, a->message_error ? COL_ERROR : COL_OK,
                 ALIGN_LEFT, a->message);
    widget_draw(d, &a->widgets[WID_RECONNECT]);
}

static void draw_data_extras(app *a, rect r)
{
    char text[700];
    const widget *t = &a->widgets[WID_TIME];
    if (a->have_var && !a->have_values)
        snprintf(text, sizeof text, "%.200s %ldx%ldx%ld, no valid values%s", a->var_ok, a->nx, a->ny,
                 a->nz, a->nt > 1 ? " at this step" : "");
    else if (a->have_var && a->nt > 1 && a->playing) {
        /* Playing: the step, its date (the STEP line) and the frames per
         * second measured here. */
        double bps;
        snprintf(text, sizeof text, "playing %.1f fps: step %ld of %ld: %.160s",
                 recent_fps(a, &bps), (long)lround(a->m.time) + 1, a->nt, a->time_label);
    } else if (a->have_var && a->nt > 1)
        /* The step and its date first: the line is clipped at the right. */
        snprintf(text, sizeof text, "step %ld of %ld: %.160s; %.200s %ldx%ldx%ld, range %.4g .. %.4g",
                 (long)lround(a->m.time) + 1, a->nt, a->time_label, a->var_ok, a->nx, a->ny, a->nz,
                 a->vmin, a->vmax);
    else if (a->have_var)
        snprintf(text, sizeof text, "%.200s %ldx%ldx%ld, range %.4g .. %.4g, one time step",
                 a->var_ok, a->nx, a->ny, a->nz, a->vmin, a->vmax);
    else
        snprintf(text, sizeof text, "%s", a->m.open[0] ? "opening..." : "no dataset open");
    drw_text(&a->d, r.x + 4, t->y + t->h, r.w - 8, 16, COL_FG, ALIGN_LEFT, text);
}

static void draw_panel(app *a, int rg)
{
    rect r = a->region[rg];
    drw *d = &a->d;
    drw_rect(d, r.x, r.y, r.w, r.h, COL_PANEL, 1);
    drw_rect(d, r.x, r.y, r.w, SV_TITLE_H, COL_TITLE, 1);
    char title[200];
    if (rg == RG_DATA && a->m.open[0])
        snprintf(title, sizeof title, "Data: %s", a->m.open + 5);
    else
        snprintf(title, sizeof title, "%s", region_titles[rg]);
    drw_text(d, r.x + 4, r.y, r.w - 8, SV_TITLE_H, COL_WHITE, ALIGN_LEFT, title);
    for (int i = 0; i < NWIDGETS; i++)
        if (a->widgets[i].panel == rg)
            widget_draw(d, &a->widgets[i]);
    if (rg == RG_DATA)
        draw_data_extras(a, r);
    if (rg == RG_VIEW) {
        const widget *f = &a->widgets[WID_FLIPX];
        drw_text(d, f->x - 32, f->y, 30, f->h, a->have_var ? COL_FG : COL_DIM, ALIGN_LEFT, "flip");
    }
    if (rg == RG_CLASS)
        trace_tf_points(a);
}

void panels_draw(app *a, unsigned regions)
{
    sync_widgets(a);
    for (int rg = 0; rg < NREGIONS; rg++) {
        if (!(regions & RGBIT(rg)) || rg == RG_IMAGE)
            continue;
        if (rg == RG_STATUS)
            draw_status(a);
        else if (rg == RG_CBAR)
            cbar_draw(a);
        else
            draw_panel(a, rg);
    }
}
