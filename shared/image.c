#include "shared/image.h"

#include <errno.h>
#include <png.h>
#include <setjmp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define IMAGE_MAX_SIDE 65535

static int check_args(const char *what, const uint8_t *px, int w, int h, int channels, sp_err *err)
{
    if (!px || w <= 0 || h <= 0 || w > IMAGE_MAX_SIDE || h > IMAGE_MAX_SIDE)
        return sp_fail(err, SP_BAD_REQUEST, "%s: bad image size %dx%d", what, w, h);
    if (channels != 1 && channels != 3 && channels != 4)
        return sp_fail(err, SP_BAD_REQUEST, "%s: channels must be 1, 3 or 4, got %d", what, channels);
    return 0;
}

/* libpng reports errors through a callback that must not return; we keep
 * its message and longjmp back to image_write_png. */
typedef struct png_failure {
    jmp_buf jump;
    char text[200];
} png_failure;

static void on_png_error(png_structp png, png_const_charp msg)
{
    png_failure *f = png_get_error_ptr(png);
    snprintf(f->text, sizeof f->text, "%s", msg ? msg : "libpng error");
    longjmp(f->jump, 1);
}

static void on_png_warning(png_structp png, png_const_charp msg)
{
    (void)png;
    (void)msg;
}

int image_write_png_file(FILE *f, const uint8_t *px, int w, int h, int channels, sp_err *err)
{
    int rc = check_args("PNG", px, w, h, channels, err);
    if (rc)
        return rc;
    /* volatile: these are read after a longjmp. */
    png_failure *volatile fail = calloc(1, sizeof(png_failure));
    png_structp volatile png = NULL;
    png_infop volatile info = NULL;
    if (!fail)
        return sp_fail(err, SP_INTERNAL, "out of memory writing PNG");
    png = png_create_write_struct(PNG_LIBPNG_VER_STRING, fail, on_png_error, on_png_warning);
    if (png)
        info = png_create_info_struct(png);
    if (!png || !info) {
        png_structp p = png;
        png_infop i = info;
        png_destroy_write_struct(p ? &p : NULL, i ? &i : NULL);
        free(fail);
        return sp_fail(err, SP_INTERNAL, "out of memory writing PNG");
    }
    if (setjmp(fail->jump)) {
        png_structp p = png;
        png_infop i = info;
        png_destroy_write_struct(&p, &i);
        rc = sp_fail(err, SP_INTERNAL, "PNG write failed: %s", fail->text);
        free(fail);
        return rc;
    }
    static const int color_type[5] = {0, PNG_COLOR_TYPE_GRAY, 0, PNG_COLOR_TYPE_RGB,
                                      PNG_COLOR_TYPE_RGB_ALPHA};
    png_init_io(png, f);
    /* Frames are written while a user waits: a fast zlib level is enough. */
    png_set_compression_level(png, 3);
    png_set_IHDR(png, info, (png_uint_32)w, (png_uint_32)h, 8, color_type[channels],
                 PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_write_info(png, info);
    size_t stride = (size_t)w * (size_t)channels;
    for (int y = 0; y < h; y++)
        png_write_row(png, (png_const_bytep)(px + (size_t)y * stride));
    png_write_end(png, info);
    {
        png_structp p = png;
        png_infop i = info;
        png_destroy_write_struct(&p, &i);
    }
    free(fail);
    if (fflush(f) != 0 || ferror(f))
        return sp_fail(err, SP_INTERNAL, "PNG write failed: %s", strerror(errno));
    return 0;
}

int image_write_ppm_file(FILE *f, const uint8_t *px, int w, int h, int channels, sp_err *err)
{
    int rc = check_args("PPM", px, w, h, channels, err);
    if (rc)
        return rc;
    errno = 0;
    int ok = fprintf(f, "P6\n%d %d\n255\n", w, h) > 0;
    uint8_t *row = malloc((size_t)w * 3);
    if (!row)
        ok = 0;
    for (int y = 0; ok && y < h; y++) {
        const uint8_t *src = px + (size_t)y * (size_t)w * (size_t)channels;
        for (int x = 0; x < w; x++) {
            const uint8_t *s = src + (size_t)x * (size_t)channels;
            row[3 * x + 0] = s[0];
            row[3 * x + 1] = channels == 1 ? s[0] : s[1];
            row[3 * x + 2] = channels == 1 ? s[0] : s[2];
        }
        ok = fwrite(row, 3, (size_t)w, f) == (size_t)w;
    }
    free(row);
    if (ok && fflush(f) != 0)
        ok = 0;
    if (!ok)
        return sp_fail(err, SP_INTERNAL, "PPM write failed: %s",
                       errno ? strerror(errno) : "short write");
    return 0;
}

typedef int (*write_fn)(FILE *, const uint8_t *, int, int, int, sp_err *);

static int write_path(write_fn fn, const char *what, const char *path, const uint8_t *px, int w,
                      int h, int channels, sp_err *err)
{
    int rc = check_args(what, px, w, h, channels, err);
    if (rc)
        return rc;
    FILE *f = fopen(path, "wb");
    if (!f)
        return sp_fail(err, SP_INTERNAL, "cannot write %s: %s", path, strerror(errno));
    rc = fn(f, px, w, h, channels, err);
    if (fclose(f) != 0 && rc == 0)
        rc = sp_fail(err, SP_INTERNAL, "cannot write %s: %s", path, strerror(errno));
    return rc;
}

int image_write_png(const char *path, const uint8_t *px, int w, int h, int channels, sp_err *err)
{
    return write_path(image_write_png_file, "PNG", path, px, w, h, channels, err);
}

int image_write_ppm(const char *path, const uint8_t *px, int w, int h, int channels, sp_err *err)
{
    return write_path(image_write_ppm_file, "PPM", path, px, w, h, channels, err);
}
