/* Decoding the FRAME payloads splatview receives (docs/protocol.md, FRAME
 * and "Delta frames"): zlib and raw through proto/frame.h, jpeg through
 * libjpeg-turbo's TurboJPEG API, delta by proto/frame.h's frame_apply_delta
 * onto the reference - the last lossless frame of the connection, which
 * this keeps.
 * A JPEG frame is never a reference (it is lossy; the server's next
 * lossless frame after one is full). */
#ifndef SPLATVIEW_FRAMEDEC_H
#define SPLATVIEW_FRAMEDEC_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "proto/frame.h"

typedef struct framedec {
    void *tj;                    /* tjhandle, made at the first JPEG */
    uint8_t *ref;                /* the reference frame */
    size_t ref_cap;
    int ref_w, ref_h, ref_pixfmt;
    bool have_ref;
    int last_tiles;              /* tiles of the last delta frame; -1 after a full one */
} framedec;

void framedec_init(framedec *f);
void framedec_free(framedec *f);
/* A new connection: no reference until its first lossless frame. */
void framedec_reset(framedec *f);
/* Decodes payload (h->nbytes bytes) into pixels (w*h*channels bytes).
 * Returns 0, or -1 with *why (a static string) for a corrupt payload or a
 * delta without a matching reference. */
int framedec_decode(framedec *f, const frame_header_info *h, const uint8_t *payload,
                    uint8_t *pixels, const char **why);

/* The parts, for the unit tests. */
/* A JFIF image of exactly w x h into out as pixfmt rgb8 or gray8. */
int framedec_jpeg(void **tj, const uint8_t *jpeg, size_t n, int w, int h, int pixfmt,
                  uint8_t *out);

#endif
