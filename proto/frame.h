/* FRAME units, shared by splatd (encoder) and splatview (decoder):
 *
 *     FRAME <id> <width> <height> <pixfmt> <encoding> <nbytes>\n
 *     <exactly nbytes bytes>
 *
 * pixfmt rgb8 | rgba8 | gray8, rows top first; encoding zlib (an RFC 1950
 * stream of the pixel bytes), raw, jpeg (a baseline JFIF image) or delta
 * (the tiles changed since the previous lossless frame; docs/protocol.md,
 * "Delta frames").  jpeg is decoded by the client (client/framedec.h:
 * libturbojpeg). */
#ifndef SPLATD_FRAME_H
#define SPLATD_FRAME_H

#include <stddef.h>
#include <stdint.h>

enum frame_pixfmt { PIX_RGB8 = 0, PIX_RGBA8 = 1, PIX_GRAY8 = 2 };
enum frame_encoding { ENC_ZLIB = 0, ENC_RAW = 1, ENC_JPEG = 2, ENC_DELTA = 3 };

const char *frame_pixfmt_name(int pixfmt);
int frame_pixfmt_parse(const char *name);        /* -1 if unknown */
int frame_pixfmt_channels(int pixfmt);
const char *frame_encoding_name(int enc);
int frame_encoding_parse(const char *name);      /* -1 if unknown */

/* Converts a w*h RGBA8 image (background composited) to pixfmt; out holds
 * w*h*channels bytes.  gray8 uses Rec. 601 luma. */
void frame_convert(const uint8_t *rgba, int w, int h, int pixfmt, uint8_t *out);

/* Encodes pixels (w*h*channels bytes) as a payload, on one thread (the
 * server encodes frames with server/daemon/encode.h).  ENC_ZLIB or ENC_RAW; with
 * ENC_ZLIB, level is 0..9 (zlib's).  On success *payload is malloc'd and *len its size.
 * Returns 0, or -1 on failure (out of memory, zlib error). */
int frame_encode(const uint8_t *pixels, size_t npixels_bytes, int enc, int level,
                 uint8_t **payload, size_t *len);

/* Formats the header line (with its "\n") into buf; returns its length. */
int frame_header(char *buf, size_t bufsize, unsigned long id, int w, int h, int pixfmt,
                 int enc, size_t nbytes);

typedef struct frame_header_info {
    unsigned long id;
    int width, height, pixfmt, encoding;
    size_t nbytes;
} frame_header_info;

/* Parses a header line (without its newline).  Returns 0 or -1 if it is not
 * a well-formed FRAME header within limits (w, h 1..VOCAB_IMAGE_MAX). */
int frame_parse_header(const char *line, frame_header_info *out);

/* The largest payload a well-formed header may announce for its encoding
 * (zlib's bound over the raw, or the delta's worst-case tile list; a JPEG's
 * worst case, libjpeg-turbo's tjBufSize for 4:4:4). */
size_t frame_payload_bound(int w, int h, int pixfmt, int enc);

/* Decodes a zlib or raw payload into pixels (w*h*channels bytes,
 * caller-allocated).  Returns 0, or -1 if the payload is corrupt or the
 * wrong size (and for jpeg and delta, which this does not decode). */
int frame_decode(const frame_header_info *h, const uint8_t *payload, uint8_t *pixels);

/* Applies a delta payload to pixels, which holds the previous frame of the
 * same size and pixfmt (docs/protocol.md, "Delta frames").  Returns 0, or
 * -1 if the payload is corrupt (tiles out of range or not increasing, the
 * wrong length); pixels may then be partly updated. */
int frame_apply_delta(const frame_header_info *h, const uint8_t *payload, uint8_t *pixels);

#endif
