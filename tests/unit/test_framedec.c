/* Unit tests: splatview's decoders of JPEG and delta frames
 * (client/framedec.c: TurboJPEG, and proto/frame.c's frame_apply_delta
 * onto the reference it keeps; docs/protocol.md, FRAME and "Delta frames").  The
 * payloads are made here, independently of any server code: JPEG by
 * libjpeg-turbo's tjCompress2, delta tile lists by hand (the documented
 * layout, little-endian) and deflated with zlib's compress2.  Expected
 * frames are computed by the test from the images it changed. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <turbojpeg.h>
#include <zlib.h>

#include "client/framedec.h"
#include "proto/frame.h"

/* A smooth test picture with some structure (JPEG's kind of content). */
static void picture(uint8_t *px, int w, int h, int ch, int seed)
{
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++)
            for (int c = 0; c < ch; c++) {
                double v = 128 + 90 * sin((x + 3 * seed) * 0.11 + c) * cos((y - seed) * 0.07 - c);
                px[((size_t)y * w + x) * ch + c] = (uint8_t)lround(v);
            }
}

static double psnr(const uint8_t *a, const uint8_t *b, size_t n)
{
    double se = 0;
    for (size_t i = 0; i < n; i++)
        se += (double)(a[i] - b[i]) * (a[i] - b[i]);
    return se == 0 ? 99 : 10 * log10(255.0 * 255.0 * (double)n / se);
}

static uint8_t *jpeg_of(const uint8_t *px, int w, int h, int pixfmt, int quality, unsigned long *len)
{
    tjhandle tj = tjInitCompress();
    assert_non_null(tj);
    unsigned char *out = NULL;
    int rc = tjCompress2(tj, px, w, 0, h, pixfmt == PIX_GRAY8 ? TJPF_GRAY : TJPF_RGB, &out, len,
                         pixfmt == PIX_GRAY8 ? TJSAMP_GRAY : TJSAMP_420, quality, 0);
    assert_int_equal(rc, 0);
    tjDestroy(tj);
    return out;
}

static void header(frame_header_info *h, int w, int ht, int pixfmt, int enc, size_t n)
{
    char line[128];
    snprintf(line, sizeof line, "FRAME 9 %d %d %s %s %zu", w, ht, frame_pixfmt_name(pixfmt),
             frame_encoding_name(enc), n);
    assert_int_equal(frame_parse_header(line, h), 0);
    assert_int_equal(h->encoding, enc);
}

static void test_jpeg_rgb_and_gray_decode(void **state)
{
    const int w = 96, h = 72;
    for (int pf = PIX_RGB8; pf <= PIX_GRAY8; pf += PIX_GRAY8 - PIX_RGB8) {
        int ch = frame_pixfmt_channels(pf);
        size_t n = (size_t)w * h * ch;
        uint8_t *src = malloc(n), *out = malloc(n);
        picture(src, w, h, ch, 1);
        unsigned long len;
        uint8_t *jpg = jpeg_of(src, w, h, pf, 75, &len);
        framedec f;
        framedec_init(&f);
        frame_header_info hi;
        header(&hi, w, h, pf, ENC_JPEG, len);
        const char *why = NULL;
        assert_int_equal(framedec_decode(&f, &hi, jpg, out, &why), 0);
        double db = psnr(src, out, n);
        printf("jpeg q75 %s %dx%d: %lu bytes of %zu, %.1f dB\n", frame_pixfmt_name(pf), w, h, len,
               n, db);
        assert_true(db >= 30);
        assert_true(len < n / 4);
        /* A JPEG is never the reference: a delta after it has none. */
        assert_false(f.have_ref);
        /* The header's size must be the image's; a truncated image fails. */
        frame_header_info bad = hi;
        bad.width = w + 1;
        assert_int_equal(framedec_decode(&f, &bad, jpg, out, &why), -1);
        bad = hi;
        bad.nbytes = len / 3;
        assert_int_equal(framedec_decode(&f, &bad, jpg, out, &why), -1);
        /* rgba8 is never JPEG. */
        assert_int_equal(framedec_jpeg(&f.tj, jpg, len, w, h, PIX_RGBA8, out), -1);
        tjFree(jpg);
        framedec_free(&f);
        free(src);
        free(out);
    }
}

/* A delta tile list, built by hand: tile_w, tile_h, ntiles, then each
 * listed tile's index and its pixels taken from `frame`. */
typedef struct list {
    uint8_t b[1 << 20];
    size_t n;
} list;

static void put16(list *l, unsigned v)
{
    l->b[l->n++] = (uint8_t)(v & 0xff);
    l->b[l->n++] = (uint8_t)(v >> 8);
}

static void put32(list *l, uint32_t v)
{
    for (int k = 0; k < 4; k++)
        l->b[l->n++] = (uint8_t)(v >> (8 * k));
}

static void make_list(list *l, const uint8_t *frame, int w, int h, int ch, int tw, int th,
                      const uint32_t *tiles, int ntiles)
{
    l->n = 0;
    put16(l, (unsigned)tw);
    put16(l, (unsigned)th);
    put32(l, (uint32_t)ntiles);
    int cols = (w + tw - 1) / tw;
    for (int k = 0; k < ntiles; k++) {
        put32(l, tiles[k]);
        int x0 = (int)(tiles[k] % cols) * tw, y0 = (int)(tiles[k] / cols) * th;
        for (int y = y0; y < y0 + th && y < h; y++)
            for (int x = x0; x < x0 + tw && x < w; x++)
                for (int c = 0; c < ch; c++)
                    l->b[l->n++] = frame[((size_t)y * w + x) * ch + c];
    }
}

static uint8_t *deflate_of(const uint8_t *b, size_t n, size_t *len)
{
    uLongf cap = compressBound((uLong)n);
    uint8_t *out = malloc(cap);
    assert_int_equal(compress2(out, &cap, b, (uLong)n, 1), Z_OK);
    *len = cap;
    return out;
}

/* Changes the pixels of the rectangle in `frame` (the test's own model of
 * the new frame). */
static void change_rect(uint8_t *frame, int w, int ch, int x0, int y0, int x1, int y1, int v)
{
    for (int y = y0; y < y1; y++)
        for (int x = x0; x < x1; x++)
            for (int c = 0; c < ch; c++)
                frame[((size_t)y * w + x) * ch + c] = (uint8_t)(v + 7 * c + x - y);
}

static int decode_zlib_full(framedec *f, const uint8_t *px, int w, int h, int pf, uint8_t *out)
{
    size_t n = (size_t)w * h * frame_pixfmt_channels(pf), len;
    uint8_t *z = deflate_of(px, n, &len);
    frame_header_info hi;
    header(&hi, w, h, pf, ENC_ZLIB, len);
    const char *why;
    int rc = framedec_decode(f, &hi, z, out, &why);
    free(z);
    return rc;
}

static int decode_delta(framedec *f, const list *l, int w, int h, int pf, uint8_t *out,
                        size_t *payload)
{
    size_t len;
    uint8_t *z = deflate_of(l->b, l->n, &len);
    frame_header_info hi;
    header(&hi, w, h, pf, ENC_DELTA, len);
    const char *why = NULL;
    int rc = framedec_decode(f, &hi, z, out, &why);
    if (payload)
        *payload = len;
    free(z);
    return rc;
}

/* A sequence like a TF edit on part of the image and time steps under a
 * fixed camera: each delta rebuilds the test's frame bit for bit. */
static void test_delta_sequence_rebuilds_frames(void **state)
{
    const int w = 70, h = 45, tw = 16, th = 16; /* 5 x 3 tiles, the last column and row clipped */
    for (int pf = PIX_RGB8; pf <= PIX_GRAY8; pf++) {
        int ch = frame_pixfmt_channels(pf);
        size_t n = (size_t)w * h * ch;
        uint8_t *want = malloc(n), *out = malloc(n);
        static list l;
        picture(want, w, h, ch, 2);
        framedec f;
        framedec_init(&f);
        assert_int_equal(decode_zlib_full(&f, want, w, h, pf, out), 0);
        assert_memory_equal(out, want, n);
        assert_true(f.have_ref);
        /* 1: a change inside tile 6 (column 1, row 1) and across tiles 3-4
         * (top right, clipped at the right edge). */
        change_rect(want, w, ch, 20, 20, 30, 30, 40);
        change_rect(want, w, ch, 50, 2, 70, 10, 90);
        make_list(&l, want, w, h, ch, tw, th, (const uint32_t[]){3, 4, 6}, 3);
        assert_int_equal(decode_delta(&f, &l, w, h, pf, out, NULL), 0);
        assert_int_equal(f.last_tiles, 3);
        assert_memory_equal(out, want, n);
        /* 2: the bottom-right corner tile (clipped both ways) and tile 0. */
        change_rect(want, w, ch, 64, 32, 70, 45, 200);
        change_rect(want, w, ch, 0, 0, 3, 3, 10);
        make_list(&l, want, w, h, ch, tw, th, (const uint32_t[]){0, 14}, 2);
        assert_int_equal(decode_delta(&f, &l, w, h, pf, out, NULL), 0);
        assert_memory_equal(out, want, n);
        /* 3: a new time step: every tile. */
        picture(want, w, h, ch, 5);
        uint32_t all[15];
        for (uint32_t i = 0; i < 15; i++)
            all[i] = i;
        make_list(&l, want, w, h, ch, tw, th, all, 15);
        assert_int_equal(decode_delta(&f, &l, w, h, pf, out, NULL), 0);
        assert_memory_equal(out, want, n);
        /* 4: an identical frame is zero tiles, a few bytes. */
        make_list(&l, want, w, h, ch, tw, th, NULL, 0);
        size_t bytes;
        assert_int_equal(decode_delta(&f, &l, w, h, pf, out, &bytes), 0);
        assert_int_equal(f.last_tiles, 0);
        assert_true(bytes < 100);
        assert_memory_equal(out, want, n);
        /* 5: a JPEG in between does not become the reference: the next
         * delta applies to the last lossless frame. */
        if (pf != PIX_RGBA8) {
            uint8_t *other = malloc(n);
            picture(other, w, h, ch, 9);
            unsigned long jl;
            uint8_t *jpg = jpeg_of(other, w, h, pf, 75, &jl);
            frame_header_info hi;
            header(&hi, w, h, pf, ENC_JPEG, jl);
            const char *why;
            assert_int_equal(framedec_decode(&f, &hi, jpg, out, &why), 0);
            tjFree(jpg);
            free(other);
            change_rect(want, w, ch, 33, 17, 40, 30, 120);
            make_list(&l, want, w, h, ch, tw, th, (const uint32_t[]){7}, 1);
            assert_int_equal(decode_delta(&f, &l, w, h, pf, out, NULL), 0);
            assert_memory_equal(out, want, n);
        }
        framedec_free(&f);
        free(want);
        free(out);
    }
}

/* A malformed list is refused through framedec_decode (proto/frame.c's
 * frame_apply_delta does the work) and drops the reference, which may be
 * partly updated: the next delta is refused until a full frame comes. */
static int refused_then_restored(framedec *f, const list *l, const uint8_t *ref, int w, int h,
                                 uint8_t *out)
{
    static list zero;
    if (decode_delta(f, l, w, h, PIX_RGB8, out, NULL) != -1 || f->have_ref)
        return -1;
    make_list(&zero, ref, w, h, 3, 8, 8, NULL, 0);
    if (decode_delta(f, &zero, w, h, PIX_RGB8, out, NULL) != -1)
        return -1;
    if (decode_zlib_full(f, ref, w, h, PIX_RGB8, out) != 0 || !f->have_ref)
        return -1;
    return 0;
}

static void test_delta_rejects_malformed_lists(void **state)
{
    const int w = 40, h = 20, ch = 3;
    size_t n = (size_t)w * h * ch;
    uint8_t *ref = malloc(n), *want = malloc(n), *out = malloc(n);
    static list l;
    picture(ref, w, h, ch, 3);
    framedec f;
    framedec_init(&f);
    /* No reference yet (a new connection): refused. */
    make_list(&l, ref, w, h, ch, 8, 8, NULL, 0);
    assert_int_equal(decode_delta(&f, &l, w, h, PIX_RGB8, out, NULL), -1);
    assert_int_equal(decode_zlib_full(&f, ref, w, h, PIX_RGB8, out), 0);
    /* Another size or pixfmt than the reference: refused. */
    make_list(&l, ref, w - 1, h, ch, 8, 8, NULL, 0);
    assert_int_equal(decode_delta(&f, &l, w - 1, h, PIX_RGB8, out, NULL), -1);
    assert_true(f.have_ref);
    memcpy(want, ref, n);
    change_rect(want, w, ch, 0, 0, 40, 20, 50);
    /* 5 x 3 tiles of 8x8: indices must increase and stay below 15. */
    struct {
        uint32_t tiles[3];
        int n;
    } bad[] = {{{2, 1}, 2}, {{4, 4}, 2}, {{15}, 1}};
    for (unsigned i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        make_list(&l, want, w, h, ch, 8, 8, bad[i].tiles, bad[i].n);
        assert_int_equal(refused_then_restored(&f, &l, ref, w, h, out), 0);
    }
    /* truncated, trailing bytes, more tiles announced than listed, tile size 0 */
    make_list(&l, want, w, h, ch, 8, 8, (const uint32_t[]){1, 2}, 2);
    l.n--;
    assert_int_equal(refused_then_restored(&f, &l, ref, w, h, out), 0);
    l.n++;
    l.b[l.n++] = 0;
    assert_int_equal(refused_then_restored(&f, &l, ref, w, h, out), 0);
    l.n--;
    l.b[4] = 3;
    assert_int_equal(refused_then_restored(&f, &l, ref, w, h, out), 0);
    l.b[4] = 2;
    l.b[0] = l.b[1] = 0;
    assert_int_equal(refused_then_restored(&f, &l, ref, w, h, out), 0);
    /* The well-formed list still applies: tiles 1 and 2 of `want` over ref. */
    l.b[0] = 8;
    assert_int_equal(decode_delta(&f, &l, w, h, PIX_RGB8, out, NULL), 0);
    assert_int_equal(f.last_tiles, 2);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            size_t i = ((size_t)y * w + x) * ch;
            const uint8_t *src = (y < 8 && x >= 8 && x < 24) ? want : ref;
            assert_memory_equal(out + i, src + i, ch);
        }
    /* A payload that does not inflate: refused. */
    frame_header_info hi;
    header(&hi, w, h, PIX_RGB8, ENC_DELTA, 10);
    const char *why = NULL;
    assert_int_equal(framedec_decode(&f, &hi, (const uint8_t *)"not zlib!!", out, &why), -1);
    assert_non_null(why);
    assert_false(f.have_ref);
    framedec_free(&f);
    free(ref);
    free(want);
    free(out);
}

static void test_header_bounds_per_encoding(void **state)
{
    frame_header_info h;
    assert_int_equal(frame_parse_header("FRAME 1 512 512 rgb8 jpeg 7300", &h), 0);
    assert_int_equal(h.encoding, ENC_JPEG);
    assert_int_equal(frame_parse_header("FRAME 2 512 512 gray8 delta 21", &h), 0);
    assert_int_equal(h.encoding, ENC_DELTA);
    assert_string_equal(frame_encoding_name(ENC_DELTA), "delta");
    assert_int_equal(frame_parse_header("FRAME 1 16 16 rgb8 jpeg 99999999", &h), -1);
    assert_int_equal(frame_parse_header("FRAME 1 16 16 rgb8 delta 99999999", &h), -1);
    /* frame_decode leaves jpeg and delta to the client's decoders. */
    uint8_t px[16 * 16 * 3];
    frame_header_info j = {1, 16, 16, PIX_RGB8, ENC_JPEG, 4};
    assert_int_equal(frame_decode(&j, (const uint8_t *)"\xff\xd8\xff\xd9", px), -1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_jpeg_rgb_and_gray_decode),
        cmocka_unit_test(test_delta_sequence_rebuilds_frames),
        cmocka_unit_test(test_delta_rejects_malformed_lists),
        cmocka_unit_test(test_header_bounds_per_encoding),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
