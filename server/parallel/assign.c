#include "server/parallel/assign.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "server/render/params.h"
#include "shared/growbuf.h"

/* The summed-volume table stays under about a megabyte. */
#define SAT_MAX_ENTRIES (300 * 1000)

/* ---- counts ------------------------------------------------------------------ */

static inline size_t sat_at(const voxel_counts *vc, int x, int y, int z)
{
    return ((size_t)z * (vc->nc[1] + 1) + (size_t)y) * (vc->nc[0] + 1) + (size_t)x;
}

/* The cell side's shift of an n volume's table. */
static int sat_shift(const int n[3])
{
    int shift = 0;
    for (;; shift++) {
        size_t e = 1;
        for (int a = 0; a < 3; a++)
            e *= (size_t)(((n[a] + (1 << shift) - 1) >> shift) + 1);
        if (e <= SAT_MAX_ENTRIES || shift >= 12)
            return shift;
    }
}

/* Prefix sums of the table along x, then y, then z (cell counts at
 * sat[c + 1]). */
static void sat_prefix(voxel_counts *vc)
{
    const int X = vc->nc[0] + 1, Y = vc->nc[1] + 1, Z = vc->nc[2] + 1;
    for (int z = 1; z < Z; z++)
        for (int y = 1; y < Y; y++) {
            uint32_t *row = vc->sat + sat_at(vc, 0, y, z);
            for (int x = 1; x < X; x++)
                row[x] += row[x - 1];
        }
    for (int z = 1; z < Z; z++)
        for (int y = 1; y < Y; y++) {
            uint32_t *row = vc->sat + sat_at(vc, 0, y, z);
            const uint32_t *prev = vc->sat + sat_at(vc, 0, y - 1, z);
            for (int x = 1; x < X; x++)
                row[x] += prev[x];
        }
    for (int z = 1; z < Z; z++) {
        uint32_t *plane = vc->sat + sat_at(vc, 0, 0, z), *prev = vc->sat + sat_at(vc, 0, 0, z - 1);
        for (size_t i = 0; i < (size_t)X * Y; i++)
            plane[i] += prev[i];
    }
}

/* The table's cells and the rows' room for an n volume whose rows run
 * along sheet axis `axis` (row axis ax_row); the table zeroed. */
static int counts_shape(voxel_counts *vc, const int n[3], int axis, int ax_row, sp_err *err)
{
    const int shift = sat_shift(n);
    vc->shift = shift;
    size_t entries = 1;
    for (int a = 0; a < 3; a++) {
        vc->n[a] = n[a];
        vc->nc[a] = (n[a] + (1 << shift) - 1) >> shift;
        entries *= (size_t)vc->nc[a] + 1;
    }
    if (growbuf_fit(&vc->sat, &vc->cap, entries))
        return sp_fail(err, SP_INTERNAL, "out of memory for voxel counts");
    memset(vc->sat, 0, entries * sizeof *vc->sat);
    vc->axis = axis;
    vc->ax_row = ax_row;
    vc->nslice = n[axis];
    vc->nrow = n[ax_row];
    size_t nrows = (size_t)vc->nslice * (size_t)vc->nrow + 1;
    if (growbuf_fit(&vc->row_prefix, &vc->row_cap, nrows) ||
        growbuf_fit(&vc->row_cols, &vc->cols_cap, nrows))
        return sp_fail(err, SP_INTERNAL, "out of memory for voxel counts");
    return 0;
}

int voxel_counts_build(voxel_counts *vc, const splat_list *l, const int n[3], int clip_on,
                       const double clip_n[3], double clip_d, sp_err *err)
{
    int rc = counts_shape(vc, n, l->axis, l->ax_row, err);
    if (rc)
        return rc;
    const int shift = vc->shift;
    const size_t nrows = (size_t)l->nslice * (size_t)l->nrow + 1;
    /* Cell counts at sat[c + 1], from the list (slice, row, column order). */
    int p[3];
    uint64_t total = 0;
    for (int s = 0; s < l->nslice; s++)
        for (int r = 0; r < l->nrow; r++) {
            size_t base = ((size_t)s * l->nrow + r) * l->nchunk;
            size_t v0 = l->chunk_start[base], v1 = l->chunk_start[base + l->nchunk];
            uint16_t *cols = vc->row_cols[(size_t)s * l->nrow + r];
            vc->row_prefix[(size_t)s * l->nrow + r] = total;
            cols[0] = cols[1] = 0;
            if (v0 == v1)
                continue;
            p[l->axis] = s;
            p[l->ax_row] = r;
            uint64_t before = total;
            for (size_t i = v0; i < v1; i++) {
                p[l->ax_col] = l->vox[i].col;
                /* a little inclusive: counts bound the splats from above */
                if (clip_on &&
                    clip_n[0] * p[0] + clip_n[1] * p[1] + clip_n[2] * p[2] < clip_d - 1e-6)
                    continue;
                int cx = (p[0] >> shift) + 1, cy = (p[1] >> shift) + 1, cz = (p[2] >> shift) + 1;
                vc->sat[sat_at(vc, cx, cy, cz)]++;
                if (total++ == before)
                    cols[0] = l->vox[i].col;
                cols[1] = l->vox[i].col; /* columns increase along a row */
            }
        }
    vc->total = total;
    vc->row_prefix[nrows - 1] = total;
    sat_prefix(vc);
    return 0;
}

/* ---- parts of the counts ------------------------------------------------------- */

int voxel_parts_init(voxel_parts *vp, const int n[3], int axis, sp_err *err)
{
    memset(vp, 0, sizeof *vp);
    vp->shift = sat_shift(n);
    vp->ncells = 1;
    for (int a = 0; a < 3; a++) {
        vp->n[a] = n[a];
        vp->nc[a] = (n[a] + (1 << vp->shift) - 1) >> vp->shift;
        vp->ncells *= (size_t)vp->nc[a];
    }
    vp->axis = axis;
    int col;
    splat_list_axes(axis, &vp->ax_row, &col);
    vp->nslice = n[axis];
    vp->nrow = n[vp->ax_row];
    vp->nrows = (size_t)vp->nslice * (size_t)vp->nrow;
    /* one MPI count (an int) covers the whole message */
    if (vp->ncells + vp->nrows > (size_t)INT32_MAX)
        return sp_fail(err, SP_TOO_LARGE, "voxel counts of %zu entries: too many to gather",
                       vp->ncells + vp->nrows);
    vp->data = calloc(vp->ncells + vp->nrows + 1, sizeof *vp->data);
    if (!vp->data)
        return sp_fail(err, SP_INTERNAL, "out of memory for voxel counts");
    return 0;
}

/* Voxel p into its cell and its row, unless the clip drops it (the same
 * test as voxel_counts_build's). */
static inline void part_add(voxel_parts *vp, const int p[3], int clip_on, const double clip_n[3],
                            double clip_d)
{
    if (clip_on && clip_n[0] * p[0] + clip_n[1] * p[1] + clip_n[2] * p[2] < clip_d - 1e-6)
        return;
    const int shift = vp->shift;
    const size_t c = ((size_t)(p[2] >> shift) * vp->nc[1] + (size_t)(p[1] >> shift)) * vp->nc[0] +
                     (size_t)(p[0] >> shift);
    vp->data[c]++;
    vp->data[vp->ncells + (size_t)p[vp->axis] * vp->nrow + p[vp->ax_row]]++;
}

void voxel_parts_add_list(voxel_parts *vp, const splat_list *l, const int *whole_slice,
                          int own_axis, int own_lo, int own_hi, int clip_on,
                          const double clip_n[3], double clip_d)
{
    int p[3];
    for (int s = 0; s < l->nslice; s++) {
        p[l->axis] = whole_slice ? whole_slice[s] : s;
        for (int r = 0; r < l->nrow; r++) {
            size_t base = ((size_t)s * l->nrow + r) * l->nchunk;
            size_t v0 = l->chunk_start[base], v1 = l->chunk_start[base + l->nchunk];
            p[l->ax_row] = r;
            for (size_t i = v0; i < v1; i++) {
                p[l->ax_col] = l->vox[i].col;
                if (p[own_axis] < own_lo || p[own_axis] >= own_hi)
                    continue;
                part_add(vp, p, clip_on, clip_n, clip_d);
            }
        }
    }
}

void voxel_parts_add_values(voxel_parts *vp, const volume *v, const cls_range *r,
                            const uint8_t keep[CLS_LUT_SIZE], int own_lo, int own_hi, int clip_on,
                            const double clip_n[3], double clip_d)
{
    int p[3];
    for (int k = 0; k < v->nz; k++) {
        p[2] = v->sub ? v->sub_slices[k] : k;
        if (p[2] < own_lo || p[2] >= own_hi)
            continue;
        size_t i = (size_t)k * v->nx * v->ny;
        for (p[1] = 0; p[1] < v->ny; p[1]++)
            for (p[0] = 0; p[0] < v->nx; p[0]++, i++) {
                if (!v->valid[i] || !isfinite(v->value[i]) || !keep[cls_index(r, v->value[i])])
                    continue;
                part_add(vp, p, clip_on, clip_n, clip_d);
            }
    }
}

int voxel_counts_from_parts(voxel_counts *vc, const voxel_parts *vp, sp_err *err)
{
    int rc = counts_shape(vc, vp->n, vp->axis, vp->ax_row, err);
    if (rc)
        return rc;
    const uint32_t *cells = vp->data, *rows = vp->data + vp->ncells;
    for (int z = 0; z < vp->nc[2]; z++)
        for (int y = 0; y < vp->nc[1]; y++)
            for (int x = 0; x < vp->nc[0]; x++)
                vc->sat[sat_at(vc, x + 1, y + 1, z + 1)] =
                    cells[((size_t)z * vp->nc[1] + y) * vp->nc[0] + x];
    uint64_t total = 0;
    for (size_t i = 0; i < vp->nrows; i++) {
        vc->row_prefix[i] = total;
        vc->row_cols[i][0] = vc->row_cols[i][1] = 0; /* not known from counts */
        total += rows[i];
    }
    vc->row_prefix[vp->nrows] = total;
    vc->total = total;
    sat_prefix(vc);
    return 0;
}

void voxel_parts_free(voxel_parts *vp)
{
    free(vp->data);
    memset(vp, 0, sizeof *vp);
}

void voxel_counts_free(voxel_counts *vc)
{
    free(vc->sat);
    free(vc->row_prefix);
    free(vc->row_cols);
    memset(vc, 0, sizeof *vc);
}

/* Count of the cell box [c0, c1). */
static uint64_t cell_box(const voxel_counts *vc, const int c0[3], const int c1[3])
{
    if (c1[0] <= c0[0] || c1[1] <= c0[1] || c1[2] <= c0[2])
        return 0;
    /* inclusion-exclusion over the eight corners */
    const uint32_t *t = vc->sat;
    int64_t s = (int64_t)t[sat_at(vc, c1[0], c1[1], c1[2])] - t[sat_at(vc, c0[0], c1[1], c1[2])] -
                t[sat_at(vc, c1[0], c0[1], c1[2])] - t[sat_at(vc, c1[0], c1[1], c0[2])] +
                t[sat_at(vc, c0[0], c0[1], c1[2])] + t[sat_at(vc, c0[0], c1[1], c0[2])] +
                t[sat_at(vc, c1[0], c0[1], c0[2])] - t[sat_at(vc, c0[0], c0[1], c0[2])];
    return s > 0 ? (uint64_t)s : 0;
}

uint64_t voxel_counts_box(const voxel_counts *vc, const int lo[3], const int hi[3])
{
    int c0[3], c1[3];
    for (int a = 0; a < 3; a++) {
        int l = lo[a] < 0 ? 0 : lo[a], h = hi[a] > vc->n[a] ? vc->n[a] : hi[a];
        if (h <= l)
            return 0;
        c0[a] = l >> vc->shift;                                  /* down */
        c1[a] = (h + (1 << vc->shift) - 1) >> vc->shift;         /* up */
    }
    return cell_box(vc, c0, c1);
}

/* ---- plans ------------------------------------------------------------------- */

void assign_plan_free(block_plan *plan)
{
    free(plan->lo);
    free(plan->hi);
    free(plan->count);
    free(plan->worker);
    free(plan->load);
    free(plan->row0);
    free(plan->row1);
    free(plan->grid_tmp);
    memset(plan, 0, sizeof *plan);
}

int assign_plan_reserve(block_plan *plan, int nblocks, int nworkers, sp_err *err)
{
    if (nblocks > plan->cap) {
        free(plan->lo);
        free(plan->hi);
        free(plan->count);
        free(plan->worker);
        free(plan->row0);
        free(plan->row1);
        free(plan->grid_tmp);
        plan->lo = malloc((size_t)nblocks * sizeof *plan->lo);
        plan->hi = malloc((size_t)nblocks * sizeof *plan->hi);
        plan->count = malloc((size_t)nblocks * sizeof *plan->count);
        plan->worker = malloc((size_t)nblocks * sizeof *plan->worker);
        plan->row0 = malloc((size_t)nblocks * sizeof *plan->row0);
        plan->row1 = malloc((size_t)nblocks * sizeof *plan->row1);
        plan->grid_tmp = calloc((size_t)nblocks, sizeof *plan->grid_tmp);
        plan->cap = nblocks;
        if (!plan->lo || !plan->hi || !plan->count || !plan->worker || !plan->row0 || !plan->row1 ||
            !plan->grid_tmp) {
            assign_plan_free(plan);
            return sp_fail(err, SP_INTERNAL, "out of memory for the block plan");
        }
    }
    free(plan->load);
    plan->load = calloc((size_t)nworkers, sizeof *plan->load);
    if (!plan->load) {
        assign_plan_free(plan);
        return sp_fail(err, SP_INTERNAL, "out of memory for the block plan");
    }
    return 0;
}

/* The first unit e in [u, U] with prefix[e] - prefix[u] > limit, minus
 * one: the end of the longest run from u whose count is at most limit. */
static size_t run_end(const uint64_t *prefix, size_t u, size_t U, uint64_t limit)
{
    size_t a = u, b = U; /* prefix[a] - prefix[u] <= limit */
    while (a < b) {
        size_t m = a + (b - a + 1) / 2;
        if (prefix[m] - prefix[u] <= limit)
            a = m;
        else
            b = m - 1;
    }
    return a;
}

/* Whether units [0, U) cut into consecutive runs of count <= limit fit in
 * m runs (each run at least one unit). */
static int runs_fit(const uint64_t *prefix, size_t U, int m, uint64_t limit)
{
    size_t u = 0;
    for (int k = 0; k < m && u < U; k++) {
        size_t e = run_end(prefix, u, U, limit);
        if (e == u)
            return 0; /* one unit over the limit */
        u = e;
    }
    return u >= U;
}

/* BALANCED slabs: the rows of the volume in list order (the units) cut
 * into m consecutive runs whose largest count is the smallest possible
 * (binary search on that count, each step a greedy pass of binary
 * searches on the prefix counts).  Whole slices as units were measured
 * too coarse (fuel P = 5: 17% imbalance; a slice holds several percent of
 * the voxels), and recursive halving adds up its errors.  Returns the
 * number of slabs. */
static int balanced_slabs(block_plan *plan, const voxel_counts *vc, int m)
{
    const int axis = vc->axis, nrow = vc->nrow;
    const size_t U = (size_t)vc->nslice * (size_t)nrow;
    const uint64_t *prefix = vc->row_prefix;
    if ((size_t)m > U)
        m = (int)U;
    uint64_t lo = 0, hi = vc->total;
    for (size_t u = 0; u < U; u++)
        lo = prefix[u + 1] - prefix[u] > lo ? prefix[u + 1] - prefix[u] : lo;
    while (lo < hi) {
        uint64_t mid = lo + (hi - lo) / 2;
        if (runs_fit(prefix, U, m, mid))
            hi = mid;
        else
            lo = mid + 1;
    }
    /* Exactly m runs of at most lo: each as long as it may be, but leaving
     * one unit for each run still to make. */
    size_t u = 0;
    for (int k = 0; k < m; k++) {
        size_t e = k == m - 1 ? U : run_end(prefix, u, U, lo);
        size_t cap = U - (size_t)(m - 1 - k);
        if (e > cap)
            e = cap;
        if (e <= u)
            e = u + 1;
        for (int a = 0; a < 3; a++) {
            plan->lo[k][a] = 0;
            plan->hi[k][a] = vc->n[a];
        }
        plan->lo[k][axis] = (int)(u / nrow);
        plan->hi[k][axis] = (int)((e - 1) / nrow) + 1;
        plan->row0[k] = (int)(u % nrow);
        plan->row1[k] = (int)((e - 1) % nrow) + 1;
        plan->count[k] = prefix[e] - prefix[u];
        u = e;
    }
    return m;
}

/* Greedy largest first (Graham 1969, LPT): each block in order of
 * decreasing count goes to the worker with the smallest load so far.
 * Ties go to the lower index, so plans repeat. */
static void assign_lpt(block_plan *plan)
{
    int n = plan->nblocks;
    int *idx = (int *)(void *)plan->grid_tmp; /* scratch: n ints fit in n render_blocks */
    for (int i = 0; i < n; i++)
        idx[i] = i;
    /* insertion sort by count, descending (n is small) */
    for (int i = 1; i < n; i++) {
        int k = idx[i], j = i - 1;
        while (j >= 0 && plan->count[idx[j]] < plan->count[k]) {
            idx[j + 1] = idx[j];
            j--;
        }
        idx[j + 1] = k;
    }
    for (int i = 0; i < n; i++) {
        int b = idx[i], best = 0;
        for (int w = 1; w < plan->nworkers; w++)
            if (plan->load[w] < plan->load[best])
                best = w;
        plan->worker[b] = best;
        plan->load[best] += plan->count[b];
    }
}

/* INTERLEAVED's layout: min(want, n[axis]) slabs of whole sheets of
 * (nearly) equal thickness along axis, written to blocks (room for
 * `want`).  Returns the number written (>= 1). */
static int uniform_slabs(const int n[3], int axis, int want, render_block *blocks)
{
    /* Slabs: every block spans the whole volume across the sheets and a
     * run of whole sheets along the sheet axis (splat.h: why). */
    int ns = n[axis] > 0 ? n[axis] : 1;
    if (want < 1)
        want = 1;
    if (want > ns)
        want = ns;
    for (int k = 0; k < want; k++) {
        render_block *b = &blocks[k];
        for (int a = 0; a < 3; a++) {
            b->lo[a] = 0;
            b->hi[a] = n[a];
        }
        b->lo[axis] = (int)((long)ns * k / want);
        b->hi[axis] = (int)((long)ns * (k + 1) / want);
        int ar, ac;
        splat_list_axes(axis, &ar, &ac);
        b->row0 = 0;
        b->row1 = n[ar];
    }
    return want;
}

int assign_plan(block_plan *plan, const voxel_counts *vc, int mode, int nworkers, int nblocks,
                sp_err *err)
{
    if (nworkers < 1)
        nworkers = 1;
    if (nblocks < 1)
        nblocks = 1;
    if (nblocks > ASSIGN_MAX_BLOCKS)
        nblocks = ASSIGN_MAX_BLOCKS;
    int rc = assign_plan_reserve(plan, nblocks, nworkers, err);
    if (rc)
        return rc;
    const int axis = vc->axis;
    plan->mode = mode;
    plan->axis = axis;
    plan->ax_row = vc->ax_row;
    plan->nworkers = nworkers;
    plan->nblocks = 0;
    if (mode == ASSIGN_SCREEN) {
        /* Every block is the whole volume (its band is cut per frame);
         * each counts as a 1 / nblocks share, dealt round robin so that
         * with R > 1 a worker's bands are spread over the image and the
         * estimate's errors average out. */
        for (int k = 0; k < nblocks; k++) {
            for (int a = 0; a < 3; a++) {
                plan->lo[k][a] = 0;
                plan->hi[k][a] = vc->n[a];
            }
            plan->row0[k] = 0;
            plan->row1[k] = vc->n[vc->ax_row];
            plan->count[k] = vc->total;
            plan->worker[k] = k % nworkers;
            plan->load[k % nworkers] += vc->total / (uint64_t)nblocks;
        }
        plan->nblocks = nblocks;
        return 0;
    }
    if (mode == ASSIGN_INTERLEAVED) {
        int nb = uniform_slabs(vc->n, axis, nblocks, plan->grid_tmp);
        for (int k = 0; k < nb; k++) {
            memcpy(plan->lo[k], plan->grid_tmp[k].lo, sizeof plan->lo[0]);
            memcpy(plan->hi[k], plan->grid_tmp[k].hi, sizeof plan->hi[0]);
            plan->row0[k] = plan->grid_tmp[k].row0;
            plan->row1[k] = plan->grid_tmp[k].row1;
            plan->count[k] = voxel_counts_box(vc, plan->lo[k], plan->hi[k]);
            plan->worker[k] = k % nworkers;
            plan->load[k % nworkers] += plan->count[k];
        }
        plan->nblocks = nb;
        return 0;
    }
    plan->nblocks = balanced_slabs(plan, vc, nblocks);
    assign_lpt(plan);
    return 0;
}

/* ---- bands of image rows --------------------------------------------------------- */

/* Row i's estimate times its factor (weight NULL: 1). */
static inline double weighted(const double *hist, const double *weight, int i)
{
    return weight ? hist[i] * weight[i] : hist[i];
}

void assign_screen_bands(const voxel_counts *vc, const double org[2], const double step[3][2],
                         int y0, int y1, int nb, const double *weight, double *hist, int *cut)
{
    const int H = y1 - y0 > 0 ? y1 - y0 : 0;
    memset(hist, 0, ((size_t)H + 1) * sizeof *hist);
    const int a = vc->axis;
    int ar, ac;
    splat_list_axes(a, &ar, &ac);
    /* a difference array: rows [ia, ib] get the row's count / (ib - ia + 1)
     * each.  The row prefix counts and column ends are read in order
     * (12 bytes a row), not the list (two random reads a row: 1.4 ms of
     * set-up for walnut, 3-7.5 ms at 256^3; docs/measurements.md). */
    const uint64_t *prefix = vc->row_prefix;
    for (int s = 0; s < vc->nslice && H > 0; s++) {
        const double ys = org[1] + s * step[a][1] - y0;
        for (int r = 0; r < vc->nrow; r++) {
            size_t u = (size_t)s * vc->nrow + r;
            uint64_t c = prefix[u + 1] - prefix[u];
            if (!c)
                continue;
            double y = ys + r * step[ar][1];
            double ya = y + vc->row_cols[u][0] * step[ac][1], yb = y + vc->row_cols[u][1] * step[ac][1];
            if (ya > yb) {
                double t = ya;
                ya = yb;
                yb = t;
            }
            if (!(yb >= 0 && ya < H)) /* off the box (also NaN) */
                continue;
            int ia = ya > 0 ? (int)ya : 0, ib = yb < H - 1 ? (int)yb : H - 1;
            double share = (double)c / (ib - ia + 1);
            hist[ia] += share;
            hist[ib + 1] -= share;
        }
    }
    double total = 0;
    for (int i = 0; i < H; i++) {
        if (i > 0)
            hist[i] += hist[i - 1];
    }
    for (int i = 0; i < H; i++) {
        if (hist[i] < 0) /* rounding */
            hist[i] = 0;
        total += weighted(hist, weight, i);
    }
    /* cut k: the first row at which the rows before it hold k / nb of the
     * (weighted) work (an empty estimate: equal bands) */
    cut[0] = y0;
    double sum = 0;
    int i = 0;
    for (int k = 1; k < nb; k++) {
        if (total > 0) {
            double want = total * k / nb;
            while (i < H && sum + weighted(hist, weight, i) <= want) {
                sum += weighted(hist, weight, i);
                i++;
            }
            cut[k] = y0 + i;
        } else {
            cut[k] = y0 + (int)((long)H * k / nb);
        }
        if (cut[k] < cut[k - 1])
            cut[k] = cut[k - 1];
    }
    cut[nb] = y0 + H;
}

/* ---- what the last bands measured ---------------------------------------------- */

/* A factor moves at most this much a frame and stays within its bounds:
 * one frame's measurement (another client's turn in a band's time, a
 * view that changed much) cannot throw the next cut far off. */
#define SCREEN_STEP_MAX 2.0
#define SCREEN_W_MIN 0.125
#define SCREEN_W_MAX 8.0

void screen_memory_free(screen_memory *m)
{
    free(m->w);
    memset(m, 0, sizeof *m);
}

static int same_screen_key(const screen_key *a, const screen_key *b)
{
    return a->list == b->list && a->vox == b->vox && a->count == b->count && a->axis == b->axis &&
           a->nworkers == b->nworkers && a->nbands == b->nbands && a->buf_w == b->buf_w &&
           a->buf_h == b->buf_h;
}

int screen_memory_weights(const screen_memory *m, const screen_key *key, int y0, int y1,
                          double *weight)
{
    int any = 0;
    const int ok = m->valid && same_screen_key(&m->key, key);
    for (int y = y0; y < y1; y++) {
        int in = ok && y >= m->y0 && y < m->y1;
        weight[y - y0] = in ? m->w[y - m->y0] : 1.0;
        any |= in;
    }
    return any;
}

int screen_memory_learn(screen_memory *m, const screen_key *key, int y0, int y1,
                        const double *hist, const double *weight, const int *cut, int nb,
                        const double *work)
{
    const int H = y1 - y0;
    m->valid = 0;
    if (H <= 0 || nb < 2)
        return 0;
    if (nb > ASSIGN_MAX_BLOCKS)
        return -1;
    if (growbuf_fit(&m->w, &m->w_cap, (size_t)H))
        return -1;
    double est[ASSIGN_MAX_BLOCKS], est_all = 0, work_all = 0;
    for (int k = 0; k < nb; k++) {
        work_all += work[k] > 0 ? work[k] : 0;
        est[k] = 0;
        for (int y = cut[k]; y < cut[k + 1]; y++)
            est[k] += weighted(hist, weight, y - y0);
        est_all += est[k];
    }
    for (int k = 0; k < nb; k++) {
        /* measured share over estimated share; a band without an
         * estimate (or no measurement at all) keeps its factors */
        double f = est[k] > 0 && est_all > 0 && work_all > 0
                       ? ((work[k] > 0 ? work[k] : 0) / work_all) / (est[k] / est_all)
                       : 1.0;
        f = f > SCREEN_STEP_MAX ? SCREEN_STEP_MAX : f < 1 / SCREEN_STEP_MAX ? 1 / SCREEN_STEP_MAX : f;
        for (int y = cut[k]; y < cut[k + 1]; y++) {
            double w = weight[y - y0] * f;
            m->w[y - y0] = w > SCREEN_W_MAX ? SCREEN_W_MAX : w < SCREEN_W_MIN ? SCREEN_W_MIN : w;
        }
    }
    m->key = *key;
    m->y0 = y0;
    m->y1 = y1;
    m->valid = 1;
    return 0;
}

/* ---- visibility ---------------------------------------------------------------- */

void assign_visibility_order(const block_plan *plan, const double depth_step[3], int *order)
{
    /* Slabs follow each other along the axis in plan order: the high side
     * is in front when the depth grows along it.  (Blocks that share a
     * sheet are next to each other either way: their partial sheets are
     * added.) */
    const int n = plan->nblocks, low_first = !(depth_step[plan->axis] > 0);
    for (int b = 0; b < n; b++)
        order[b] = low_first ? b : n - 1 - b;
}

double assign_imbalance_pct(const uint64_t *load, int n)
{
    if (n < 1)
        return 0;
    uint64_t max = 0;
    double sum = 0;
    for (int i = 0; i < n; i++) {
        sum += (double)load[i];
        if (load[i] > max)
            max = load[i];
    }
    double mean = sum / n;
    return mean > 0 ? 100.0 * ((double)max / mean - 1.0) : 0.0;
}
