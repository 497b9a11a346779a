/* main() for the replay builds of the fuzz harnesses (make test): runs
 * LLVMFuzzerTestOneInput once on every file named, or found directly in a
 * directory named, on the command line, as libFuzzer does with -runs=0 but
 * without needing libFuzzer.  Prints one line per input; a harness that
 * finds a bug aborts (the sanitizers print why). */
#include <dirent.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

int LLVMFuzzerInitialize(int *argc, char ***argv);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static int run_file(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        fprintf(stderr, "replay: cannot read %s\n", path);
        return 1;
    }
    uint8_t *buf = NULL;
    size_t len = 0, cap = 0, n;
    for (;;) {
        if (len == cap) {
            cap = cap ? cap * 2 : 65536;
            uint8_t *p = realloc(buf, cap);
            if (!p) {
                fclose(f);
                free(buf);
                return 1;
            }
            buf = p;
        }
        n = fread(buf + len, 1, cap - len, f);
        if (n == 0)
            break;
        len += n;
    }
    fclose(f);
    /* An exact-size copy, so that a read past the input is caught. */
    uint8_t *exact = malloc(len ? len : 1);
    if (!exact) {
        free(buf);
        return 1;
    }
    memcpy(exact, buf, len);
    free(buf);
    printf("replay %s (%zu bytes)\n", path, len);
    fflush(stdout);
    LLVMFuzzerTestOneInput(exact, len);
    free(exact);
    return 0;
}

static int cmp(const void *a, const void *b)
{
    return strcmp(*(char *const *)a, *(char *const *)b);
}

int main(int argc, char **argv)
{
    LLVMFuzzerInitialize(&argc, &argv);
    int bad = 0, inputs = 0;
    for (int i = 1; i < argc; i++) {
        struct stat st;
        if (stat(argv[i], &st) != 0) {
            fprintf(stderr, "replay: no such file or directory: %s\n", argv[i]);
            bad = 1;
            continue;
        }
        if (!S_ISDIR(st.st_mode)) {
            bad |= run_file(argv[i]);
            inputs++;
            continue;
        }
        DIR *d = opendir(argv[i]);
        if (!d) {
            bad = 1;
            continue;
        }
        char **names = NULL;
        size_t nnames = 0;
        struct dirent *e;
        while ((e = readdir(d)) != NULL) {
            if (e->d_name[0] == '.')
                continue;  /* ., .., .gitkeep */
            char **p = realloc(names, (nnames + 1) * sizeof *names);
            if (!p)
                break;
            names = p;
            names[nnames] = malloc(strlen(argv[i]) + strlen(e->d_name) + 2);
            if (!names[nnames])
                break;
            sprintf(names[nnames], "%s/%s", argv[i], e->d_name);
            nnames++;
        }
        closedir(d);
        if (nnames)
            qsort(names, nnames, sizeof *names, cmp);
        for (size_t k = 0; k < nnames; k++) {
            bad |= run_file(names[k]);
            inputs++;
            free(names[k]);
        }
        free(names);
    }
    printf("replay: %d inputs, %s\n", inputs, bad ? "some unreadable" : "all ran");
    return bad;
}
