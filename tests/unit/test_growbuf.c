/* The growable-buffer helper (shared/growbuf.h): capacities double from the
 * first allocation (so n appends reallocate about log2(n) times), the
 * contents survive each growth, a request that fits changes nothing, a size
 * whose byte count overflows size_t fails and leaves the buffer as it was,
 * and a request for zero elements allocates nothing. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h>

#include "shared/growbuf.h"

static void test_appends_double_from_the_first_capacity(void **state)
{
    int *v = NULL;
    size_t cap = 0, grew = 0, last = 0;
    for (size_t n = 0; n < 1000; n++) {
        assert_int_equal(growbuf_reserve(&v, &cap, n + 1, 32), 0);
        if (cap != last) {
            /* 32, 64, ..., 1024: each capacity is the first times a power of two */
            assert_int_equal(cap, (size_t)32 << grew);
            grew++;
            last = cap;
        }
        assert_true(cap >= n + 1);
        v[n] = (int)(n * 7 + 1);
    }
    assert_int_equal(grew, 6);
    for (size_t n = 0; n < 1000; n++)
        assert_int_equal(v[n], (int)(n * 7 + 1));
    free(v);
}

static void test_a_jump_past_double_takes_what_is_needed(void **state)
{
    char *b = NULL;
    size_t cap = 0;
    assert_int_equal(growbuf_reserve(&b, &cap, 10, 4), 0);
    assert_int_equal(cap, 10);                  /* need beats first */
    assert_int_equal(growbuf_reserve(&b, &cap, 11, 4), 0);
    assert_int_equal(cap, 20);                  /* double beats need */
    assert_int_equal(growbuf_reserve(&b, &cap, 500, 4), 0);
    assert_int_equal(cap, 500);                 /* need beats double */
    free(b);
}

static void test_fit_takes_exactly_what_is_needed_and_never_shrinks(void **state)
{
    struct px { float r, g, b, a; } *f = NULL;
    size_t cap = 0;
    assert_int_equal(growbuf_fit(&f, &cap, 300), 0);
    assert_int_equal(cap, 300);
    f[299].a = 0.5f;
    struct px *before = f;
    assert_int_equal(growbuf_fit(&f, &cap, 200), 0);
    assert_ptr_equal(f, before);
    assert_int_equal(cap, 300);
    assert_int_equal(growbuf_fit(&f, &cap, 301), 0);
    assert_int_equal(cap, 301);
    assert_true(f[299].a == 0.5f);
    free(f);
}

static void test_a_request_that_fits_changes_nothing(void **state)
{
    double *d = NULL;
    size_t cap = 0;
    assert_int_equal(growbuf_reserve(&d, &cap, 64, 0), 0);
    double *before = d;
    for (size_t n = 0; n <= 64; n++) {
        assert_int_equal(growbuf_reserve(&d, &cap, n, 1000), 0);
        assert_ptr_equal(d, before);
        assert_int_equal(cap, 64);
    }
    free(d);
}

static void test_zero_elements_allocate_nothing(void **state)
{
    uint8_t *b = NULL;
    size_t cap = 0;
    assert_int_equal(growbuf_reserve(&b, &cap, 0, 4096), 0);
    assert_null(b);
    assert_int_equal(cap, 0);
    assert_int_equal(growbuf_fit(&b, &cap, 0), 0);
    assert_null(b);
    assert_int_equal(cap, 0);
    assert_int_equal(growbuf_capacity(0, 0, 8, 16), 0);
    assert_int_equal(growbuf_capacity(5, 1, 0, 0), 0); /* no element size, no capacity */
}

static void test_overflow_fails_and_keeps_the_buffer(void **state)
{
    double *d = NULL;
    size_t cap = 0;
    assert_int_equal(growbuf_reserve(&d, &cap, 8, 0), 0);
    for (int i = 0; i < 8; i++)
        d[i] = i + 0.25;
    double *before = d;
    const size_t too_many = SIZE_MAX / sizeof(double) + 1; /* * 8 wraps to 0 */
    assert_int_equal(growbuf_reserve(&d, &cap, too_many, 0), -1);
    assert_int_equal(growbuf_fit(&d, &cap, too_many), -1);
    assert_int_equal(growbuf_reserve(&d, &cap, SIZE_MAX, 0), -1);
    assert_ptr_equal(d, before);
    assert_int_equal(cap, 8);
    for (int i = 0; i < 8; i++)
        assert_true(d[i] == i + 0.25);
    free(d);
    assert_int_equal(growbuf_capacity(0, too_many, sizeof(double), 0), 0);
}

static void test_doubling_that_would_overflow_falls_back_to_need(void **state)
{
    /* Capacities only: nothing this large is allocated. */
    const size_t limit = SIZE_MAX / 8;
    assert_int_equal(growbuf_capacity(limit / 2 + 1, limit / 2 + 2, 8, 0), limit / 2 + 2);
    assert_int_equal(growbuf_capacity(limit / 2, limit / 2 + 1, 8, 0), limit / 2 * 2);
    assert_int_equal(growbuf_capacity(limit - 1, limit, 8, 0), limit);
    assert_int_equal(growbuf_capacity(0, 3, 8, SIZE_MAX), 3);   /* a first past the limit is ignored */
    assert_int_equal(growbuf_capacity(0, 3, 8, limit), limit);  /* the limit itself is not */
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_appends_double_from_the_first_capacity),
        cmocka_unit_test(test_a_jump_past_double_takes_what_is_needed),
        cmocka_unit_test(test_fit_takes_exactly_what_is_needed_and_never_shrinks),
        cmocka_unit_test(test_a_request_that_fits_changes_nothing),
        cmocka_unit_test(test_zero_elements_allocate_nothing),
        cmocka_unit_test(test_overflow_fails_and_keeps_the_buffer),
        cmocka_unit_test(test_doubling_that_would_overflow_falls_back_to_need),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
