/* The renderer's public face: render parameters (a copy of a session's view
 * and classification state), what a frame costs, and PROBE's result.  The
 * render context and the frame entry (render_frame) are the frame
 * driver's, server/parallel/render_frame.h; the renderer's pieces it puts
 * together are in renderer.h.
 *
 * Conventions (docs/protocol.md): orthographic camera aimed at the
 * volume centre; VIEW 0 0 looks along +y with +x right and +z up; azimuth
 * turns about z counter-clockwise seen from +z; elevation lifts the eye
 * toward +z (VIEW 0 90: straight down, +x right, +y up).  ZOOM 1 = the
 * bounding sphere just fits the shorter image side.  Opacity `a` is per unit
 * length, the unit being the smallest voxel spacing.  Colours are
 * premultiplied; final pixel = C + (1 - A) * background. */
#ifndef SPLATD_RENDER_H
#define SPLATD_RENDER_H

#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "server/data/volume.h"
#include "server/render/params.h"
#include "server/render/stats.h"
#include "server/render/frame_threads.h"
#include "shared/error.h"

/* A frame's parameters: one struct per concern (params.h), so that a
 * session holds one copy and each module is handed only its own part. */
typedef struct render_params {
    view_params view;
    tf_params tf;
    shade_params shade;
    clip_params clip;
    decomp_params decomp;
    method_params method;
    const atomic_bool *cancel;        /* checked at every unit (sheet, block, SLICE pixel run);
                                         NULL = never */
} render_params;

/* The default per-frame work limit (render_frame_work): about 20 s of one
 * core on the SLICE reference, under a second of splatting. */
#define RENDER_DEFAULT_MAX_WORK 1e9
/* The default bound on the workspaces of all frames in flight, MiB. */
#define RENDER_DEFAULT_FRAME_MB 1024

/* The long-lived render context: the classification cache and the frame
 * workspaces (render.c), with the frame driver's state beside them.  It
 * is made by render_context_new, in the frame entry that renders with it
 * (render_frame: server/parallel/render_frame.h). */
typedef struct render_context render_context;
struct vcache;

void render_context_free(render_context *ctx);
/* Counts the classification arrays and coarse copies in budget's memory
 * budget (vcache_charge), and sets the per-frame work limit (<= 0: keep).
 * Without it a context uses a private unbounded budget. */
void render_context_set_budget(render_context *ctx, struct vcache *budget, double max_work);

/* Bounds the workspaces (render_frame_bytes) of all frames in flight:
 * a frame waits until its own fits beside the others (--frame-mb). */
void render_context_set_frame_mb(render_context *ctx, size_t mb);

/* Occlusion culling and early ray termination of the splatter (splat.h,
 * splat_block), on by default.  Off, no pixel is ever closed and every
 * voxel is splatted: the reference the culled images are measured
 * against (tests, benchmarks; no protocol command sets it). */
void render_context_set_culling(render_context *ctx, bool on);
/* The sheared splat image (docs/render.md, "The sheared splat image") on
 * (the default) or off: every frame then splats on the screen's grid. */
void render_context_set_shear(render_context *ctx, bool on);

/* Drops the unused classification entries of volume vol_id, which its
 * holder has freed (an MPI rank's replaced slabs: mpi_data.h); the cache
 * would otherwise keep a few such entries until newer ones push them out. */
void render_context_forget_volume(render_context *ctx, uint64_t vol_id);

/* Frame workspaces that exist now (in use or kept idle). */
int render_workspaces(render_context *ctx);

/* The memory a frame works in, estimated from its parameters: its output
 * buffers and the renderer's (SLICE's float image; the splatter's
 * accumulation, sub-images and sheets at the splat image's size). */
size_t render_frame_bytes(const volume *v, const render_params *p);

/* What a frame costs, in pixel samples: SLICE, pixels x samples along the
 * longest ray; SPLAT, splat-image pixels x sheets (each sheet is composited
 * over its box) plus the output pixels.  render_frame refuses (413) a frame
 * over the limit. */
double render_frame_work(const volume *v, const render_params *p);

/* Fills p with the defaults for volume v (VIEW 0 0, ZOOM 1, 512x512, gray
 * colour band and a ramp alpha band over [v->min, v->max], shading on with
 * two lights on opposite sides, SPLAT, GAUSS, quality 1, spacing from v). */
void render_params_default(render_params *p, const volume *v);
/* A frame with these parameters reads the voxels in the process that
 * draws it (SLICE, the clip's cut face): under --mpi it cannot be made from
 * the ranks' slabs alone (docs/parallel.md, "Rank 0 holds only its
 * slabs"). */
bool render_needs_voxels(const render_params *p);

/* Work on the finished image that runs on the frame's own threads while
 * the frame still holds its turn (server/parallel/fair_gate.h): the frame encoding
 * (server/daemon/encode.h; docs/daemon.md, "The remote path").  fn(arg, thread,
 * nthreads) is called on each of the frame's threads (one for WORKERS 1 or
 * SLICE) once `out` is complete, only when the frame succeeded; its time is
 * ms (thread 0's), not part of the frame's render time (render_frame_post,
 * server/parallel/render_frame.h). */
typedef struct render_post {
    render_task fn;
    void *arg;
    double ms;                /* out */
} render_post;

typedef struct probe_result { double x, y, z; float value; } probe_result;

/* The data value where pixel (px, py)'s ray first passes 0.5 accumulated
 * opacity, with its grid coordinates.  404 if it never does; 400 if the
 * pixel is outside the image. */
int render_probe(render_context *ctx, const volume *v, const render_params *p, int px, int py,
                 probe_result *out, sp_err *err);

#endif
