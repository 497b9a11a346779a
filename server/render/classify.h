/* Classification: data value -> colour and opacity by lookup tables.
 *
 * A volume's values are quantised to CLS_LUT_SIZE entries over its range
 * [min, max] (the "tf index" of a voxel); the colour band and the alpha band
 * (piecewise linear control points in data units, docs/protocol.md
 * COLORMAP/OPACITY) are evaluated at the entry centres.  Opacities in the
 * bands are per unit length (the unit is the smallest voxel spacing); the
 * renderers correct them for their actual sample spacing d (TRex, eq. 7):
 *     a' = 1 - (1 - a)^(d / unit)
 * so that the look does not change with QUALITY or the view.  Colours are
 * premultiplied by the corrected opacity where they are used.
 *
 * ISO replaces the alpha band by Levoy's gradient-weighted iso-surface
 * classification (Levoy 1988, "Display of surfaces from volume data",
 * eq. 3), evaluated per voxel because it depends on |grad f|.
 *
 * Colour band presets (gray, hot, ...) live in server/render/colormap.c; here only
 * control points are seen. */
#ifndef SPLATD_CLASSIFY_H
#define SPLATD_CLASSIFY_H

#include <stdint.h>

#include "server/render/params.h"

#define CLS_LUT_SIZE 4096
#define CLS_EMPTY 0xFFFFu /* tf index of a missing voxel (fill, NaN, out of range) */

/* Quantisation of data values to tf indices. */
typedef struct cls_range {
    float lo, hi;
    float scale; /* (CLS_LUT_SIZE - 1) / (hi - lo), 0 for a constant volume */
} cls_range;

void cls_range_init(cls_range *r, float lo, float hi);

static inline uint16_t cls_index(const cls_range *r, float v)
{
    float t = (v - r->lo) * r->scale + 0.5f;
    if (!(t > 0.0f)) /* also NaN */
        return 0;
    if (t >= (float)(CLS_LUT_SIZE - 1))
        return CLS_LUT_SIZE - 1;
    return (uint16_t)t;
}

/* The data value an entry stands for. */
double cls_entry_value(const cls_range *r, int idx);

/* Colour band at every entry (components 0..1), clamped to the end points
 * outside the control range; each entry is (r, g, b, 0), so that a
 * renderer loads it as one vector. */
void cls_color_table(const tf_color_point *pts, int n, const cls_range *r,
                     float rgb[CLS_LUT_SIZE][4]);
/* Entries [i0, i1) only (tables filled on several threads). */
void cls_color_table_range(const tf_color_point *pts, int n, const cls_range *r,
                           float rgb[CLS_LUT_SIZE][4], int i0, int i1);

/* Alpha band at every entry: opacity per unit length, 0..1. */
void cls_alpha_table(const tf_alpha_point *pts, int n, const cls_range *r,
                     float alpha[CLS_LUT_SIZE]);

/* Which opacity indices a voxel list keeps: those not transparent.  One
 * rule for the classification (render.c) and for the MPI ranks' counts
 * made from values alone (render_frame.c, render_count_part). */
static inline void cls_keep_table(const float alpha[CLS_LUT_SIZE], uint8_t keep[CLS_LUT_SIZE])
{
    for (int k = 0; k < CLS_LUT_SIZE; k++)
        keep[k] = alpha[k] > 0;
}

/* TRex, eq. 7: the opacity of a sample of length d (in units) from the
 * opacity a of one unit. */
double cls_correct_opacity(double a, double d_units);

/* out[i] = cls_correct_opacity(a[i], d_units) for n entries. */
void cls_correct_table(const float *a, int n, double d_units, float *out);

/* The same from log_clear[i] = log(1 - a[i]) (cls_log_clear_table, once per
 * opacity setting): one exponential per entry and frame instead of a
 * logarithm and an exponential. */
void cls_log_clear_table(const float *a, int n, double *log_clear);
void cls_correct_table_log(const double *log_clear, int n, double d_units, float *out);

/* Levoy 1988, eq. 3: opacity of a voxel of value f with gradient magnitude
 * gmag (data units per unit length) for an iso-surface of value fv, transition
 * width r (units of length) and opacity av. */
double cls_iso_opacity(double f, double gmag, double fv, double r, double av);

/* What a classification (render.c's cache) is computed from, and its key:
 * level 1, the voxel codes, from the volume, its grid and the spacing;
 * level 2, the opacity of every value, from the alpha band or, under ISO,
 * the ISO settings (the colour band and the lights are per-frame tables,
 * no part of it).  Made by cls_key_make only, on a zeroed struct with what
 * does not apply left zero (the alpha band under ISO, the ISO settings
 * without it, points past nalpha), so that two keys are the same setting
 * exactly when their bytes are equal: compare them whole with memcmp (a
 * part, grid or opacity, likewise) and copy them with memcpy, not member
 * by member (which need not copy the padding). */
typedef struct cls_key {
    struct cls_grid_key {
        uint64_t vol_id;
        int n[3];
        double spacing[3];
    } grid;
    struct cls_opacity_key {
        bool iso_on;
        double iso_value, iso_width, iso_opacity;
        int nalpha;
        tf_alpha_point alpha[TF_MAX_POINTS];
    } opacity;
} cls_key;

void cls_key_make(cls_key *k, uint64_t vol_id, const int n[3], const double spacing[3],
                  const tf_params *tf);

/* ISO opacities are stored per voxel as a 12-bit code of a/av. */
#define CLS_ISO_LEVELS (CLS_LUT_SIZE - 1)

/* Per-unit opacity of each ISO code 0..CLS_LUT_SIZE-1. */
void cls_iso_table(double av, float alpha[CLS_LUT_SIZE]);

#endif
