/* Orientation from CF coordinates (server/data/cf_axes.c) and the volume flip
 * that applies it (volume_flip): which attributes make an axis longitude,
 * latitude or vertical, which way vertical coordinates grow (CF 4.3:
 * pressure and depth downward unless `positive` says otherwise), when an
 * axis is reversed, and that a flip moves every voxel to its mirror. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "server/data/cf_axes.h"
#include "server/data/volume.h"

static cf_axis classify(const char *units, const char *axis, const char *positive,
                        const char *standard, int dir)
{
    cf_axis a = {0};
    cf_axis_classify(units, axis, positive, standard, &a);
    a.dir = dir;
    return a;
}

static void test_kinds(void **state)
{
    (void)state;
    assert_int_equal(classify("degrees_east", NULL, NULL, NULL, 1).kind, CF_AXIS_LON);
    assert_int_equal(classify("degrees north", NULL, NULL, NULL, 1).kind, CF_AXIS_LAT); /* NCEP */
    assert_int_equal(classify("", "Y", NULL, NULL, 1).kind, CF_AXIS_LAT);
    assert_int_equal(classify("", NULL, NULL, "grid_longitude", 1).kind, CF_AXIS_LON);
    cf_axis p = classify("hPa", NULL, NULL, NULL, 1);
    assert_int_equal(p.kind, CF_AXIS_VERTICAL);
    assert_int_equal(p.up, -1);
    assert_int_equal(classify("m", NULL, "up", NULL, 1).up, 1);
    assert_int_equal(classify("m", NULL, "down", NULL, 1).up, -1);
    assert_int_equal(classify("m", NULL, NULL, "depth", 1).up, -1);
    assert_int_equal(classify("m", "Z", NULL, NULL, 1).up, 1);
    assert_int_equal(classify("Pa", NULL, "up", NULL, 1).up, 1); /* positive wins */
    assert_int_equal(classify("K", NULL, NULL, NULL, 1).kind, CF_AXIS_OTHER);
}

static void test_flips(void **state)
{
    (void)state;
    /* x, y: reversed when the values fall along the index */
    cf_axis lat_n2s = classify("degrees_north", NULL, NULL, NULL, -1);
    assert_true(cf_axis_flip(&lat_n2s, 1));
    cf_axis lat_s2n = classify("degrees_north", NULL, NULL, NULL, 1);
    assert_false(cf_axis_flip(&lat_s2n, 1));
    /* z: pressure surface first (falling values, growing downward) is
     * already bottom-up; top first is reversed */
    assert_false(cf_axis_flip(&(cf_axis){.kind = CF_AXIS_VERTICAL, .up = -1, .dir = -1}, 2));
    assert_true(cf_axis_flip(&(cf_axis){.kind = CF_AXIS_VERTICAL, .up = -1, .dir = 1}, 2));
    assert_false(cf_axis_flip(&(cf_axis){.kind = CF_AXIS_VERTICAL, .up = 1, .dir = 1}, 2));
    assert_true(cf_axis_flip(&(cf_axis){.kind = CF_AXIS_VERTICAL, .up = 1, .dir = -1}, 2));
    /* no coordinate, or constant: never */
    assert_false(cf_axis_flip(&(cf_axis){.kind = CF_AXIS_NONE, .dir = -1}, 0));
    assert_false(cf_axis_flip(&(cf_axis){.kind = CF_AXIS_LON, .dir = 0}, 0));
}

static void test_volume_flip_mirrors_every_voxel(void **state)
{
    (void)state;
    const int nx = 5, ny = 4, nz = 3;
    for (int mask = 0; mask < 8; mask++) {
        volume *v = volume_alloc(nx, ny, nz);
        assert_non_null(v);
        size_t i = 0;
        for (int z = 0; z < nz; z++)
            for (int y = 0; y < ny; y++)
                for (int x = 0; x < nx; x++, i++) {
                    v->value[i] = (float)(x + 10 * y + 100 * z);
                    v->valid[i] = (uint8_t)((x + y + z) % 2);
                }
        bool flip[3] = {mask & 1, mask & 2, mask & 4};
        volume_flip(v, flip);
        i = 0;
        for (int z = 0; z < nz; z++)
            for (int y = 0; y < ny; y++)
                for (int x = 0; x < nx; x++, i++) {
                    int sx = flip[0] ? nx - 1 - x : x, sy = flip[1] ? ny - 1 - y : y,
                        sz = flip[2] ? nz - 1 - z : z;
                    assert_true(v->value[i] == (float)(sx + 10 * sy + 100 * sz));
                    assert_int_equal(v->valid[i], (sx + sy + sz) % 2);
                }
        volume_free(v);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_kinds),
        cmocka_unit_test(test_flips),
        cmocka_unit_test(test_volume_flip_mirrors_every_voxel),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
