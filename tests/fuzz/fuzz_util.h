/* Helpers shared by the fuzz harnesses (docs/testing.md, "Fuzzing"): temp
 * directories, file copies, where the repository and its shared data are. */
#ifndef SPLATD_FUZZ_UTIL_H
#define SPLATD_FUZZ_UTIL_H

#include <dirent.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#ifndef FUZZ_REPO_DIR
#define FUZZ_REPO_DIR "."
#endif

/* The shared test data lives beside the checkout (tests reach it as
 * ../shared/data); SPLATD_FUZZ_DATA overrides. */
static inline const char *fuzz_shared_data(void)
{
    const char *env = getenv("SPLATD_FUZZ_DATA");
    return env && *env ? env : FUZZ_REPO_DIR "/../shared/data";
}

static inline void fuzz_die(const char *what)
{
    fprintf(stderr, "fuzz harness set-up: %s\n", what);
    abort();
}

/* A fresh directory under $TMPDIR (or /tmp); path receives its name. */
static inline void fuzz_mkdtemp(char *path, size_t n, const char *tag)
{
    const char *tmp = getenv("TMPDIR");
    snprintf(path, n, "%s/splatd-fuzz-%s-XXXXXX", tmp && *tmp ? tmp : "/tmp", tag);
    if (!mkdtemp(path))
        fuzz_die("mkdtemp");
}

static inline int fuzz_write_file(const char *path, const uint8_t *data, size_t len)
{
    FILE *f = fopen(path, "wb");
    if (!f)
        return -1;
    int ok = fwrite(data, 1, len, f) == len;
    return (fclose(f) == 0 && ok) ? 0 : -1;
}

/* Copies src to dst; returns 0, or -1 if src cannot be read (a missing
 * optional file is not an error for the callers). */
static inline int fuzz_copy_file(const char *src, const char *dst)
{
    FILE *in = fopen(src, "rb");
    if (!in)
        return -1;
    FILE *out = fopen(dst, "wb");
    if (!out) {
        fclose(in);
        return -1;
    }
    char buf[65536];
    size_t n;
    int rc = 0;
    while ((n = fread(buf, 1, sizeof buf, in)) > 0)
        if (fwrite(buf, 1, n, out) != n)
            rc = -1;
    fclose(in);
    if (fclose(out) != 0)
        rc = -1;
    return rc;
}

/* Removes every regular file directly in dir (SAVE's output). */
static inline void fuzz_empty_dir(const char *dir)
{
    DIR *d = opendir(dir);
    if (!d)
        return;
    struct dirent *e;
    char path[4352];
    while ((e = readdir(d)) != NULL) {
        if (e->d_name[0] == '.' && (e->d_name[1] == '\0' || (e->d_name[1] == '.' && e->d_name[2] == '\0')))
            continue;
        snprintf(path, sizeof path, "%s/%s", dir, e->d_name);
        unlink(path);
    }
    closedir(d);
}

#endif
