/* Semi-automatic boundary opacity (server/render/boundary.c) against the model it
 * rests on (Kindlmann and Durkin 1998): nested spherical shells whose steps
 * are blurred by a Gaussian of known width sigma, so that the position
 * function p(v), the boundary values (the steps' midpoints) and sigma are
 * known analytically; then volumes with no boundary to find. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "server/render/boundary.h"

/* Value of a step from 0 to 1 at radius r0, blurred by sigma: Phi((r0 - r)/sigma). */
static double blurred_step(double r, double r0, double sigma)
{
    return 0.5 * (1.0 + erf((r0 - r) / (sigma * sqrt(2.0))));
}

/* Two shells: 0 outside radius 22, 100 between 22 and 10, 200 inside 10
 * (in physical units; sz the z spacing, so the grid has n/sz slices). */
static volume *shells(int n, double sigma, double sz)
{
    int nz = (int)(n / sz);
    volume *v = volume_alloc(n, n, nz);
    double c = (n - 1) / 2.0, cz = (nz - 1) / 2.0;
    for (int z = 0; z < nz; z++)
        for (int y = 0; y < n; y++)
            for (int x = 0; x < n; x++) {
                double dz = (z - cz) * sz;
                double r = sqrt((x - c) * (x - c) + (y - c) * (y - c) + dz * dz);
                size_t i = (size_t)x + (size_t)n * ((size_t)y + (size_t)n * (size_t)z);
                v->value[i] = (float)(100 * blurred_step(r, 22, sigma) +
                                      100 * blurred_step(r, 10, sigma));
                v->valid[i] = 1;
            }
    volume_finish_stats(v);
    return v;
}

static double alpha_at(const boundary_result *r, double value)
{
    const tf_alpha_point *a = r->alpha;
    if (value <= a[0].v)
        return a[0].a;
    for (int i = 1; i < r->nalpha; i++)
        if (value <= a[i].v)
            return a[i - 1].a + (a[i].a - a[i - 1].a) * (value - a[i - 1].v) / (a[i].v - a[i - 1].v);
    return a[r->nalpha - 1].a;
}

static void check_shells(double sigma, double sz)
{
    volume *v = shells(56, sigma, sz);
    const double spacing[3] = {1, 1, sz};
    boundary_profile prof;
    assert_int_equal(boundary_measure(v, spacing, NULL, &prof), 0);
    boundary_result r;
    sp_err err = {0};
    assert_int_equal(boundary_opacity(&prof, 0, 0, 0.5, &r, &err), 0);
    /* sigma from g_max and the extremes of h: within 10% of the blur. */
    assert_true(fabs(r.sigma - sigma) < 0.1 * sigma);
    assert_true(r.width == r.sigma);
    /* The two steps' midpoints, within a bin and a half (200/256 each). */
    assert_int_equal(r.nboundaries, 2);
    assert_true(fabs(r.boundary[0] - 50) < 1.2);
    assert_true(fabs(r.boundary[1] - 150) < 1.2);
    /* The band peaks at the boundaries and is clear on the plateaus. */
    assert_int_equal(r.nalpha, TF_MAX_POINTS);
    for (int i = 1; i < r.nalpha; i++)
        assert_true(r.alpha[i].v > r.alpha[i - 1].v);
    assert_true(alpha_at(&r, 50) > 0.4);
    assert_true(alpha_at(&r, 150) > 0.4);
    assert_true(alpha_at(&r, 1) < 0.05);
    assert_true(alpha_at(&r, 100) < 0.05);
    assert_true(alpha_at(&r, 199) < 0.05);
    volume_free(v);
}

static void test_shells_isotropic(void **state)
{
    (void)state;
    check_shells(1.5, 1.0);
    check_shells(2.0, 1.0);
}

/* With z slices twice as far apart, the same physical shells: the same sigma
 * and boundaries (derivatives are taken at the spacing). */
static void test_shells_anisotropic(void **state)
{
    (void)state;
    check_shells(2.0, 2.0);
}

static void test_given_sigma_and_width(void **state)
{
    (void)state;
    volume *v = shells(40, 1.5, 1.0);
    const double spacing[3] = {1, 1, 1};
    boundary_profile prof;
    assert_int_equal(boundary_measure(v, spacing, NULL, &prof), 0);
    boundary_result wide, narrow;
    sp_err err = {0};
    assert_int_equal(boundary_opacity(&prof, 1.5, 3.0, 0.5, &wide, &err), 0);
    assert_int_equal(boundary_opacity(&prof, 1.5, 0.5, 0.5, &narrow, &err), 0);
    assert_true(wide.sigma == 1.5 && wide.width == 3.0);
    /* A narrower tent in p covers fewer values. */
    int nw = 0, nn = 0;
    for (int i = 0; i < TF_MAX_POINTS; i++) {
        nw += wide.alpha[i].a > 0.01;
        nn += narrow.alpha[i].a > 0.01;
    }
    assert_true(nn < nw);
    volume_free(v);
}

static void test_no_gradient_is_a_conflict(void **state)
{
    (void)state;
    volume *v = volume_alloc(16, 16, 16);
    for (size_t i = 0; i < 16 * 16 * 16; i++) {
        v->value[i] = 7;
        v->valid[i] = 1;
    }
    volume_finish_stats(v);
    const double spacing[3] = {1, 1, 1};
    boundary_profile prof;
    assert_int_equal(boundary_measure(v, spacing, NULL, &prof), 0);
    boundary_result r;
    sp_err err = {0};
    assert_int_equal(boundary_opacity(&prof, 0, 0, 0.5, &r, &err), SP_CONFLICT);
    volume_free(v);
}

/* A linear ramp has a gradient but no second derivative: sigma cannot be
 * estimated (a conflict), but a given sigma works and every value is "at
 * the boundary" (p = 0). */
static void test_ramp_needs_a_sigma(void **state)
{
    (void)state;
    int n = 20;
    volume *v = volume_alloc(n, n, n);
    for (int z = 0; z < n; z++)
        for (int y = 0; y < n; y++)
            for (int x = 0; x < n; x++) {
                size_t i = (size_t)x + (size_t)n * ((size_t)y + (size_t)n * (size_t)z);
                v->value[i] = (float)(3 * x);
                v->valid[i] = 1;
            }
    volume_finish_stats(v);
    const double spacing[3] = {1, 1, 1};
    boundary_profile prof;
    assert_int_equal(boundary_measure(v, spacing, NULL, &prof), 0);
    boundary_result r;
    sp_err err = {0};
    assert_int_equal(boundary_opacity(&prof, 0, 0, 0.5, &r, &err), SP_CONFLICT);
    assert_int_equal(boundary_opacity(&prof, 1.0, 0, 0.5, &r, &err), 0);
    assert_true(alpha_at(&r, 30) > 0.49);
    assert_int_equal(r.nboundaries, 0);
    volume_free(v);
}

/* Missing voxels are never differenced: a shell volume with a missing
 * half-space gives the same boundaries from the other half. */
static void test_missing_voxels_skipped(void **state)
{
    (void)state;
    volume *v = shells(56, 1.5, 1.0);
    for (size_t i = 0; i < (size_t)56 * 56 * 28; i++) {
        v->value[i] = NAN;
        v->valid[i] = 0;
    }
    volume_finish_stats(v);
    const double spacing[3] = {1, 1, 1};
    boundary_profile prof;
    assert_int_equal(boundary_measure(v, spacing, NULL, &prof), 0);
    boundary_result r;
    sp_err err = {0};
    assert_int_equal(boundary_opacity(&prof, 0, 0, 0.5, &r, &err), 0);
    assert_int_equal(r.nboundaries, 2);
    assert_true(fabs(r.boundary[0] - 50) < 1.5 && fabs(r.boundary[1] - 150) < 1.5);
    volume_free(v);
}

static void test_cancel(void **state)
{
    (void)state;
    volume *v = shells(24, 1.5, 1.0);
    const double spacing[3] = {1, 1, 1};
    atomic_bool cancel = true;
    boundary_profile prof;
    assert_int_equal(boundary_measure(v, spacing, &cancel, &prof), 1);
    volume_free(v);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_shells_isotropic),
        cmocka_unit_test(test_shells_anisotropic),
        cmocka_unit_test(test_given_sigma_and_width),
        cmocka_unit_test(test_no_gradient_is_a_conflict),
        cmocka_unit_test(test_ramp_needs_a_sigma),
        cmocka_unit_test(test_missing_voxels_skipped),
        cmocka_unit_test(test_cancel),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
