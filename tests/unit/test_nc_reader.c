/* The reader processes of netCDF datasets (server/data/nc_reader.c): files that
 * crash or hang libnetcdf/HDF5 are answered with an error while this
 * process lives on; a reader that crashes or hangs during a load, or dies
 * while idle, is replaced; a file changed since OPEN is refused; datasets
 * of one file share a reader; readers hold no inherited sockets and none is
 * left behind.
 *
 * The hostile files are copies of the real ones in ../shared/data with a
 * few bytes replaced at positions and values drawn from a fixed xorshift
 * sequence (seeds chosen so that they crash or hang libnetcdf 4.9 / HDF5
 * 1.10 today: in-process, this test program would die on them). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <time.h>

#include "server/data/dataset.h"
#include "server/data/nc_reader.h"
#include "shared/timing.h"
#include "tests/unit/ds_test_util.h"

static char scratch[1024];

static int setup(void **state)
{
    (void)state;
    return scratch_make(scratch, sizeof scratch);
}

static int teardown(void **state)
{
    (void)state;
    scratch_remove(scratch);
    return 0;
}

static uint64_t xorshift(uint64_t *s)
{
    *s ^= *s >> 12;
    *s ^= *s << 25;
    *s ^= *s >> 27;
    return *s * 2685821657736338717ULL;
}

/* A copy of the shared file name with 1 + seed % 16 bytes of its first
 * region bytes replaced; returns its path in out. */
static void hostile_copy(const char *name, size_t region, int seed, char *out, size_t cap)
{
    char src[4096];
    shared_path(name, src, sizeof src);
    FILE *f = fopen(src, "rb");
    assert_non_null(f);
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    rewind(f);
    unsigned char *b = malloc((size_t)n);
    assert_non_null(b);
    assert_int_equal(fread(b, 1, (size_t)n, f), (size_t)n);
    fclose(f);
    uint64_t s = 0x9E3779B97F4A7C15ULL ^ (uint64_t)seed * 0x100000001B3ULL;
    for (int i = 0; i < 1 + seed % 16; i++) {
        uint64_t pos = xorshift(&s) % region;
        b[pos] = (unsigned char)(xorshift(&s) >> 56);
    }
    snprintf(out, cap, "%s/%s.seed%d", scratch, name, seed);
    f = fopen(out, "wb");
    assert_non_null(f);
    assert_int_equal(fwrite(b, 1, (size_t)n, f), (size_t)n);
    fclose(f);
    free(b);
}

static dataset *open_path(const char *path)
{
    sp_err err;
    dataset *ds = NULL;
    int rc = dataset_open_netcdf(path, "test.nc", &ds, &err);
    if (rc)
        fail_msg("open %s: %d %s", path, rc, err.text);
    return ds;
}

static dataset *open_shared(const char *name)
{
    char path[4096];
    shared_path(name, path, sizeof path);
    return open_path(path);
}

static dataset *open_wrf(void)
{
    return open_shared("wrf-python_ci_test_file.nc");
}

static volume *load(dataset *ds, const char *var, size_t t)
{
    volume *v = NULL;
    sp_err err;
    int rc = dataset_load(ds, dataset_find_var(ds, var), t, NULL, &v, &err);
    if (rc)
        fail_msg("load %s t=%zu: %d %s", var, t, rc, err.text);
    return v;
}

static void expect_same(const volume *a, const volume *b)
{
    assert_int_equal(a->nx * a->ny * a->nz, b->nx * b->ny * b->nz);
    size_t n = (size_t)a->nx * a->ny * a->nz;
    assert_memory_equal(a->value, b->value, n * sizeof(float));
    assert_memory_equal(a->valid, b->valid, n);
}

/* Waits until process pid is gone or a zombie (its parent has not reaped it). */
static void wait_dead(pid_t pid)
{
    for (int i = 0; i < 400; i++) {
        char path[64], line[512];
        snprintf(path, sizeof path, "/proc/%d/stat", (int)pid);
        FILE *f = fopen(path, "r");
        if (!f)
            return;
        char *ok = fgets(line, sizeof line, f);
        fclose(f);
        char *close = ok ? strrchr(line, ')') : NULL;
        if (!close || close[2] == 'Z')
            return;
        usleep(5000);
    }
    fail_msg("process %d did not die", (int)pid);
}

/* Children of this process (from /proc/N/stat: "pid (comm) state ppid"):
 * how many, and how many of them are zombies. */
static int children(int *zombies)
{
    DIR *d = opendir("/proc");
    assert_non_null(d);
    int n = 0;
    *zombies = 0;
    struct dirent *e;
    while ((e = readdir(d))) {
        if (e->d_name[0] < '1' || e->d_name[0] > '9')
            continue;
        char path[300], line[512];
        snprintf(path, sizeof path, "/proc/%s/stat", e->d_name);
        FILE *f = fopen(path, "r");
        if (!f)
            continue;
        char *ok = fgets(line, sizeof line, f);
        fclose(f);
        char *close = ok ? strrchr(line, ')') : NULL;
        char state;
        int ppid;
        if (close && sscanf(close + 1, " %c %d", &state, &ppid) == 2 && ppid == (int)getpid()) {
            n++;
            if (state == 'Z')
                (*zombies)++;
        }
    }
    closedir(d);
    return n;
}

/* Built with AddressSanitizer: a bad access the sanitizer's interceptors
 * catch first (a memcpy out of bounds inside the library) ends the reader
 * with the sanitizer's exit status 1 instead of the signal. */
#if defined(__SANITIZE_ADDRESS__)
#define SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define SANITIZED 1
#endif
#endif
#ifndef SANITIZED
#define SANITIZED 0
#endif

/* ---------------------------------------------------------------- tests */

static void test_headers_that_crash_the_library(void **state)
{
    (void)state;
    dataset *wrf = open_wrf();
    volume *before = load(wrf, "QVAPOR", 1);
    static const int seeds[] = {3, 5, 8, 10, 14, 21, 30};
    int crashed = 0;
    for (size_t i = 0; i < sizeof seeds / sizeof seeds[0]; i++) {
        char path[4096];
        hostile_copy("wrf-python_ci_test_file.nc", 16384, seeds[i], path, sizeof path);
        sp_err err;
        dataset *ds = NULL;
        int rc = dataset_open_netcdf(path, "hostile.nc", &ds, &err);
        assert_int_equal(rc, SP_BAD_REQUEST);
        assert_null(ds);
        if (strstr(err.text, "hostile.nc: damaged netCDF file (the reader crashed: signal ") ||
            (SANITIZED && strstr(err.text, "hostile.nc: damaged netCDF file (the reader crashed: "
                                           "exit status 1)")))
            crashed++;
    }
    /* libnetcdf 4.9.0 / HDF5 1.10.8 abort or segfault on every one. */
    assert_true(crashed >= 1);
    /* Nothing else changed: an open dataset still loads the same numbers. */
    volume *after = load(wrf, "QVAPOR", 1);
    expect_same(before, after);
    vcache_release(NULL, before);
    vcache_release(NULL, after);
    dataset_close(wrf);
}

static void test_headers_that_hang_the_library(void **state)
{
    (void)state;
    setenv("SPLATD_READER_TIMEOUT", "1", 1);
    static const struct {
        const char *name;
        size_t region;
        int seed;
    } files[] = {{"nibabel_minc1_4d.mnc", 4096, 5}, {"geocat_NCEP_06_climo.nc", 5600, 1}};
    for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
        char path[4096];
        hostile_copy(files[i].name, files[i].region, files[i].seed, path, sizeof path);
        sp_err err;
        dataset *ds = NULL;
        double t0 = now_ms();
        int rc = dataset_open_netcdf(path, "slow.nc", &ds, &err);
        double ms = now_ms() - t0;
        assert_int_equal(rc, SP_BAD_REQUEST);
        assert_non_null(strstr(err.text, "slow.nc: the reader did not finish within 1 s and was stopped"));
        assert_true(ms >= 1000 && ms < 4000);
    }
    unsetenv("SPLATD_READER_TIMEOUT");
    dataset *wrf = open_wrf();
    dataset_close(wrf);
}

static void test_crash_during_a_load(void **state)
{
    (void)state;
    dataset *ds = open_wrf();
    volume *ref = load(ds, "QVAPOR", 1);
    pid_t first = nc_reader_pid(ds->reader);
    assert_true(first > 0);
    assert_int_equal(nc_reader_test_fault(ds->reader, NC_READER_FAULT_CRASH_ON_LOAD), 0);
    volume *v = NULL;
    sp_err err;
    int rc = dataset_load(ds, dataset_find_var(ds, "QVAPOR"), 2, NULL, &v, &err);
    assert_int_equal(rc, SP_BAD_REQUEST);
    assert_null(v);
    assert_string_equal(err.text, "test.nc: damaged netCDF file (the reader crashed reading QVAPOR at time 2: "
                                  "signal 11)");
    assert_int_equal(nc_reader_pid(ds->reader), -1);
    /* The next load starts a new reader. */
    v = load(ds, "QVAPOR", 1);
    expect_same(ref, v);
    assert_true(nc_reader_pid(ds->reader) > 0 && nc_reader_pid(ds->reader) != first);
    vcache_release(NULL, v);
    vcache_release(NULL, ref);
    dataset_close(ds);
}

static void test_hang_during_a_load(void **state)
{
    (void)state;
    setenv("SPLATD_READER_TIMEOUT", "1", 1);
    dataset *ds = open_wrf();
    volume *ref = load(ds, "T", 0);
    assert_int_equal(nc_reader_test_fault(ds->reader, NC_READER_FAULT_HANG_ON_LOAD), 0);
    volume *v = NULL;
    sp_err err;
    double t0 = now_ms();
    int rc = dataset_load(ds, dataset_find_var(ds, "T"), 0, NULL, &v, &err);
    double ms = now_ms() - t0;
    assert_int_equal(rc, SP_INTERNAL);
    assert_non_null(strstr(err.text, "test.nc: the reader did not finish reading T at time 0 within 1."));
    /* The bound: 1 s plus 1 s per 16 MiB of volume (T: 48*48*14*5 bytes). */
    assert_true(ms >= 1000 && ms < 3000);
    unsetenv("SPLATD_READER_TIMEOUT");
    v = load(ds, "T", 0);
    expect_same(ref, v);
    vcache_release(NULL, v);
    vcache_release(NULL, ref);
    dataset_close(ds);
}

static void test_idle_reader_death_is_silent(void **state)
{
    (void)state;
    dataset *ds = open_wrf();
    volume *ref = load(ds, "P", 3);
    pid_t pid = nc_reader_pid(ds->reader);
    kill(pid, SIGKILL);
    wait_dead(pid);
    volume *v = load(ds, "P", 3);
    expect_same(ref, v);
    vcache_release(NULL, v);
    assert_int_equal(nc_reader_test_fault(ds->reader, NC_READER_FAULT_EXIT_NOW), 0);
    wait_dead(nc_reader_pid(ds->reader));
    v = load(ds, "P", 3);
    expect_same(ref, v);
    vcache_release(NULL, v);
    vcache_release(NULL, ref);
    dataset_close(ds);
}

static void test_file_changed_since_open(void **state)
{
    (void)state;
    char src[4096], path[4096];
    shared_path("geocat_NCEP_06_climo.nc", src, sizeof src);
    snprintf(path, sizeof path, "%s/ncep.nc", scratch);
    assert_int_equal(copy_prefix(src, path, (size_t)-1), 0);
    dataset *ds = open_path(path);
    volume *v = load(ds, "T", 0);
    vcache_release(NULL, v);
    /* The running reader has the file open and keeps reading it. */
    struct timespec times[2] = {{.tv_sec = 1000000000}, {.tv_sec = 1000000000}};
    assert_int_equal(utimensat(AT_FDCWD, path, times, 0), 0);
    v = load(ds, "U", 0);
    vcache_release(NULL, v);
    /* A new one checks that the file is still the one opened. */
    assert_int_equal(nc_reader_test_fault(ds->reader, NC_READER_FAULT_EXIT_NOW), 0);
    wait_dead(nc_reader_pid(ds->reader));
    sp_err err;
    v = NULL;
    assert_int_equal(dataset_load(ds, dataset_find_var(ds, "T"), 0, NULL, &v, &err), SP_CONFLICT);
    assert_string_equal(err.text, "test.nc changed since it was opened; OPEN it again");
    dataset_close(ds);
}

/* Counts the sockets among the open descriptors of process pid. */
static int sockets_of(pid_t pid)
{
    char dir[64];
    snprintf(dir, sizeof dir, "/proc/%d/fd", (int)pid);
    DIR *d = opendir(dir);
    assert_non_null(d);
    int n = 0;
    struct dirent *e;
    while ((e = readdir(d))) {
        char link[320], target[256];
        snprintf(link, sizeof link, "%s/%s", dir, e->d_name);
        ssize_t len = readlink(link, target, sizeof target - 1);
        if (len > 0) {
            target[len] = '\0';
            if (strncmp(target, "socket:", 7) == 0)
                n++;
        }
    }
    closedir(d);
    return n;
}

static void test_readers_hold_no_inherited_sockets(void **state)
{
    (void)state;
    int pair[2];
    assert_int_equal(socketpair(AF_UNIX, SOCK_STREAM, 0, pair), 0); /* inheritable */
    /* Readers started from now on inherit the pair (the one after next
     * is started from here too: each start also starts the spare). */
    dataset *a = open_wrf();
    dataset *b = open_shared("geocat_NCEP_06_climo.nc");
    assert_int_equal(sockets_of(nc_reader_pid(b->reader)), 1); /* its own end only */
    assert_int_equal(sockets_of(nc_reader_pid(a->reader)), 1);
    dataset_close(a);
    dataset_close(b);
    close(pair[0]);
    close(pair[1]);
}

static void test_one_reader_per_file_none_left_behind(void **state)
{
    (void)state;
    static const char *names[5] = {"wrf-python_ci_test_file.nc", "geocat_NCEP_06_climo.nc",
                                   "wrf-python_ci_test_file.nc", "nibabel_minc1_4d.mnc",
                                   "wrf-python_ci_test_file.nc"};
    dataset *ds[5];
    for (int i = 0; i < 5; i++)
        ds[i] = open_shared(names[i]);
    /* Datasets of one file share its reader. */
    assert_int_equal(nc_reader_pid(ds[0]->reader), nc_reader_pid(ds[2]->reader));
    assert_int_equal(nc_reader_pid(ds[0]->reader), nc_reader_pid(ds[4]->reader));
    assert_int_not_equal(nc_reader_pid(ds[0]->reader), nc_reader_pid(ds[1]->reader));
    int zombies;
    assert_int_equal(children(&zombies), 4); /* three readers and the spare */
    /* One sharer's crash costs the others nothing but a restart. */
    volume *ref = load(ds[2], "W", 2);
    assert_int_equal(nc_reader_test_fault(ds[0]->reader, NC_READER_FAULT_CRASH_ON_LOAD), 0);
    volume *v = NULL;
    sp_err err;
    assert_int_equal(dataset_load(ds[0], dataset_find_var(ds[0], "W"), 2, NULL, &v, &err), SP_BAD_REQUEST);
    v = load(ds[2], "W", 2);
    expect_same(ref, v);
    vcache_release(NULL, v);
    vcache_release(NULL, ref);
    dataset_close(ds[0]);
    dataset_close(ds[2]);
    v = load(ds[4], "W", 2); /* still served after two of its sharers closed */
    vcache_release(NULL, v);
    for (int i = 0; i < 5; i++)
        if (i != 0 && i != 2)
            dataset_close(ds[i]);
    assert_int_equal(children(&zombies), 1); /* the spare, running */
    assert_int_equal(zombies, 0);
}

/* Bytes rewritten in place with the modification time set back: the same
 * inode, size and mtime, but a new status-change time, which no user can
 * set back; a restarted reader refuses the file. */
static void test_rewrite_with_mtime_set_back(void **state)
{
    (void)state;
    char src[4096], path[4096];
    shared_path("geocat_NCEP_06_climo.nc", src, sizeof src);
    snprintf(path, sizeof path, "%s/ncep-rewrite.nc", scratch);
    assert_int_equal(copy_prefix(src, path, (size_t)-1), 0);
    struct stat before, after;
    assert_int_equal(stat(path, &before), 0);
    dataset *ds = open_path(path);
    volume *v = load(ds, "T", 0);
    vcache_release(NULL, v);
    usleep(20000); /* past the file system's timestamp granularity */
    int fd = open(path, O_WRONLY);
    assert_true(fd >= 0);
    char zero[4] = {0};
    assert_int_equal(pwrite(fd, zero, sizeof zero, before.st_size - 4), 4);
    close(fd);
    struct timespec times[2] = {before.st_atim, before.st_mtim};
    assert_int_equal(utimensat(AT_FDCWD, path, times, 0), 0);
    assert_int_equal(stat(path, &after), 0);
    assert_int_equal(after.st_ino, before.st_ino);
    assert_int_equal(after.st_size, before.st_size);
    assert_int_equal(after.st_mtim.tv_sec, before.st_mtim.tv_sec);
    assert_int_equal(after.st_mtim.tv_nsec, before.st_mtim.tv_nsec);
    assert_true(after.st_ctim.tv_sec != before.st_ctim.tv_sec || after.st_ctim.tv_nsec != before.st_ctim.tv_nsec);
    assert_int_equal(nc_reader_test_fault(ds->reader, NC_READER_FAULT_EXIT_NOW), 0);
    wait_dead(nc_reader_pid(ds->reader));
    sp_err err;
    v = NULL;
    assert_int_equal(dataset_load(ds, dataset_find_var(ds, "T"), 0, NULL, &v, &err), SP_CONFLICT);
    assert_string_equal(err.text, "test.nc changed since it was opened; OPEN it again");
    assert_null(v);
    dataset_close(ds);
}

/* A reader that dies before it is up (here: told to by the test-only
 * variable, as one whose libraries fail to load or that runs out of memory
 * at start-up) is the machine's state, 503, not a damaged file (400); for
 * an OPEN and for the restart before a load alike; and nothing is left
 * behind: with the variable gone the same file opens and loads. */
static void test_reader_that_fails_to_start_is_503(void **state)
{
    (void)state;
    dataset *ds = open_wrf();
    volume *ref = load(ds, "QVAPOR", 1);
    setenv("SPLATD_TEST_READER_FAIL_START", "1", 1);
    /* The spare started before may still be healthy: one OPEN of another
     * file uses it up (and starts the next spare, which inherits the
     * variable). */
    char path[4096];
    shared_path("nibabel_minc1_4d.mnc", path, sizeof path);
    sp_err err;
    dataset *other = NULL;
    int rc = dataset_open_netcdf(path, "minc.nc", &other, &err);
    assert_true(rc == 0 || rc == SP_BUSY);
    dataset_close(other);
    /* Every reader started from now on fails. */
    shared_path("geocat_NCEP_06_climo.nc", path, sizeof path);
    other = NULL;
    assert_int_equal(dataset_open_netcdf(path, "ncep.nc", &other, &err), SP_BUSY);
    assert_null(other);
    assert_string_equal(err.text, "cannot start a reader process for ncep.nc: it exited with status 1 before it "
                                  "was ready; try again later");
    /* The running reader is unaffected; once it is gone, its restart fails
     * the same way. */
    volume *v = load(ds, "QVAPOR", 1);
    expect_same(ref, v);
    vcache_release(NULL, v);
    assert_int_equal(nc_reader_test_fault(ds->reader, NC_READER_FAULT_EXIT_NOW), 0);
    wait_dead(nc_reader_pid(ds->reader));
    v = NULL;
    assert_int_equal(dataset_load(ds, dataset_find_var(ds, "QVAPOR"), 1, NULL, &v, &err), SP_BUSY);
    assert_null(v);
    assert_string_equal(err.text, "cannot start a reader process for test.nc: it exited with status 1 before it "
                                  "was ready; try again later");
    unsetenv("SPLATD_TEST_READER_FAIL_START");
    /* The spare now is one of the failing ones: the start replaces it. */
    v = load(ds, "QVAPOR", 1);
    expect_same(ref, v);
    vcache_release(NULL, v);
    other = open_path(path);
    dataset_close(other);
    vcache_release(NULL, ref);
    dataset_close(ds);
    int zombies;
    assert_int_equal(children(&zombies), 1); /* the spare */
    assert_int_equal(zombies, 0);
}

/* A reader is this program started again with the reader's flag, which
 * main hands to nc_reader_entry first: its command line says so, and its
 * parent is this process. */
static void test_reader_is_started_through_main(void **state)
{
    (void)state;
    dataset *ds = open_wrf();
    pid_t pid = nc_reader_pid(ds->reader);
    char path[64], cmd[256] = {0};
    snprintf(path, sizeof path, "/proc/%d/cmdline", (int)pid);
    FILE *f = fopen(path, "rb");
    assert_non_null(f);
    size_t n = fread(cmd, 1, sizeof cmd - 1, f);
    fclose(f);
    /* argv: the name, the flag, the socket's descriptor, the parent. */
    const char *arg[4];
    size_t at = 0;
    for (int i = 0; i < 4; i++) {
        assert_true(at < n);
        arg[i] = cmd + at;
        at += strlen(arg[i]) + 1;
    }
    assert_int_equal(at, n);
    assert_string_equal(arg[0], "splatd-nc-reader");
    assert_string_equal(arg[1], "--reader-child");
    assert_true(atoi(arg[2]) > 2);
    assert_int_equal(atol(arg[3]), (long)getpid());
    dataset_close(ds);
}

/* A process started as a reader whose program lacks the entry call runs
 * its own main; it is refused readers of its own (503), so such a program
 * cannot start readers without end. */
static void test_a_reader_starts_no_readers(void **state)
{
    (void)state;
    setenv("SPLATD_NC_READER_CHILD", "1", 1);
    /* The spare started before is taken by the first OPEN; the next
     * needs a new process. */
    char path[4096];
    shared_path("nibabel_minc1_4d.mnc", path, sizeof path);
    sp_err err;
    dataset *first = NULL;
    int rc = dataset_open_netcdf(path, "minc.nc", &first, &err);
    assert_true(rc == 0 || rc == SP_BUSY);
    shared_path("geocat_NCEP_06_climo.nc", path, sizeof path);
    dataset *other = NULL;
    assert_int_equal(dataset_open_netcdf(path, "ncep.nc", &other, &err), SP_BUSY);
    assert_null(other);
    assert_string_equal(err.text, "cannot start a reader process: this process was itself started as one, and its "
                                  "program does not call nc_reader_entry first");
    unsetenv("SPLATD_NC_READER_CHILD");
    other = open_path(path);
    dataset_close(other);
    dataset_close(first);
}

int main(int argc, char **argv)
{
    nc_reader_entry(argc, argv); /* a reader process started by the tests (nc_reader.h) */
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_headers_that_crash_the_library),
        cmocka_unit_test(test_headers_that_hang_the_library),
        cmocka_unit_test(test_crash_during_a_load),
        cmocka_unit_test(test_hang_during_a_load),
        cmocka_unit_test(test_idle_reader_death_is_silent),
        cmocka_unit_test(test_file_changed_since_open),
        cmocka_unit_test(test_rewrite_with_mtime_set_back),
        cmocka_unit_test(test_reader_that_fails_to_start_is_503),
        cmocka_unit_test(test_readers_hold_no_inherited_sockets),
        cmocka_unit_test(test_one_reader_per_file_none_left_behind),
        cmocka_unit_test(test_reader_is_started_through_main),
        cmocka_unit_test(test_a_reader_starts_no_readers),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
