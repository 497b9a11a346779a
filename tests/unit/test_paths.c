/* Unit tests: path policy (data root escapes, output names). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "server/daemon/paths.h"

static char root[PATH_MAX], outside[PATH_MAX];

static void touch(const char *dir, const char *name)
{
    char p[PATH_MAX + 64];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    FILE *f = fopen(p, "w");
    assert_non_null(f);
    fputs("x", f);
    fclose(f);
}

static int setup(void **state)
{
    char t1[] = "/tmp/splatd-paths-XXXXXX", t2[] = "/tmp/splatd-out-XXXXXX";
    if (!mkdtemp(t1) || !mkdtemp(t2))
        return -1;
    if (!realpath(t1, root) || !realpath(t2, outside))
        return -1;
    touch(root, "a.nc");
    touch(outside, "secret.nc");
    char p[PATH_MAX * 2], q[PATH_MAX * 2];
    snprintf(p, sizeof p, "%s/sub", root);
    mkdir(p, 0755);
    touch(p, "b.nc");
    snprintf(p, sizeof p, "%s/secret.nc", outside);
    snprintf(q, sizeof q, "%s/escape.nc", root);
    if (symlink(p, q) != 0)
        return -1;
    snprintf(q, sizeof q, "%s/inside.nc", root);
    if (symlink("sub/b.nc", q) != 0)
        return -1;
    /* A sibling whose name starts with the root's name must not count as inside. */
    snprintf(p, sizeof p, "%s2", root);
    mkdir(p, 0755);
    touch(p, "c.nc");
    snprintf(q, sizeof q, "%s/sibling.nc", root);
    snprintf(p, sizeof p, "%s2/c.nc", root);
    if (symlink(p, q) != 0)
        return -1;
    return 0;
}

static int teardown(void **state)
{
    char cmd[PATH_MAX * 3 + 32];
    snprintf(cmd, sizeof cmd, "rm -rf '%s' '%s' '%s2'", root, outside, root);
    return system(cmd) == 0 ? 0 : -1;
}

static int resolve(const char *rel, char *out)
{
    sp_err e = {0};
    return path_resolve_under(root, rel, out, PATH_MAX, &e);
}

static void test_inside(void **state)
{
    char out[PATH_MAX], expect[PATH_MAX * 2];
    assert_int_equal(resolve("a.nc", out), 0);
    snprintf(expect, sizeof expect, "%s/a.nc", root);
    assert_string_equal(out, expect);
    assert_int_equal(resolve("sub/b.nc", out), 0);
    assert_int_equal(resolve("./sub//b.nc", out), 0);
    assert_int_equal(resolve("inside.nc", out), 0);
    snprintf(expect, sizeof expect, "%s/sub/b.nc", root);
    assert_string_equal(out, expect);
}

static void test_escapes(void **state)
{
    char out[PATH_MAX];
    assert_int_equal(resolve("../x.nc", out), SP_FORBIDDEN);
    assert_int_equal(resolve("sub/../a.nc", out), SP_FORBIDDEN);
    assert_int_equal(resolve("sub/..", out), SP_FORBIDDEN);
    assert_int_equal(resolve("/etc/passwd", out), SP_FORBIDDEN);
    assert_int_equal(resolve("escape.nc", out), SP_FORBIDDEN);
    assert_int_equal(resolve("sibling.nc", out), SP_FORBIDDEN);
    /* '..' inside a name is not a component */
    assert_int_equal(resolve("a..nc", out), SP_NOT_FOUND);
}

static void test_missing_and_empty(void **state)
{
    char out[PATH_MAX];
    assert_int_equal(resolve("nope.nc", out), SP_NOT_FOUND);
    assert_int_equal(resolve("a.nc/x", out), SP_NOT_FOUND);
    assert_int_equal(resolve("", out), SP_BAD_REQUEST);
    sp_err e = {0};
    assert_int_equal(path_resolve_under(root, "../../etc", out, PATH_MAX, &e), SP_FORBIDDEN);
    assert_non_null(strstr(e.text, ".."));
}

/* docs/protocol.md, "Names": control characters 400 (never echoed), hidden
 * components 403 (also through a symlink), spaces allowed. */
static void test_name_rules(void **state)
{
    char out[PATH_MAX], p[PATH_MAX * 2], q[PATH_MAX * 2];
    touch(root, "with space.nc");
    touch(root, ".hidden.nc");
    touch(root, "ctl\x01.nc");
    snprintf(q, sizeof q, "%s/to_hidden.nc", root);
    assert_int_equal(symlink(".hidden.nc", q), 0);
    snprintf(q, sizeof q, "%s/to_ctl.nc", root);
    assert_int_equal(symlink("ctl\x01.nc", q), 0);
    snprintf(p, sizeof p, "%s/.hdir", root);
    mkdir(p, 0755);
    touch(p, "in.nc");
    assert_int_equal(resolve("with space.nc", out), 0);
    sp_err e = {0};
    assert_int_equal(path_resolve_under(root, "ctl\x01.nc", out, PATH_MAX, &e), SP_BAD_REQUEST);
    assert_non_null(strstr(e.text, "control character"));
    assert_null(strchr(e.text, '\x01'));
    assert_int_equal(path_resolve_under(root, "to_ctl.nc", out, PATH_MAX, &e), SP_BAD_REQUEST);
    assert_int_equal(path_resolve_under(root, "sub/x\x7f", out, PATH_MAX, &e), SP_BAD_REQUEST);
    assert_int_equal(path_resolve_under(root, "nl\nOK 1.nc", out, PATH_MAX, &e), SP_BAD_REQUEST);
    assert_int_equal(path_resolve_under(root, ".hidden.nc", out, PATH_MAX, &e), SP_FORBIDDEN);
    assert_non_null(strstr(e.text, "hidden"));
    assert_int_equal(resolve(".hdir/in.nc", out), SP_FORBIDDEN);
    assert_int_equal(resolve("sub/.x.nc", out), SP_FORBIDDEN);
    assert_int_equal(resolve("to_hidden.nc", out), SP_FORBIDDEN);
    /* "." is not hidden */
    assert_int_equal(resolve("./a.nc", out), 0);
    assert_true(path_name_listable("with space.nc"));
    assert_true(path_name_listable("a.nc"));
    assert_false(path_name_listable(".hidden.nc"));
    assert_false(path_name_listable("."));
    assert_false(path_name_listable(""));
    assert_false(path_name_listable("nl\nOK 99 injected.raw"));
    assert_false(path_name_listable("del\x7f"));
    assert_false(path_name_listable("tab\tx"));
}

static void test_output_names(void **state)
{
    sp_err e;
    assert_int_equal(path_check_output_name("-rf.png", &e), SP_BAD_REQUEST);
    assert_non_null(strstr(e.text, "letter or digit"));
    assert_int_equal(path_check_output_name("_x.png", &e), SP_BAD_REQUEST);
    assert_int_equal(path_check_output_name("\x1bx.png", &e), SP_BAD_REQUEST);
    assert_null(strchr(e.text, '\x1b'));
    assert_int_equal(path_check_output_name("x\r.png", &e), SP_BAD_REQUEST);
    assert_null(strchr(e.text, '\r'));
    assert_int_equal(path_check_output_name("9x.ppm", &e), 0);
    assert_int_equal(path_check_output_name("frame-01.png", &e), 0);
    assert_int_equal(path_check_output_name("a_b.ppm", &e), 0);
    /* the extension in any case */
    assert_int_equal(path_check_output_name("x.PNG", &e), 0);
    assert_int_equal(path_check_output_name("x.PpM", &e), 0);
    assert_int_equal(path_check_output_name("x.PNGX", &e), SP_BAD_REQUEST);
    assert_int_equal(path_check_output_name("x.JPG", &e), SP_BAD_REQUEST);
    assert_int_equal(path_check_output_name("../x.png", &e), SP_FORBIDDEN);
    assert_int_equal(path_check_output_name("/tmp/x.png", &e), SP_FORBIDDEN);
    assert_int_equal(path_check_output_name(".x.png", &e), SP_BAD_REQUEST);
    assert_int_equal(path_check_output_name("x.jpg", &e), SP_BAD_REQUEST);
    assert_int_equal(path_check_output_name("x y.png", &e), SP_BAD_REQUEST);
    assert_int_equal(path_check_output_name(".png", &e), SP_BAD_REQUEST);
    assert_int_equal(path_check_output_name("", &e), SP_BAD_REQUEST);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_inside),
        cmocka_unit_test(test_escapes),
        cmocka_unit_test(test_missing_and_empty),
        cmocka_unit_test(test_output_names),
        cmocka_unit_test(test_name_rules),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
