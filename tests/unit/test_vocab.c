/* Unit tests: one protocol vocabulary (proto/vocab.h) for the server's
 * command table and the client's model (client/model.c).  The client must
 * accept every command, name and in-limit value the vocabulary has, and
 * refuse what the server refuses: the wrong arity, a name outside its set,
 * a number beyond its limit (tests/e2e/test_vocab.py holds splatd and
 * docs/protocol.md to the same vocabulary). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <ctype.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "client/model.h"
#include "proto/frame.h"
#include "proto/vocab.h"
#include "server/daemon/commands.h"
#include "server/render/colormap.h"

/* A well-formed request per command. */
static const struct {
    const char *name, *line;
} samples[] = {
    {"HELP", "HELP SIZE"}, {"PING", "PING"}, {"VERSION", "VERSION"}, {"AUTH", "AUTH tok"},
    {"LIST", "LIST sub"}, {"OPEN", "OPEN \"run 2/a.nc\""}, {"INFO", "INFO"}, {"DIMS", "DIMS"},
    {"VARS", "VARS"}, {"ATTRS", "ATTRS GLOBAL"}, {"VAR", "VAR T"}, {"TIME", "TIME 3"},
    {"INDEX", "INDEX member 1"}, {"FLIP", "FLIP y ON"}, {"RANGE", "RANGE ALL"},
    {"HISTOGRAM", "HISTOGRAM ALL 16"}, {"PROBE", "PROBE 1 2"}, {"STATS", "STATS"},
    {"STATE", "STATE"}, {"QUIT", "QUIT"}, {"SIZE", "SIZE 64 48"}, {"VIEW", "VIEW 10 20 5"},
    {"ZOOM", "ZOOM 2"}, {"PAN", "PAN 0.1 0"}, {"RESET", "RESET"}, {"SPACING", "SPACING 1 1 2"},
    {"COLORMAP", "COLORMAP 0 0 0 0 1 1 1 1"}, {"OPACITY", "OPACITY 0 0 1 0.5"},
    {"ISO", "ISO 1 1 0.5"}, {"SHADE", "SHADE ON 0.3 0.6 0.3 20"}, {"LIGHT", "LIGHT 1 0 0 1 1"},
    {"CLIP", "CLIP 1 0 0 5 RAMP 0 1"}, {"STEREO", "STEREO 4 ANAGLYPH"},
    {"BACKGROUND", "BACKGROUND 0 0 0"}, {"QUALITY", "QUALITY 1"}, {"KERNEL", "KERNEL TENT"},
    {"RENDERER", "RENDERER SLICE"}, {"WORKERS", "WORKERS 2 1 BALANCED"},
    {"FORMAT", "FORMAT rgb8 zlib 3 delta"}, {"RENDER", "RENDER LATEST"},
    {"ANIMATE", "ANIMATE 0 3 1 10"}, {"STOP", "STOP"}, {"SAVE", "SAVE a.png REPLACE"},
};
#define NSAMPLES (sizeof samples / sizeof samples[0])

static long long apply(model *m, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static long long apply(model *m, const char *fmt, ...)
{
    char line[PROTO_MAX_LINE + 1];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(line, sizeof line, fmt, ap);
    va_end(ap);
    return model_apply(m, line);
}

static void test_table_names_and_handlers(void **state)
{
    assert_int_equal(NSAMPLES, VC_NCOMMANDS); /* a sample per command, below */
    for (int i = 0; i < VC_NCOMMANDS; i++) {
        const vocab_command *c = &vocab_commands[i];
        assert_non_null(c->name);
        assert_non_null(c->usage);
        /* HELP's usage starts with the command's own name */
        assert_int_equal(strncmp(c->usage, c->name, strlen(c->name)), 0);
        for (const char *p = c->name; *p; p++)
            assert_true(isupper((unsigned char)*p));
        assert_true(c->min_args >= 0 && (c->max_args < 0 || c->max_args >= c->min_args));
        /* the server has a handler for every command of the vocabulary */
        assert_non_null(commands_handler(i));
        char lower[32];
        size_t k = 0;
        for (; c->name[k] && k + 1 < sizeof lower; k++)
            lower[k] = (char)tolower((unsigned char)c->name[k]);
        lower[k] = '\0';
        assert_ptr_equal(vocab_find(lower), c);
        int found = 0;
        for (size_t s = 0; s < NSAMPLES; s++)
            found += strcmp(samples[s].name, c->name) == 0;
        assert_int_equal(found, 1);
        for (int j = 0; j < i; j++)
            assert_string_not_equal(vocab_commands[j].name, c->name);
    }
    assert_null(commands_handler(VC_NCOMMANDS));
    assert_null(commands_handler(-1));
    assert_null(vocab_find("NOSUCH"));
}

/* Every command at every arity: the client takes its sample and refuses
 * exactly the arities outside the vocabulary's bounds, as vocab_parse
 * (the server's dispatcher) does. */
static void test_client_arity_is_the_vocabulary(void **state)
{
    for (size_t s = 0; s < NSAMPLES; s++) {
        const vocab_command *c = vocab_find(samples[s].name);
        assert_non_null(c);
        model m;
        model_defaults(&m);
        long long r = model_apply(&m, samples[s].line);
        if (r < 0)
            fail_msg("%s refused by the client", samples[s].line);
        char copy0[256], *w0[64];
        snprintf(copy0, sizeof copy0, "%s", samples[s].line);
        assert_true(vocab_has_form(c, proto_tokenize(copy0, w0, 64) - 1));
        char copy[256], *words[64];
        snprintf(copy, sizeof copy, "%s", samples[s].line);
        int nw = proto_tokenize(copy, words, 64);
        int top = c->max_args >= 0 ? c->max_args + 1 : c->min_args + 3;
        for (int k = 0; k <= top; k++) {
            char line[512];
            size_t pos = (size_t)snprintf(line, sizeof line, "%s", c->name);
            for (int i = 1; i <= k; i++) {
                char q[128];
                assert_true(proto_quote_word(i < nw ? words[i] : "1", q, sizeof q));
                pos += (size_t)snprintf(line + pos, sizeof line - pos, " %s", q);
            }
            bool out = k < c->min_args || (c->max_args >= 0 && k > c->max_args);
            vocab_request rq;
            char parsed[512];
            snprintf(parsed, sizeof parsed, "%s", line);
            assert_int_equal(vocab_parse(parsed, &rq), out ? VOCAB_BAD_ARITY : VOCAB_OK);
            /* a count within the bounds may still have no form (OPEN with 2
             * words): the server's handler refuses it, so does the client */
            assert_true(!out || !vocab_has_form(c, k));
            model_defaults(&m);
            r = model_apply(&m, line);
            if (!vocab_has_form(c, k) && r != -1)
                fail_msg("'%s' (arity %d..%d, forms %#x): client took it (%lld)", line,
                         c->min_args, c->max_args, c->forms, r);
        }
    }
    /* unbounded: up to the line's word limit */
    model m;
    model_defaults(&m);
    char *line = malloc(PROTO_MAX_LINE + 1);
    assert_non_null(line);
    size_t pos = (size_t)snprintf(line, PROTO_MAX_LINE + 1, "OPACITY");
    for (int i = 0; i < PROTO_MAX_WORDS; i++)
        pos += (size_t)snprintf(line + pos, PROTO_MAX_LINE + 1 - pos, " 1");
    assert_int_equal(model_apply(&m, line), -1); /* 513 words */
    free(line);
}

static void test_client_refuses_what_the_server_refuses(void **state)
{
    model m, before;
    model_defaults(&m);
    before = m;
    assert_int_equal(model_apply(&m, "NOSUCH 1 2"), -1);
    assert_int_equal(model_apply(&m, "OPEN \"unterminated"), -1);
    assert_int_equal(model_apply(&m, "  \t "), 0);
    assert_memory_equal(&m, &before, sizeof m);
}

/* Each name set, every name in any case, through the command that takes
 * it; a set the test does not know fails (so a new set gets a check). */
static void test_client_takes_every_name(void **state)
{
    for (int t = 0; t < vocab_nall_names; t++) {
        const vocab_names *set = vocab_all_names[t];
        assert_int_equal(set->names[set->n], NULL);
        for (int i = 0; i < set->n; i++) {
            char lower[32], upper[32];
            size_t k = 0;
            for (; set->names[i][k]; k++) {
                lower[k] = (char)tolower((unsigned char)set->names[i][k]);
                upper[k] = (char)toupper((unsigned char)set->names[i][k]);
            }
            lower[k] = upper[k] = '\0';
            const char *spell[] = {set->names[i], lower, upper};
            for (int v = 0; v < 3; v++) {
                const char *w = spell[v];
                model m;
                model_defaults(&m);
                char buf[256];
                assert_int_equal(vocab_lookup(set, w), i);
                if (set == &vocab_kernels) {
                    assert_int_equal(apply(&m, "KERNEL %s", w), CHBIT(CH_KERNEL));
                    assert_int_equal(m.kernel, i);
                    assert_true(model_format(&m, CH_KERNEL, false, buf, sizeof buf));
                    assert_string_equal(buf + strlen("KERNEL "), set->names[i]);
                } else if (set == &vocab_renderers) {
                    assert_int_equal(apply(&m, "RENDERER %s", w), CHBIT(CH_RENDERER));
                    assert_int_equal(m.renderer, i);
                    assert_true(model_format(&m, CH_RENDERER, false, buf, sizeof buf));
                    assert_string_equal(buf + strlen("RENDERER "), set->names[i]);
                } else if (set == &vocab_colormaps) {
                    assert_int_equal(apply(&m, "COLORMAP %s", w), CHBIT(CH_COLORMAP));
                    assert_int_equal(m.colormap, i);
                    assert_true(model_format(&m, CH_COLORMAP, false, buf, sizeof buf));
                    assert_string_equal(buf + strlen("COLORMAP "), set->names[i]);
                } else if (set == &vocab_pixfmts) {
                    assert_int_equal(apply(&m, "FORMAT %s", w), CHBIT(CH_FORMAT));
                    assert_int_equal(m.pixfmt, i);
                    assert_string_equal(frame_pixfmt_name(i), set->names[i]);
                } else if (set == &vocab_encodings || set == &vocab_frame_encodings) {
                    bool zlib = i == ENC_ZLIB, delta = i == ENC_DELTA;
                    long long r = delta ? apply(&m, "FORMAT rgb8 zlib 1 %s", w)
                                        : apply(&m, "FORMAT rgb8 %s", w);
                    assert_int_equal(r, zlib || delta ? CHBIT(CH_FORMAT) : 0);
                    assert_string_equal(frame_encoding_name(i), set->names[i]);
                } else if (set == &vocab_stereo_modes) {
                    assert_int_equal(apply(&m, "STEREO 4 %s", w), 0);
                } else if (set == &vocab_assigns) {
                    assert_int_equal(apply(&m, "WORKERS 2 1 %s", w), 0);
                } else if (set == &vocab_axes) {
                    assert_int_equal(apply(&m, "FLIP %s ON", w), CHBIT(CH_FLIPX + i));
                    assert_true(m.flip[i]);
                } else if (set == &vocab_switch) {
                    assert_int_equal(apply(&m, "SHADE %s", w), CHBIT(CH_SHADE));
                    assert_int_equal(m.shade_on, i == 1);
                    assert_int_equal(apply(&m, "FLIP x %s", w), CHBIT(CH_FLIPX));
                    assert_int_equal(m.flip[0], i == 1);
                } else if (set == &vocab_raw_types) {
                    assert_true(apply(&m, "OPEN a.raw 4 4 4 %s", w) & CHBIT(CH_OPEN));
                    snprintf(buf, sizeof buf, "OPEN a.raw 4 4 4 %s", w);
                    assert_string_equal(m.open, buf);
                } else {
                    fail_msg("name set '%s' has no check here", set->what);
                }
            }
        }
    }
    /* and no other name */
    static const char *const bogus[] = {
        "KERNEL CUBIC", "RENDERER RAY", "COLORMAP jet", "FORMAT rgb16", "FORMAT rgb8 png",
        "FORMAT rgb8 delta 1", "STEREO 4 TOPDOWN", "WORKERS 2 1 RANDOM", "FLIP w ON",
        "FLIP x MAYBE", "SHADE YES", "OPEN a.raw 4 4 4 int8", "ISO ON", "STEREO ON",
        "VAR T PREVIEW",
    };
    for (size_t i = 0; i < sizeof bogus / sizeof bogus[0]; i++) {
        model m, before;
        model_defaults(&m);
        before = m;
        if (model_apply(&m, bogus[i]) != -1)
            fail_msg("'%s' taken by the client", bogus[i]);
        assert_memory_equal(&m, &before, sizeof m);
    }
}

/* Values at each limit are taken, just beyond it refused (the model left
 * as it was); the server holds the same limits (tests/e2e/test_vocab.py). */
static void test_client_limits_are_the_vocabulary(void **state)
{
    char at[64][128], beyond[64][128];
    int na = 0, nb = 0;
#define AT(...) snprintf(at[na++], sizeof at[0], __VA_ARGS__)
#define BEYOND(...) snprintf(beyond[nb++], sizeof beyond[0], __VA_ARGS__)
    AT("SIZE %d %d", VOCAB_IMAGE_MIN, VOCAB_IMAGE_MAX);
    BEYOND("SIZE %d 64", VOCAB_IMAGE_MIN - 1);
    BEYOND("SIZE 64 %d", VOCAB_IMAGE_MAX + 1);
    AT("ZOOM %g", VOCAB_ZOOM_MIN);
    AT("ZOOM %g", (double)VOCAB_ZOOM_MAX);
    BEYOND("ZOOM %g", VOCAB_ZOOM_MIN / 2);
    BEYOND("ZOOM %g", VOCAB_ZOOM_MAX * 1.01);
    AT("PAN %d -%d", VOCAB_PAN_MAX, VOCAB_PAN_MAX);
    BEYOND("PAN %g 0", VOCAB_PAN_MAX * 1.01);
    AT("VIEW %d %d -%d", VOCAB_AZIMUTH_MAX, VOCAB_ELEVATION_MAX, VOCAB_AZIMUTH_MAX);
    BEYOND("VIEW %d 0", VOCAB_AZIMUTH_MAX + 1);
    BEYOND("VIEW 0 %g", VOCAB_ELEVATION_MAX + 0.5);
    BEYOND("VIEW 0 0 %d", -VOCAB_AZIMUTH_MAX - 1);
    AT("QUALITY %g", VOCAB_QUALITY_MIN);
    AT("QUALITY %g", (double)VOCAB_QUALITY_MAX);
    BEYOND("QUALITY %g", VOCAB_QUALITY_MIN / 2);
    BEYOND("QUALITY %g", VOCAB_QUALITY_MAX * 1.01);
    AT("SHADE ON 0 1 1 %d", VOCAB_SHININESS_MAX);
    AT("SHADE OFF 0 1 1 %d", VOCAB_SHININESS_MIN);
    BEYOND("SHADE ON 0 1 1 %d", VOCAB_SHININESS_MAX + 1);
    BEYOND("SHADE ON 0 1 1 %g", VOCAB_SHININESS_MIN / 2.0);
    BEYOND("SHADE ON 1.5 1 1 20");
    AT("LIGHT %d 0 0 1 %d", VOCAB_LIGHTS - 1, VOCAB_LIGHT_INTENSITY_MAX);
    BEYOND("LIGHT %d 0 0 1 1", VOCAB_LIGHTS);
    BEYOND("LIGHT 0 0 0 1 %g", VOCAB_LIGHT_INTENSITY_MAX * 1.01);
    BEYOND("LIGHT 0 0 0 0 1");
    AT("STEREO %g PAIR", VOCAB_STEREO_MIN_DEG);
    AT("STEREO %d SIDE", VOCAB_STEREO_MAX_DEG);
    BEYOND("STEREO %g PAIR", VOCAB_STEREO_MIN_DEG / 2);
    BEYOND("STEREO %d PAIR", VOCAB_STEREO_MAX_DEG + 1);
    AT("WORKERS %d %d", VOCAB_WORKERS_MAX, VOCAB_BLOCKS_MAX);
    BEYOND("WORKERS %d", VOCAB_WORKERS_MAX + 1);
    BEYOND("WORKERS 0");
    BEYOND("WORKERS 1 %d", VOCAB_BLOCKS_MAX + 1);
    AT("FORMAT rgb8 zlib %d", VOCAB_ZLIB_LEVEL_MAX);
    AT("FORMAT gray8 jpeg %d", VOCAB_JPEG_QUALITY_MIN);
    AT("FORMAT rgb8 jpeg %d", VOCAB_JPEG_QUALITY_MAX);
    BEYOND("FORMAT rgb8 zlib %d", VOCAB_ZLIB_LEVEL_MAX + 1);
    BEYOND("FORMAT rgb8 jpeg %d", VOCAB_JPEG_QUALITY_MIN - 1);
    BEYOND("FORMAT rgb8 jpeg %d", VOCAB_JPEG_QUALITY_MAX + 1);
    BEYOND("FORMAT rgba8 jpeg");          /* jpeg is rgb8 or gray8 */
    BEYOND("FORMAT rgb8 jpeg 75 delta");  /* delta is lossless only */
    AT("OPEN a.raw %ld 1 1 uint8", VOCAB_RAW_DIM_MAX);
    BEYOND("OPEN a.raw %ld 1 1 uint8", VOCAB_RAW_DIM_MAX + 1);
    BEYOND("OPEN a.raw 4 4 uint8");       /* OPEN takes 1 or 5 arguments */
    AT("ISO 1 1e-30 1");
    BEYOND("ISO 1 0 0.5");
    BEYOND("ISO 1 1 1.5");
    BEYOND("TIME -1");
    BEYOND("COLORMAP 0 0 0 0 1 1.5 1 1");
    BEYOND("COLORMAP 1 0 0 0 0 1 1 1");   /* values must not decrease */
    BEYOND("OPACITY 1 0.5 0 0.5");
    BEYOND("OPACITY 0 1.5");
#undef AT
#undef BEYOND
    for (int i = 0; i < na; i++) {
        model m;
        model_defaults(&m);
        if (model_apply(&m, at[i]) < 0)
            fail_msg("'%s' refused by the client", at[i]);
    }
    for (int i = 0; i < nb; i++) {
        model m, before;
        model_defaults(&m);
        before = m;
        if (model_apply(&m, beyond[i]) != -1)
            fail_msg("'%s' taken by the client", beyond[i]);
        assert_memory_equal(&m, &before, sizeof m);
    }
    /* control points: as many as the server's transfer function takes */
    static char line[PROTO_MAX_LINE + 1];
    for (int extra = 0; extra <= 1; extra++) {
        int n = VOCAB_MAX_POINTS + extra;
        size_t pos = (size_t)snprintf(line, sizeof line, "COLORMAP");
        for (int i = 0; i < n; i++)
            pos += (size_t)snprintf(line + pos, sizeof line - pos, " %d 1 0.5 0", i);
        model m;
        model_defaults(&m);
        assert_int_equal(model_apply(&m, line), extra ? -1LL : (long long)CHBIT(CH_COLORMAP));
        assert_int_equal(m.ncolor, extra ? 0 : VOCAB_MAX_POINTS);
        pos = (size_t)snprintf(line, sizeof line, "OPACITY");
        for (int i = 0; i < n; i++)
            pos += (size_t)snprintf(line + pos, sizeof line - pos, " %d 0.5", i);
        assert_int_equal(model_apply(&m, line), extra ? -1LL : (long long)CHBIT(CH_OPACITY));
        assert_int_equal(m.alpha.n, extra ? 0 : VOCAB_MAX_POINTS);
    }
    /* the alpha editor stops where the server does */
    alpha_band b = {0};
    for (int i = 0; i < VOCAB_MAX_POINTS; i++)
        assert_int_equal(alpha_insert(&b, i, 0.5), i);
    assert_int_equal(alpha_insert(&b, 1000, 0.5), -1);
}

/* HELP's usage lists each command's name set, spelled from the set. */
static void test_usage_lists_the_names(void **state)
{
    static const struct {
        int cmd;
        const vocab_names *set;
        const char *before, *after;
    } uses[] = {
        {VC_KERNEL, &vocab_kernels, " ", ""},
        {VC_RENDERER, &vocab_renderers, " ", ""},
        {VC_COLORMAP, &vocab_colormaps, "<", ">"},
        {VC_FORMAT, &vocab_pixfmts, "<", ">"},
        {VC_FORMAT, &vocab_encodings, "[", "]"},
        {VC_STEREO, &vocab_stereo_modes, " ", " "},
        {VC_WORKERS, &vocab_assigns, "[", "]"},
        {VC_FLIP, &vocab_axes, "<", ">"},
        {VC_OPEN, &vocab_raw_types, "<", ">"},
    };
    for (size_t i = 0; i < sizeof uses / sizeof uses[0]; i++) {
        char names[128], want[160];
        vocab_join(uses[i].set, names, sizeof names);
        snprintf(want, sizeof want, "%s%s%s", uses[i].before, names, uses[i].after);
        if (!strstr(vocab_commands[uses[i].cmd].usage, want))
            fail_msg("usage '%s' lacks '%s'", vocab_commands[uses[i].cmd].usage, want);
    }
    char want[64];
    snprintf(want, sizeof want, "<w %d..%d> <h %d..%d>", VOCAB_IMAGE_MIN, VOCAB_IMAGE_MAX,
             VOCAB_IMAGE_MIN, VOCAB_IMAGE_MAX);
    assert_non_null(strstr(vocab_commands[VC_SIZE].usage, want));
    snprintf(want, sizeof want, "<%g..%g>", VOCAB_QUALITY_MIN, (double)VOCAB_QUALITY_MAX);
    assert_non_null(strstr(vocab_commands[VC_QUALITY].usage, want));
}

/* A preset means the same colours to the server's renderer and to the
 * client's colour strip. */
static void test_presets_agree(void **state)
{
    for (int i = 0; i < VOCAB_NCOLORMAPS; i++) {
        tf_color_point pts[TF_MAX_POINTS];
        int n = colormap_preset(vocab_colormaps.names[i], 10, 30, pts, TF_MAX_POINTS);
        assert_int_equal(n, vocab_cmap_presets[i].n);
        model m;
        model_defaults(&m);
        m.colormap = i;
        for (int k = 0; k < n; k++) {
            double rgb[3];
            model_colour_at(&m, pts[k].v, 10, 30, rgb);
            assert_float_equal(rgb[0], pts[k].r, 1e-6);
            assert_float_equal(rgb[1], pts[k].g, 1e-6);
            assert_float_equal(rgb[2], pts[k].b, 1e-6);
        }
    }
    tf_color_point pts[TF_MAX_POINTS];
    assert_int_equal(colormap_preset("jet", 0, 1, pts, TF_MAX_POINTS), 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_table_names_and_handlers),
        cmocka_unit_test(test_client_arity_is_the_vocabulary),
        cmocka_unit_test(test_client_refuses_what_the_server_refuses),
        cmocka_unit_test(test_client_takes_every_name),
        cmocka_unit_test(test_client_limits_are_the_vocabulary),
        cmocka_unit_test(test_usage_lists_the_names),
        cmocka_unit_test(test_presets_agree),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
