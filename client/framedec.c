#include "client/framedec.h"

#include <stdlib.h>
#include <string.h>
#include <turbojpeg.h>
#include <zlib.h>

#include "shared/growbuf.h"

void framedec_init(framedec *f)
{
    memset(f, 0, sizeof *f);
    f->last_tiles = -1;
}

void framedec_free(framedec *f)
{
    if (f->tj)
        tjDestroy(f->tj);
    free(f->ref);
    framedec_init(f);
}

void framedec_reset(framedec *f)
{
    f->have_ref = false;
    f->last_tiles = -1;
}

int framedec_jpeg(void **tj, const uint8_t *jpeg, size_t n, int w, int h, int pixfmt,
                  uint8_t *out)
{
    if (pixfmt != PIX_RGB8 && pixfmt != PIX_GRAY8)
        return -1; /* rgba8 is never JPEG (docs/protocol.md FORMAT) */
    if (!*tj && !(*tj = tjInitDecompress()))
        return -1;
    int jw, jh, subsamp, colorspace;
    if (tjDecompressHeader3(*tj, jpeg, (unsigned long)n, &jw, &jh, &subsamp, &colorspace) != 0 ||
        jw != w || jh != h)
        return -1;
    return tjDecompress2(*tj, jpeg, (unsigned long)n, out, w, 0, h,
                         pixfmt == PIX_GRAY8 ? TJPF_GRAY : TJPF_RGB, 0) == 0 ? 0 : -1;
}

/* The tile count of a delta payload: its header's third field (docs/protocol.md
 * "Delta frames"), read by inflating the first 8 bytes.  -1 if they do not
 * inflate. */
static int delta_ntiles(const uint8_t *payload, size_t n)
{
    uint8_t hd[8];
    z_stream zs;
    memset(&zs, 0, sizeof zs);
    if (inflateInit(&zs) != Z_OK)
        return -1;
    zs.next_in = (Bytef *)payload;
    zs.avail_in = (uInt)n;
    zs.next_out = hd;
    zs.avail_out = sizeof hd;
    int zr = inflate(&zs, Z_SYNC_FLUSH);
    inflateEnd(&zs);
    if ((zr != Z_OK && zr != Z_STREAM_END) || zs.avail_out != 0)
        return -1;
    uint32_t v = (uint32_t)hd[4] | (uint32_t)hd[5] << 8 | (uint32_t)hd[6] << 16 |
                 (uint32_t)hd[7] << 24;
    return v > (uint32_t)INT32_MAX ? -1 : (int)v;
}

int framedec_decode(framedec *f, const frame_header_info *h, const uint8_t *payload,
                    uint8_t *pixels, const char **why)
{
    int ch = frame_pixfmt_channels(h->pixfmt);
    size_t raw = (size_t)h->width * (size_t)h->height * (size_t)ch;
    switch (h->encoding) {
    case ENC_JPEG:
        if (framedec_jpeg(&f->tj, payload, h->nbytes, h->width, h->height, h->pixfmt, pixels) != 0) {
            *why = "corrupt JPEG frame";
            return -1;
        }
        f->last_tiles = -1;
        return 0;
    case ENC_DELTA: {
        if (!f->have_ref || f->ref_w != h->width || f->ref_h != h->height ||
            f->ref_pixfmt != h->pixfmt) {
            *why = "delta frame without a matching previous frame";
            return -1;
        }
        /* proto/frame.c's decoder, the one the server's tests use too; it
         * may leave the reference partly updated when it fails, so a failed
         * delta drops it (the connection is closed anyway). */
        if (frame_apply_delta(h, payload, f->ref) != 0) {
            f->have_ref = false;
            *why = "corrupt delta frame";
            return -1;
        }
        memcpy(pixels, f->ref, raw);
        f->last_tiles = delta_ntiles(payload, h->nbytes);
        return 0;
    }
    default:
        if (frame_decode(h, payload, pixels) != 0) {
            *why = "corrupt FRAME payload";
            return -1;
        }
        /* Every lossless full frame is the new reference. */
        if (growbuf_fit(&f->ref, &f->ref_cap, raw) != 0) {
            f->have_ref = false;
            *why = "out of memory for the reference frame";
            return -1;
        }
        memcpy(f->ref, pixels, raw);
        f->ref_w = h->width;
        f->ref_h = h->height;
        f->ref_pixfmt = h->pixfmt;
        f->have_ref = true;
        f->last_tiles = -1;
        return 0;
    }
}
