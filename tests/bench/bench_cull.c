/* make bench: occlusion culling on dense data (issue 12 step 9): splatd with
 * 2 workers (and 1) against VolPack on one thread, in the same run.
 *
 * Volumes: walnut (128x96x114, 16-bit, scaled to bytes so that both
 * renderers read the same values), neghip and fuel (../shared/data), and a
 * dense synthetic 256^3 (bench_common.h's blobs with 50% of the voxels
 * non-transparent).  512x512, shading on, splatd's default transfer
 * function, then again with an opaque alpha band (bench_opaque_params:
 * dense opaque material, where culling matters); VolPack on its
 * classified path with the same colour band and opacity (bench_vp_open_tf,
 * same_tf), early termination at 0.98 like splatd.
 *
 * Per volume: median wall and CPU ms per frame over the rotating views of
 * splatd WORKERS 2 1 (BALANCED slabs), WORKERS 2 1 SCREEN (bands of image
 * rows: docs/parallel.md), WORKERS 1 1 and VolPack, alternating frame by
 * frame in the same run, and the CPU ratios to VolPack; the share of voxels culled; the worst pixel of the culled
 * frame against the unculled one (render_context_set_culling off: every
 * voxel splatted) over the first views; and the PSNR of WORKERS 2 1
 * against the SLICE reference.  First, what two threads give this loop on
 * this machine against one (core_capacity).
 *
 *     build/bench/bench_cull [--frames N] [--only name]
 *
 * Data folder: $SPLATD_SHARED_DATA, else ../shared/data. */
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tests/bench/bench_common.h"

/* A raw brick of nx x ny x nz voxels of `bytes` (1, or 2 little endian)
 * as bytes: (value - min) / (max - min) scaled to 0..255. */
static int load_brick_u8(bench_volume *bv, const char *name, const char *file, int nx, int ny,
                         int nz, int bytes)
{
    size_t nv = (size_t)nx * ny * nz;
    unsigned char *raw = read_data_file(file, nv * (size_t)bytes);
    if (!raw)
        return -1;
    unsigned lo = 65535, hi = 0;
    for (size_t i = 0; i < nv; i++) {
        unsigned x = bytes == 1 ? raw[i] : (unsigned)raw[2 * i] | (unsigned)raw[2 * i + 1] << 8;
        lo = x < lo ? x : lo;
        hi = x > hi ? x : hi;
    }
    bv->u8 = malloc(nv);
    bv->v = volume_alloc(nx, ny, nz);
    for (size_t i = 0; i < nv; i++) {
        unsigned x = bytes == 1 ? raw[i] : (unsigned)raw[2 * i] | (unsigned)raw[2 * i + 1] << 8;
        bv->u8[i] = (unsigned char)(hi > lo ? lrint(255.0 * (x - lo) / (hi - lo)) : 0);
        bv->v->value[i] = bv->u8[i];
        bv->v->valid[i] = 1;
    }
    free(raw);
    volume_finish_stats(bv->v);
    bv->name = name;
    return 0;
}

static int worst_pixel(const uint8_t *a, const uint8_t *b, size_t n)
{
    int w = 0;
    for (size_t i = 0; i < n; i++) {
        int d = abs((int)a[i] - (int)b[i]);
        w = d > w ? d : w;
    }
    return w;
}

/* CPU time of the process (all its threads), ms. */
static double process_cpu_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec / 1e6;
}

/* One splatd configuration of the paired run: its own render context (its
 * classification and plan cached, so that alternating configurations
 * costs none of them a re-plan), WORKERS P 1 with an assignment. */
typedef struct splat_cfg {
    render_context *ctx;
    int P, mode;
    render_params p;
    double *t, *c;           /* wall and CPU ms per frame */
    double *setup, *imb, *cimb; /* setup_ms, splat time and count imbalance % per frame */
    uint64_t splats, culled;
} splat_cfg;

static void cfg_open(splat_cfg *g, const bench_volume *bv, int opaque, int P, int mode,
                     int frames)
{
    memset(g, 0, sizeof *g);
    g->ctx = render_context_new(2);
    g->P = P;
    g->mode = mode;
    bench_params(&g->p, bv->v);
    if (opaque)
        bench_opaque_params(&g->p, bv->v);
    g->p.decomp.workers = P;
    g->p.decomp.assign = mode;
    g->t = malloc((size_t)frames * sizeof *g->t);
    g->c = malloc((size_t)frames * sizeof *g->c);
    g->setup = malloc((size_t)frames * sizeof *g->setup);
    g->imb = malloc((size_t)frames * sizeof *g->imb);
    g->cimb = malloc((size_t)frames * sizeof *g->cimb);
}

static void cfg_close(splat_cfg *g)
{
    render_context_free(g->ctx);
    free(g->t);
    free(g->c);
    free(g->setup);
    free(g->imb);
    free(g->cimb);
}

/* Frame k of g (k < 0: the untimed warm-up that classifies). */
static void cfg_frame(splat_cfg *g, const bench_volume *bv, int k, uint8_t *img)
{
    sp_err err;
    render_stats st;
    view_of_frame(k < 0 ? 0 : k, &g->p.view.azimuth, &g->p.view.elevation);
    double t0 = now_ms(), c0 = process_cpu_ms();
    if (render_frame(g->ctx, bv->v, &g->p, img, &st, &err)) {
        fprintf(stderr, "bench: %s\n", err.text);
        exit(1);
    }
    if (k < 0)
        return;
    g->t[k] = now_ms() - t0;
    g->c[k] = process_cpu_ms() - c0;
    g->setup[k] = st.setup_ms;
    g->imb[k] = st.splat_imbalance_pct;
    g->cimb[k] = st.splat_count_imbalance_pct;
    g->splats += st.splats;
    g->culled += st.culled;
}

/* Median ms of splatd over the rotating views with WORKERS P 1, alone
 * (the culling-off row); cpu: median CPU ms of all threads per frame. */
static double bench_splatd(const bench_volume *bv, int opaque, int P, int frames, double *cpu,
                           bool culling)
{
    splat_cfg g;
    cfg_open(&g, bv, opaque, P, ASSIGN_BALANCED, frames);
    render_context_set_culling(g.ctx, culling);
    uint8_t *img = malloc((size_t)IMG * IMG * 4);
    cfg_frame(&g, bv, -1, img);
    for (int k = 0; k < frames; k++)
        cfg_frame(&g, bv, k, img);
    double m = median(g.t, frames);
    *cpu = median(g.c, frames);
    free(img);
    cfg_close(&g);
    return m;
}

/* The worst pixel, culled against unculled, over `views` views with
 * WORKERS P 1, and the worst PSNR of the culled frame against SLICE. */
static int culled_vs_unculled(render_context *ctx, const bench_volume *bv, int opaque, int P,
                              int views, double *psnr)
{
    render_params p;
    bench_params(&p, bv->v);
    if (opaque)
        bench_opaque_params(&p, bv->v);
    p.decomp.workers = P;
    const size_t n = (size_t)IMG * IMG * 4;
    uint8_t *a = malloc(n), *b = malloc(n), *c = malloc(n);
    sp_err err;
    int worst = 0;
    *psnr = 99;
    for (int k = 0; k < views; k++) {
        view_of_frame(3 + 5 * k, &p.view.azimuth, &p.view.elevation);
        p.method.renderer = RENDERER_SPLAT;
        render_frame(ctx, bv->v, &p, a, NULL, &err);
        render_context_set_culling(ctx, false);
        render_frame(ctx, bv->v, &p, b, NULL, &err);
        render_context_set_culling(ctx, true);
        int d = worst_pixel(a, b, n);
        worst = d > worst ? d : worst;
        p.method.renderer = RENDERER_SLICE;
        render_frame(ctx, bv->v, &p, c, NULL, &err);
        double q = psnr_rgb(a, c, IMG * IMG);
        *psnr = q < *psnr ? q : *psnr;
    }
    free(a);
    free(b);
    free(c);
    return worst;
}

/* What the machine's two cores give this loop: WORKERS 1 1 frames of one
 * volume on one thread alone, then on two threads at once (each its own
 * context).  Two independent cores render two frames in the time of one
 * (2.00x); two hardware threads of one core, which a VM may present as
 * two cores, share its units and caches and give less.  The WORKERS 2 1
 * columns can do no better than this factor allows. */
typedef struct pair_job {
    const bench_volume *bv;
    int frames;
    double ms; /* median wall ms per frame */
} pair_job;

static void *pair_run(void *arg)
{
    pair_job *j = arg;
    splat_cfg g;
    cfg_open(&g, j->bv, 0, 1, ASSIGN_BALANCED, j->frames);
    uint8_t *img = malloc((size_t)IMG * IMG * 4);
    cfg_frame(&g, j->bv, -1, img);
    for (int k = 0; k < j->frames; k++)
        cfg_frame(&g, j->bv, k, img);
    j->ms = median(g.t, j->frames);
    free(img);
    cfg_close(&g);
    return NULL;
}

static void core_capacity(const bench_volume *bv, int frames)
{
    pair_job alone = {bv, frames, 0}, two[2] = {{bv, frames, 0}, {bv, frames, 0}};
    pair_run(&alone);
    pthread_t th[2];
    for (int i = 0; i < 2; i++)
        pthread_create(&th[i], NULL, pair_run, &two[i]);
    for (int i = 0; i < 2; i++)
        pthread_join(th[i], NULL);
    double both = (two[0].ms + two[1].ms) / 2;
    printf("cores: a WORKERS 1 1 frame of %s takes %.2f ms alone, %.2f ms with another on the "
           "other thread: two threads give %.2fx one\n",
           bv->name, alone.ms, both, 2 * alone.ms / both);
}

int main(int argc, char **argv)
{
    int frames = 20;
    const char *only = NULL;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--frames") && i + 1 < argc)
            frames = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--only") && i + 1 < argc)
            only = argv[++i];
    }
    if (frames < 1)
        frames = 1;
    enum { NVOL = 4 };
    bench_volume vols[NVOL];
    memset(vols, 0, sizeof vols);
    int nv = 0;
    if ((!only || !strcmp(only, "walnut")) &&
        !load_brick_u8(&vols[nv], "walnut", "walnut_128x96x114_uint16le.raw", 128, 96, 114, 2))
        nv++;
    if ((!only || !strcmp(only, "neghip")) &&
        !load_brick_u8(&vols[nv], "neghip", "neghip_64x64x64_uint8.raw", 64, 64, 64, 1))
        nv++;
    if ((!only || !strcmp(only, "fuel")) &&
        !load_brick_u8(&vols[nv], "fuel", "fuel_64x64x64_uint8.raw", 64, 64, 64, 1))
        nv++;
    if ((!only || !strcmp(only, "dense256")) && !make_synthetic(&vols[nv], "dense256", 256, 0.5))
        nv++;
    render_context *ctx = render_context_new(2);
    printf("bench_cull: %dx%d, shading on, median of %d frames (rotating views); ms per frame\n"
           "w2 = splatd WORKERS 2 1 (BALANCED slabs), w2s = WORKERS 2 1 SCREEN (bands of image\n"
           "rows), w1 = WORKERS 1 1, vp = VolPack 1 thread (RGB, same transfer function): these\n"
           "four alternate frame by frame (the order turning each frame), each splatd one in its\n"
           "own context; w1_off = WORKERS 1 1 culling off, alone after; _cpu: CPU ms of the\n"
           "process (all threads) per frame; culled = voxels skipped / visited (w2, w2s);\n"
           "worst = culled vs unculled, /255 (w2, w1); psnr: w2 vs SLICE; -op: the opaque alpha\n"
           "band (0.9 per unit from 5%% of the range), both renderers\n",
           IMG, IMG, frames);
    if (nv > 0)
        core_capacity(&vols[0], frames);
    printf("%-11s %7s %7s %7s %7s %7s %7s %7s %7s %7s %7s %6s %6s %7s %7s %8s %7s\n", "volume",
           "nonempty", "w2", "w2_cpu", "w2s", "w2s_cpu", "w1", "w1_cpu", "w1_off", "vp", "vp_cpu",
           "cpu/vp", "s_c/vp", "culled", "culled_s", "worst", "psnr_dB");
    uint8_t *img = malloc((size_t)IMG * IMG * 4);
    for (int opaque = 0; opaque < 2; opaque++)
    for (int k = 0; k < nv; k++) {
        const bench_volume *bv = &vols[k];
        splat_cfg g[3];
        cfg_open(&g[0], bv, opaque, 2, ASSIGN_BALANCED, frames);
        cfg_open(&g[1], bv, opaque, 2, ASSIGN_SCREEN, frames);
        cfg_open(&g[2], bv, opaque, 1, ASSIGN_BALANCED, frames);
        bench_vp vp;
        bench_vp_open_tf(&vp, bv, 1, opaque);
        double *tv = malloc((size_t)frames * sizeof *tv), *cv = malloc((size_t)frames * sizeof *cv);
        for (int i = 0; i < 3; i++)
            cfg_frame(&g[i], bv, -1, img);
        bench_vp_frame(&vp, 0); /* warm-up */
        for (int f = 0; f < frames; f++)
            for (int j = 0; j < 4; j++) {
                int i = (j + f) % 4; /* who goes first turns */
                if (i < 3) {
                    cfg_frame(&g[i], bv, f, img);
                } else {
                    double c0 = process_cpu_ms();
                    tv[f] = bench_vp_frame(&vp, f);
                    cv[f] = process_cpu_ms() - c0;
                }
            }
        double w[3], cpu[3], cul[3];
        double s_setup = median(g[1].setup, frames), s_imb = median(g[1].imb, frames);
        double s_cimb = median(g[1].cimb, frames);
        for (int i = 0; i < 3; i++) {
            w[i] = median(g[i].t, frames);
            cpu[i] = median(g[i].c, frames);
            uint64_t tot = g[i].splats + g[i].culled;
            cul[i] = tot ? 100.0 * g[i].culled / tot : 0;
            cfg_close(&g[i]);
        }
        double vpm = median(tv, frames), cpuv = median(cv, frames);
        free(tv);
        free(cv);
        bench_vp_close(&vp);
        double cpu0;
        double w0 = bench_splatd(bv, opaque, 1, frames, &cpu0, false);
        double q, q1;
        int d2 = culled_vs_unculled(ctx, bv, opaque, 2, 3, &q);
        int d1 = culled_vs_unculled(ctx, bv, opaque, 1, 3, &q1);
        char name[32];
        snprintf(name, sizeof name, "%s%s", bv->name, opaque ? "-op" : "");
        printf("%-11s %6.1f%% %7.2f %7.2f %7.2f %7.2f %7.2f %7.2f %7.2f %7.2f %7.2f %6.2f %6.2f "
               "%6.1f%% %6.1f%% %4d %3d %7.2f\n",
               name, nonempty_pct(bv->v), w[0], cpu[0], w[1], cpu[1], w[2], cpu[2], w0, vpm, cpuv,
               cpu[0] / cpuv, cpu[1] / cpuv, cul[0], cul[1], d2, d1, q);
        printf("%-11s w2s medians: setup %.2f ms, splat time imbalance %.1f%%, splat count "
               "imbalance %.1f%%\n",
               "", s_setup, s_imb, s_cimb);
        fflush(stdout);
    }
    free(img);
    render_context_free(ctx);
    bench_volumes_free(vols, nv);
    return 0;
}
