/* Occlusion culling (issue 12 step 9; server/render/splat.h, splat_block;
 * server/parallel/parallel.c, P = 1's map of the blocks in front):
 *
 *  - the culled frame is within 8/255 in every channel of every pixel of
 *    the unculled one (render_context_set_culling off: nothing closes,
 *    every voxel is splatted), on walnut, neghip, fuel (../shared/data) and
 *    a dense synthetic volume, for several (P, R) and views, with the
 *    default transfer function and an opaque one;
 *  - it stays >= 30 dB against the SLICE reference on the dense volumes;
 *  - it skips work: on an opaque volume most voxels are culled, and the
 *    splatted and culled counts add up to the voxels splatted without
 *    culling (every culled voxel is one that is not splatted); on a
 *    volume too transparent for any pixel to close nothing is culled and
 *    the frame is the unculled one byte for byte. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>

#include <cmocka.h>

#include "render_test_util.h"

#define IMG 160

/* The alpha band: the default ramp, or opaque (0.9 per unit) from just
 * above the minimum. */
static void set_opacity(render_params *p, const volume *v, int opaque)
{
    if (!opaque)
        return;
    float span = v->max - v->min;
    p->tf.nalpha = 3;
    p->tf.alpha[0] = (tf_alpha_point){v->min, 0};
    p->tf.alpha[1] = (tf_alpha_point){v->min + 0.05f * span, 0.9f};
    p->tf.alpha[2] = (tf_alpha_point){v->max, 0.9f};
}

static const int configs[][2] = {{1, 1}, {1, 4}, {2, 1}, {2, 4}, {3, 2}};
#define NCONFIG (int)(sizeof configs / sizeof configs[0])

/* Worst pixel, culled against unculled, over the configurations, two views
 * and both alpha bands; asserts <= 8/255. */
static void check_within_8(const volume *v, const char *name)
{
    static const double view[2][2] = {{30, 20}, {200, -50}};
    render_context *ctx = render_context_new(4);
    uint8_t *on = test_image(IMG, IMG), *off = test_image(IMG, IMG);
    int worst = 0;
    uint64_t culled = 0;
    for (int opaque = 0; opaque < 2; opaque++)
        for (int vw = 0; vw < 2; vw++)
            for (int k = 0; k < NCONFIG; k++) {
                render_params p;
                render_params_default(&p, v);
                p.view.width = p.view.height = IMG;
                set_opacity(&p, v, opaque);
                p.view.azimuth = view[vw][0];
                p.view.elevation = view[vw][1];
                p.decomp.workers = configs[k][0];
                p.decomp.blocks_per_worker = configs[k][1];
                render_stats st;
                sp_err err;
                assert_int_equal(render_frame(ctx, v, &p, on, &st, &err), 0);
                culled += st.culled;
                render_context_set_culling(ctx, false);
                assert_int_equal(render_frame(ctx, v, &p, off, NULL, &err), 0);
                render_context_set_culling(ctx, true);
                int d = test_worst_pixel(on, off, (size_t)IMG * IMG * 4);
                if (d > 8)
                    print_error("%s %s view %d WORKERS %d %d: worst pixel %d/255\n", name,
                                opaque ? "opaque" : "ramp", vw, configs[k][0], configs[k][1], d);
                assert_true(d <= 8);
                worst = d > worst ? d : worst;
            }
    print_message("%s: culled vs unculled worst pixel %d/255 (%llu voxels culled)\n", name, worst,
                  (unsigned long long)culled);
    assert_true(culled > 0); /* the comparison was of frames that culled something */
    free(on);
    free(off);
    render_context_free(ctx);
}

static void test_within_8_real(void **state)
{
    volume *v = test_load_brick("walnut_128x96x114_uint16le.raw", 128, 96, 114, 2);
    assert_non_null(v);
    check_within_8(v, "walnut");
    volume_free(v);
    v = test_load_brick("neghip_64x64x64_uint8.raw", 64, 64, 64, 1);
    assert_non_null(v);
    check_within_8(v, "neghip");
    volume_free(v);
    v = test_load_brick("fuel_64x64x64_uint8.raw", 64, 64, 64, 1);
    assert_non_null(v);
    check_within_8(v, "fuel");
    volume_free(v);
}

static void test_within_8_dense(void **state)
{
    volume *v = test_dense_ball(96);
    check_within_8(v, "dense ball 96^3");
    volume_free(v);
}

/* The culled frame (WORKERS 2 1 and 2 4) against SLICE: >= 30 dB. */
static void check_slice(const volume *v, const char *name, int opaque)
{
    render_context *ctx = render_context_new(2);
    uint8_t *a = test_image(IMG, IMG), *b = test_image(IMG, IMG);
    render_params p;
    render_params_default(&p, v);
    p.view.width = p.view.height = IMG;
    set_opacity(&p, v, opaque);
    p.view.azimuth = 35;
    p.view.elevation = 25;
    sp_err err;
    p.method.renderer = RENDERER_SLICE;
    assert_int_equal(render_frame(ctx, v, &p, b, NULL, &err), 0);
    p.method.renderer = RENDERER_SPLAT;
    for (int R = 1; R <= 4; R += 3) {
        p.decomp.workers = 2;
        p.decomp.blocks_per_worker = R;
        assert_int_equal(render_frame(ctx, v, &p, a, NULL, &err), 0);
        double q = test_psnr(a, b, IMG * IMG);
        print_message("%s %s WORKERS 2 %d: %.2f dB against SLICE\n", name,
                      opaque ? "opaque" : "ramp", R, q);
        assert_true(q >= 30);
    }
    free(a);
    free(b);
    render_context_free(ctx);
}

static void test_against_slice(void **state)
{
    volume *v = test_load_brick("walnut_128x96x114_uint16le.raw", 128, 96, 114, 2);
    assert_non_null(v);
    check_slice(v, "walnut", 0);
    volume_free(v);
    v = test_load_brick("neghip_64x64x64_uint8.raw", 64, 64, 64, 1);
    assert_non_null(v);
    check_slice(v, "neghip", 0);
    volume_free(v);
    v = test_dense_ball(96);
    check_slice(v, "dense ball", 0);
    check_slice(v, "dense ball", 1);
    volume_free(v);
}

/* Opaque: most voxels are culled, and splatted + culled = splatted without
 * culling, for every configuration.  Culling off counts none. */
static void test_skips_work(void **state)
{
    volume *v = test_dense_ball(96);
    render_context *ctx = render_context_new(4);
    uint8_t *img = test_image(IMG, IMG);
    for (int k = 0; k < NCONFIG; k++) {
        render_params p;
        render_params_default(&p, v);
        p.view.width = p.view.height = IMG;
        set_opacity(&p, v, 1);
        p.view.azimuth = 10;
        p.view.elevation = 5;
        p.decomp.workers = configs[k][0];
        p.decomp.blocks_per_worker = configs[k][1];
        render_stats on, off;
        sp_err err;
        assert_int_equal(render_frame(ctx, v, &p, img, &on, &err), 0);
        render_context_set_culling(ctx, false);
        assert_int_equal(render_frame(ctx, v, &p, img, &off, &err), 0);
        render_context_set_culling(ctx, true);
        double frac = (double)on.culled / (double)(on.splats + on.culled);
        print_message("opaque ball WORKERS %d %d: %llu splatted, %llu culled (%.1f%%); %llu "
                      "without culling\n",
                      configs[k][0], configs[k][1], (unsigned long long)on.splats,
                      (unsigned long long)on.culled, 100 * frac, (unsigned long long)off.splats);
        assert_int_equal(off.culled, 0);
        assert_true(on.splats + on.culled == off.splats);
        /* A ray through the ball closes within a few voxels of 0.9 per
         * unit; it crosses 2 x 0.45 x 96 = 86 on the diameter. */
        assert_true(frac > 0.5);
    }
    free(img);
    render_context_free(ctx);
    volume_free(v);
}

/* So transparent that no pixel reaches the threshold: nothing is culled
 * and the frame is the unculled one, byte for byte. */
static void test_transparent_culls_nothing(void **state)
{
    volume *v = test_dense_ball(64);
    render_context *ctx = render_context_new(2);
    uint8_t *a = test_image(IMG, IMG), *b = test_image(IMG, IMG);
    for (int k = 0; k < NCONFIG; k++) {
        render_params p;
        render_params_default(&p, v);
        p.view.width = p.view.height = IMG;
        p.tf.nalpha = 2;
        p.tf.alpha[0] = (tf_alpha_point){v->min, 0};
        p.tf.alpha[1] = (tf_alpha_point){v->max, 0.01f}; /* < 1 - 0.99^60: never 0.98 */
        p.decomp.workers = configs[k][0];
        p.decomp.blocks_per_worker = configs[k][1];
        render_stats st;
        sp_err err;
        assert_int_equal(render_frame(ctx, v, &p, a, &st, &err), 0);
        assert_int_equal(st.culled, 0);
        assert_true(st.splats > 0);
        render_context_set_culling(ctx, false);
        assert_int_equal(render_frame(ctx, v, &p, b, NULL, &err), 0);
        render_context_set_culling(ctx, true);
        assert_memory_equal(a, b, (size_t)IMG * IMG * 4);
    }
    free(a);
    free(b);
    render_context_free(ctx);
    volume_free(v);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_within_8_real),   cmocka_unit_test(test_within_8_dense),
        cmocka_unit_test(test_against_slice),   cmocka_unit_test(test_skips_work),
        cmocka_unit_test(test_transparent_culls_nothing),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
