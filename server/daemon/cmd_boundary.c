/* OPACITY AUTO [sigma] [width]: the alpha band from the data's boundaries
 * (server/render/boundary.h, Kindlmann and Durkin 1998).  Measuring reads every
 * voxel with a 27-point stencil, so it is a job; the session's volume
 * cannot change while the connection waits for it. */
#include <stdlib.h>
#include <string.h>

#include "server/daemon/args.h"
#include "server/parallel/mpi_frame.h"
#include "server/render/boundary.h"
#include "server/daemon/commands.h"
#include "server/daemon/jobs.h"

/* Peak opacity (per unit length, render.h) of the band at a boundary's
 * centre: the default band's 0.4 is for a ramp over a whole range; a
 * boundary is a thin shell and needs a little more to show. */
#define AUTO_PEAK_OPACITY 0.5

typedef struct boundary_job {
    job base;
    conn *c;
    const volume *vol;
    volume *held;              /* the voxels read for it (session_voxels), or NULL */
    double spacing[3];
    double sigma, width;
    int rc;
    sp_err err;
    boundary_profile prof;
    boundary_result res;
} boundary_job;

static void boundary_run(job *j)
{
    boundary_job *bj = (boundary_job *)j;
    /* Under --mpi rank 0 may hold the header only: the ranks measure their
     * home slabs (docs/parallel.md, "Rank 0 holds only its slabs"), or,
     * when one cannot, the voxels are read here. */
    int remote = !volume_has_voxels(bj->vol) && bj->c->srv->remote
                     ? mpi_frame_boundary(bj->vol, bj->spacing, &bj->prof, &bj->err)
                     : 1;
    if (remote == 1) {
        if ((bj->rc = session_voxels(&bj->c->sess, bj->c->srv->cache, &bj->vol, &bj->held,
                                     &bj->err)))
            return;
        if (boundary_measure(bj->vol, bj->spacing, &j->cancelled, &bj->prof))
            return; /* the client left */
    }
    bj->rc = boundary_opacity(&bj->prof, bj->sigma, bj->width, AUTO_PEAK_OPACITY, &bj->res,
                              &bj->err);
}

static void boundary_done(job *j)
{
    boundary_job *bj = (boundary_job *)j;
    conn *c = bj->c;
    if (!conn_gone(c) && !atomic_load(&j->cancelled) && j->ran) {
        if (bj->rc) {
            conn_err(c, bj->rc, "%s", bj->err.text);
        } else {
            render_params *p = &c->sess.rp;
            memcpy(p->tf.alpha, bj->res.alpha, sizeof bj->res.alpha[0] * (size_t)bj->res.nalpha);
            p->tf.nalpha = bj->res.nalpha;
            for (int i = 0; i < bj->res.nboundaries; i++)
                conn_line(c, "BOUNDARY %.9g", bj->res.boundary[i]);
            conn_ok(c, "%d %.6g %.6g", bj->res.nboundaries, bj->res.sigma, bj->res.width);
        }
    }
    if (bj->held)
        vcache_release(c->srv->cache, bj->held);
    free(bj);
    conn_end_job(c);
}

int cmd_opacity_auto(conn *c, int argc, char **argv, sp_err *err)
{
    if (argc > 4)
        return sp_fail(err, SP_BAD_REQUEST, "OPACITY AUTO: usage: OPACITY AUTO [sigma] [width]");
    if (!c->sess.vol)
        return sp_fail(err, SP_CONFLICT, "OPACITY AUTO: no renderable variable selected");
    double sigma = 0, width = 0;
    int rc;
    if (argc >= 3 && (rc = arg_double("OPACITY AUTO", "sigma", argv[2], 1e-6, 1e6, &sigma, err)))
        return rc;
    if (argc >= 4 && (rc = arg_double("OPACITY AUTO", "width", argv[3], 1e-6, 1e6, &width, err)))
        return rc;
    if (c->sess.vol->nvalid == 0)
        return sp_fail(err, SP_CONFLICT,
                       "OPACITY AUTO: no valid values at this time step (all %zu voxels are "
                       "missing)", c->sess.vol->nmissing);
    boundary_job *bj = calloc(1, sizeof *bj);
    if (!bj)
        return sp_fail(err, SP_INTERNAL, "out of memory");
    bj->base.run = boundary_run;
    bj->base.done = boundary_done;
    bj->c = c;
    bj->vol = c->sess.vol;
    memcpy(bj->spacing, c->sess.rp.view.spacing, sizeof bj->spacing);
    bj->sigma = sigma;
    bj->width = width;
    conn_begin_job(c, &bj->base);
    return CMD_ASYNC;
}
