/* The last step of a frame: the splat image (premultiplied RGBA floats,
 * possibly at another resolution than the output) resampled to the output
 * image, with the background composited in (final pixel = C + (1 - A) *
 * background, docs/protocol.md) and converted to 8-bit RGBA.
 *
 * The splat image relates to the output by a scale r (splat pixels per
 * output pixel, same origin): r < 1 when a magnified volume was splatted at
 * data resolution (bilinear upsampling), r = 1 for the same grid, r > 1 when
 * it was supersampled (box-filter downsampling). */
#ifndef SPLATD_RESAMPLE_H
#define SPLATD_RESAMPLE_H

#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "server/render/frame_threads.h"
#include "shared/error.h"

/* The image being resampled (set by resample_prepare). */
typedef struct resample_job {
    const float *win;    /* ww x wh premultiplied RGBA pixels from (wx0, wy0) */
    int wx0, wy0, ww, wh;
    double r;
    int W, H;
    double bg[3];
    uint8_t *out;        /* W x H x 4 bytes */
    int nthreads;        /* resample_run will be called on this many threads */
    int ox0, ox1;        /* upsampling: the output columns that see the window */
    /* resample_prepare_warp: win is filled first from the sheared image */
    bool warp;
    double map[2][3];    /* splat image (x, y, 1) -> sheared image pixel coordinates */
    const float *src;    /* the sheared window: src_w x src_h pixels from (src_x0, src_y0) */
    int src_x0, src_y0, src_w, src_h;
} resample_job;

/* Scratch memory kept between frames (no allocation per frame). */
typedef struct resample_buffers {
    resample_job job;
    uint32_t *bg_row;    /* a row of background pixels (upsampling) */
    size_t bg_row_cap;
    float *row;          /* one row of floats per thread */
    size_t row_cap;
    uint32_t *packed;    /* upsampling: the padded window's rows, horizontally
                            interpolated to the output's columns, 8-bit */
    size_t packed_cap;
    int *tap_index;
    float *tap_weight;
    uint16_t *tap_weight8;
    size_t taps_cap;
    /* several threads: the next band of rows to take, per pass */
    atomic_int next_band[3];
    float *warped;       /* the screen window warped from the sheared one */
    size_t warped_cap;
} resample_buffers;

void resample_free(resample_buffers *b);

/* win: ww x wh premultiplied RGBA pixels covering the splat image from
 * (wx0, wy0); everything outside it is transparent.  out: W x H x 4 bytes.
 * Errors: 500 no memory. */
int resample_to_output(resample_buffers *b, const float *win, int wx0, int wy0, int ww, int wh,
                       double r, int W, int H, const double background[3], uint8_t *out,
                       sp_err *err);

/* The same on several threads (the frame's threads, docs/design.md, "One
 * frame", step 4): resample_prepare (one thread: memory and filter taps), then
 * resample_run on each of nthreads threads, which take bands of
 * RESAMPLE_BAND_ROWS rows in turn (a slower core takes fewer).
 * Upsampling has two passes (the window's rows interpolated horizontally,
 * then the output rows); between them the threads meet at `sync` (unused
 * when nthreads is 1).  The result is the same bytes for any nthreads. */
#define RESAMPLE_BAND_ROWS 8

int resample_prepare(resample_buffers *b, const float *win, int wx0, int wy0, int ww, int wh,
                     double r, int W, int H, const double background[3], uint8_t *out,
                     int nthreads, sp_err *err);
void resample_run(resample_buffers *b, int thread, int nthreads, const render_barrier *sync);

/* The sheared splat image (docs/render.md, "The sheared splat image"):
 * win holds ww x wh pixels of it from (wx0, wy0).  Its pixel coordinates
 * are map (x, y, 1) of the splat image's at scale r (pixel i covers [i,
 * i + 1)); the splat image's window that the sheared one covers is first
 * filled with bilinear samples of it (premultiplied floats; outside it,
 * transparent), then resampled to the output as above.  resample_run does
 * both, on nthreads threads. */
int resample_prepare_warp(resample_buffers *b, const float *win, int wx0, int wy0, int ww, int wh,
                          const double map[2][3], double r, int W, int H,
                          const double background[3], uint8_t *out, int nthreads, sp_err *err);

#endif
