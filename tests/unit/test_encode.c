/* Unit tests: the frame encoder (server/daemon/encode.h): banded zlib joined into
 * one stream (inflated by zlib's own inflate), JPEG, delta frames against a
 * reference (applied with frame_apply_delta, checked against the frame),
 * the reference's memory budget, and corrupt delta payloads. */
#define _GNU_SOURCE /* memmem */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <turbojpeg.h>
#include <zlib.h>

#include "proto/frame.h"
#include "server/daemon/encode.h"
#include "server/data/vcache.h"
#include "server/parallel/workers.h"

/* Image-like bytes: flat runs, gradients and some noise. */
static uint8_t *make_data(size_t n, unsigned seed)
{
    uint8_t *d = malloc(n ? n : 1);
    unsigned x = seed * 2654435761u + 1;
    for (size_t i = 0; i < n; i++) {
        x = x * 1103515245u + 12345u;
        size_t region = (i / 997) % 4;
        d[i] = region == 0 ? 0 : region == 1 ? (uint8_t)(i / 7) : region == 2 ? (uint8_t)(x >> 24)
                                                                                : (uint8_t)(i % 3 * 40);
    }
    return d;
}

/* Inflates one zlib stream that must end exactly at the payload's end. */
static void assert_inflates_to(const uint8_t *z, size_t zlen, const uint8_t *want, size_t n)
{
    uint8_t *out = malloc(n + 16);
    z_stream zs;
    memset(&zs, 0, sizeof zs);
    assert_int_equal(inflateInit(&zs), Z_OK);
    zs.next_in = (Bytef *)z;
    zs.avail_in = (uInt)zlen;
    zs.next_out = out;
    zs.avail_out = (uInt)(n + 16);
    assert_int_equal(inflate(&zs, Z_FINISH), Z_STREAM_END);
    assert_int_equal(zs.avail_in, 0);
    assert_int_equal(zs.total_out, n);
    inflateEnd(&zs);
    assert_true(n == 0 || memcmp(out, want, n) == 0);
    free(out);
}

static void test_pz_bands_join_into_one_stream(void **state)
{
    const size_t sizes[] = {0, 1, 100, 65536 * 2 + 17, 17 * 4096 * 3, 513 * 511 * 3};
    for (size_t k = 0; k < sizeof sizes / sizeof *sizes; k++) {
        uint8_t *d = make_data(sizes[k], (unsigned)k);
        for (int level = 0; level <= 9; level++) {
            /* every level on two sizes, 0, 1, 6 and 9 on the others */
            if (k != 2 && k != 3 && level != 0 && level != 1 && level != 6 && level != 9)
                continue;
            for (int nb = 1; nb <= 8; nb += (nb < 3 ? 1 : 3)) {
                uint8_t *z;
                size_t zlen;
                assert_int_equal(pz_compress(d, sizes[k], level, nb, &z, &zlen), 0);
                assert_int_equal(z[0], 0x78);
                assert_int_equal((z[0] * 256 + z[1]) % 31, 0);
                assert_inflates_to(z, zlen, d, sizes[k]);
                free(z);
            }
        }
        free(d);
    }
}

/* An RGBA frame: a gradient with a disc. */
static uint8_t *make_rgba(int w, int h, int shift)
{
    uint8_t *p = malloc((size_t)w * h * 4);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            uint8_t *q = p + ((size_t)y * w + x) * 4;
            int dx = x - w / 2 - shift, dy = y - h / 2;
            int in = dx * dx + dy * dy < (w * w) / 9;
            q[0] = (uint8_t)(in ? 200 : x);
            q[1] = (uint8_t)(in ? 100 : y);
            q[2] = (uint8_t)(in ? 50 : 0);
            q[3] = 255;
        }
    return p;
}

typedef struct encoded {
    int enc, tiles;
    uint8_t *payload;
    size_t len;
} encoded;

static encoded encode(worker_pool *pool, int threads, const uint8_t *rgba, int w, int h,
                      int pixfmt, int enc, int level, bool delta, frame_ref *ref)
{
    frame_encoder fe;
    assert_int_equal(frame_encoder_init(&fe, rgba, w, h, pixfmt, enc, level, 75, delta, ref), 0);
    int n = worker_pool_reserve(pool, threads);
    worker_pool_run(pool, n, frame_encode_task, &fe);
    assert_int_equal(fe.rc, 0);
    encoded r = {fe.enc_out, fe.delta_tiles, fe.payload, fe.len};
    fe.payload = NULL;
    frame_encoder_destroy(&fe);
    return r;
}

static void test_encoder_zlib_on_threads(void **state)
{
    worker_pool *pool = worker_pool_new(2);
    const int dims[][2] = {{513, 511}, {17, 4096}, {4096, 17}, {16, 16}};
    for (int k = 0; k < 4; k++) {
        int w = dims[k][0], h = dims[k][1];
        uint8_t *rgba = make_rgba(w, h, 0);
        for (int pf = 0; pf < 3; pf++) {
            size_t n = (size_t)w * h * frame_pixfmt_channels(pf);
            uint8_t *px = malloc(n);
            frame_convert(rgba, w, h, pf, px);
            for (int threads = 1; threads <= 2; threads++) {
                encoded e = encode(pool, threads, rgba, w, h, pf, ENC_ZLIB, 1, false, NULL);
                assert_int_equal(e.enc, ENC_ZLIB);
                assert_inflates_to(e.payload, e.len, px, n);
                free(e.payload);
                e = encode(pool, threads, rgba, w, h, pf, ENC_RAW, 1, false, NULL);
                assert_int_equal(e.enc, ENC_RAW);
                assert_int_equal(e.len, n);
                assert_memory_equal(e.payload, px, n);
                free(e.payload);
            }
            free(px);
        }
        free(rgba);
    }
    worker_pool_free(pool);
}

/* Decodes a JPEG with TurboJPEG; any warning (a bad restart marker, a
 * short scan) fails. */
static uint8_t *jpeg_decode(const encoded *e, int w, int h, int pf)
{
    tjhandle tj = tjInitDecompress();
    int jw, jh, sub, cs;
    assert_int_equal(e->payload[0], 0xff);
    assert_int_equal(e->payload[1], 0xd8);
    assert_int_equal(tjDecompressHeader3(tj, e->payload, e->len, &jw, &jh, &sub, &cs), 0);
    assert_int_equal(jw, w);
    assert_int_equal(jh, h);
    assert_int_equal(sub, pf == PIX_GRAY8 ? TJSAMP_GRAY : TJSAMP_420);
    uint8_t *out = malloc((size_t)w * h * frame_pixfmt_channels(pf));
    assert_int_equal(tjDecompress2(tj, e->payload, e->len, out, w, 0, h,
                                   pf == PIX_GRAY8 ? TJPF_GRAY : TJPF_RGB, 0),
                     0);
    tjDestroy(tj);
    return out;
}

static void test_encoder_jpeg(void **state)
{
    worker_pool *pool = worker_pool_new(2);
    const int dims[][2] = {{200, 120}, {513, 511}, {1030, 600}, {4096, 17}, {17, 4096}, {16, 16}};
    for (int k = 0; k < 6; k++) {
        int w = dims[k][0], h = dims[k][1];
        uint8_t *rgba = make_rgba(w, h, 0);
        for (int pf = 0; pf < 3; pf += 2) { /* rgb8, gray8 */
            encoded e1 = encode(pool, 1, rgba, w, h, pf, ENC_JPEG, 0, false, NULL);
            encoded e2 = encode(pool, 2, rgba, w, h, pf, ENC_JPEG, 0, false, NULL);
            assert_int_equal(e1.enc, ENC_JPEG);
            assert_int_equal(e2.enc, ENC_JPEG);
            uint8_t *d1 = jpeg_decode(&e1, w, h, pf), *d2 = jpeg_decode(&e2, w, h, pf);
            size_t n = (size_t)w * h * frame_pixfmt_channels(pf);
            /* bands of 64 rows joined with restart markers: the same
             * pixels as one image */
            assert_memory_equal(d1, d2, n);
            /* banded (a DRI segment) when two threads take it: frames of
             * 256 KiB and more, taller than a band */
            const void *dri = memmem(e2.payload, e2.len, "\xff\xdd", 2);
            if (n >= 256 * 1024 && h > 64)
                assert_non_null(dri);
            else
                assert_null(dri);
            uint8_t *px = malloc(n);
            frame_convert(rgba, w, h, pf, px);
            double se = 0;
            for (size_t i = 0; i < n; i++)
                se += ((double)d2[i] - px[i]) * ((double)d2[i] - px[i]);
            /* > 30 dB (16 x 16: the saturated disc is all edges, where
             * 4:2:0 alone costs more; measured 24.7 dB) */
            assert_true(se / (double)n < (w == 16 ? 300.0 : 65.0));
            free(px);
            free(d1);
            free(d2);
            free(e1.payload);
            free(e2.payload);
        }
        free(rgba);
    }
    worker_pool_free(pool);
}

static void test_delta_frames(void **state)
{
    worker_pool *pool = worker_pool_new(2);
    const int w = 100, h = 70; /* 4 x 3 tiles of 32, clipped at the edges */
    for (int pf = 0; pf < 3; pf++) {
        for (int enc = ENC_ZLIB; enc <= ENC_RAW; enc++) {
            frame_ref ref = {0};
            uint8_t *a = make_rgba(w, h, 0);
            size_t n = (size_t)w * h * frame_pixfmt_channels(pf);
            uint8_t *shown = malloc(n), *want = malloc(n);
            /* no reference: full, and it becomes the reference */
            encoded e = encode(pool, 2, a, w, h, pf, enc, 1, true, &ref);
            assert_int_equal(e.enc, enc);
            frame_header_info hi = {1, w, h, pf, e.enc, e.len};
            assert_int_equal(frame_decode(&hi, e.payload, shown), 0);
            free(e.payload);
            assert_non_null(ref.px);
            /* unchanged: zero tiles */
            e = encode(pool, 1, a, w, h, pf, enc, 1, true, &ref);
            assert_int_equal(e.enc, ENC_DELTA);
            assert_int_equal(e.tiles, 0);
            assert_true(e.len < 32);
            hi.encoding = ENC_DELTA;
            hi.nbytes = e.len;
            assert_int_equal(frame_apply_delta(&hi, e.payload, shown), 0);
            free(e.payload);
            /* pixels changed in tiles 0 (top left), 7 (right edge, clipped)
             * and 9 (bottom row, clipped) */
            uint8_t *b = malloc((size_t)w * h * 4);
            memcpy(b, a, (size_t)w * h * 4);
            b[(5 * w + 3) * 4] ^= 0x80;
            b[(40 * w + 99) * 4 + 1] ^= 0x40;
            b[(69 * w + 33) * 4 + 2] ^= 0x20;
            frame_convert(b, w, h, pf, want);
            e = encode(pool, 2, b, w, h, pf, enc, 1, true, &ref);
            assert_int_equal(e.enc, ENC_DELTA);
            assert_int_equal(e.tiles, 3);
            hi.nbytes = e.len;
            assert_int_equal(frame_apply_delta(&hi, e.payload, shown), 0);
            assert_memory_equal(shown, want, n);
            free(e.payload);
            /* every tile changed: full */
            uint8_t *c = make_rgba(w, h, 0);
            for (size_t i = 0; i < (size_t)w * h * 4; i++)
                if (i % 4 != 3)
                    c[i] = (uint8_t)(255 - c[i]); /* the negative */
            e = encode(pool, 2, c, w, h, pf, enc, 1, true, &ref);
            assert_int_equal(e.enc, enc);
            free(e.payload);
            /* delta off: no reference is kept */
            e = encode(pool, 2, c, w, h, pf, enc, 1, false, &ref);
            assert_null(ref.px);
            free(e.payload);
            free(a);
            free(b);
            free(c);
            free(shown);
            free(want);
        }
    }
    worker_pool_free(pool);
}

static void test_reference_counts_in_the_budget(void **state)
{
    worker_pool *pool = worker_pool_new(1);
    const int w = 64, h = 64;
    uint8_t *a = make_rgba(w, h, 0);
    vcache *big = vcache_new(1 << 20), *small = vcache_new(1000);
    frame_ref ref = {.budget = big};
    encoded e = encode(pool, 1, a, w, h, PIX_RGB8, ENC_ZLIB, 1, true, &ref);
    free(e.payload);
    assert_non_null(ref.px);
    assert_int_equal(vcache_charged_bytes(big), (size_t)w * h * 3);
    frame_ref_drop(&ref);
    assert_int_equal(vcache_charged_bytes(big), 0);
    /* a reference that does not fit is not kept: the next frame is full */
    frame_ref ref2 = {.budget = small};
    e = encode(pool, 1, a, w, h, PIX_RGB8, ENC_ZLIB, 1, true, &ref2);
    free(e.payload);
    assert_null(ref2.px);
    e = encode(pool, 1, a, w, h, PIX_RGB8, ENC_ZLIB, 1, true, &ref2);
    assert_int_equal(e.enc, ENC_ZLIB);
    free(e.payload);
    assert_int_equal(vcache_charged_bytes(small), 0);
    vcache_free(big);
    vcache_free(small);
    free(a);
    worker_pool_free(pool);
}

/* A delta payload with the given inflated body. */
static uint8_t *zpack(const uint8_t *body, size_t n, size_t *len)
{
    uLongf cap = compressBound((uLong)n);
    uint8_t *z = malloc(cap);
    assert_int_equal(compress2(z, &cap, body, (uLong)n, 1), Z_OK);
    *len = cap;
    return z;
}

static void test_apply_delta_rejects_corrupt(void **state)
{
    const int w = 40, h = 40; /* 2 x 2 tiles of 32; tile 1 is 8 x 32 */
    uint8_t px[40 * 40];
    memset(px, 7, sizeof px);
    frame_header_info hi = {1, w, h, PIX_GRAY8, ENC_DELTA, 0};
    uint8_t body[8 + 2 * (4 + 32 * 32)];
    memset(body, 9, sizeof body);
    /* header 32 x 32, n tiles; tile index at 8 */
    const uint8_t good_hdr[8] = {32, 0, 32, 0, 1, 0, 0, 0};
    memcpy(body, good_hdr, 8);
    uint8_t idx1[4] = {1, 0, 0, 0};
    memcpy(body + 8, idx1, 4);
    size_t good_len = 8 + 4 + 8 * 32, len;
    uint8_t *z = zpack(body, good_len, &len);
    hi.nbytes = len;
    assert_int_equal(frame_apply_delta(&hi, z, px), 0);
    assert_int_equal(px[32], 9);   /* tile 1 starts at x = 32 */
    assert_int_equal(px[31], 7);
    assert_int_equal(px[32 * 40 + 32], 7); /* tile 3 untouched */
    free(z);
    /* one byte short, one byte too many */
    z = zpack(body, good_len - 1, &len);
    hi.nbytes = len;
    assert_int_equal(frame_apply_delta(&hi, z, px), -1);
    free(z);
    z = zpack(body, good_len + 1, &len);
    hi.nbytes = len;
    assert_int_equal(frame_apply_delta(&hi, z, px), -1);
    free(z);
    /* tile index out of range */
    uint8_t idx4[4] = {4, 0, 0, 0};
    memcpy(body + 8, idx4, 4);
    z = zpack(body, 8 + 4 + 8 * 32, &len);
    hi.nbytes = len;
    assert_int_equal(frame_apply_delta(&hi, z, px), -1);
    free(z);
    /* indices not increasing: 1 then 1 */
    body[4] = 2;
    memcpy(body + 8, idx1, 4);
    memcpy(body + 8 + 4 + 8 * 32, idx1, 4);
    z = zpack(body, 8 + 2 * (4 + 8 * 32), &len);
    hi.nbytes = len;
    assert_int_equal(frame_apply_delta(&hi, z, px), -1);
    free(z);
    /* zero tile size, more tiles than the image has */
    const uint8_t bad_sizes[2][8] = {{0, 0, 32, 0, 0, 0, 0, 0}, {32, 0, 32, 0, 5, 0, 0, 0}};
    for (int k = 0; k < 2; k++) {
        z = zpack(bad_sizes[k], 8, &len);
        hi.nbytes = len;
        assert_int_equal(frame_apply_delta(&hi, z, px), -1);
        free(z);
    }
    /* not zlib */
    hi.nbytes = 8;
    assert_int_equal(frame_apply_delta(&hi, body, px), -1);
    /* the other decoders refuse delta and jpeg */
    hi.nbytes = 10;
    assert_int_equal(frame_decode(&hi, body, px), -1);
    hi.encoding = ENC_JPEG;
    assert_int_equal(frame_decode(&hi, body, px), -1);
}

static void test_header_names_and_limits(void **state)
{
    frame_header_info h;
    assert_int_equal(frame_parse_header("FRAME 3 512 512 rgb8 jpeg 7000", &h), 0);
    assert_int_equal(h.encoding, ENC_JPEG);
    assert_int_equal(frame_parse_header("FRAME 3 512 512 rgb8 delta 13", &h), 0);
    assert_int_equal(h.encoding, ENC_DELTA);
    /* a JPEG of a tiny image may exceed the raw size (its tables) */
    assert_int_equal(frame_parse_header("FRAME 3 16 16 gray8 jpeg 700", &h), 0);
    assert_int_equal(frame_parse_header("FRAME 3 16 16 gray8 jpeg 99999", &h), -1);
    /* a delta's tiles may be as small as 1x1 (the client takes the size
     * from the payload): up to zlib's bound over 8 + 4 + 1 bytes a pixel */
    assert_int_equal(frame_parse_header("FRAME 3 16 16 gray8 delta 700", &h), 0);
    assert_int_equal(frame_parse_header("FRAME 3 16 16 gray8 delta 99999", &h), -1);
    assert_string_equal(frame_encoding_name(ENC_JPEG), "jpeg");
    assert_string_equal(frame_encoding_name(ENC_DELTA), "delta");
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_pz_bands_join_into_one_stream),
        cmocka_unit_test(test_encoder_zlib_on_threads),
        cmocka_unit_test(test_encoder_jpeg),
        cmocka_unit_test(test_delta_frames),
        cmocka_unit_test(test_reference_counts_in_the_budget),
        cmocka_unit_test(test_apply_delta_rejects_corrupt),
        cmocka_unit_test(test_header_names_and_limits),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
