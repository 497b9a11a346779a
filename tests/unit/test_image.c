/* Image writers: PNG read back through libpng (its simplified reading API,
 * a path independent of the writer), PPM checked byte by byte against the
 * P6 format; channels 1, 3, 4; bad arguments and unwritable paths. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>

#include <cmocka.h>
#include <png.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "shared/image.h"

#define W 37
#define H 23

static char dir[64];

static int setup(void **state)
{
    snprintf(dir, sizeof dir, "/tmp/splatd_test_image_XXXXXX");
    return mkdtemp(dir) ? 0 : -1;
}

static int teardown(void **state)
{
    char cmd[128];
    snprintf(cmd, sizeof cmd, "rm -rf %s", dir);
    return system(cmd) == 0 ? 0 : -1;
}

static uint8_t *pattern(int channels)
{
    uint8_t *px = malloc((size_t)W * H * channels);
    for (int y = 0; y < H; y++)
        for (int x = 0; x < W; x++)
            for (int c = 0; c < channels; c++)
                px[((size_t)y * W + x) * channels + c] = (uint8_t)(x * 7 + y * 13 + c * 61);
    return px;
}

static void png_round_trip(int channels)
{
    char path[128];
    snprintf(path, sizeof path, "%s/t%d.png", dir, channels);
    uint8_t *px = pattern(channels);
    sp_err err;
    assert_int_equal(image_write_png(path, px, W, H, channels, &err), 0);

    png_image img;
    memset(&img, 0, sizeof img);
    img.version = PNG_IMAGE_VERSION;
    assert_true(png_image_begin_read_from_file(&img, path));
    assert_int_equal(img.width, W);
    assert_int_equal(img.height, H);
    static const png_uint_32 fmt[5] = {0, PNG_FORMAT_GRAY, 0, PNG_FORMAT_RGB, PNG_FORMAT_RGBA};
    /* the file's own format says how many channels were written */
    assert_int_equal(PNG_IMAGE_PIXEL_CHANNELS(img.format), channels);
    img.format = fmt[channels];
    uint8_t *back = malloc(PNG_IMAGE_SIZE(img));
    assert_true(png_image_finish_read(&img, NULL, back, 0, NULL));
    assert_memory_equal(back, px, (size_t)W * H * channels);
    free(back);
    free(px);
}

static void test_png_gray(void **state) { png_round_trip(1); }
static void test_png_rgb(void **state) { png_round_trip(3); }
static void test_png_rgba(void **state) { png_round_trip(4); }

static void ppm_bytes(int channels)
{
    char path[128];
    snprintf(path, sizeof path, "%s/t%d.ppm", dir, channels);
    uint8_t *px = pattern(channels);
    sp_err err;
    assert_int_equal(image_write_ppm(path, px, W, H, channels, &err), 0);
    FILE *f = fopen(path, "rb");
    assert_non_null(f);
    static uint8_t buf[64 + W * H * 3 + 16];
    size_t n = fread(buf, 1, sizeof buf, f);
    fclose(f);
    char header[32];
    int hl = snprintf(header, sizeof header, "P6\n%d %d\n255\n", W, H);
    assert_int_equal(n, (size_t)hl + (size_t)W * H * 3);
    assert_memory_equal(buf, header, (size_t)hl);
    for (int i = 0; i < W * H; i++) {
        const uint8_t *s = px + (size_t)i * channels, *d = buf + hl + (size_t)i * 3;
        uint8_t r = s[0], g = channels == 1 ? s[0] : s[1], b = channels == 1 ? s[0] : s[2];
        assert_int_equal(d[0], r);
        assert_int_equal(d[1], g);
        assert_int_equal(d[2], b);
    }
    free(px);
}

static void test_ppm_gray(void **state) { ppm_bytes(1); }
static void test_ppm_rgb(void **state) { ppm_bytes(3); }
static void test_ppm_rgba(void **state) { ppm_bytes(4); }

static void test_bad_arguments(void **state)
{
    char path[128];
    snprintf(path, sizeof path, "%s/bad.png", dir);
    uint8_t px[16] = {0};
    sp_err err;
    assert_int_equal(image_write_png(path, px, 2, 2, 2, &err), SP_BAD_REQUEST);
    assert_int_equal(image_write_ppm(path, px, 2, 2, 5, &err), SP_BAD_REQUEST);
    assert_int_equal(image_write_png(path, px, 0, 2, 3, &err), SP_BAD_REQUEST);
    assert_int_equal(image_write_ppm(path, NULL, 2, 2, 3, &err), SP_BAD_REQUEST);
    /* a folder that does not exist */
    snprintf(path, sizeof path, "%s/no/such/dir/x.png", dir);
    assert_int_equal(image_write_png(path, px, 2, 2, 1, &err), SP_INTERNAL);
    assert_non_null(strstr(err.text, "cannot write"));
    snprintf(path, sizeof path, "%s/no/such/dir/x.ppm", dir);
    assert_int_equal(image_write_ppm(path, px, 2, 2, 1, &err), SP_INTERNAL);
}

/* The stream variants write the same bytes as the path ones into a stream
 * the caller owns (SAVE's mkstemp descriptor), leaving it open. */
static void test_stream_variants(void **state)
{
    char a[128], b[128];
    uint8_t *px = pattern(3);
    sp_err err;
    for (int png = 0; png < 2; png++) {
        snprintf(a, sizeof a, "%s/path.%s", dir, png ? "png" : "ppm");
        snprintf(b, sizeof b, "%s/stream.%s", dir, png ? "png" : "ppm");
        assert_int_equal(png ? image_write_png(a, px, W, H, 3, &err)
                             : image_write_ppm(a, px, W, H, 3, &err), 0);
        FILE *f = fopen(b, "wb");
        assert_non_null(f);
        assert_int_equal(png ? image_write_png_file(f, px, W, H, 3, &err)
                             : image_write_ppm_file(f, px, W, H, 3, &err), 0);
        /* still open and flushed: the size is visible through the fd */
        long pos = ftell(f);
        assert_true(pos > (png ? 8 : W * H * 3));
        assert_int_equal(fclose(f), 0);
        static uint8_t ba[1 << 16], bb[1 << 16];
        FILE *fa = fopen(a, "rb"), *fb = fopen(b, "rb");
        size_t na = fread(ba, 1, sizeof ba, fa), nb = fread(bb, 1, sizeof bb, fb);
        fclose(fa);
        fclose(fb);
        assert_int_equal(na, (size_t)pos);
        assert_int_equal(na, nb);
        assert_memory_equal(ba, bb, na);
    }
    /* a stream that cannot be written: 500, not a crash */
    FILE *ro = fopen(a, "rb");
    assert_non_null(ro);
    assert_int_equal(image_write_ppm_file(ro, px, W, H, 3, &err), SP_INTERNAL);
    assert_int_equal(image_write_png_file(ro, px, W, H, 3, &err), SP_INTERNAL);
    fclose(ro);
    assert_int_equal(image_write_png_file(stdout, px, 0, H, 3, &err), SP_BAD_REQUEST);
    free(px);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_png_gray), cmocka_unit_test(test_png_rgb),
        cmocka_unit_test(test_png_rgba), cmocka_unit_test(test_ppm_gray),
        cmocka_unit_test(test_ppm_rgb),  cmocka_unit_test(test_ppm_rgba),
        cmocka_unit_test(test_bad_arguments),  cmocka_unit_test(test_stream_variants),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
