/* The sheared splat image (docs/render.md, "The sheared splat image";
 * server/render/render.c shear_frame, splat.c's aligned path,
 * resample.c's warp):
 *
 *  - which frames take it: SPLAT frames whose output is at least as fine as
 *    the data at QUALITY 1 / 2^level; minified frames, other QUALITY values,
 *    SLICE frames and a context with it off splat on the screen's grid
 *    (STATS sheared);
 *  - the picture: against the SLICE reference >= 30 dB (the bar)
 *    and against the same frame on the screen's grid >= 36 dB (the two
 *    measure 50-58 dB apart; a wrong warp or offset measures 8-17 dB), on
 *    neghip, fuel (../shared/data) and a dense synthetic ball, for the
 *    three kernels, several views, WORKERS 1 1, 2 1, 3 2 and 2 1 SCREEN,
 *    a clip plane, a zoomed-in and panned view (the sheared image cut to
 *    what the screen shows), and anisotropic spacing (q = 2: sheared, not
 *    aligned);
 *  - the seams: every decomposition within 8/255 of WORKERS 1 1;
 *  - the aligned path's culling: within 8/255 of the unculled frame, the
 *    splatted and culled voxels add up to the voxels splatted without
 *    culling, and on an opaque ball most voxels are culled. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>

#include <cmocka.h>

#include "render_test_util.h"

#define IMG 200

/* 0.9 per unit from just above the minimum: dense opaque material. */
static void set_opaque(render_params *p, const volume *v)
{
    float span = v->max - v->min;
    p->tf.nalpha = 3;
    p->tf.alpha[0] = (tf_alpha_point){v->min, 0};
    p->tf.alpha[1] = (tf_alpha_point){v->min + 0.05f * span, 0.9f};
    p->tf.alpha[2] = (tf_alpha_point){v->max, 0.9f};
}

/* WORKERS d[0] d[1] with assignment d[2]. */
static void set_decomp(render_params *p, const int d[3])
{
    p->decomp.workers = d[0];
    p->decomp.blocks_per_worker = d[1];
    p->decomp.assign = d[2];
}

static int frame(render_context *ctx, const volume *v, const render_params *p, uint8_t *img,
                 render_stats *st)
{
    sp_err err;
    int rc = render_frame(ctx, v, p, img, st, &err);
    if (rc)
        print_error("render_frame: %s\n", err.text);
    return rc;
}

static void test_which_frames_are_sheared(void **state)
{
    volume *v = test_load_brick("neghip_64x64x64_uint8.raw", 64, 64, 64, 1);
    assert_non_null(v);
    render_context *ctx = render_context_new(2);
    uint8_t *img = test_image(IMG, IMG);
    struct {
        int size;
        double quality;
        int renderer;
        int sheared;
    } cases[] = {
        {IMG, 1.0, RENDERER_SPLAT, 1},  /* 64^3 on 200 pixels: magnified */
        {IMG, 0.5, RENDERER_SPLAT, 1},  /* the 2x level at a pixel per coarse voxel */
        {IMG, 0.25, RENDERER_SPLAT, 1}, /* the 4x level */
        {IMG, 0.75, RENDERER_SPLAT, 0}, /* 0.75 pixel per voxel */
        {IMG, 2.0, RENDERER_SPLAT, 0},  /* supersampled */
        {60, 1.0, RENDERER_SPLAT, 0},   /* minified: the output coarser than the data */
        {IMG, 1.0, RENDERER_SLICE, 0},
    };
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        render_params p;
        render_params_default(&p, v);
        p.view.width = p.view.height = cases[k].size;
        p.method.quality = cases[k].quality;
        p.method.renderer = cases[k].renderer;
        p.view.azimuth = 30;
        p.view.elevation = 20;
        render_stats st;
        memset(&st, 0, sizeof st);
        assert_int_equal(frame(ctx, v, &p, img, &st), 0);
        if (st.sheared != cases[k].sheared)
            print_error("case %zu: sheared %d, expected %d\n", k, st.sheared, cases[k].sheared);
        assert_int_equal(st.sheared, cases[k].sheared);
    }
    /* off in the context: the screen's grid */
    render_context_set_shear(ctx, false);
    render_params p;
    render_params_default(&p, v);
    p.view.width = p.view.height = IMG;
    render_stats st;
    assert_int_equal(frame(ctx, v, &p, img, &st), 0);
    assert_int_equal(st.sheared, 0);
    free(img);
    render_context_free(ctx);
    volume_free(v);
}

/* The sheared frame of p against SLICE and against the screen's grid;
 * returns the worst of the PSNRs against SLICE and updates *screen_min. */
static double compare(render_context *sheared, render_context *screen, const volume *v,
                      render_params *p, uint8_t *a, uint8_t *b, uint8_t *c, double *screen_min)
{
    render_stats st;
    p->method.renderer = RENDERER_SPLAT;
    assert_int_equal(frame(sheared, v, p, a, &st), 0);
    assert_int_equal(st.sheared, 1);
    assert_int_equal(frame(screen, v, p, b, &st), 0);
    assert_int_equal(st.sheared, 0);
    p->method.renderer = RENDERER_SLICE;
    assert_int_equal(frame(screen, v, p, c, NULL), 0);
    p->method.renderer = RENDERER_SPLAT;
    double q_screen = test_psnr(a, b, p->view.width * p->view.height);
    double q_slice = test_psnr(a, c, p->view.width * p->view.height);
    if (q_screen < 36 || q_slice < 30)
        print_error("view %.0f %.0f kernel %d WORKERS %d %d %s: %.2f dB against the screen's "
                    "grid, %.2f against SLICE\n",
                    p->view.azimuth, p->view.elevation, p->method.kernel, p->decomp.workers,
                    p->decomp.blocks_per_worker, p->decomp.assign == ASSIGN_SCREEN ? "SCREEN" : "",
                    q_screen, q_slice);
    *screen_min = q_screen < *screen_min ? q_screen : *screen_min;
    return q_slice;
}

static void check_volume(const volume *v, const char *name, const double spacing[3])
{
    render_context *sheared = render_context_new(4), *screen = render_context_new(4);
    render_context_set_shear(screen, false);
    uint8_t *a = test_image(IMG, IMG), *b = test_image(IMG, IMG), *c = test_image(IMG, IMG);
    static const double views[][2] = {{30, 20}, {125, -40}, {250, 65}, {3, 1}};
    static const int kernels[] = {KERNEL_GAUSS, KERNEL_TENT, KERNEL_BOX};
    static const int decomp[][3] = {{1, 1, ASSIGN_BALANCED},
                                    {2, 1, ASSIGN_BALANCED},
                                    {3, 2, ASSIGN_BALANCED},
                                    {2, 1, ASSIGN_SCREEN}};
    double slice_min = 99, screen_min = 99;
    for (int vw = 0; vw < 4; vw++)
        for (int k = 0; k < 3; k++)
            for (int d = 0; d < 4; d++) {
                if (k > 0 && d > 0)
                    continue; /* the kernels at WORKERS 1 1 */
                render_params p;
                render_params_default(&p, v);
                if (spacing)
                    memcpy(p.view.spacing, spacing, sizeof p.view.spacing);
                p.view.width = p.view.height = IMG;
                p.view.azimuth = views[vw][0];
                p.view.elevation = views[vw][1];
                p.method.kernel = kernels[k];
                set_decomp(&p, decomp[d]);
                double q = compare(sheared, screen, v, &p, a, b, c, &screen_min);
                slice_min = q < slice_min ? q : slice_min;
            }
    /* a clip plane through the middle, at an angle */
    render_params p;
    render_params_default(&p, v);
    if (spacing)
        memcpy(p.view.spacing, spacing, sizeof p.view.spacing);
    p.view.width = p.view.height = IMG;
    p.view.azimuth = 40;
    p.view.elevation = 25;
    p.clip.on = true;
    p.clip.n[0] = 1;
    p.clip.n[1] = 0.3;
    p.clip.n[2] = 0.2;
    p.clip.d = 0.5 * (v->nx - 1) + 0.15 * (v->ny - 1) + 0.1 * (v->nz - 1);
    double q = compare(sheared, screen, v, &p, a, b, c, &screen_min);
    slice_min = q < slice_min ? q : slice_min;
    /* zoomed in and panned: the sheared image is cut to what the screen
     * shows (shear_frame) */
    p.clip.on = false;
    p.view.zoom = 3;
    p.view.pan_x = 0.15;
    p.view.pan_y = -0.1;
    q = compare(sheared, screen, v, &p, a, b, c, &screen_min);
    slice_min = q < slice_min ? q : slice_min;
    print_message("%s: sheared against SLICE >= %.2f dB, against the screen's grid >= %.2f dB\n",
                  name, slice_min, screen_min);
    assert_true(slice_min >= 30);
    assert_true(screen_min >= 36);
    free(a);
    free(b);
    free(c);
    render_context_free(sheared);
    render_context_free(screen);
}

static void test_against_slice_and_the_screen_grid(void **state)
{
    volume *v = test_load_brick("neghip_64x64x64_uint8.raw", 64, 64, 64, 1);
    assert_non_null(v);
    check_volume(v, "neghip", NULL);
    volume_free(v);
    v = test_load_brick("fuel_64x64x64_uint8.raw", 64, 64, 64, 1);
    assert_non_null(v);
    check_volume(v, "fuel", NULL);
    volume_free(v);
    v = test_dense_ball(48);
    check_volume(v, "dense ball 48^3", NULL);
    volume_free(v);
}

/* SPACING 1 1 2: the z step spans up to two pixels, so the sheared image
 * has q = 2 pixels along it where it is a sheet's row or column axis (the
 * generic path of splat_block). */
static void test_anisotropic_spacing(void **state)
{
    volume *v = test_load_brick("neghip_64x64x64_uint8.raw", 64, 64, 64, 1);
    assert_non_null(v);
    const double spacing[3] = {1, 1, 2};
    check_volume(v, "neghip, spacing 1 1 2", spacing);
    volume_free(v);
}

/* Seams: every decomposition of the sheared frame within 8/255 of
 * WORKERS 1 1 (the bound of tests/unit/test_parallel.c). */
static void test_seams(void **state)
{
    volume *v = test_load_brick("neghip_64x64x64_uint8.raw", 64, 64, 64, 1);
    assert_non_null(v);
    render_context *ctx = render_context_new(4);
    uint8_t *one = test_image(IMG, IMG), *many = test_image(IMG, IMG);
    static const int decomp[][3] = {{2, 1, ASSIGN_BALANCED}, {3, 2, ASSIGN_BALANCED},
                                    {4, 4, ASSIGN_INTERLEAVED}, {2, 1, ASSIGN_SCREEN},
                                    {3, 1, ASSIGN_SCREEN}};
    int worst = 0;
    for (int opaque = 0; opaque < 2; opaque++)
        for (int vw = 0; vw < 3; vw++) {
            render_params p;
            render_params_default(&p, v);
            if (opaque)
                set_opaque(&p, v);
            p.view.width = p.view.height = IMG;
            p.view.azimuth = 20 + 110 * vw;
            p.view.elevation = -30 + 35 * vw;
            render_stats st;
            assert_int_equal(frame(ctx, v, &p, one, &st), 0);
            assert_int_equal(st.sheared, 1);
            for (int d = 0; d < 5; d++) {
                set_decomp(&p, decomp[d]);
                assert_int_equal(frame(ctx, v, &p, many, NULL), 0);
                int w = test_worst_pixel(one, many, (size_t)IMG * IMG * 4);
                if (w > 8)
                    print_error("view %d WORKERS %d %d (%d): worst pixel %d/255\n", vw,
                                decomp[d][0], decomp[d][1], decomp[d][2], w);
                assert_true(w <= 8);
                worst = w > worst ? w : worst;
            }
            set_decomp(&p, (const int[3]){1, 1, ASSIGN_BALANCED});
        }
    print_message("sheared seams: worst pixel %d/255 against WORKERS 1 1\n", worst);
    free(one);
    free(many);
    render_context_free(ctx);
    volume_free(v);
}

/* The aligned path's culling on an opaque ball: within 8/255 of the
 * unculled frame, splatted + culled = splatted unculled, most culled. */
static void test_aligned_culling(void **state)
{
    volume *v = test_dense_ball(64);
    render_context *ctx = render_context_new(4);
    uint8_t *on = test_image(IMG, IMG), *off = test_image(IMG, IMG);
    static const int decomp[][3] = {{1, 1, ASSIGN_BALANCED}, {2, 1, ASSIGN_BALANCED},
                                    {2, 1, ASSIGN_SCREEN}, {3, 2, ASSIGN_BALANCED}};
    for (int opaque = 0; opaque < 2; opaque++)
        for (int vw = 0; vw < 3; vw++)
            for (int d = 0; d < 4; d++) {
                render_params p;
                render_params_default(&p, v);
                if (opaque)
                    set_opaque(&p, v);
                p.view.width = p.view.height = IMG;
                p.view.azimuth = 15 + 100 * vw;
                p.view.elevation = 40 - 30 * vw;
                set_decomp(&p, decomp[d]);
                render_stats st, st_off;
                assert_int_equal(frame(ctx, v, &p, on, &st), 0);
                assert_int_equal(st.sheared, 1);
                render_context_set_culling(ctx, false);
                assert_int_equal(frame(ctx, v, &p, off, &st_off), 0);
                render_context_set_culling(ctx, true);
                int w = test_worst_pixel(on, off, (size_t)IMG * IMG * 4);
                if (w > 8)
                    print_error("view %d WORKERS %d %d: worst pixel %d/255\n", vw, decomp[d][0],
                                decomp[d][1], w);
                assert_true(w <= 8);
                assert_int_equal(st_off.culled, 0);
                if (d != 2) /* a band splats the voxels along its border twice */
                    assert_true(st.splats + st.culled == st_off.splats);
                if (opaque && d == 0) {
                    double share = (double)st.culled / (double)(st.splats + st.culled);
                    print_message("opaque ball, view %d: %.1f%% of the voxels culled\n", vw,
                                  100 * share);
                    assert_true(share > 0.5);
                }
            }
    free(on);
    free(off);
    render_context_free(ctx);
    volume_free(v);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_which_frames_are_sheared),
        cmocka_unit_test(test_against_slice_and_the_screen_grid),
        cmocka_unit_test(test_anisotropic_spacing),
        cmocka_unit_test(test_seams),
        cmocka_unit_test(test_aligned_culling),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
