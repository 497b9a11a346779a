/* RENDER, SAVE and PROBE: render jobs.  A job holds a copy of the session's
 * render parameters (immutable) and uses the session's volume reference,
 * which cannot change while the connection waits for its job. */
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

#include "proto/frame.h"
#include "server/daemon/args.h"
#include "server/data/cf_axes.h"
#include "server/data/time_axis.h"
#include "server/daemon/commands.h"
#include "server/daemon/encode.h"
#include "server/parallel/render_frame.h"
#include "server/daemon/jobs.h"
#include "server/daemon/paths.h"
#include "shared/image.h"
#include "shared/log.h"
#include "shared/timing.h"

enum render_kind { JOB_RENDER, JOB_SAVE, JOB_PROBE };

typedef struct render_job {
    job base;
    conn *c;
    enum render_kind kind;
    render_params rp;
    const volume *vol;
    volume *held;             /* the voxels read for this job (session_voxels), or NULL */
    frame_format fmt;         /* FORMAT; its ref is the session's (one job at a time) */
    int enc_out;              /* the encoding sent (a delta may fall back to full) */
    int stereo;               /* STEREO mode (session.h), RENDER only */
    double stereo_deg;
    /* a second frame (STEREO PAIR: the right eye) */
    uint8_t *payload2;
    size_t payload2_len;
    int enc_out2;
    int out_w;                /* the frame's width (STEREO SIDE: both eyes) */
    char name[160];           /* SAVE: output file name */
    bool replace;             /* SAVE ... REPLACE */
    int px, py;               /* PROBE */
    /* results */
    int rc;
    sp_err err;
    render_stats st;
    double render_ms, encode_ms;
    uint8_t *payload;
    size_t payload_len, raw_len;
    char saved_path[PATH_MAX];
    long long saved_bytes;
    probe_result probe;
} render_job;

static int save_exists_error(const char *name, sp_err *err)
{
    return sp_fail(err, SP_CONFLICT,
                   "SAVE: %s exists in the output folder; SAVE %s REPLACE replaces it", name, name);
}

/* Writes pixels to out_dir/name through a temporary file in the same folder,
 * put in place by link(2) or (REPLACE) rename(2), so a reader never sees a
 * partial image.  The image goes
 * through mkstemp's descriptor and its size comes from fstat on it: the
 * temporary name is never opened again, so swapping another file in under
 * that name cannot redirect the write or the byte count.
 *
 * Without replace the finished file is put in place with link(2), which
 * fails with EEXIST when the name exists (any entry: a file, a symlink, a
 * folder) and otherwise creates it, in one step: checking first and then
 * renaming would let another client's SAVE (or any process) create the name
 * in between and be replaced silently.  Of two SAVEs of one name at once,
 * exactly one links; the other is 409 (docs/protocol.md, SAVE).  The
 * temporary name is then unlinked; the image keeps its inode, mode and
 * size.  link is POSIX and works on every local Linux file system
 * (renameat2's RENAME_NOREPLACE would do the same in one call but is not
 * supported by every file system). */
static int save_atomically(const char *out_dir, mode_t mode, const char *name, bool replace,
                           const uint8_t *px, int w, int h, int channels, char *path_out,
                           long long *bytes, sp_err *err)
{
    char tmp[PATH_MAX], final[PATH_MAX];
    snprintf(final, sizeof final, "%s/%s", out_dir, name);
    snprintf(tmp, sizeof tmp, "%s/.%s.XXXXXX", out_dir, name);
    int fd = mkstemp(tmp);
    if (fd < 0)
        return sp_fail(err, SP_INTERNAL, "cannot create a file in the output folder: %s",
                       strerror(errno));
    /* mkstemp makes the file 0600; an image is for sharing, like any file
     * created under the process umask (read once at start-up). */
    fchmod(fd, mode);
    FILE *f = fdopen(fd, "wb");
    if (!f) {
        int e = errno;
        close(fd);
        unlink(tmp);
        return sp_fail(err, SP_INTERNAL, "cannot write in the output folder: %s", strerror(e));
    }
    size_t n = strlen(name);
    bool png = n > 4 && strcasecmp(name + n - 4, ".png") == 0;
    int rc = png ? image_write_png_file(f, px, w, h, channels, err)
                 : image_write_ppm_file(f, px, w, h, channels, err);
    struct stat st;
    if (rc == 0 && fstat(fd, &st) != 0)
        rc = sp_fail(err, SP_INTERNAL, "cannot stat the saved image: %s", strerror(errno));
    if (fclose(f) != 0 && rc == 0) /* closes fd */
        rc = sp_fail(err, SP_INTERNAL, "cannot write in the output folder: %s", strerror(errno));
    if (rc) {
        unlink(tmp);
        return rc;
    }
    if (replace) {
        if (rename(tmp, final) != 0) {
            int e = errno;
            unlink(tmp);
            return sp_fail(err, SP_INTERNAL, "cannot rename into the output folder: %s",
                           strerror(e));
        }
    } else {
        if (link(tmp, final) != 0) {
            int e = errno;
            unlink(tmp);
            if (e == EEXIST)
                return save_exists_error(name, err);
            return sp_fail(err, SP_INTERNAL, "cannot link into the output folder: %s",
                           strerror(e));
        }
        unlink(tmp);
    }
    *bytes = (long long)st.st_size;
    snprintf(path_out, PATH_MAX, "%s", name);
    return 0;
}

/* One eye of a stereo pair, rendered on its own thread. */
typedef struct eye_render {
    render_context *ctx;
    const volume *vol;
    render_params rp;
    uint8_t *rgba;
    render_stats st;
    int rc;
    sp_err err;
} eye_render;

static void *eye_thread(void *arg)
{
    eye_render *e = arg;
    e->rc = render_frame(e->ctx, e->vol, &e->rp, e->rgba, &e->st, &e->err);
    return NULL;
}

/* Encodes w x h RGBA with the job's format (on this thread). */
static int encode_one(render_job *rj, const uint8_t *rgba, int w, int h, uint8_t **payload,
                      size_t *len, int *enc_out, double *ms)
{
    encoded_frame ef;
    int rc = frame_encode_now(rgba, w, h, &rj->fmt, &ef, &rj->err);
    *ms += ef.encode_ms;
    if (rc == 0) {
        *payload = ef.payload;
        *len = ef.len;
        *enc_out = ef.enc_out;
        rj->raw_len += ef.raw_len;
    }
    return rc;
}

/* STEREO (docs/protocol.md): the two eyes, the camera turned by -/+ half
 * the separation about its up axis (view.c), rendered at once (the left on
 * a second thread; each frame takes its turns at the fair gate like any
 * other), then sent as two frames (PAIR), one frame twice as wide (SIDE),
 * or one red-cyan anaglyph (red from the left eye, green and blue from the
 * right, opacity the larger). */
static void render_stereo(render_job *rj, uint8_t *rgba_right)
{
    server *srv = rj->c->srv;
    int w = rj->rp.view.width, h = rj->rp.view.height;
    size_t npx = (size_t)w * (size_t)h;
    eye_render eye[2];
    memset(eye, 0, sizeof eye);
    for (int k = 0; k < 2; k++) {
        eye[k].ctx = srv->render;
        eye[k].vol = rj->vol;
        eye[k].rp = rj->rp;
        eye[k].rp.view.eye_deg = (k ? 0.5 : -0.5) * rj->stereo_deg;
    }
    eye[0].rgba = malloc(npx * 4);
    eye[1].rgba = rgba_right;
    uint8_t *joined = NULL;
    if (!eye[0].rgba) {
        rj->rc = sp_fail(&rj->err, SP_TOO_LARGE, "out of memory for a %dx%d image", w, h);
        goto out;
    }
    pthread_t th;
    bool threaded = pthread_create(&th, NULL, eye_thread, &eye[0]) == 0;
    eye_thread(&eye[1]);
    if (threaded)
        pthread_join(th, NULL);
    else
        eye_thread(&eye[0]);
    for (int k = 0; k < 2 && !rj->rc; k++)
        if (eye[k].rc) {
            rj->rc = eye[k].rc;
            rj->err = eye[k].err;
        }
    if (rj->rc)
        goto out;
    rj->st = eye[1].st;
    rj->render_ms = eye[0].st.total_ms + eye[1].st.total_ms;
    rj->raw_len = 0;
    if (rj->stereo == STEREO_PAIR) {
        rj->out_w = w;
        if ((rj->rc = encode_one(rj, eye[0].rgba, w, h, &rj->payload, &rj->payload_len,
                                 &rj->enc_out, &rj->encode_ms)) == 0)
            rj->rc = encode_one(rj, eye[1].rgba, w, h, &rj->payload2, &rj->payload2_len,
                                &rj->enc_out2, &rj->encode_ms);
        goto out;
    }
    if (rj->stereo == STEREO_SIDE) {
        joined = malloc(npx * 8);
        if (!joined) {
            rj->rc = sp_fail(&rj->err, SP_TOO_LARGE, "out of memory for a %dx%d image", 2 * w, h);
            goto out;
        }
        for (int y = 0; y < h; y++)
            for (int k = 0; k < 2; k++)
                memcpy(joined + ((size_t)y * 2 + (size_t)k) * (size_t)w * 4,
                       eye[k].rgba + (size_t)y * (size_t)w * 4, (size_t)w * 4);
        rj->out_w = 2 * w;
        rj->rc = encode_one(rj, joined, 2 * w, h, &rj->payload, &rj->payload_len, &rj->enc_out,
                            &rj->encode_ms);
        goto out;
    }
    /* ANAGLYPH, into the left eye's buffer */
    for (size_t i = 0; i < npx; i++) {
        uint8_t *l = eye[0].rgba + 4 * i;
        const uint8_t *r = eye[1].rgba + 4 * i;
        l[1] = r[1];
        l[2] = r[2];
        l[3] = l[3] > r[3] ? l[3] : r[3];
    }
    rj->out_w = w;
    rj->rc = encode_one(rj, eye[0].rgba, w, h, &rj->payload, &rj->payload_len, &rj->enc_out,
                        &rj->encode_ms);
out:
    free(eye[0].rgba);
    free(joined);
}

static void render_run(job *j)
{
    render_job *rj = (render_job *)j;
    server *srv = rj->c->srv;
    /* Under --mpi rank 0 may hold the header only: a PROBE, a SLICE frame
     * or a cut face reads the voxels here (SPLAT frames, the ranks'). */
    if ((rj->kind == JOB_PROBE || render_needs_voxels(&rj->rp)) &&
        (rj->rc = session_voxels(&rj->c->sess, srv->cache, &rj->vol, &rj->held, &rj->err)))
        return;
    if (rj->kind == JOB_PROBE) {
        rj->rc = render_probe(srv->render, rj->vol, &rj->rp, rj->px, rj->py, &rj->probe, &rj->err);
        return;
    }
    int w = rj->rp.view.width, h = rj->rp.view.height;
    size_t npx = (size_t)w * (size_t)h;
    uint8_t *rgba = malloc(npx * 4);
    int channels = frame_pixfmt_channels(rj->fmt.pixfmt);
    /* SAVE's converted image (RENDER's encoder has its own) */
    uint8_t *pixels = rj->kind == JOB_SAVE ? malloc(npx * (size_t)channels) : NULL;
    if (!rgba || (rj->kind == JOB_SAVE && !pixels)) {
        rj->rc = sp_fail(&rj->err, SP_TOO_LARGE, "out of memory for a %dx%d image", w, h);
        goto out;
    }
    rj->out_w = w;
    if (rj->kind == JOB_RENDER && rj->stereo != STEREO_OFF) {
        render_stereo(rj, rgba);
        goto out;
    }
    if (rj->kind == JOB_RENDER) {
        /* RENDER: the frame is encoded on the frame's own threads, in its
         * turn (server/daemon/encode.h; docs/daemon.md, "The remote path"). */
        encoded_frame ef;
        rj->rc = frame_render_encoded(srv->render, rj->vol, &rj->rp, rgba, &rj->fmt, &rj->st, &ef,
                                      &rj->err);
        rj->render_ms = rj->st.total_ms;
        rj->encode_ms = ef.encode_ms;
        rj->payload = ef.payload;
        rj->payload_len = ef.len;
        rj->raw_len = ef.raw_len;
        rj->enc_out = ef.enc_out;
        goto out;
    }
    rj->rc = render_frame(srv->render, rj->vol, &rj->rp, rgba, &rj->st, &rj->err);
    /* The work only (render_stats.total_ms); the waits are queue_ms. */
    rj->render_ms = rj->st.total_ms;
    if (rj->rc)
        goto out;
    double t1 = now_ms();
    frame_convert(rgba, w, h, rj->fmt.pixfmt, pixels);
    rj->raw_len = npx * (size_t)channels;
    rj->rc = save_atomically(srv->cfg.out_dir, srv->cfg.file_mode, rj->name, rj->replace, pixels,
                             w, h, channels, rj->saved_path, &rj->saved_bytes, &rj->err);
    rj->encode_ms = now_ms() - t1;
out:
    free(rgba);
    free(pixels);
}

/* PROBE's COORD lines: the coordinate values at the grid point it found
 * (longitude, latitude, level with units), undoing the preview's stride
 * and the shown orientation, and the time step's date or value. */
static void probe_coords(conn *c, const probe_result *pr)
{
    const session *s = &c->sess;
    const dataset *ds = s->ds;
    if (!ds || s->var < 0 || !ds->dim_axis)
        return;
    const ds_var *v = &ds->vars[s->var];
    bool flip[3];
    dataset_axis_flips(ds, s->var, flip);
    const double g[3] = {pr->x, pr->y, pr->z};
    const unsigned k = s->vol && s->vol->stride > 1 ? s->vol->stride : 1;
    for (int a = 0; a < 3; a++) {
        if (v->axis_pos[a] < 0)
            continue;
        int d = v->dimids[v->axis_pos[a]];
        const cf_axis *ax = &ds->dim_axis[d];
        double n = (double)ds->dims[d].len, idx = g[a] * k, value;
        if (flip[a] != s->flip[a])
            idx = (n - 1) - idx;
        char units[sizeof ax->units];
        snprintf(units, sizeof units, "%s", ax->units[0] ? ax->units : "-");
        for (char *p = units; *p; p++)
            if (*p == ' ' || *p == '\t')
                *p = '_'; /* one word, as VARS writes units */
        if (cf_axis_value(ax, idx, &value))
            conn_line(c, "COORD %s %.9g %s", ds->dims[d].name, value, units);
    }
    if (ds->time_dim >= 0 && v->time_pos >= 0 && s->t < ds->nt) {
        double tv = ds->time_values ? ds->time_values[s->t] : (double)s->t;
        char date[48];
        if (time_ref_date(&ds->time_ref, tv, date, sizeof date))
            conn_line(c, "COORD %s %s", ds->dims[ds->time_dim].name, date);
        else
            conn_line(c, "COORD %s %.17g %s", ds->dims[ds->time_dim].name, tv,
                      ds->time_units[0] ? ds->time_units : "-");
    }
}

void count_frame(conn *c, const job *j, const render_stats *st, double render_ms,
                 double encode_ms, size_t raw_len)
{
    session *s = &c->sess;
    s->frames++;
    c->srv->total_frames++;
    s->last = *st;
    s->last_render_ms = render_ms;
    s->last_encode_ms = encode_ms;
    /* waiting for a job thread, then for turns at the fair gate */
    s->last_queue_ms = (j->started_ms - j->submitted_ms) + st->queue_ms;
    s->last_frame_raw = raw_len;
}

unsigned long send_frame(conn *c, int w, int h, int pixfmt, int enc, uint8_t *payload,
                         size_t len, size_t *sent)
{
    session *s = &c->sess;
    unsigned long id = ++s->frame_id;
    char hdr[160];
    int n = frame_header(hdr, sizeof hdr, id, w, h, pixfmt, enc, len);
    conn_write(c, hdr, (size_t)n);
    /* The payload is handed over, not copied: a frame queued for a slow
     * reader exists once. */
    conn_write_owned(c, payload, len);
    s->bytes_sent += (uint64_t)n + len;
    c->srv->total_bytes_sent += (uint64_t)n + len;
    if (sent)
        *sent = (size_t)n + len;
    return id;
}

static void render_done(job *j)
{
    render_job *rj = (render_job *)j;
    conn *c = rj->c;
    session *s = &c->sess;
    if (conn_gone(c) || atomic_load(&j->cancelled) || rj->rc == RENDER_CANCELLED) {
        /* The client left (the render may have stopped early): nothing to send. */
    } else if (rj->rc) {
        conn_err(c, rj->rc, "%s", rj->err.text);
    } else if (rj->kind == JOB_PROBE) {
        probe_coords(c, &rj->probe);
        conn_ok(c, "%.3f %.3f %.3f %.9g", rj->probe.x, rj->probe.y, rj->probe.z,
                (double)rj->probe.value);
    } else {
        count_frame(c, j, &rj->st, rj->render_ms, rj->encode_ms, rj->raw_len);
        if (rj->kind == JOB_SAVE) {
            s->last_frame_bytes = (size_t)rj->saved_bytes;
            log_msg(LOG_INFO, "conn %lu: saved %s (%lld bytes)", c->id, rj->saved_path,
                    rj->saved_bytes);
            conn_ok(c, "%s %lld", rj->saved_path, rj->saved_bytes);
        } else {
            unsigned long id = 0;
            s->last_frame_bytes = 0;
            /* One frame, or two (STEREO PAIR: left, then right). */
            for (int k = 0; k < (rj->payload2 ? 2 : 1); k++) {
                uint8_t **payload = k ? &rj->payload2 : &rj->payload;
                size_t len = k ? rj->payload2_len : rj->payload_len;
                id = send_frame(c, rj->out_w, rj->rp.view.height, rj->fmt.pixfmt,
                                k ? rj->enc_out2 : rj->enc_out, *payload, len, NULL);
                *payload = NULL;
                s->last_frame_bytes += len;
            }
            conn_ok(c, "%lu %.3f %.3f", id, rj->render_ms, rj->encode_ms);
        }
    }
    free(rj->payload);
    free(rj->payload2);
    if (rj->held)
        vcache_release(c->srv->cache, rj->held);
    free(rj);
    conn_end_job(c);
}

static int start_render_job(conn *c, enum render_kind kind, render_job *proto_job, sp_err *err)
{
    session *s = &c->sess;
    if (!s->vol)
        return sp_fail(err, SP_CONFLICT, "no renderable variable selected");
    render_job *rj = calloc(1, sizeof *rj);
    if (!rj)
        return sp_fail(err, SP_INTERNAL, "out of memory");
    if (proto_job)
        *rj = *proto_job;
    rj->base.run = render_run;
    rj->base.done = render_done;
    rj->c = c;
    rj->kind = kind;
    rj->rp = s->rp;
    /* WORKERS P R is kept as asked: the render context runs the P logical
     * workers on at most --threads threads, so the image does not depend
     * on the cap (server/parallel/parallel.h). */
    /* A client that goes away cancels its frame at the next block. */
    rj->rp.cancel = &rj->base.cancelled;
    rj->vol = s->vol;
    rj->fmt = session_frame_format(s);
    if (kind == JOB_RENDER) {
        if (s->stereo == STEREO_SIDE && 2 * s->rp.view.width > VOCAB_IMAGE_MAX) {
            free(rj);
            return sp_fail(err, SP_TOO_LARGE,
                           "STEREO SIDE: two %d-pixel-wide eyes side by side exceed %d pixels",
                           s->rp.view.width, VOCAB_IMAGE_MAX);
        }
        rj->stereo = s->stereo;
        rj->stereo_deg = s->stereo_deg;
    }
    conn_begin_job(c, &rj->base);
    return CMD_ASYNC;
}

/* RENDER [LATEST].  LATEST lets a dragging client keep requests in flight
 * without queueing stale frames: a RENDER LATEST that has not started when
 * another RENDER already waits behind it on the connection is answered
 * `OK skipped` with no frame, so only the newest view is drawn.  Commands
 * between the two (VIEW, ...) still apply, in order; every request still
 * gets exactly one status line (docs/protocol.md, RENDER). */
int cmd_render(conn *c, int argc, char **argv, sp_err *err)
{
    if (argc == 2) {
        if (strcasecmp(argv[1], "LATEST") != 0)
            return sp_fail(err, SP_BAD_REQUEST, "RENDER: expected LATEST or nothing, got '%.40s'",
                           argv[1]);
        if (!c->sess.vol)
            return sp_fail(err, SP_CONFLICT, "no renderable variable selected");
        if (conn_render_waiting(c)) {
            c->sess.frames_skipped++;
            conn_ok(c, "skipped");
            return 0;
        }
    }
    return start_render_job(c, JOB_RENDER, NULL, err);
}

int cmd_save(conn *c, int argc, char **argv, sp_err *err)
{
    int rc = path_check_output_name(argv[1], err);
    if (rc)
        return rc;
    bool replace = false;
    if (argc == 3) {
        if (strcasecmp(argv[2], "REPLACE") != 0)
            return sp_fail(err, SP_BAD_REQUEST, "SAVE: the word after the name must be REPLACE, got '%.40s'",
                           argv[2]);
        replace = true;
    }
    /* An existing name is refused before rendering, so the common case
     * costs no frame; the authoritative check is the link in
     * save_atomically (the name may appear while the frame renders). */
    if (!replace) {
        char final[PATH_MAX];
        struct stat st;
        int k = snprintf(final, sizeof final, "%s/%s", c->srv->cfg.out_dir, argv[1]);
        if (k > 0 && (size_t)k < sizeof final && lstat(final, &st) == 0)
            return save_exists_error(argv[1], err);
    }
    render_job tmpl = {0};
    snprintf(tmpl.name, sizeof tmpl.name, "%s", argv[1]);
    tmpl.replace = replace;
    return start_render_job(c, JOB_SAVE, &tmpl, err);
}

int cmd_probe(conn *c, int argc, char **argv, sp_err *err)
{
    long px, py;
    int rc;
    const render_params *p = &c->sess.rp;
    if ((rc = arg_long("PROBE", "px", argv[1], 0, p->view.width - 1, &px, err)) ||
        (rc = arg_long("PROBE", "py", argv[2], 0, p->view.height - 1, &py, err)))
        return rc;
    render_job tmpl = {0};
    tmpl.px = (int)px;
    tmpl.py = (int)py;
    return start_render_job(c, JOB_PROBE, &tmpl, err);
}
