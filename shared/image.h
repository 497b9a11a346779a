/* Image files: PNG (through libpng) and binary PPM (P6), written to a path
 * or to an open stream.  Pixels are 8-bit, rows top first, `channels`
 * interleaved components per pixel: 1 = gray, 3 = RGB, 4 = RGBA.  The daemon
 * writes to the stream of its mkstemp descriptor and renames (atomic SAVE);
 * these functions only write the one file. */
#ifndef SPLATD_IMAGE_H
#define SPLATD_IMAGE_H

#include <stdint.h>
#include <stdio.h>

#include "shared/error.h"

/* PNG: gray, RGB or RGBA as given (no alpha dropped).  Errors: 400 bad
 * size/channels, 500 cannot write (text from errno or libpng). */
int image_write_png(const char *path, const uint8_t *px, int w, int h, int channels, sp_err *err);

/* Binary PPM "P6 <w> <h> 255\n" + w*h*3 bytes.  Gray is replicated into
 * r = g = b; RGBA drops alpha (PPM has none). */
int image_write_ppm(const char *path, const uint8_t *px, int w, int h, int channels, sp_err *err);

/* The same onto an open stream (written and flushed, not closed: the caller
 * owns f).  On error f holds a partial image. */
int image_write_png_file(FILE *f, const uint8_t *px, int w, int h, int channels, sp_err *err);
int image_write_ppm_file(FILE *f, const uint8_t *px, int w, int h, int channels, sp_err *err);

#endif
