/* Frame encodings, run on the frame's own threads while the frame still
 * holds its turn (docs/daemon.md, "The remote path"; docs/protocol.md,
 * FRAME encodings and "Delta frames").
 *
 * - zlib: the pixels are cut into horizontal bands, each compressed as an
 *   independent raw deflate stream (primed with the previous band's last
 *   32 KiB as its dictionary, ended with Z_SYNC_FLUSH; the last with
 *   Z_FINISH), and the streams are joined into ONE RFC 1950 stream: one
 *   zlib header, the bands' deflate data in order, the adler32 of the
 *   whole (adler32_combine of the bands').  This is pigz's construction.
 * - jpeg: one baseline JFIF image: bands of 64 rows compressed by TurboJPEG
 *   (tjCompress2) on the threads, their scans joined with restart markers.
 * - delta: the tiles that differ from the connection's reference (the last
 *   lossless frame it sent), in one zlib stream compressed the same way.
 *
 * The encoder is a worker_task: frame_encode_task(enc, t, T) is called on
 * each of the frame's T threads (render_frame_post); with T = 1 it is
 * serial. */
#ifndef SPLATD_ENCODE_H
#define SPLATD_ENCODE_H

#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "server/render/render.h"
#include "server/parallel/workers.h"
#include "shared/error.h"

struct vcache;

/* Delta tiles (docs/protocol.md, "Delta frames"): the server's choice. */
#define DELTA_TILE_W 32
#define DELTA_TILE_H 32

/* A connection's delta reference: the pixels of the last lossless frame it
 * sent (w*h*channels bytes), charged to the memory budget while held. */
typedef struct frame_ref {
    uint8_t *px;              /* NULL: no reference */
    int w, h, pixfmt;
    size_t bytes;             /* charged to budget */
    struct vcache *budget;    /* where it is charged (NULL: nowhere) */
} frame_ref;

/* Frees the reference and gives its bytes back to the budget. */
void frame_ref_drop(frame_ref *r);

/* One frame's encoding: inputs set by frame_encoder_init, outputs valid
 * after frame_encode_task has run on every thread. */
typedef struct frame_encoder {
    /* inputs */
    const uint8_t *rgba;      /* w*h*4, background composited */
    int w, h, pixfmt, encoding, level, quality;
    bool delta;               /* FORMAT ... delta */
    frame_ref *ref;           /* the connection's reference (delta), or NULL */
    /* outputs */
    int rc;                   /* 0, or -1 (out of memory, codec error) */
    int enc_out;              /* the FRAME encoding sent: ENC_ZLIB, ENC_RAW, ENC_JPEG, ENC_DELTA */
    uint8_t *payload;         /* malloc'd; the caller owns it */
    size_t len, raw_len;
    int delta_tiles;          /* tiles in a delta frame (-1: not a delta) */
    /* internal */
    uint8_t *pixels;          /* the converted frame (w*h*channels) */
    uint8_t *draw;            /* the delta's uncompressed content */
    size_t draw_len;
    struct pz_job *job[2];    /* [0]: delta or full, [1]: full after a delta */
    struct jpeg_job *jpeg;    /* JPEG bands */
    bool need_full;
    pool_barrier sync;
    atomic_int failed;
} frame_encoder;

/* quality: JPEG 1..100; level: zlib 0..9 (also the delta stream's). */
int frame_encoder_init(frame_encoder *e, const uint8_t *rgba, int w, int h, int pixfmt,
                       int encoding, int level, int quality, bool delta, frame_ref *ref);
void frame_encoder_destroy(frame_encoder *e); /* frees what the caller did not take */

/* The worker_task (workers.h).  T may be 1. */
void frame_encode_task(void *arg, int t, int T);

/* A frame's payload as sent (the caller owns payload). */
typedef struct encoded_frame {
    uint8_t *payload;
    size_t len, raw_len;
    int enc_out;              /* ENC_ZLIB, ENC_RAW, ENC_JPEG or ENC_DELTA */
    double encode_ms;
} encoded_frame;

/* The format a frame goes out in (FORMAT, docs/protocol.md): pixel format,
 * encoding, zlib level, JPEG quality, deltas on, and the connection's
 * delta reference they are taken against.  A RENDER or ANIMATE job takes
 * its session's (session_frame_format) when it starts. */
typedef struct frame_format {
    int pixfmt, encoding, level, quality;
    bool delta;
    frame_ref *ref;
} frame_format;

/* Renders v into rgba (p->width * p->height * 4 bytes, the caller's) and
 * encodes it on the frame's own threads within its turn
 * (render_frame_post), in format f.  The one path of RENDER and ANIMATE
 * frames.  Errors: render_frame's; 413 no memory for the encoder; 500 the
 * encoding failed. */
int frame_render_encoded(render_context *ctx, const volume *v, const render_params *p,
                         uint8_t *rgba, const frame_format *f, render_stats *st,
                         encoded_frame *out, sp_err *err);
/* Encodes a finished w x h RGBA frame on the calling thread (composed
 * frames: STEREO's side by side and anaglyph).  Errors as above. */
int frame_encode_now(const uint8_t *rgba, int w, int h, const frame_format *f, encoded_frame *out,
                     sp_err *err);

/* Parallel zlib on one thread, for tests and benchmarks: data compressed as
 * nbands bands joined into one RFC 1950 stream, exactly as the threads do. */
int pz_compress(const uint8_t *data, size_t len, int level, int nbands, uint8_t **out,
                size_t *outlen);

#endif
