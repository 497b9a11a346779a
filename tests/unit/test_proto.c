/* Unit tests: the request tokenizer, strict number parsing, and the FRAME
 * header/payload codec (zlib round trip checked against zlib directly). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <zlib.h>

#include "proto/frame.h"
#include "proto/tokenize.h"

static void test_tokenize_spaces_tabs(void **state)
{
    char line[] = "  VIEW\t30  -20.5\t\t7 ";
    char *w[8];
    int n = proto_tokenize(line, w, 8);
    assert_int_equal(n, 4);
    assert_string_equal(w[0], "VIEW");
    assert_string_equal(w[1], "30");
    assert_string_equal(w[2], "-20.5");
    assert_string_equal(w[3], "7");
}

static void test_tokenize_empty_and_limit(void **state)
{
    char empty[] = " \t ";
    char *w[3];
    assert_int_equal(proto_tokenize(empty, w, 3), 0);
    char many[] = "a b c d";
    assert_int_equal(proto_tokenize(many, w, 3), -1);
    char exact[] = "a b c";
    assert_int_equal(proto_tokenize(exact, w, 3), 3);
    assert_string_equal(w[2], "c");
}

static void test_tokenize_quoted_words(void **state)
{
    char line[] = "OPEN \"my file.nc\"\t\"a \\\"q\\\" \\\\b\" \"\" x\"y a\\b";
    char *w[8];
    int n = proto_tokenize(line, w, 8);
    assert_int_equal(n, 6);
    assert_string_equal(w[0], "OPEN");
    assert_string_equal(w[1], "my file.nc");
    assert_string_equal(w[2], "a \"q\" \\b");
    assert_string_equal(w[3], "");
    /* a quote or backslash inside an unquoted word is an ordinary byte */
    assert_string_equal(w[4], "x\"y");
    assert_string_equal(w[5], "a\\b");
    char last[] = "OPEN \"a b\"";
    assert_int_equal(proto_tokenize(last, w, 8), 2);
    assert_string_equal(w[1], "a b");
}

static void test_tokenize_bad_quotes(void **state)
{
    const char *bad[] = {"OPEN \"unterminated", "OPEN \"a\"b", "OPEN \"a\\x\"",
                         "OPEN \"ends in backslash\\", "\"", NULL};
    for (int i = 0; bad[i]; i++) {
        char line[64], *w[8];
        snprintf(line, sizeof line, "%s", bad[i]);
        assert_int_equal(proto_tokenize(line, w, 8), PROTO_BAD_QUOTE);
    }
}

static void test_quote_word_round_trip(void **state)
{
    const char *words[] = {"plain.nc", "my file.nc", "a\"b", "\"lead", "back\\slash",
                           "sp \"and\" \\", "", "tab\there", NULL};
    const char *want[] = {"plain.nc", "\"my file.nc\"", "a\"b", "\"\\\"lead\"",
                          "back\\slash", "\"sp \\\"and\\\" \\\\\"", "\"\"",
                          "\"tab\there\"", NULL};
    for (int i = 0; words[i]; i++) {
        char q[64], line[80], *w[4];
        assert_true(proto_quote_word(words[i], q, sizeof q));
        assert_string_equal(q, want[i]);
        snprintf(line, sizeof line, "X %s Y", q);
        assert_int_equal(proto_tokenize(line, w, 4), 3);
        assert_string_equal(w[1], words[i]);
        assert_string_equal(w[2], "Y");
    }
    char small[6];
    assert_true(proto_quote_word("abcde", small, sizeof small));
    assert_false(proto_quote_word("abcdef", small, sizeof small));
    assert_false(proto_quote_word("a b c", small, sizeof small)); /* needs 8 */
    assert_true(proto_quote_word("a b", small, sizeof small));    /* "a b" + NUL */
    assert_string_equal(small, "\"a b\"");
}

static void test_parse_numbers_strict(void **state)
{
    double d;
    long l;
    assert_true(proto_parse_double("1.5e2", &d));
    assert_true(d == 150.0);
    assert_true(proto_parse_double("-0.25", &d));
    assert_true(d == -0.25);
    assert_false(proto_parse_double("1.5x", &d));
    assert_false(proto_parse_double("", &d));
    assert_false(proto_parse_double("nan", &d));
    assert_false(proto_parse_double("inf", &d));
    assert_false(proto_parse_double("1e999", &d));
    assert_true(proto_parse_long("42", &l));
    assert_int_equal(l, 42);
    assert_true(proto_parse_long("-7", &l));
    assert_int_equal(l, -7);
    assert_false(proto_parse_long("4.0", &l));
    assert_false(proto_parse_long("99999999999999999999999", &l));
    assert_false(proto_parse_long("12 ", &l));
}

static void test_frame_header_roundtrip(void **state)
{
    char buf[128];
    int n = frame_header(buf, sizeof buf, 7, 640, 480, PIX_RGBA8, ENC_ZLIB, 12345);
    assert_string_equal(buf, "FRAME 7 640 480 rgba8 zlib 12345\n");
    assert_int_equal(n, (int)strlen(buf));
    buf[n - 1] = '\0';
    frame_header_info h;
    assert_int_equal(frame_parse_header(buf, &h), 0);
    assert_int_equal(h.id, 7);
    assert_int_equal(h.width, 640);
    assert_int_equal(h.height, 480);
    assert_int_equal(h.pixfmt, PIX_RGBA8);
    assert_int_equal(h.encoding, ENC_ZLIB);
    assert_int_equal(h.nbytes, 12345);
}

static void test_frame_header_rejects(void **state)
{
    frame_header_info h;
    assert_int_equal(frame_parse_header("FRAME 1 0 10 rgb8 zlib 10", &h), -1);
    assert_int_equal(frame_parse_header("FRAME 1 10 10 rgb9 zlib 10", &h), -1);
    assert_int_equal(frame_parse_header("FRAME 1 10 10 rgb8 lz4 10", &h), -1);
    assert_int_equal(frame_parse_header("FRAME 1 10 10 rgb8 raw 299", &h), -1); /* raw must be 300 */
    assert_int_equal(frame_parse_header("FRAME 1 10 10 rgb8 raw 300", &h), 0);
    assert_int_equal(frame_parse_header("FRAME 1 10 10 rgb8 zlib 999999", &h), -1);
    assert_int_equal(frame_parse_header("FRAME 1 10 10 rgb8 zlib 10 x", &h), -1);
    assert_int_equal(frame_parse_header("FRAME 1 5000 10 rgb8 zlib 10", &h), -1);
}

static void test_frame_zlib_roundtrip(void **state)
{
    int w = 33, h = 17;
    size_t n = (size_t)w * h * 3;
    uint8_t *px = malloc(n), *back = malloc(n), *check = malloc(n);
    for (size_t i = 0; i < n; i++)
        px[i] = (uint8_t)((i * 7) ^ (i >> 3));
    uint8_t *payload;
    size_t len;
    assert_int_equal(frame_encode(px, n, ENC_ZLIB, 6, &payload, &len), 0);
    /* The payload is a plain RFC 1950 stream: zlib's uncompress reads it. */
    uLongf got = (uLongf)n;
    assert_int_equal(uncompress(check, &got, payload, (uLong)len), Z_OK);
    assert_int_equal(got, n);
    assert_memory_equal(check, px, n);
    frame_header_info hi = {1, w, h, PIX_RGB8, ENC_ZLIB, len};
    assert_int_equal(frame_decode(&hi, payload, back), 0);
    assert_memory_equal(back, px, n);
    /* A corrupted payload is rejected, not decoded into garbage. */
    payload[len / 2] ^= 0x55;
    payload[len - 1] ^= 0x55;
    assert_int_equal(frame_decode(&hi, payload, back), -1);
    free(payload);
    assert_int_equal(frame_encode(px, n, ENC_RAW, 0, &payload, &len), 0);
    assert_int_equal(len, n);
    assert_memory_equal(payload, px, n);
    free(payload);
    free(px);
    free(back);
    free(check);
}

static void test_frame_convert(void **state)
{
    const uint8_t rgba[8] = {255, 0, 0, 255, 10, 200, 30, 128};
    uint8_t rgb[6], gray[2], out4[8];
    frame_convert(rgba, 2, 1, PIX_RGB8, rgb);
    const uint8_t rgb_expect[6] = {255, 0, 0, 10, 200, 30};
    assert_memory_equal(rgb, rgb_expect, 6);
    frame_convert(rgba, 2, 1, PIX_GRAY8, gray);
    /* Rec. 601 luma: 0.299 R + 0.587 G + 0.114 B */
    assert_int_equal(gray[0], 76);
    assert_true(abs(gray[1] - (int)(0.299 * 10 + 0.587 * 200 + 0.114 * 30 + 0.5)) <= 1);
    frame_convert(rgba, 2, 1, PIX_RGBA8, out4);
    assert_memory_equal(out4, rgba, 8);
    assert_int_equal(frame_pixfmt_channels(PIX_GRAY8), 1);
    assert_int_equal(frame_pixfmt_parse("gray8"), PIX_GRAY8);
    assert_int_equal(frame_pixfmt_parse("GRAY8"), -1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_tokenize_spaces_tabs),
        cmocka_unit_test(test_tokenize_empty_and_limit),
        cmocka_unit_test(test_tokenize_quoted_words),
        cmocka_unit_test(test_tokenize_bad_quotes),
        cmocka_unit_test(test_quote_word_round_trip),
        cmocka_unit_test(test_parse_numbers_strict),
        cmocka_unit_test(test_frame_header_roundtrip),
        cmocka_unit_test(test_frame_header_rejects),
        cmocka_unit_test(test_frame_zlib_roundtrip),
        cmocka_unit_test(test_frame_convert),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
