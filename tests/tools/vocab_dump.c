/* vocab_dump: prints the protocol vocabulary (proto/vocab.h) as text, so
 * the end-to-end tests can hold splatd and docs/protocol.md to it
 * (tests/e2e/test_vocab.py).
 *
 *     vocab_dump
 *
 * One line each:
 *     CMD <name> <min args> <max args, -1 unbounded> <PREAUTH|-> <DATASET|->
 *         <forms: argument counts a,b,... or - for every count> <usage>
 *     NAMES <set, spaces as _> <name> ...
 *     LIMIT <macro> <value> */
#include <stdio.h>

#include "proto/vocab.h"

int main(void)
{
    for (int i = 0; i < VC_NCOMMANDS; i++) {
        const vocab_command *c = &vocab_commands[i];
        printf("CMD %s %d %d %s %s ", c->name, c->min_args, c->max_args,
               c->flags & VOCAB_PREAUTH ? "PREAUTH" : "-",
               c->flags & VOCAB_NEEDS_DATASET ? "DATASET" : "-");
        if (!c->forms)
            putchar('-');
        for (int k = 0, first = 1; k < 32; k++)
            if (c->forms >> k & 1u) {
                printf("%s%d", first ? "" : ",", k);
                first = 0;
            }
        printf(" %s\n", c->usage);
    }
    for (int i = 0; i < vocab_nall_names; i++) {
        const vocab_names *s = vocab_all_names[i];
        printf("NAMES ");
        for (const char *p = s->what; *p; p++)
            putchar(*p == ' ' ? '_' : *p);
        for (int k = 0; k < s->n; k++)
            printf(" %s", s->names[k]);
        putchar('\n');
    }
#define LIMIT(x) printf("LIMIT %s %.17g\n", #x, (double)(x))
    LIMIT(VOCAB_IMAGE_MIN);
    LIMIT(VOCAB_IMAGE_MAX);
    LIMIT(VOCAB_MAX_POINTS);
    LIMIT(VOCAB_AZIMUTH_MAX);
    LIMIT(VOCAB_ELEVATION_MAX);
    LIMIT(VOCAB_ZOOM_MIN);
    LIMIT(VOCAB_ZOOM_MAX);
    LIMIT(VOCAB_PAN_MAX);
    LIMIT(VOCAB_QUALITY_MIN);
    LIMIT(VOCAB_QUALITY_MAX);
    LIMIT(VOCAB_SHININESS_MIN);
    LIMIT(VOCAB_SHININESS_MAX);
    LIMIT(VOCAB_LIGHTS);
    LIMIT(VOCAB_LIGHT_INTENSITY_MAX);
    LIMIT(VOCAB_STEREO_MIN_DEG);
    LIMIT(VOCAB_STEREO_MAX_DEG);
    LIMIT(VOCAB_WORKERS_MAX);
    LIMIT(VOCAB_BLOCKS_MAX);
    LIMIT(VOCAB_ZLIB_LEVEL_MAX);
    LIMIT(VOCAB_JPEG_QUALITY_MIN);
    LIMIT(VOCAB_JPEG_QUALITY_MAX);
    LIMIT(VOCAB_HISTOGRAM_MAX_BINS);
    LIMIT(VOCAB_FPS_MIN);
    LIMIT(VOCAB_FPS_MAX);
    LIMIT(VOCAB_RAW_DIM_MAX);
#undef LIMIT
    return 0;
}
