/* The parallel splatter (issue 4; docs/parallel.md, "The parallel splatter").
 *
 *  - transport: concurrent reserve/put from several threads into several
 *    inboxes; every piece arrives whole under its seq number, none overlap;
 *  - tiles: cutting a block image along tile lines and compositing the
 *    pieces back gives the image; interleaved ownership is even;
 *  - counts: box counts of the summed-volume table equal brute-force counts;
 *  - plans: blocks partition the volume; the visibility order is one (for
 *    every pair, the earlier block is on the near side of a plane that
 *    separates them), for random views, both assignments;
 *  - images: every (P, R) in {1,2,3,4} x {1,2,4}, both assignments, agrees
 *    with P = 1, R = 1 (PSNR >= 40 dB) on neghip, fuel (../shared/data, env
 *    SPLATD_SHARED_DATA) and a synthetic anisotropic volume; a fixed (P, R)
 *    repeats bit for bit, also on another number of threads;
 *  - balance: the splat-count imbalance (max/mean - 1 of the per-worker
 *    splat counts, computed here) stays under 10% for P = 2..16 on fuel and
 *    neghip with BALANCED; INTERLEAVED is printed beside it, and is worse;
 *  - SCREEN: the bands partition the box's rows and balance their
 *    estimate; WORKERS p r SCREEN is WORKERS 1 1 byte for byte;
 *  - cancellation and the Table 1 statistics. */
#include <pthread.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <unistd.h>

#include <cmocka.h>

#include "render_test_util.h"
#include "server/parallel/assign.h"
#include "server/data/dataset.h"
#include "server/data/nc_reader.h"
#include "server/render/resample.h"
#include "server/parallel/tiles.h"
#include "server/parallel/transport.h"
#include "server/parallel/workers.h"
#include "server/data/vcache.h"
#include "shared/timing.h"

#define IMG 192

static unsigned rng_state = 12345;
static unsigned rng(void)
{
    rng_state = rng_state * 1103515245u + 12345u;
    return (rng_state >> 8) & 0xFFFFFF;
}

/* An anisotropic volume (sides not multiples of 16) of three soft blobs
 * over an empty background, a few missing voxels. */
static volume *make_synthetic(void)
{
    const int nx = 45, ny = 38, nz = 53;
    volume *v = volume_alloc(nx, ny, nz);
    const double c[3][3] = {{12, 10, 15}, {30, 25, 35}, {22, 28, 12}}, r[3] = {9, 11, 7};
    size_t i = 0;
    for (int z = 0; z < nz; z++)
        for (int y = 0; y < ny; y++)
            for (int x = 0; x < nx; x++, i++) {
                double s = 0;
                for (int b = 0; b < 3; b++) {
                    double d2 = ((x - c[b][0]) * (x - c[b][0]) + (y - c[b][1]) * (y - c[b][1]) +
                                 (z - c[b][2]) * (z - c[b][2])) /
                                (r[b] * r[b]);
                    s += exp(-2 * d2);
                }
                v->value[i] = s > 0.2 ? (float)(100 * s) : 0.0f;
                v->valid[i] = (i % 997) != 0;
            }
    volume_finish_stats(v);
    return v;
}

/* ---- transport ------------------------------------------------------------- */

#define T_WORKERS 4
#define T_PIECES 150 /* per sender and owner */

typedef struct transport_test {
    transport *tp;
    int fails;
} transport_test;

typedef struct transport_arg {
    transport_test *tt;
    int me;
} transport_arg;

static int piece_w(int s, int o, int k) { return 1 + (s * 7 + o * 3 + k) % 9; }
static int piece_h(int s, int o, int k) { return (s + o * 5 + k * 3) % 6; } /* 0: empty */

static float piece_value(int s, int o, int k, int i)
{
    return (float)(s * 1000000 + o * 100000 + k * 100 + i);
}

static void *transport_thread(void *argp)
{
    transport_arg *a = argp;
    transport *tp = a->tt->tp;
    const int s = a->me;
    float px[9 * 6 * 4];
    /* Send to every owner, interleaved, in an order that differs per sender. */
    for (int k = 0; k < T_PIECES; k++)
        for (int j = 0; j < T_WORKERS; j++) {
            int o = (j + s) % T_WORKERS;
            int w = piece_w(s, o, k), h = piece_h(s, o, k);
            for (int i = 0; i < w * h * 4; i++)
                px[i] = piece_value(s, o, k, i);
            transport_piece hdr = {k, s, o, w, h, {0, 0, 0}};
            int seq = s * T_PIECES + k;
            if (h == 0) {
                transport_put(tp, s, o, seq, 0, &hdr, NULL, 0);
                continue;
            }
            size_t off = transport_reserve(tp, o, transport_piece_bytes(w, h));
            transport_put(tp, s, o, seq, off, &hdr, px, (size_t)w * 4);
        }
    transport_barrier(tp, s);
    /* Owner s: every piece whole, in its slot. */
    for (int from = 0; from < T_WORKERS; from++)
        for (int k = 0; k < T_PIECES; k++) {
            const transport_piece *pc = transport_poll(tp, s, from * T_PIECES + k);
            int w = piece_w(from, s, k), h = piece_h(from, s, k);
            if (!pc) {
                a->tt->fails++;
                continue;
            }
            if (h == 0) {
                if (pc->w * pc->h != 0)
                    a->tt->fails++;
                continue;
            }
            if (pc->block != k || pc->x0 != from || pc->y0 != s || pc->w != w || pc->h != h) {
                a->tt->fails++;
                continue;
            }
            const float *d = (const float *)(const void *)(pc + 1);
            for (int i = 0; i < w * h * 4; i++)
                if (d[i] != piece_value(from, s, k, i)) {
                    a->tt->fails++;
                    break;
                }
        }
    return NULL;
}

static void test_transport_threads(void **state)
{
    transport *tp = transport_threads_new(T_WORKERS, T_WORKERS);
    assert_non_null(tp);
    size_t inbox[T_WORKERS];
    int npieces[T_WORKERS];
    for (int o = 0; o < T_WORKERS; o++) {
        inbox[o] = 0;
        for (int s = 0; s < T_WORKERS; s++)
            for (int k = 0; k < T_PIECES; k++)
                inbox[o] += transport_piece_bytes(piece_w(s, o, k), piece_h(s, o, k));
        npieces[o] = T_WORKERS * T_PIECES;
    }
    float frame[4];
    for (int round = 0; round < 3; round++) { /* inboxes are reused frame after frame */
        transport_frame_desc d = {T_WORKERS, T_WORKERS, inbox, npieces, frame, 0, 0, 1, 1, 0};
        sp_err err;
        assert_int_equal(transport_begin_frame(tp, &d, &err), 0);
        assert_null(transport_poll(tp, 0, 0));
        assert_null(transport_poll(tp, T_WORKERS - 1, npieces[0] - 1));
        transport_test tt = {tp, 0};
        pthread_t th[T_WORKERS];
        transport_arg args[T_WORKERS];
        for (int s = 0; s < T_WORKERS; s++) {
            args[s] = (transport_arg){&tt, s};
            assert_int_equal(pthread_create(&th[s], NULL, transport_thread, &args[s]), 0);
        }
        for (int s = 0; s < T_WORKERS; s++)
            pthread_join(th[s], NULL);
        assert_int_equal(tt.fails, 0);
        /* bytes: what went to other workers, headers included */
        uint64_t want = 0, got = 0, pieces = 0;
        for (int s = 0; s < T_WORKERS; s++)
            for (int o = 0; o < T_WORKERS; o++)
                for (int k = 0; k < T_PIECES; k++)
                    if (o != s && piece_h(s, o, k) > 0)
                        want += transport_piece_bytes(piece_w(s, o, k), piece_h(s, o, k));
        for (int r = 0; r < T_WORKERS; r++) {
            transport_stats st;
            transport_get_stats(tp, r, &st);
            got += st.bytes;
            pieces += st.pieces;
        }
        assert_true(got == want);
        assert_true(pieces == (uint64_t)T_WORKERS * T_WORKERS * T_PIECES);
    }
    transport_free(tp);
}

/* ---- tiles ------------------------------------------------------------------ */

static void test_tiles_cut_and_composite(void **state)
{
    for (int trial = 0; trial < 20; trial++) {
        int P = 1 + trial % 7;
        int fx0 = (int)(rng() % 20), fy0 = (int)(rng() % 20);
        int fw = 30 + (int)(rng() % 150), fh = 30 + (int)(rng() % 150);
        tile_grid g;
        tile_grid_init(&g, fx0, fy0, fw, fh, P);
        int nt = tile_count(&g);
        assert_true(nt >= 1);
        /* ownership: even, every tile inside the window, tiles cover it */
        int owned[16] = {0};
        long area = 0;
        for (int t = 0; t < nt; t++) {
            owned[tile_owner(&g, t)]++;
            int r[4];
            tile_rect(&g, t, r);
            assert_true(r[0] >= fx0 && r[1] >= fy0 && r[2] <= fx0 + fw && r[3] <= fy0 + fh);
            area += (long)(r[2] - r[0]) * (r[3] - r[1]);
        }
        assert_true(area == (long)fw * fh);
        for (int w = 0; w < P; w++)
            assert_true(owned[w] >= nt / P && owned[w] <= (nt + P - 1) / P);
        if (P == 2) /* a checkerboard: neighbours differ */
            for (int t = 0; t < nt; t++) {
                int tx = t % g.ntx, ty = t / g.ntx;
                if (tx + 1 < g.ntx)
                    assert_int_not_equal(tile_owner(&g, t), tile_owner(&g, t + 1));
                if (ty + 1 < g.nty)
                    assert_int_not_equal(tile_owner(&g, t), tile_owner(&g, t + g.ntx));
            }
        /* a block image inside the window, with empty rows and columns */
        int bw = 1 + (int)(rng() % (unsigned)fw), bh = 1 + (int)(rng() % (unsigned)fh);
        int bx0 = fx0 + (int)(rng() % (unsigned)(fw - bw + 1)),
            by0 = fy0 + (int)(rng() % (unsigned)(fh - bh + 1));
        float *img = calloc((size_t)bw * bh * 4, sizeof *img);
        for (int y = 0; y < bh; y++)
            for (int x = 0; x < bw; x++)
                if ((x * 7 + y * 3) % 11 < 4 && y % 5 != 1) {
                    float a = 0.1f + 0.8f * (float)((x + y) % 10) / 10.0f;
                    float *p = img + ((size_t)y * bw + x) * 4;
                    p[0] = a * 0.5f;
                    p[1] = a * 0.25f;
                    p[2] = a;
                    p[3] = a;
                }
        int *span = malloc((size_t)2 * bh * sizeof *span);
        tile_row_spans(img, bw, bh, span);
        float *frame = calloc((size_t)fw * fh * 4, sizeof *frame);
        const int blk[4] = {bx0, by0, bx0 + bw, by0 + bh};
        int tr[4];
        tile_range(&g, blk, tr);
        int covered = 0;
        for (int ty = tr[1]; ty < tr[3]; ty++)
            for (int tx = tr[0]; tx < tr[2]; tx++) {
                int r[4], box[4];
                tile_rect(&g, ty * g.ntx + tx, r);
                if (!tile_piece_box(span, blk, r, box))
                    continue;
                assert_true(box[0] >= r[0] && box[2] <= r[2] && box[1] >= r[1] && box[3] <= r[3]);
                /* copy the piece out, as a put would, and composite it */
                int w = box[2] - box[0], h = box[3] - box[1];
                float *pc = malloc((size_t)w * h * 4 * sizeof *pc);
                for (int y = 0; y < h; y++)
                    memcpy(pc + (size_t)y * w * 4,
                           img + ((size_t)(box[1] - by0 + y) * bw + (box[0] - bx0)) * 4,
                           (size_t)w * 4 * sizeof(float));
                tile_composite(frame, fx0, fy0, fw, box[0], box[1], w, h, pc);
                covered += w * h;
                free(pc);
            }
        /* every non-transparent pixel came through, nothing else */
        for (int y = 0; y < fh; y++)
            for (int x = 0; x < fw; x++) {
                const float *d = frame + ((size_t)y * fw + x) * 4;
                int ix = x + fx0 - bx0, iy = y + fy0 - by0;
                const float zero[4] = {0, 0, 0, 0};
                const float *s = ix >= 0 && ix < bw && iy >= 0 && iy < bh
                                     ? img + ((size_t)iy * bw + ix) * 4
                                     : zero;
                assert_memory_equal(d, s, 4 * sizeof(float));
            }
        assert_true(covered <= bw * bh);
        free(frame);
        free(span);
        free(img);
    }
}

/* ---- counts and plans --------------------------------------------------------- */

typedef struct list_fixture {
    int n[3];
    uint8_t *on;
    uint16_t *tf, *nrm;
    uint8_t keep[CLS_LUT_SIZE];
    splat_list list;
} list_fixture;

static void list_fixture_make(list_fixture *lf, int nx, int ny, int nz, int axis, unsigned density)
{
    lf->n[0] = nx;
    lf->n[1] = ny;
    lf->n[2] = nz;
    size_t nv = (size_t)nx * ny * nz;
    lf->on = malloc(nv);
    lf->tf = malloc(nv * sizeof *lf->tf);
    lf->nrm = calloc(nv, sizeof *lf->nrm);
    memset(lf->keep, 0, sizeof lf->keep);
    lf->keep[1] = 1;
    size_t i = 0;
    for (int z = 0; z < nz; z++)
        for (int y = 0; y < ny; y++)
            for (int x = 0; x < nx; x++, i++) {
                /* clustered: denser near one corner, like real data */
                unsigned d = density * (unsigned)(nx - x + ny - y) / (unsigned)(nx + ny);
                lf->on[i] = rng() % 100 < d;
                lf->tf[i] = lf->on[i] ? 1 : (rng() % 2 ? CLS_EMPTY : 2); /* 2: transparent */
            }
    sp_err err;
    assert_int_equal(
        splat_list_build(&lf->list, axis, lf->n, lf->tf, lf->nrm, NULL, lf->keep, &err), 0);
}

static void list_fixture_free(list_fixture *lf)
{
    splat_list_free(&lf->list);
    free(lf->on);
    free(lf->tf);
    free(lf->nrm);
}

static uint64_t brute_count(const list_fixture *lf, const int lo[3], const int hi[3])
{
    uint64_t c = 0;
    for (int z = lo[2]; z < hi[2]; z++)
        for (int y = lo[1]; y < hi[1]; y++)
            for (int x = lo[0]; x < hi[0]; x++)
                c += lf->on[(size_t)x + (size_t)lf->n[0] * ((size_t)y + (size_t)lf->n[1] * z)];
    return c;
}

static void test_counts_exact(void **state)
{
    static const int dims[][3] = {{37, 29, 41}, {64, 64, 64}, {130, 20, 90}};
    for (int d = 0; d < 3; d++)
        for (int axis = 0; axis < 3; axis++) {
            list_fixture lf;
            list_fixture_make(&lf, dims[d][0], dims[d][1], dims[d][2], axis, 30);
            voxel_counts vc = {0};
            sp_err err;
            assert_int_equal(voxel_counts_build(&vc, &lf.list, lf.n, 0, NULL, 0, &err), 0);
            const int zero[3] = {0, 0, 0};
            assert_true(vc.total == brute_count(&lf, zero, lf.n));
            const int side = 1 << vc.shift;
            for (int k = 0; k < 60; k++) {
                int lo[3], hi[3];
                for (int a = 0; a < 3; a++) {
                    /* faces on cell boundaries or the volume's faces: exact */
                    int cells = vc.nc[a];
                    int c0 = (int)(rng() % (unsigned)cells);
                    int c1 = c0 + 1 + (int)(rng() % (unsigned)(cells - c0));
                    lo[a] = c0 * side;
                    hi[a] = c1 * side > lf.n[a] ? lf.n[a] : c1 * side;
                }
                assert_true(voxel_counts_box(&vc, lo, hi) == brute_count(&lf, lo, hi));
                /* any box: an upper bound */
                for (int a = 0; a < 3; a++) {
                    lo[a] = (int)(rng() % (unsigned)lf.n[a]);
                    hi[a] = lo[a] + 1 + (int)(rng() % (unsigned)(lf.n[a] - lo[a]));
                }
                assert_true(voxel_counts_box(&vc, lo, hi) >= brute_count(&lf, lo, hi));
            }
            /* a clip plane keeps only n.p >= d */
            const double cn[3] = {1, -0.5, 0.25};
            const double cd = 5;
            assert_int_equal(voxel_counts_build(&vc, &lf.list, lf.n, 1, cn, cd, &err), 0);
            uint64_t kept = 0;
            size_t i = 0;
            for (int z = 0; z < lf.n[2]; z++)
                for (int y = 0; y < lf.n[1]; y++)
                    for (int x = 0; x < lf.n[0]; x++, i++)
                        kept += lf.on[i] && cn[0] * x + cn[1] * y + cn[2] * z >= cd;
            assert_true(vc.total == kept);
            voxel_counts_free(&vc);
            list_fixture_free(&lf);
        }
}

/* The parts of the counts (assign.h, voxel_parts) that MPI ranks make
 * of their own z slabs add up to the counts of the whole list: each rank
 * counts the list of its slab (with ghost slices around it, not counted)
 * built from the slab's codes alone, along z, whatever the frame's axis;
 * the sums give the same table, the same row prefix counts and the same
 * plan as voxel_counts_build from the whole list along the frame's axis. */
static void test_counts_from_parts(void **state)
{
    static const int dims[][3] = {{37, 29, 41}, {64, 48, 33}};
    for (int d = 0; d < 2; d++)
        for (int axis = 0; axis < 3; axis++)
            for (int clip = 0; clip < 2; clip++) {
                list_fixture lf;
                list_fixture_make(&lf, dims[d][0], dims[d][1], dims[d][2], axis, 30);
                const double cn[3] = {1, -0.5, 0.25};
                const double cd = 5;
                voxel_counts whole = {0}, sum = {0};
                sp_err err;
                assert_int_equal(
                    voxel_counts_build(&whole, &lf.list, lf.n, clip, cn, cd, &err), 0);
                /* ranks' z ranges: uneven cuts, one rank empty */
                const int nz = lf.n[2];
                const int cut[] = {0, 3, 3, nz / 2, nz - 1, nz};
                const int nparts = 5;
                voxel_parts total;
                assert_int_equal(voxel_parts_init(&total, lf.n, axis, &err), 0);
                for (int r = 0; r < nparts; r++) {
                    const int lo = cut[r], hi = cut[r + 1];
                    const int g0 = lo - 2 < 0 ? 0 : lo - 2, g1 = hi + 2 > nz ? nz : hi + 2;
                    const size_t sheet = (size_t)lf.n[0] * lf.n[1];
                    int sn[3] = {lf.n[0], lf.n[1], g1 - g0};
                    int *whole_slice = malloc((size_t)(g1 - g0 + 1) * sizeof *whole_slice);
                    for (int i = 0; i < g1 - g0; i++)
                        whole_slice[i] = g0 + i;
                    splat_list sl;
                    assert_int_equal(splat_list_build(&sl, 2, sn, lf.tf + (size_t)g0 * sheet,
                                                      lf.nrm + (size_t)g0 * sheet, NULL, lf.keep,
                                                      &err),
                                     0);
                    voxel_parts part;
                    assert_int_equal(voxel_parts_init(&part, lf.n, axis, &err), 0);
                    voxel_parts_add_list(&part, &sl, whole_slice, 2, lo, hi, clip, cn, cd);
                    for (size_t i = 0; i < part.ncells + part.nrows; i++)
                        total.data[i] += part.data[i];
                    voxel_parts_free(&part);
                    splat_list_free(&sl);
                    free(whole_slice);
                }
                assert_int_equal(voxel_counts_from_parts(&sum, &total, &err), 0);
                assert_true(sum.total == whole.total);
                assert_int_equal(sum.shift, whole.shift);
                assert_int_equal(sum.axis, whole.axis);
                assert_int_equal(sum.ax_row, whole.ax_row);
                size_t entries = (size_t)(whole.nc[0] + 1) * (whole.nc[1] + 1) * (whole.nc[2] + 1);
                assert_memory_equal(sum.sat, whole.sat, entries * sizeof *whole.sat);
                size_t nrows = (size_t)whole.nslice * whole.nrow + 1;
                assert_memory_equal(sum.row_prefix, whole.row_prefix,
                                    nrows * sizeof *whole.row_prefix);
                /* and so the same plan */
                block_plan a = {0}, b = {0};
                assert_int_equal(assign_plan(&a, &whole, ASSIGN_BALANCED, 3, 6, &err), 0);
                assert_int_equal(assign_plan(&b, &sum, ASSIGN_BALANCED, 3, 6, &err), 0);
                assert_int_equal(a.nblocks, b.nblocks);
                for (int k = 0; k < a.nblocks; k++) {
                    assert_memory_equal(a.lo[k], b.lo[k], sizeof a.lo[k]);
                    assert_memory_equal(a.hi[k], b.hi[k], sizeof a.hi[k]);
                    assert_int_equal(a.row0[k], b.row0[k]);
                    assert_int_equal(a.row1[k], b.row1[k]);
                    assert_int_equal(a.worker[k], b.worker[k]);
                    assert_true(a.count[k] == b.count[k]);
                }
                assign_plan_free(&a);
                assign_plan_free(&b);
                voxel_parts_free(&total);
                voxel_counts_free(&whole);
                voxel_counts_free(&sum);
                list_fixture_free(&lf);
            }
}

/* A rank's part counted from the values (voxel_parts_add_values: no
 * classification made) is the part counted from the list of the codes
 * render.c would make (valid, finite, keep[cls_index]); a sub-volume's
 * slices are named in the whole. */
static void test_counts_from_values(void **state)
{
    (void)state;
    const int n[3] = {23, 17, 29};
    volume *v = volume_alloc(n[0], n[1], n[2]);
    size_t nv = (size_t)n[0] * n[1] * n[2];
    for (size_t i = 0; i < nv; i++) {
        v->value[i] = (float)(rng() % 1000) / 10.0f;
        v->valid[i] = rng() % 13 != 0;
    }
    v->value[5] = NAN;
    v->valid[5] = 1;
    volume_finish_stats(v);
    cls_range r;
    cls_range_init(&r, v->min, v->max);
    uint8_t keep[CLS_LUT_SIZE];
    for (int k = 0; k < CLS_LUT_SIZE; k++)
        keep[k] = (k / 300) % 2 == 0;
    uint16_t *tf = malloc(nv * sizeof *tf), *nrm = calloc(nv, sizeof *nrm);
    for (size_t i = 0; i < nv; i++)
        tf[i] = v->valid[i] && isfinite(v->value[i]) ? cls_index(&r, v->value[i]) : CLS_EMPTY;
    const double cn[3] = {0.5, 1, -0.25};
    sp_err err;
    for (int axis = 0; axis < 3; axis++)
        for (int clip = 0; clip < 2; clip++) {
            splat_list l;
            assert_int_equal(splat_list_build(&l, axis, n, tf, nrm, NULL, keep, &err), 0);
            voxel_parts a, b;
            assert_int_equal(voxel_parts_init(&a, n, axis, &err), 0);
            assert_int_equal(voxel_parts_init(&b, n, axis, &err), 0);
            voxel_parts_add_list(&a, &l, NULL, 2, 4, 21, clip, cn, 3);
            /* b: two sub-volumes, z [2, 12) and [12, 25), owning [4, 12) and [12, 21) */
            for (int part = 0; part < 2; part++) {
                const int z0 = part ? 12 : 2, z1 = part ? 25 : 12;
                volume *sv = volume_alloc(n[0], n[1], z1 - z0);
                const size_t sheet = (size_t)n[0] * n[1];
                memcpy(sv->value, v->value + z0 * sheet, (size_t)(z1 - z0) * sheet * sizeof(float));
                memcpy(sv->valid, v->valid + z0 * sheet, (size_t)(z1 - z0) * sheet);
                sv->sub = true;
                sv->sub_axis = 2;
                sv->sub_slices = malloc((size_t)(z1 - z0) * sizeof(int));
                for (int k = 0; k < z1 - z0; k++)
                    sv->sub_slices[k] = z0 + k;
                voxel_parts_add_values(&b, sv, &r, keep, part ? 12 : 4, part ? 21 : 12, clip, cn,
                                       3);
                volume_free(sv);
            }
            assert_memory_equal(a.data, b.data, (a.ncells + a.nrows) * sizeof *a.data);
            uint64_t sum = 0;
            for (size_t i = 0; i < a.nrows; i++)
                sum += a.data[a.ncells + i];
            assert_true(sum > 100); /* the test counts something */
            voxel_parts_free(&a);
            voxel_parts_free(&b);
            splat_list_free(&l);
        }
    free(tf);
    free(nrm);
    volume_free(v);
}

/* Whether voxel p lies in block b of a slab plan: inside the box, and in
 * the first / last slice only in rows [row0, ...) / [..., row1). */
static int in_block(const block_plan *plan, int b, const int p[3])
{
    const int a = plan->axis, r = plan->ax_row;
    for (int k = 0; k < 3; k++)
        if (p[k] < plan->lo[b][k] || p[k] >= plan->hi[b][k])
            return 0;
    if (p[a] == plan->lo[b][a] && p[r] < plan->row0[b])
        return 0;
    if (p[a] == plan->hi[b][a] - 1 && p[r] >= plan->row1[b])
        return 0;
    return 1;
}

static void check_plan(const block_plan *plan, const list_fixture *lf, const voxel_counts *vc,
                       int nworkers)
{
    const int *n = lf->n, axis = lf->list.axis;
    assert_int_equal(plan->axis, axis);
    assert_int_equal(plan->ax_row, lf->list.ax_row);
    size_t nv = (size_t)n[0] * n[1] * n[2];
    uint8_t *hit = calloc(nv, 1);
    uint64_t sum = 0, load[64] = {0};
    for (int b = 0; b < plan->nblocks; b++) {
        for (int a = 0; a < 3; a++) {
            assert_true(plan->lo[b][a] >= 0 && plan->hi[b][a] <= n[a] &&
                        plan->lo[b][a] < plan->hi[b][a]);
            if (a != axis) /* a slab: whole rows of the sheets, no border across a row */
                assert_true(plan->lo[b][a] == 0 && plan->hi[b][a] == n[a]);
        }
        uint64_t count = 0;
        int p[3];
        size_t i = 0;
        for (p[2] = 0; p[2] < n[2]; p[2]++)
            for (p[1] = 0; p[1] < n[1]; p[1]++)
                for (p[0] = 0; p[0] < n[0]; p[0]++, i++)
                    if (in_block(plan, b, p)) {
                        hit[i]++;
                        count += lf->on[i];
                    }
        assert_true(plan->count[b] == count);
        assert_true(plan->worker[b] >= 0 && plan->worker[b] < nworkers);
        load[plan->worker[b]] += plan->count[b];
        sum += plan->count[b];
        /* consecutive slabs in plan order along the axis */
        if (b > 0) {
            int pl = plan->hi[b - 1][axis] - 1, pr = plan->row1[b - 1];
            if (pr == n[lf->list.ax_row])
                assert_true(plan->lo[b][axis] == pl + 1 && plan->row0[b] == 0);
            else
                assert_true(plan->lo[b][axis] == pl && plan->row0[b] == pr);
        }
    }
    for (size_t i = 0; i < nv; i++)
        assert_int_equal(hit[i], 1); /* a partition */
    free(hit);
    assert_true(sum == vc->total);
    for (int w = 0; w < nworkers; w++)
        assert_true(load[w] == plan->load[w]);
    /* Visibility: front to back along the axis, whichever way it faces. */
    int *order = malloc((size_t)plan->nblocks * sizeof *order);
    for (int view = 0; view < 12; view++) {
        double ds[3];
        for (int a = 0; a < 3; a++)
            ds[a] = (double)((int)(rng() % 2001) - 1000) / 1000.0;
        assign_visibility_order(plan, ds, order);
        for (int i = 0; i < plan->nblocks; i++)
            assert_int_equal(order[i], ds[axis] > 0 ? plan->nblocks - 1 - i : i);
    }
    free(order);
}

/* max/mean - 1 of a plan's loads, %, computed here */
static double plan_imbalance(const block_plan *plan)
{
    uint64_t max = 0, sum = 0;
    for (int w = 0; w < plan->nworkers; w++) {
        sum += plan->load[w];
        max = plan->load[w] > max ? plan->load[w] : max;
    }
    return sum ? 100.0 * ((double)max * plan->nworkers / (double)sum - 1.0) : 0.0;
}

static void test_plans(void **state)
{
    static const int dims[][3] = {{64, 64, 64}, {45, 38, 53}, {98, 34, 34}};
    for (int d = 0; d < 3; d++)
        for (int axis = 0; axis < 3; axis++) {
            list_fixture lf;
            list_fixture_make(&lf, dims[d][0], dims[d][1], dims[d][2], axis, 12);
            voxel_counts vc = {0};
            sp_err err;
            assert_int_equal(voxel_counts_build(&vc, &lf.list, lf.n, 0, NULL, 0, &err), 0);
            static const int pr[][2] = {{1, 1}, {2, 1}, {3, 2}, {4, 4}, {7, 3}, {16, 4}};
            for (size_t k = 0; k < sizeof pr / sizeof pr[0]; k++)
                for (int mode = 0; mode < 2; mode++) {
                    block_plan plan = {0};
                    int P = pr[k][0], want = pr[k][0] * pr[k][1];
                    assert_int_equal(assign_plan(&plan, &vc, mode, P, want, &err), 0);
                    /* INTERLEAVED: whole slices, as many as there are;
                     * BALANCED: runs of rows, all asked for */
                    int can = mode == ASSIGN_INTERLEAVED && lf.n[axis] < want ? lf.n[axis] : want;
                    assert_int_equal(plan.nblocks, can);
                    check_plan(&plan, &lf, &vc, P);
                    if (mode == ASSIGN_BALANCED) /* rows of ~1-40 voxels of >= 1000 a worker */
                        assert_true(plan_imbalance(&plan) < 5.0);
                    assign_plan_free(&plan);
                }
            voxel_counts_free(&vc);
            list_fixture_free(&lf);
        }
}

/* ---- images ------------------------------------------------------------------ */

static const double views[][2] = {{35, 25}, {-110, -40}};

static void render(render_context *ctx, const volume *v, int P, int R, int mode, int view,
                   uint8_t *img, render_stats *st)
{
    render_params p;
    render_params_default(&p, v);
    p.view.width = p.view.height = IMG;
    p.decomp.workers = P;
    p.decomp.blocks_per_worker = R;
    p.decomp.assign = mode;
    p.view.azimuth = views[view][0];
    p.view.elevation = views[view][1];
    sp_err err;
    int rc = render_frame(ctx, v, &p, img, st, &err);
    if (rc)
        print_error("render P=%d R=%d: %s\n", P, R, err.text);
    assert_int_equal(rc, 0);
}

static void check_agreement(const volume *v, const char *name)
{
    render_context *ctx = render_context_new(16);
    uint8_t *ref = test_image(IMG, IMG), *img = test_image(IMG, IMG);
    double worst = 99;
    for (int view = 0; view < 2; view++) {
        render(ctx, v, 1, 1, ASSIGN_BALANCED, view, ref, NULL);
        for (int P = 1; P <= 4; P++)
            for (int R = 1; R <= 4; R *= 2)
                for (int mode = 0; mode < 2; mode++) {
                    render_stats st;
                    render(ctx, v, P, R, mode, view, img, &st);
                    double q = test_psnr(ref, img, IMG * IMG);
                    if (q < 40)
                        print_error("%s view %d P=%d R=%d %s: PSNR %.2f dB\n", name, view, P, R,
                                    mode ? "interleaved" : "balanced", q);
                    assert_true(q >= 40.0);
                    assert_int_equal(st.workers, P);
                    worst = q < worst ? q : worst;
                }
    }
    print_message("%s: every (P, R) vs P=1 R=1: worst PSNR %.2f dB\n", name, worst);
    free(ref);
    free(img);
    render_context_free(ctx);
}

static void test_agree_neghip(void **state)
{
    volume *v = test_load_brick("neghip_64x64x64_uint8.raw", 64, 64, 64, 1);
    assert_non_null(v);
    check_agreement(v, "neghip");
    volume_free(v);
}

static void test_agree_fuel(void **state)
{
    volume *v = test_load_brick("fuel_64x64x64_uint8.raw", 64, 64, 64, 1);
    assert_non_null(v);
    check_agreement(v, "fuel");
    volume_free(v);
}

static void test_agree_synthetic(void **state)
{
    volume *v = make_synthetic();
    check_agreement(v, "synthetic 45x38x53");
    volume_free(v);
}

/* ---- no seams ---------------------------------------------------------------- */

/* An nx x ny x nz brick of uint8 (bytes 1) or little-endian uint16. */
/* Variable var of a netCDF file at time 0, and its spacing. */
static volume *load_netcdf(const char *file, const char *var, double spacing[3])
{
    char path[1024];
    snprintf(path, sizeof path, "%s/%s", test_data_dir(), file);
    dataset *ds;
    volume *v = NULL;
    sp_err err;
    if (dataset_open_netcdf(path, file, &ds, &err) != 0) {
        print_error("%s: %s\n", path, err.text);
        return NULL;
    }
    int k = dataset_find_var(ds, var);
    if (k >= 0 && dataset_load(ds, k, 0, NULL, &v, &err) == 0)
        dataset_spacing(ds, k, spacing);
    dataset_close(ds);
    return v;
}

/* The largest difference of one channel of one pixel, in 1/255. */
static int worst_pixel(const uint8_t *a, const uint8_t *b, size_t n)
{
    int worst = 0;
    for (size_t i = 0; i < n; i++) {
        int d = abs((int)a[i] - (int)b[i]);
        worst = d > worst ? d : worst;
    }
    return worst;
}

/* Any WORKERS P R, either assignment, gives the image of WORKERS 1 1 within
 * 8/255 in every channel of every pixel: real data, three views (from the
 * front, from above, oblique), the default transfer function and an opaque
 * iso-surface.  Before blocks were slabs of whole sheet rows, footprints
 * straddling a block border were composited block after block instead of
 * added within their sheet: 53-68/255 (measured: neghip, geocat T). */
static void check_no_seams(const volume *v, const double spacing[3], const char *name)
{
    static const double view[3][2] = {{0, 0}, {0, 90}, {35, 25}};
    static const int pr[][2] = {{2, 1}, {2, 4}, {4, 4}, {5, 1}, {8, 2}};
    render_context *ctx = render_context_new(8);
    uint8_t *ref = test_image(IMG, IMG), *img = test_image(IMG, IMG);
    int worst = 0;
    for (int iso = 0; iso < 2; iso++)
        for (int vw = 0; vw < 3; vw++) {
            render_params p;
            render_params_default(&p, v);
            p.view.width = p.view.height = IMG;
            memcpy(p.view.spacing, spacing, sizeof p.view.spacing);
            p.view.azimuth = view[vw][0];
            p.view.elevation = view[vw][1];
            if (iso) {
                p.tf.iso_on = true;
                p.tf.iso_value = v->min + 0.4 * (v->max - v->min);
                p.tf.iso_width = 1.0;
                p.tf.iso_opacity = 1.0;
            }
            sp_err err;
            p.decomp.workers = p.decomp.blocks_per_worker = 1;
            assert_int_equal(render_frame(ctx, v, &p, ref, NULL, &err), 0);
            for (size_t k = 0; k < sizeof pr / sizeof pr[0]; k++)
                for (int mode = 0; mode < 2; mode++) {
                    p.decomp.workers = pr[k][0];
                    p.decomp.blocks_per_worker = pr[k][1];
                    p.decomp.assign = mode;
                    assert_int_equal(render_frame(ctx, v, &p, img, NULL, &err), 0);
                    int d = worst_pixel(ref, img, (size_t)IMG * IMG * 4);
                    if (d > 8)
                        print_error("%s %s view %d WORKERS %d %d %s: worst pixel %d/255\n", name,
                                    iso ? "iso" : "tf", vw, pr[k][0], pr[k][1],
                                    mode ? "INTERLEAVED" : "BALANCED", d);
                    assert_true(d <= 8);
                    worst = d > worst ? d : worst;
                }
        }
    print_message("%s: worst pixel against WORKERS 1 1: %d/255\n", name, worst);
    free(ref);
    free(img);
    render_context_free(ctx);
}

static void test_no_seams(void **state)
{
    const double unit[3] = {1, 1, 1};
    volume *v = test_load_brick("neghip_64x64x64_uint8.raw", 64, 64, 64, 1);
    assert_non_null(v);
    check_no_seams(v, unit, "neghip");
    volume_free(v);
    v = test_load_brick("fuel_64x64x64_uint8.raw", 64, 64, 64, 1);
    assert_non_null(v);
    check_no_seams(v, unit, "fuel");
    volume_free(v);
    v = test_load_brick("walnut_128x96x114_uint16le.raw", 128, 96, 114, 2);
    assert_non_null(v);
    check_no_seams(v, unit, "walnut");
    volume_free(v);
    double sp[3] = {1, 1, 1};
    v = load_netcdf("geocat_NCEP_06_climo.nc", "T", sp);
    assert_non_null(v);
    assert_true(sp[0] > 2 && sp[1] > 2); /* 2.8 degrees of lon, lat per voxel */
    check_no_seams(v, sp, "geocat_NCEP_06_climo.nc T");
    vcache_release(NULL, v);
}

/* ---- bands of image rows (SCREEN) -------------------------------------------- */

/* The estimate recomputed here from the list itself, row by row: each
 * list row's voxels over the image rows between its first and last voxel
 * centres (assign_screen_bands reads the counts' row prefix and column
 * ends instead). */
static void screen_reference(const splat_list *l, const double org[2], const double step[3][2],
                             int y0, int H, double *ref)
{
    memset(ref, 0, (size_t)H * sizeof *ref);
    for (int s = 0; s < l->nslice; s++)
        for (int r = 0; r < l->nrow; r++) {
            size_t v1, v0 = splat_list_find(l, s, r, 0, &v1);
            if (v0 == v1)
                continue;
            /* in assign_screen_bands' order of operations, so that a
             * centre on a row boundary rounds alike */
            double yr = org[1] + s * step[l->axis][1] - y0 + r * step[l->ax_row][1];
            double ya = yr + l->vox[v0].col * step[l->ax_col][1];
            double yb = yr + l->vox[v1 - 1].col * step[l->ax_col][1];
            double lo = fmin(ya, yb), hi = fmax(ya, yb);
            if (hi < 0 || lo >= H)
                continue;
            int a = lo > 0 ? (int)lo : 0, b = hi < H - 1 ? (int)hi : H - 1;
            for (int y = a; y <= b; y++)
                ref[y] += (double)(v1 - v0) / (b - a + 1);
        }
}

/* A view of a clustered list for the band tests: the list, its counts,
 * the reference estimate of rows [y0, y1) and room for the code's. */
typedef struct screen_fixture {
    list_fixture lf;
    voxel_counts vc;
    double org[2], step[3][2];
    int y0, y1, H;
    double *hist, *ref;
} screen_fixture;

static void screen_fixture_make(screen_fixture *sf)
{
    memset(sf, 0, sizeof *sf);
    list_fixture_make(&sf->lf, 37, 29, 23, 2, 60);
    const double org[2] = {3.25, 5.5};
    const double step[3][2] = {{0.9, 0.35}, {-0.2, 1.1}, {0.4, 0.6}};
    memcpy(sf->org, org, sizeof org);
    memcpy(sf->step, step, sizeof step);
    sf->y0 = 2;
    sf->y1 = 70;
    sf->H = sf->y1 - sf->y0;
    sf->hist = malloc((size_t)(sf->H + 1) * sizeof *sf->hist);
    sf->ref = calloc((size_t)sf->H, sizeof *sf->ref);
    screen_reference(&sf->lf.list, sf->org, (const double(*)[2])sf->step, sf->y0, sf->H, sf->ref);
    sp_err err;
    assert_int_equal(voxel_counts_build(&sf->vc, &sf->lf.list, sf->lf.n, 0,
                                        (const double[3]){0, 0, 0}, 0, &err),
                     0);
}

static void screen_fixture_free(screen_fixture *sf)
{
    voxel_counts_free(&sf->vc);
    free(sf->hist);
    free(sf->ref);
    list_fixture_free(&sf->lf);
}

/* assign_screen_bands partitions the rows and balances its estimate: its
 * per-row estimate is the reference's, and every band is within one image
 * row's weight of total / nb, with and without factors per row. */
static void test_screen_bands(void **state)
{
    screen_fixture sf;
    screen_fixture_make(&sf);
    const int y0 = sf.y0, y1 = sf.y1, H = sf.H;
    const double *ref = sf.ref;
    double *hist = sf.hist;
    double *wt = malloc((size_t)H * sizeof *wt), *wref = malloc((size_t)H * sizeof *wref);
    double total = 0;
    for (int y = 0; y < H; y++)
        total += ref[y];
    assert_true(total > 0);
    for (int weighted = 0; weighted < 2; weighted++) {
        double wtotal = 0, row_max = 0;
        for (int y = 0; y < H; y++) {
            wt[y] = weighted ? 0.25 + (y % 7) * 0.5 : 1.0;
            wref[y] = ref[y] * wt[y];
            wtotal += wref[y];
            row_max = fmax(row_max, wref[y]);
        }
        for (int nb = 1; nb <= 16; nb++) {
            int cut[17];
            assign_screen_bands(&sf.vc, sf.org, (const double(*)[2])sf.step, y0, y1, nb,
                                weighted ? wt : NULL, hist, cut);
            for (int y = 0; y < H; y++)
                assert_true(fabs(hist[y] - ref[y]) <= 1e-9 * total);
            assert_int_equal(cut[0], y0);
            assert_int_equal(cut[nb], y1);
            for (int k = 0; k < nb; k++) {
                assert_true(cut[k] <= cut[k + 1]);
                double w = 0;
                for (int y = cut[k]; y < cut[k + 1]; y++)
                    w += wref[y - y0];
                if (fabs(w - wtotal / nb) > row_max + 1e-6 * wtotal)
                    print_error("%s nb %d band %d: %.1f of %.1f (row max %.1f)\n",
                                weighted ? "weighted" : "plain", nb, k, w, wtotal / nb, row_max);
                assert_true(fabs(w - wtotal / nb) <= row_max + 1e-6 * wtotal);
            }
        }
    }
    free(wt);
    free(wref);
    screen_fixture_free(&sf);
}

/* The feedback (screen_memory): a band that did more than its estimated
 * share of the work gets its rows' factors raised by its measured share
 * over its estimated share (and the other's lowered), so the next cut of
 * the same key gives it fewer rows, balanced on the re-weighted estimate;
 * another key (here P x R) gets no factors; a factor moves at most 2x a
 * frame. */
static void test_screen_feedback(void **state)
{
    screen_fixture sf;
    screen_fixture_make(&sf);
    const splat_list *l = &sf.lf.list;
    const int y0 = sf.y0, y1 = sf.y1, H = sf.H;
    const double *ref = sf.ref;
    double *hist = sf.hist;
    const voxel_counts *vc = &sf.vc;
    const double *org = sf.org;
    const double(*step)[2] = (const double(*)[2])sf.step;
    double *w1 = malloc((size_t)H * sizeof *w1), *w2 = malloc((size_t)H * sizeof *w2);
    screen_memory m;
    memset(&m, 0, sizeof m);
    const screen_key key = {l, l->vox, l->count, l->axis, 2, 2, 80, 90};
    /* a first frame: no memory yet, so factors of 1 */
    assert_int_equal(screen_memory_weights(&m, &key, y0, y1, w1), 0);
    int cut[3], cut2[3];
    assign_screen_bands(vc, org, step, y0, y1, 2, w1, hist, cut);
    double e0 = 0, e1 = 0;
    for (int y = cut[0]; y < cut[1]; y++)
        e0 += ref[y - y0];
    for (int y = cut[1]; y < cut[2]; y++)
        e1 += ref[y - y0];
    /* band 0 measured 1.5x the work of band 1 */
    const double work[2] = {1.5, 1.0};
    assert_int_equal(screen_memory_learn(&m, &key, y0, y1, hist, w1, cut, 2, work), 0);
    assert_int_equal(screen_memory_weights(&m, &key, y0, y1, w2), 1);
    const double f0 = (1.5 / 2.5) / (e0 / (e0 + e1)), f1 = (1.0 / 2.5) / (e1 / (e0 + e1));
    for (int y = y0; y < y1; y++)
        assert_true(fabs(w2[y - y0] - (y < cut[1] ? f0 : f1)) < 1e-9);
    assign_screen_bands(vc, org, step, y0, y1, 2, w2, hist, cut2);
    print_message("feedback: band 0 rows [%d, %d) -> [%d, %d), factors %.3f %.3f\n", cut[0],
                  cut[1], cut2[0], cut2[1], f0, f1);
    assert_true(cut2[1] < cut[1]); /* fewer rows for the band that took more */
    double a = 0, b = 0, row_max = 0;
    for (int y = y0; y < y1; y++) {
        double v = ref[y - y0] * w2[y - y0];
        row_max = fmax(row_max, v);
        *(y < cut2[1] ? &a : &b) += v;
    }
    assert_true(fabs(a - b) <= 2 * row_max + 1e-6 * (a + b));
    /* rows outside the remembered ones, and another key: factor 1 */
    double *wide = malloc((size_t)(H + 20) * sizeof *wide);
    screen_memory_weights(&m, &key, y0 - 10, y1 + 10, wide);
    assert_true(wide[0] == 1.0 && wide[H + 19] == 1.0 && wide[10] == w2[0]);
    free(wide);
    screen_key other = key;
    other.nbands = 4;
    assert_int_equal(screen_memory_weights(&m, &other, y0, y1, w1), 0);
    for (int y = 0; y < H; y++)
        assert_true(w1[y] == 1.0);
    /* a lopsided measurement moves the factors at most 2x */
    const double lop[2] = {1000, 1};
    assert_int_equal(screen_memory_learn(&m, &key, y0, y1, hist, w2, cut2, 2, lop), 0);
    screen_memory_weights(&m, &key, y0, y1, w1);
    for (int y = y0; y < y1; y++)
        assert_true(fabs(w1[y - y0] - w2[y - y0] * (y < cut2[1] ? 2.0 : 0.5)) < 1e-9);
    screen_memory_free(&m);
    free(w1);
    free(w2);
    screen_fixture_free(&sf);
}

/* WORKERS p r SCREEN is WORKERS 1 1 byte for byte (docs/parallel.md,
 * "Bands of image rows"): p = 2, 3, 4, 8, r = 1, 2, on 8 threads and on 1,
 * two views, the default transfer function and an opaque iso-surface
 * (most voxels culled), GAUSS and BOX, quality 1 and 0.6. */
static void check_screen_same_bytes(const volume *v, const char *name)
{
    static const int pr[][2] = {{2, 1}, {2, 2}, {3, 1}, {3, 2}, {4, 1}, {4, 2}, {8, 1}, {8, 2}};
    uint8_t *ref = test_image(IMG, IMG), *img = test_image(IMG, IMG);
    int cases = 0;
    for (int threads = 1; threads <= 8; threads += 7) {
        render_context *ctx = render_context_new(threads);
        for (int iso = 0; iso < 2; iso++)
            for (int vw = 0; vw < 2; vw++) {
                render_params p;
                render_params_default(&p, v);
                p.view.width = p.view.height = IMG;
                p.view.azimuth = views[vw][0];
                p.view.elevation = views[vw][1];
                p.method.kernel = vw ? KERNEL_BOX : KERNEL_GAUSS;
                p.method.quality = iso ? 0.6 : 1.0;
                if (iso) {
                    p.tf.iso_on = true;
                    p.tf.iso_value = v->min + 0.4 * (v->max - v->min);
                    p.tf.iso_width = 1.0;
                    p.tf.iso_opacity = 1.0;
                }
                sp_err err;
                p.decomp.workers = p.decomp.blocks_per_worker = 1;
                assert_int_equal(render_frame(ctx, v, &p, ref, NULL, &err), 0);
                for (size_t k = 0; k < sizeof pr / sizeof pr[0]; k++) {
                    p.decomp.workers = pr[k][0];
                    p.decomp.blocks_per_worker = pr[k][1];
                    p.decomp.assign = ASSIGN_SCREEN;
                    render_stats st;
                    assert_int_equal(render_frame(ctx, v, &p, img, &st, &err), 0);
                    assert_int_equal(st.blocks, pr[k][0] * pr[k][1]);
                    if (memcmp(ref, img, (size_t)IMG * IMG * 4) != 0)
                        print_error("%s threads %d %s view %d WORKERS %d %d SCREEN: worst %d/255\n",
                                    name, threads, iso ? "iso" : "tf", vw, pr[k][0], pr[k][1],
                                    worst_pixel(ref, img, (size_t)IMG * IMG * 4));
                    assert_memory_equal(ref, img, (size_t)IMG * IMG * 4);
                    cases++;
                }
                /* the same view again: the context's memory of the last
                 * bands (screen_memory) moves the cuts, not the bytes */
                p.decomp.workers = 2;
                p.decomp.blocks_per_worker = 2;
                for (int again = 0; again < 3; again++) {
                    assert_int_equal(render_frame(ctx, v, &p, img, NULL, &err), 0);
                    assert_memory_equal(ref, img, (size_t)IMG * IMG * 4);
                    cases++;
                }
            }
        render_context_free(ctx);
    }
    print_message("%s: WORKERS p r SCREEN = WORKERS 1 1 byte for byte in %d cases\n", name, cases);
    free(ref);
    free(img);
}

static void test_screen_same_bytes(void **state)
{
    volume *v = test_load_brick("neghip_64x64x64_uint8.raw", 64, 64, 64, 1);
    assert_non_null(v);
    check_screen_same_bytes(v, "neghip");
    volume_free(v);
    v = test_load_brick("walnut_128x96x114_uint16le.raw", 128, 96, 114, 2);
    assert_non_null(v);
    check_screen_same_bytes(v, "walnut");
    volume_free(v);
    v = make_synthetic();
    check_screen_same_bytes(v, "synthetic 45x38x53");
    volume_free(v);
}

/* The same (P, R) gives the same bytes: twice on 16 threads, and on 1. */
static void test_repeat_bit_for_bit(void **state)
{
    volume *v = test_load_brick("neghip_64x64x64_uint8.raw", 64, 64, 64, 1);
    volume *s = make_synthetic();
    assert_non_null(v);
    render_context *many = render_context_new(16), *one = render_context_new(1);
    uint8_t *a = test_image(IMG, IMG), *b = test_image(IMG, IMG), *c = test_image(IMG, IMG);
    static const int cases[][3] = {{2, 1, 0}, {3, 2, 0}, {4, 4, 1}, {4, 2, 0}};
    for (int vol = 0; vol < 2; vol++)
        for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++)
            for (int rep = 0; rep < 3; rep++) {
                const volume *x = vol ? s : v;
                render(many, x, cases[k][0], cases[k][1], cases[k][2], 0, a, NULL);
                render(many, x, cases[k][0], cases[k][1], cases[k][2], 0, b, NULL);
                render(one, x, cases[k][0], cases[k][1], cases[k][2], 0, c, NULL);
                assert_memory_equal(a, b, (size_t)IMG * IMG * 4);
                assert_memory_equal(a, c, (size_t)IMG * IMG * 4);
            }
    free(a);
    free(b);
    free(c);
    render_context_free(many);
    render_context_free(one);
    volume_free(v);
    volume_free(s);
}

/* ---- the final image on several threads --------------------------------------- */

typedef struct resample_task_arg {
    resample_buffers *b;
    render_barrier sync;
} resample_task_arg;

static void resample_task(void *arg, int thread, int nthreads)
{
    resample_task_arg *a = arg;
    resample_run(a->b, thread, nthreads, &a->sync);
}

/* Upsampling (r < 1), the same grid (r = 1) and box downsampling (r > 1)
 * on 2..5 threads give the bytes of the one-thread resampling, for windows
 * inside, overlapping and outside the image. */
static void test_resample_threads(void **state)
{
    enum { WW = 37, WH = 23, OW = 61, OH = 47 };
    float *win = malloc((size_t)WW * WH * 4 * sizeof *win);
    assert_non_null(win);
    unsigned seed = 7;
    for (int i = 0; i < WW * WH; i++) {
        float a = (float)((seed = seed * 1103515245u + 12345u) >> 16 & 0x7FFF) / 32767.0f;
        for (int c = 0; c < 3; c++)
            win[4 * i + c] = a * (float)((seed = seed * 1103515245u + 12345u) >> 16 & 0x7FFF) /
                             32767.0f;
        win[4 * i + 3] = a;
    }
    uint8_t *ref = malloc((size_t)OW * OH * 4), *par = malloc((size_t)OW * OH * 4);
    assert_true(ref && par);
    worker_pool *pool = worker_pool_new(5);
    assert_non_null(pool);
    pool_barrier sync;
    assert_int_equal(pool_barrier_init(&sync), 0);
    resample_buffers one, many;
    memset(&one, 0, sizeof one);
    memset(&many, 0, sizeof many);
    const double bg[3] = {0.2, 0.5, 0.9};
    static const double rs[] = {0.37, 0.5, 1.0, 1.6, 3.0};
    static const int org[][2] = {{4, 3}, {-9, -5}, {30, 20}, {200, 0}};
    int compared = 0;
    for (size_t ri = 0; ri < sizeof rs / sizeof rs[0]; ri++)
        for (size_t oi = 0; oi < sizeof org / sizeof org[0]; oi++)
            for (int T = 2; T <= 5; T++) {
                sp_err err;
                assert_int_equal(resample_to_output(&one, win, org[oi][0], org[oi][1], WW, WH,
                                                    rs[ri], OW, OH, bg, ref, &err),
                                 0);
                memset(par, 0xAB, (size_t)OW * OH * 4);
                int n = worker_pool_reserve(pool, T);
                assert_int_equal(n, T);
                assert_int_equal(resample_prepare(&many, win, org[oi][0], org[oi][1], WW, WH,
                                                  rs[ri], OW, OH, bg, par, n, &err),
                                 0);
                resample_task_arg a = {&many, pool_barrier_for_render(&sync)};
                worker_pool_run(pool, n, resample_task, &a);
                assert_memory_equal(ref, par, (size_t)OW * OH * 4);
                compared++;
            }
    /* a window that is not all background somewhere: the test sees pixels */
    int lit = 0;
    assert_int_equal(resample_to_output(&one, win, 4, 3, WW, WH, 0.5, OW, OH, bg, ref, NULL), 0);
    for (int i = 0; i < OW * OH; i++)
        lit += ref[4 * i + 3] != 0;
    assert_true(lit > OW * OH / 4);
    assert_int_equal(compared, 5 * 4 * 4);
    resample_free(&one);
    resample_free(&many);
    pool_barrier_destroy(&sync);
    worker_pool_free(pool);
    free(win);
    free(ref);
    free(par);
}

/* ---- the luminance sheet ------------------------------------------------------- */

/* A gray colour band splats into a luminance sheet (L, A per pixel); the
 * same colour table with a band that is not gray everywhere (an extra
 * point beyond the data's maximum, which no table entry reaches) splats
 * RGBA.  Both must give the same bytes, for P = 1 and P > 1, both kernels,
 * shading on and off. */
static void test_gray_sheet_same_bytes(void **state)
{
    volume *v = test_load_brick("neghip_64x64x64_uint8.raw", 64, 64, 64, 1);
    assert_non_null(v);
    render_context *ctx = render_context_new(4);
    uint8_t *a = test_image(IMG, IMG), *b = test_image(IMG, IMG);
    static const int cases[][2] = {{1, 1}, {2, 2}, {3, 1}};
    int compared = 0, differs_from_colour = 0;
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++)
        for (int kernel = KERNEL_GAUSS; kernel <= KERNEL_TENT; kernel += KERNEL_TENT)
            for (int shade = 0; shade <= 1; shade++)
                for (int view = 0; view < 2; view++) {
                    render_params p;
                    render_params_default(&p, v);
                    p.view.width = p.view.height = IMG;
                    p.decomp.workers = cases[c][0];
                    p.decomp.blocks_per_worker = cases[c][1];
                    p.method.kernel = kernel;
                    p.shade.on = shade;
                    p.view.azimuth = views[view][0];
                    p.view.elevation = views[view][1];
                    sp_err err;
                    assert_true(p.tf.ncolor >= 2 && p.tf.ncolor < TF_MAX_POINTS);
                    for (int k = 0; k < p.tf.ncolor; k++)
                        assert_true(p.tf.color[k].r == p.tf.color[k].g &&
                                    p.tf.color[k].g == p.tf.color[k].b);
                    assert_int_equal(render_frame(ctx, v, &p, a, NULL, &err), 0);
                    p.tf.color[p.tf.ncolor] = (tf_color_point){v->max + 1000.0f, 1.0f, 0.5f, 1.0f};
                    p.tf.ncolor++;
                    assert_int_equal(render_frame(ctx, v, &p, b, NULL, &err), 0);
                    assert_memory_equal(a, b, (size_t)IMG * IMG * 4);
                    /* and a band that is colour within the range looks different */
                    p.tf.color[p.tf.ncolor - 2].g = 0.2f;
                    assert_int_equal(render_frame(ctx, v, &p, b, NULL, &err), 0);
                    differs_from_colour += memcmp(a, b, (size_t)IMG * IMG * 4) != 0;
                    compared++;
                }
    assert_int_equal(compared, 3 * 2 * 2 * 2);
    assert_int_equal(differs_from_colour, compared);
    free(a);
    free(b);
    render_context_free(ctx);
    volume_free(v);
}

/* ---- balance ------------------------------------------------------------------ */

static double count_imbalance(const render_stats *st, int P)
{
    double sum = 0, max = 0;
    for (int w = 0; w < P; w++) {
        sum += (double)st->worker_splats[w];
        if ((double)st->worker_splats[w] > max)
            max = (double)st->worker_splats[w];
    }
    return sum > 0 ? 100.0 * (max / (sum / P) - 1.0) : 0.0;
}

static void check_balance(const char *file, const char *name, int expect_interleaved_worse)
{
    volume *v = test_load_brick(file, 64, 64, 64, 1);
    assert_non_null(v);
    render_context *ctx = render_context_new(16);
    uint8_t *img = test_image(IMG, IMG);
    double sum_bal = 0, sum_int = 0;
    int n = 0;
    print_message("%s: splat-count imbalance (max/mean - 1), balanced vs interleaved:\n", name);
    for (int R = 1; R <= 4; R *= 4)
        for (int P = 2; P <= 16; P++) {
            double worst_bal = 0, worst_int = 0;
            for (int view = 0; view < 2; view++) {
                render_stats st;
                render(ctx, v, P, R, ASSIGN_BALANCED, view, img, &st);
                uint64_t total = 0;
                for (int w = 0; w < P; w++)
                    total += st.worker_splats[w];
                assert_true(total == st.splats && st.splats > 0);
                double bal = count_imbalance(&st, P);
                render(ctx, v, P, R, ASSIGN_INTERLEAVED, view, img, &st);
                double inter = count_imbalance(&st, P);
                worst_bal = bal > worst_bal ? bal : worst_bal;
                worst_int = inter > worst_int ? inter : worst_int;
            }
            print_message("  P=%2d R=%d: balanced %5.1f%%  interleaved %6.1f%%\n", P, R, worst_bal,
                          worst_int);
            assert_true(worst_bal < 10.0);
            sum_bal += worst_bal;
            sum_int += worst_int;
            n++;
        }
    print_message("%s: mean imbalance balanced %.1f%%, interleaved %.1f%%\n", name, sum_bal / n,
                  sum_int / n);
    if (expect_interleaved_worse)
        assert_true(sum_int > 2 * sum_bal);
    free(img);
    render_context_free(ctx);
    volume_free(v);
}

static void test_balance_fuel(void **state) { check_balance("fuel_64x64x64_uint8.raw", "fuel", 1); }
static void test_balance_neghip(void **state)
{
    check_balance("neghip_64x64x64_uint8.raw", "neghip", 0);
}

/* ---- cancellation, statistics --------------------------------------------------- */

typedef struct cancel_arg {
    atomic_bool *flag;
    int delay_us;
} cancel_arg;

static void *cancel_later(void *argp)
{
    cancel_arg *a = argp;
    usleep((useconds_t)a->delay_us);
    atomic_store(a->flag, true);
    return NULL;
}

static void test_cancel(void **state)
{
    volume *v = make_synthetic();
    render_context *ctx = render_context_new(4);
    uint8_t *img = test_image(IMG, IMG);
    atomic_bool flag;
    render_params p;
    render_params_default(&p, v);
    p.view.width = p.view.height = IMG;
    p.cancel = &flag;
    sp_err err;
    for (int P = 1; P <= 3; P++) {
        p.decomp.workers = P;
        p.decomp.blocks_per_worker = 4;
        atomic_store(&flag, true);
        assert_int_equal(render_frame(ctx, v, &p, img, NULL, &err), RENDER_CANCELLED);
        atomic_store(&flag, false);
        assert_int_equal(render_frame(ctx, v, &p, img, NULL, &err), 0);
    }
    volume_free(v);
    /* Mid-frame: a 160^3 volume at 512x512 takes tens of ms; cancelled
     * after 2 ms it stops at the next block. */
    const int n = 160;
    v = volume_alloc(n, n, n);
    for (size_t i = 0; i < (size_t)n * n * n; i++) {
        v->value[i] = (float)(i % 7 == 0 ? 0 : (i * 2654435761u) % 255);
        v->valid[i] = 1;
    }
    volume_finish_stats(v);
    render_params_default(&p, v);
    p.cancel = &flag;
    p.decomp.workers = 2;
    p.decomp.blocks_per_worker = 16;
    atomic_store(&flag, false);
    uint8_t *big = test_image(p.view.width, p.view.height);
    /* warm: the classification and the voxel lists of both views */
    p.view.azimuth = 60;
    assert_int_equal(render_frame(ctx, v, &p, big, NULL, &err), 0);
    p.view.azimuth = 30;
    assert_int_equal(render_frame(ctx, v, &p, big, NULL, &err), 0);
    double t0 = now_ms();
    p.view.azimuth = 60;
    assert_int_equal(render_frame(ctx, v, &p, big, NULL, &err), 0);
    double full = now_ms() - t0;
    cancel_arg ca = {&flag, 2000};
    pthread_t th;
    assert_int_equal(pthread_create(&th, NULL, cancel_later, &ca), 0);
    t0 = now_ms();
    int rc = render_frame(ctx, v, &p, big, NULL, &err);
    double part = now_ms() - t0;
    pthread_join(th, NULL);
    print_message("full frame %.1f ms; cancelled after 2 ms: rc %d in %.1f ms\n", full, rc, part);
    if (full > 20) /* only meaningful when the frame is long enough */
        assert_int_equal(rc, RENDER_CANCELLED);
    free(big);
    free(img);
    render_context_free(ctx);
    volume_free(v);
}

static void test_table1_stats(void **state)
{
    volume *v = test_load_brick("neghip_64x64x64_uint8.raw", 64, 64, 64, 1);
    assert_non_null(v);
    render_context *ctx = render_context_new(3);
    uint8_t *img = test_image(IMG, IMG);
    for (int P = 1; P <= 5; P++) {
        render_stats st;
        render(ctx, v, P, 2, ASSIGN_BALANCED, 0, img, &st);
        assert_int_equal(st.workers, P);
        assert_true(st.blocks >= 1 && st.blocks <= 2 * P);
        assert_true(st.setup_ms >= 0 && st.splat_ms > 0 && st.local_composite_ms >= 0 &&
                    st.final_composite_ms > 0 && st.communication_ms >= 0);
        assert_true(st.splat_imbalance_pct >= 0 && st.final_imbalance_pct >= 0);
        assert_true(st.total_ms + 1e-6 >= st.setup_ms + st.final_composite_ms);
        uint64_t total = 0;
        for (int w = 0; w < P; w++)
            total += st.worker_splats[w];
        assert_true(total == st.splats);
        assert_true(fabs(st.splat_count_imbalance_pct - count_imbalance(&st, P)) < 1e-6);
        if (P > 1) {
            assert_int_equal(st.threads, P < 3 ? P : 3);
            assert_true(st.communication_bytes > 0); /* pieces to other tiles' owners */
        }
        print_message("P=%d: setup %.2f splat %.2f (imb %.1f%%, count %.1f%%) local %.2f final "
                      "%.2f (imb %.1f%%) comm %.3f ms %llu B\n",
                      P, st.setup_ms, st.splat_ms, st.splat_imbalance_pct,
                      st.splat_count_imbalance_pct, st.local_composite_ms, st.final_composite_ms,
                      st.final_imbalance_pct, st.communication_ms,
                      (unsigned long long)st.communication_bytes);
    }
    free(img);
    render_context_free(ctx);
    volume_free(v);
}

int main(int argc, char **argv)
{
    nc_reader_entry(argc, argv); /* a reader process started by the tests (nc_reader.h) */
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_transport_threads), cmocka_unit_test(test_tiles_cut_and_composite),
        cmocka_unit_test(test_counts_exact),      cmocka_unit_test(test_counts_from_parts),      cmocka_unit_test(test_counts_from_values),      cmocka_unit_test(test_plans),
        cmocka_unit_test(test_agree_neghip),      cmocka_unit_test(test_agree_fuel),
        cmocka_unit_test(test_agree_synthetic),   cmocka_unit_test(test_repeat_bit_for_bit),
        cmocka_unit_test(test_balance_fuel),      cmocka_unit_test(test_balance_neghip),
        cmocka_unit_test(test_cancel),            cmocka_unit_test(test_table1_stats),
        cmocka_unit_test(test_resample_threads),  cmocka_unit_test(test_gray_sheet_same_bytes),
        cmocka_unit_test(test_no_seams),          cmocka_unit_test(test_screen_bands),
        cmocka_unit_test(test_screen_feedback),
        cmocka_unit_test(test_screen_same_bytes),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
