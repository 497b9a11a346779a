/* A dataset's metadata as one message (contract in ds_meta.h).
 *
 * Layout: a magic word, then the fields in a fixed order; numbers in
 * native order and width, texts as a u32 length and that many bytes (no
 * NUL), arrays as a u64 count and the elements. */
#include "server/data/ds_meta.h"

#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "server/data/cf_axes.h"
#include "server/data/nc_attr_text.h"

#define META_MAGIC 0x6d657461u /* "meta" */
/* As format_netcdf.c bounds a file's header. */
#define MAX_DIMS 16384
#define MAX_VARS 16384

/* ============================================================== encoding */

typedef struct out {
    unsigned char *p;
    size_t len, cap;
    bool failed;
} out;

static void put(out *o, const void *src, size_t n)
{
    if (o->failed || n == 0)
        return;
    if (o->cap - o->len < n) {
        size_t cap = o->cap ? o->cap : 4096;
        while (cap - o->len < n) {
            if (cap > DS_META_MAX_BYTES) {
                o->failed = true;
                return;
            }
            cap *= 2;
        }
        unsigned char *q = realloc(o->p, cap);
        if (!q) {
            o->failed = true;
            return;
        }
        o->p = q;
        o->cap = cap;
    }
    memcpy(o->p + o->len, src, n);
    o->len += n;
}

static void put_u8(out *o, bool v)
{
    uint8_t b = v ? 1 : 0;
    put(o, &b, 1);
}

static void put_i32(out *o, int v)
{
    int32_t x = v;
    put(o, &x, sizeof x);
}

static void put_u64(out *o, uint64_t v)
{
    put(o, &v, sizeof v);
}

static void put_f64(out *o, double v)
{
    put(o, &v, sizeof v);
}

static void put_text(out *o, const char *s)
{
    size_t n = s ? strlen(s) : 0;
    uint32_t n32 = (uint32_t)n;
    put(o, &n32, sizeof n32);
    put(o, s, n);
}

static void put_attrs(out *o, const ds_attr *a, int n)
{
    put_u64(o, (uint64_t)n);
    for (int i = 0; i < n; i++) {
        put_text(o, a[i].name);
        put_text(o, a[i].value);
    }
}

int ds_meta_encode(const dataset *ds, unsigned char **buf, size_t *len)
{
    out o = {0};
    uint32_t magic = META_MAGIC;
    put(&o, &magic, sizeof magic);
    put_text(&o, ds->format);
    put_u64(&o, (uint64_t)ds->ndims);
    for (int i = 0; i < ds->ndims; i++) {
        const ds_dim *d = &ds->dims[i];
        put_text(&o, d->name);
        put_u64(&o, d->len);
        put_u8(&o, d->unlimited);
        put_f64(&o, ds->dim_step ? ds->dim_step[i] : 0);
        const cf_axis *a = ds->dim_axis ? &ds->dim_axis[i] : NULL;
        put_i32(&o, a ? a->kind : CF_AXIS_NONE);
        put_i32(&o, a ? a->dir : 0);
        put_i32(&o, a ? a->up : 0);
        put_f64(&o, a ? a->first : 0);
        put_f64(&o, a ? a->last : 0);
        put_u64(&o, a && a->values ? a->n : 0);
        if (a && a->values)
            put(&o, a->values, a->n * sizeof *a->values);
        put_text(&o, a ? a->units : "");
    }
    put_u64(&o, (uint64_t)ds->nvars);
    for (int v = 0; v < ds->nvars; v++) {
        const ds_var *dv = &ds->vars[v];
        put_text(&o, dv->name);
        put_i32(&o, dv->varid);
        put_text(&o, dv->type_name);
        put_i32(&o, dv->ndims);
        for (int p = 0; p < dv->ndims; p++)
            put_i32(&o, dv->dimids[p]);
        put_text(&o, dv->units);
        put_text(&o, dv->long_name);
        put_attrs(&o, dv->attrs, dv->nattrs);
        put_u8(&o, dv->renderable);
        put_i32(&o, dv->time_pos);
        for (int k = 0; k < 3; k++)
            put_i32(&o, dv->axis_pos[k]);
        put_i32(&o, dv->nextra);
        put_u64(&o, dv->nx);
        put_u64(&o, dv->ny);
        put_u64(&o, dv->nz);
        put_u64(&o, dv->nt);
    }
    put_attrs(&o, ds->gattrs, ds->ngattrs);
    put_i32(&o, ds->time_dim);
    put_u64(&o, ds->nt);
    size_t nvalues = ds->time_values ? (ds->nt ? ds->nt : 1) : 0;
    put_u64(&o, nvalues);
    if (nvalues)
        put(&o, ds->time_values, nvalues * sizeof *ds->time_values);
    put_u8(&o, ds->time_labels != NULL);
    for (size_t i = 0; ds->time_labels && i < ds->nt; i++)
        put_text(&o, ds->time_labels[i]);
    put_text(&o, ds->time_units);
    put_text(&o, ds->time_calendar);
    const time_ref *r = &ds->time_ref;
    put_u8(&o, r->ok);
    put_i32(&o, (int)r->cal);
    put_u64(&o, (uint64_t)r->y);
    put_i32(&o, r->m);
    put_i32(&o, r->d);
    put_u64(&o, (uint64_t)r->ref_ms);
    put_f64(&o, r->scale_s);
    put_text(&o, r->why);
    if (o.failed) {
        free(o.p);
        return -1;
    }
    *buf = o.p;
    *len = o.len;
    return 0;
}

/* ============================================================== decoding */

typedef struct in {
    const unsigned char *p;
    size_t left;
    const char *bad; /* the first thing found wrong, NULL while all is well */
} in;

static bool take(in *c, void *dst, size_t n, const char *what)
{
    if (c->bad)
        return false;
    if (n == 0)
        return true;
    if (c->left < n) {
        c->bad = what;
        return false;
    }
    memcpy(dst, c->p, n);
    c->p += n;
    c->left -= n;
    return true;
}

static bool get_u8(in *c, const char *what)
{
    uint8_t b = 0;
    if (take(c, &b, 1, what) && b > 1)
        c->bad = what;
    return b == 1;
}

static int get_i32(in *c, const char *what)
{
    int32_t x = 0;
    take(c, &x, sizeof x, what);
    return x;
}

static uint64_t get_u64(in *c, const char *what)
{
    uint64_t x = 0;
    take(c, &x, sizeof x, what);
    return x;
}

static double get_f64(in *c, const char *what)
{
    double x = 0;
    take(c, &x, sizeof x, what);
    return x;
}

/* A count of elements of at least min_bytes each, so no more than the
 * message can hold, and at most max. */
static size_t get_count(in *c, size_t min_bytes, uint64_t max, const char *what)
{
    uint64_t n = get_u64(c, what);
    if (!c->bad && (n > max || n > c->left / min_bytes))
        c->bad = what;
    return c->bad ? 0 : (size_t)n;
}

/* A text into dst[cap]: it must fit, NUL-free. */
static void get_text(in *c, char *dst, size_t cap, const char *what)
{
    uint32_t n = 0;
    dst[0] = '\0';
    if (!take(c, &n, sizeof n, what))
        return;
    if (n >= cap || n > c->left || memchr(c->p, '\0', n)) {
        c->bad = what;
        return;
    }
    take(c, dst, n, what);
    dst[n] = '\0';
}

/* A text of any length (attribute names and values, labels), malloc'ed;
 * NULL with c->bad set on failure (*oom for a failed allocation). */
static char *get_text_dup(in *c, bool *oom, const char *what)
{
    uint32_t n = 0;
    if (!take(c, &n, sizeof n, what))
        return NULL;
    if (n > c->left || memchr(c->p, '\0', n)) {
        c->bad = what;
        return NULL;
    }
    char *s = malloc((size_t)n + 1);
    if (!s) {
        *oom = true;
        c->bad = "out of memory";
        return NULL;
    }
    take(c, s, n, what);
    s[n] = '\0';
    return s;
}

static void get_attrs(in *c, ds_attr **out_attrs, int *out_n, bool *oom, const char *what)
{
    size_t n = get_count(c, 8, INT32_MAX, what);
    if (c->bad)
        return;
    ds_attr *a = calloc(n ? n : 1, sizeof *a);
    if (!a) {
        *oom = true;
        c->bad = "out of memory";
        return;
    }
    *out_attrs = a;
    for (size_t i = 0; i < n && !c->bad; i++) {
        a[i].name = get_text_dup(c, oom, what);
        a[i].value = get_text_dup(c, oom, what);
        *out_n = (int)i + 1;
    }
}

/* Whether position p is a valid index of a variable with nd dimensions,
 * or -1 where allowed. */
static bool pos_ok(int p, int nd, bool none_ok)
{
    return (none_ok && p == -1) || (p >= 0 && p < nd);
}

/* The variable's indices and sizes agree with the dimensions (what the
 * loaders and renderers index with). */
static const char *check_var(const dataset *ds, const ds_var *v)
{
    if (v->ndims < 0 || v->ndims > 16)
        return "a variable's dimension count";
    for (int p = 0; p < v->ndims; p++)
        if (v->dimids[p] < 0 || v->dimids[p] >= ds->ndims)
            return "a variable's dimension";
    if (!pos_ok(v->time_pos, v->ndims, true) || (v->time_pos >= 0 && v->dimids[v->time_pos] != ds->time_dim))
        return "a variable's time position";
    size_t want_nt = v->time_pos >= 0 ? ds->dims[v->dimids[v->time_pos]].len : 1;
    if (v->nt != want_nt)
        return "a variable's step count";
    const size_t *n[3] = {&v->nx, &v->ny, &v->nz};
    for (int k = 0; k < 3; k++) {
        int p = v->axis_pos[k];
        if (!pos_ok(p, v->ndims, true) || (p >= 0 && p == v->time_pos))
            return "a variable's axis position";
        for (int j = 0; j < k; j++)
            if (p >= 0 && p == v->axis_pos[j])
                return "a variable's axis position";
        if (*n[k] != (p >= 0 ? ds->dims[v->dimids[p]].len : 1))
            return "a variable's size";
    }
    if (v->nextra < 0 || v->nextra > v->ndims)
        return "a variable's extra dimensions";
    if (v->renderable && (v->axis_pos[0] < 0 || v->axis_pos[1] < 0 || v->axis_pos[2] < 0 || v->nt == 0))
        return "a renderable variable's axes";
    return NULL;
}

static int decode(dataset *ds, in *c, bool *oom)
{
    uint32_t magic = 0;
    if (take(c, &magic, sizeof magic, "its first word") && magic != META_MAGIC)
        c->bad = "its first word";
    get_text(c, ds->format, sizeof ds->format, "the format");

    size_t ndims = get_count(c, 8, MAX_DIMS, "the dimension count");
    if (c->bad)
        return -1;
    ds->dims = calloc(ndims ? ndims : 1, sizeof *ds->dims);
    ds->dim_step = calloc(ndims ? ndims : 1, sizeof *ds->dim_step);
    ds->dim_axis = calloc(ndims ? ndims : 1, sizeof *ds->dim_axis);
    if (!ds->dims || !ds->dim_step || !ds->dim_axis) {
        *oom = true;
        return -1;
    }
    for (size_t i = 0; i < ndims && !c->bad; i++) {
        ds_dim *d = &ds->dims[i];
        get_text(c, d->name, sizeof d->name, "a dimension's name");
        d->len = get_u64(c, "a dimension's length");
        d->unlimited = get_u8(c, "a dimension's unlimited flag");
        ds->dim_step[i] = get_f64(c, "a dimension's step");
        if (!(ds->dim_step[i] >= 0) || !isfinite(ds->dim_step[i]))
            c->bad = "a dimension's step";
        cf_axis *a = &ds->dim_axis[i];
        a->kind = get_i32(c, "a coordinate's kind");
        a->dir = get_i32(c, "a coordinate's direction");
        a->up = get_i32(c, "a coordinate's direction");
        a->first = get_f64(c, "a coordinate's first value");
        a->last = get_f64(c, "a coordinate's last value");
        if (a->kind < CF_AXIS_NONE || a->kind > CF_AXIS_OTHER || a->dir < -1 || a->dir > 1 || a->up < -1 ||
            a->up > 1)
            c->bad = "a coordinate's kind";
        size_t nv = get_count(c, sizeof(double), SIZE_MAX / sizeof(double), "a coordinate's values");
        if (nv && !c->bad) {
            if (!(a->values = malloc(nv * sizeof *a->values))) {
                *oom = true;
                return -1;
            }
            take(c, a->values, nv * sizeof *a->values, "a coordinate's values");
            a->n = nv;
        }
        get_text(c, a->units, sizeof a->units, "a coordinate's units");
        ds->ndims = (int)i + 1;
    }

    size_t nvars = get_count(c, 8, MAX_VARS, "the variable count");
    if (c->bad)
        return -1;
    if (!(ds->vars = calloc(nvars ? nvars : 1, sizeof *ds->vars))) {
        *oom = true;
        return -1;
    }
    for (size_t i = 0; i < nvars && !c->bad; i++) {
        ds_var *v = &ds->vars[i];
        ds->nvars = (int)i + 1;
        get_text(c, v->name, sizeof v->name, "a variable's name");
        v->varid = get_i32(c, "a variable's id");
        get_text(c, v->type_name, sizeof v->type_name, "a variable's type");
        v->ndims = get_i32(c, "a variable's dimension count");
        if (v->ndims < 0 || v->ndims > 16) {
            c->bad = "a variable's dimension count";
            break;
        }
        for (int p = 0; p < v->ndims; p++)
            v->dimids[p] = get_i32(c, "a variable's dimension");
        get_text(c, v->units, sizeof v->units, "a variable's units");
        get_text(c, v->long_name, sizeof v->long_name, "a variable's long name");
        get_attrs(c, &v->attrs, &v->nattrs, oom, "a variable's attributes");
        v->renderable = get_u8(c, "a variable's renderable flag");
        v->time_pos = get_i32(c, "a variable's time position");
        for (int k = 0; k < 3; k++)
            v->axis_pos[k] = get_i32(c, "a variable's axis position");
        v->nextra = get_i32(c, "a variable's extra dimensions");
        v->nx = get_u64(c, "a variable's size");
        v->ny = get_u64(c, "a variable's size");
        v->nz = get_u64(c, "a variable's size");
        v->nt = get_u64(c, "a variable's step count");
    }
    get_attrs(c, &ds->gattrs, &ds->ngattrs, oom, "the global attributes");
    ds->time_dim = get_i32(c, "the time dimension");
    ds->nt = get_u64(c, "the step count");
    if (c->bad)
        return -1;
    if (!pos_ok(ds->time_dim, ds->ndims, true) ||
        ds->nt != (ds->time_dim >= 0 ? ds->dims[ds->time_dim].len : 1)) {
        c->bad = "the time dimension";
        return -1;
    }
    /* Every consumer reads time_values[0 .. max(nt, 1) - 1]. */
    size_t nvalues = get_count(c, sizeof(double), SIZE_MAX / sizeof(double), "the time values");
    if (!c->bad && nvalues != (ds->nt ? ds->nt : 1) && !(ds->nt == 0 && nvalues == 0))
        c->bad = "the time values";
    if (c->bad)
        return -1;
    if (nvalues) {
        if (!(ds->time_values = malloc(nvalues * sizeof *ds->time_values))) {
            *oom = true;
            return -1;
        }
        take(c, ds->time_values, nvalues * sizeof *ds->time_values, "the time values");
    }
    if (get_u8(c, "the time labels") && !c->bad) {
        if (ds->nt > c->left / 4) {
            c->bad = "the time labels";
            return -1;
        }
        if (!(ds->time_labels = calloc(ds->nt ? ds->nt : 1, sizeof *ds->time_labels))) {
            *oom = true;
            return -1;
        }
        for (size_t i = 0; i < ds->nt && !c->bad; i++)
            ds->time_labels[i] = get_text_dup(c, oom, "the time labels");
    }
    get_text(c, ds->time_units, sizeof ds->time_units, "the time units");
    get_text(c, ds->time_calendar, sizeof ds->time_calendar, "the calendar");
    time_ref *r = &ds->time_ref;
    r->ok = get_u8(c, "the reference date");
    int cal = get_i32(c, "the calendar");
    if (cal < CF_CAL_UNKNOWN || cal > CF_CAL_360_DAY)
        c->bad = "the calendar";
    r->cal = (cf_calendar)cal;
    r->y = (long)get_u64(c, "the reference date");
    r->m = get_i32(c, "the reference date");
    r->d = get_i32(c, "the reference date");
    r->ref_ms = (int64_t)get_u64(c, "the reference date");
    r->scale_s = get_f64(c, "the reference date");
    get_text(c, ds->time_why, sizeof ds->time_why, "the reference date");
    r->why = ds->time_why;
    if (!c->bad && c->left)
        c->bad = "bytes after its end";
    for (int i = 0; i < ds->nvars && !c->bad; i++)
        c->bad = check_var(ds, &ds->vars[i]);
    return c->bad ? -1 : 0;
}

int ds_meta_decode(dataset *ds, const unsigned char *buf, size_t len, sp_err *err)
{
    in c = {.p = buf, .left = len, .bad = NULL};
    bool oom = false;
    if (decode(ds, &c, &oom) == 0)
        return 0;
    if (oom)
        return sp_fail(err, SP_INTERNAL, "out of memory reading the metadata of %s", ds->relpath);
    return sp_fail(err, SP_INTERNAL, "%s: the reader sent damaged metadata (%s)", ds->relpath,
                   c.bad ? c.bad : "truncated");
}
