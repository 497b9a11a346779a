/* The fair gate (server/parallel/fair_gate.h): turns are handed out in arrival
 * order, at most `cap` at once; a frame that yields at a unit boundary
 * lets a waiting frame go first and queues behind it (after its quantum,
 * when the caller gives its turn's start); a yield with nobody waiting
 * keeps the turn; a waiter whose cancel flag is set leaves the queue
 * without taking a turn. */
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <unistd.h>

#include <cmocka.h>

#include "server/parallel/fair_gate.h"
#include "shared/timing.h"

static fair_gate gate;
static pthread_mutex_t log_lock = PTHREAD_MUTEX_INITIALIZER;
static int order[64], norder;

static void note(int who)
{
    pthread_mutex_lock(&log_lock);
    order[norder++] = who;
    pthread_mutex_unlock(&log_lock);
}

typedef struct arrival { int who; int units; } arrival;

/* Enters, does `units` units (noting each), yielding between them. */
static void *frame(void *arg)
{
    const arrival *a = arg;
    if (!fair_gate_enter(&gate, 1, NULL, NULL, NULL))
        return NULL;
    for (int u = 0; u < a->units; u++) {
        note(a->who);
        usleep(2000);
        if (u + 1 < a->units && !fair_gate_yield(&gate, 1, NULL, NULL, NULL))
            return NULL;
    }
    fair_gate_leave(&gate, 1);
    return NULL;
}

static int noted(void)
{
    pthread_mutex_lock(&log_lock);
    int n = norder;
    pthread_mutex_unlock(&log_lock);
    return n;
}

static void wait_for_waiters(int n)
{
    for (int k = 0; k < 2000 && fair_gate_waiting(&gate) < n; k++)
        usleep(500);
    assert_int_equal(fair_gate_waiting(&gate), n);
}

static void test_arrival_order_with_one_turn(void **state)
{
    (void)state;
    assert_int_equal(fair_gate_init(&gate, 1), 0);
    norder = 0;
    assert_true(fair_gate_enter(&gate, 1, NULL, NULL, NULL)); /* the test holds the turn */
    pthread_t t[3];
    arrival a[3] = {{1, 1}, {2, 1}, {3, 1}};
    for (int i = 0; i < 3; i++) {
        pthread_create(&t[i], NULL, frame, &a[i]);
        wait_for_waiters(i + 1); /* arrivals one after another */
    }
    fair_gate_leave(&gate, 1);
    for (int i = 0; i < 3; i++)
        pthread_join(t[i], NULL);
    assert_int_equal(norder, 3);
    for (int i = 0; i < 3; i++)
        assert_int_equal(order[i], i + 1);
    fair_gate_destroy(&gate);
}

/* A long frame (8 units) and a short one (1 unit) that arrives while the
 * long one runs: the short one is served after at most one more unit of
 * the long one, not after all of them. */
static void test_a_short_frame_waits_one_unit_of_a_long_one(void **state)
{
    (void)state;
    assert_int_equal(fair_gate_init(&gate, 1), 0);
    norder = 0;
    pthread_t tl, ts;
    arrival longf = {1, 8}, shortf = {2, 1};
    pthread_create(&tl, NULL, frame, &longf);
    for (int k = 0; k < 2000 && noted() == 0; k++)
        usleep(200);
    pthread_create(&ts, NULL, frame, &shortf);
    pthread_join(ts, NULL);
    pthread_join(tl, NULL);
    assert_int_equal(norder, 9);
    int pos = -1;
    for (int i = 0; i < 9; i++)
        if (order[i] == 2)
            pos = i;
    print_message("short frame served at position %d of 9 (units of the long one before it)\n",
                  pos);
    assert_true(pos >= 1 && pos <= 2);
    fair_gate_destroy(&gate);
}

/* Two long frames alternate unit by unit. */
static void test_two_long_frames_alternate(void **state)
{
    (void)state;
    assert_int_equal(fair_gate_init(&gate, 1), 0);
    norder = 0;
    assert_true(fair_gate_enter(&gate, 1, NULL, NULL, NULL));
    pthread_t t[2];
    arrival a[2] = {{1, 6}, {2, 6}};
    for (int i = 0; i < 2; i++) {
        pthread_create(&t[i], NULL, frame, &a[i]);
        wait_for_waiters(i + 1);
    }
    fair_gate_leave(&gate, 1);
    for (int i = 0; i < 2; i++)
        pthread_join(t[i], NULL);
    assert_int_equal(norder, 12);
    for (int i = 0; i < 12; i++)
        assert_int_equal(order[i], 1 + i % 2);
    fair_gate_destroy(&gate);
}

static void test_yield_alone_keeps_the_turn_and_cap_two_admits_two(void **state)
{
    (void)state;
    assert_int_equal(fair_gate_init(&gate, 2), 0);
    double waited = 0;
    assert_true(fair_gate_enter(&gate, 1, NULL, &waited, NULL));
    assert_true(fair_gate_yield(&gate, 1, NULL, &waited, NULL));  /* nobody waits */
    assert_true(fair_gate_enter(&gate, 1, NULL, &waited, NULL));  /* a second turn: cap 2 */
    assert_true(waited < 50);
    assert_int_equal(fair_gate_waiting(&gate), 0);
    fair_gate_leave(&gate, 1);
    fair_gate_leave(&gate, 1);
    fair_gate_destroy(&gate);
}

static atomic_bool cancel_flag;
static double cancel_took_ms;
static int cancel_result;

static void *cancelled_waiter(void *arg)
{
    (void)arg;
    double t0 = now_ms();
    cancel_result = fair_gate_enter(&gate, 1, &cancel_flag, NULL, NULL);
    cancel_took_ms = now_ms() - t0;
    return NULL;
}

static void test_a_cancelled_waiter_stops_waiting(void **state)
{
    (void)state;
    assert_int_equal(fair_gate_init(&gate, 1), 0);
    atomic_store(&cancel_flag, false);
    assert_true(fair_gate_enter(&gate, 1, NULL, NULL, NULL));
    pthread_t t;
    pthread_create(&t, NULL, cancelled_waiter, NULL);
    wait_for_waiters(1);
    double t0 = now_ms();
    atomic_store(&cancel_flag, true);
    fair_gate_wake_all(&gate); /* as render_wake_waiters does on a cancellation */
    /* It leaves while the turn is still held. */
    pthread_join(t, NULL);
    double took = now_ms() - t0;
    print_message("a cancelled waiter left after %.1f ms\n", took);
    assert_false(cancel_result);
    assert_true(took < 100);
    assert_int_equal(fair_gate_waiting(&gate), 0);
    /* It left the queue: the next arrival is not held up by it. */
    fair_gate_leave(&gate, 1);
    double w = 0;
    assert_true(fair_gate_enter(&gate, 1, NULL, &w, NULL));
    assert_true(w < 50);
    fair_gate_leave(&gate, 1);
    (void)cancel_took_ms;
    fair_gate_destroy(&gate);
}

/* With a turn start given, a yield inside the quantum keeps the turn even
 * when a frame waits; after the quantum it hands the turn over. */
static void *short_waiter(void *arg)
{
    (void)arg;
    if (fair_gate_enter(&gate, 1, NULL, NULL, NULL)) {
        note(2);
        fair_gate_leave(&gate, 1);
    }
    return NULL;
}

static void test_quantum(void **state)
{
    (void)state;
    assert_int_equal(fair_gate_init(&gate, 1), 0);
    norder = 0;
    double start;
    assert_true(fair_gate_enter(&gate, 1, NULL, NULL, &start));
    pthread_t t;
    pthread_create(&t, NULL, short_waiter, NULL);
    wait_for_waiters(1);
    /* Inside the quantum (unless this thread was descheduled past it). */
    double t0 = now_ms();
    start = t0;
    assert_true(fair_gate_yield(&gate, 1, NULL, NULL, &start));
    if (now_ms() - t0 < FAIR_GATE_QUANTUM_MS / 2)
        assert_int_equal(noted(), 0);
    usleep((useconds_t)(FAIR_GATE_QUANTUM_MS * 1000 * 2));
    note(1);
    assert_true(fair_gate_yield(&gate, 1, NULL, NULL, &start)); /* hands over, then back */
    note(1);
    fair_gate_leave(&gate, 1);
    pthread_join(t, NULL);
    assert_int_equal(norder, 3);
    assert_int_equal(order[0], 1);
    assert_int_equal(order[1], 2);
    assert_int_equal(order[2], 1);
    fair_gate_destroy(&gate);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_arrival_order_with_one_turn),
        cmocka_unit_test(test_a_short_frame_waits_one_unit_of_a_long_one),
        cmocka_unit_test(test_two_long_frames_alternate),
        cmocka_unit_test(test_yield_alone_keeps_the_turn_and_cap_two_admits_two),
        cmocka_unit_test(test_a_cancelled_waiter_stops_waiting),
        cmocka_unit_test(test_quantum),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
