#include "client/framedec.h"

#include <stdlib.h>
#include <string.h>
#include <turbojpeg.h>
#include <zlib.h>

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
    free(f->scratch);
    framedec_init(f);
}

void framedec_reset(framedec *f)
{
    f->have_ref = false;
    f->last_tiles = -1;
}

static int grow(uint8_t **buf, size_t *cap, size_t need)
{
    if (need <= *cap)
        return 0;
    uint8_t *p = realloc(*buf, need);
    if (!p)
        return -1;
    *buf = p;
    *cap = need;
    return 0;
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

static uint32_t le32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

/* Walks the tile list; with ref NULL only checks it.  Tiles are row-major
 * from the top left, ceil(w/tile_w) a row, clipped at the right and bottom
 * edges; indices increase. */
static int walk_tiles(const uint8_t *list, size_t n, int w, int h, int ch, uint8_t *ref)
{
    if (n < 8)
        return -1;
    int tw = list[0] | list[1] << 8, th = list[2] | list[3] << 8;
    uint32_t ntiles = le32(list + 4);
    if (tw < 1 || th < 1)
        return -1;
    uint32_t cols = (uint32_t)((w + tw - 1) / tw), rows = (uint32_t)((h + th - 1) / th);
    uint64_t total = (uint64_t)cols * rows;
    if (ntiles > total)
        return -1;
    size_t pos = 8;
    int64_t prev = -1;
    for (uint32_t k = 0; k < ntiles; k++) {
        if (n - pos < 4)
            return -1;
        uint32_t i = le32(list + pos);
        pos += 4;
        if ((int64_t)i <= prev || i >= total)
            return -1;
        prev = i;
        int x0 = (int)(i % cols) * tw, y0 = (int)(i / cols) * th;
        int cw = w - x0 < tw ? w - x0 : tw, chh = h - y0 < th ? h - y0 : th;
        size_t row = (size_t)cw * (size_t)ch, bytes = row * (size_t)chh;
        if (n - pos < bytes)
            return -1;
        if (ref)
            for (int y = 0; y < chh; y++)
                memcpy(ref + ((size_t)(y0 + y) * (size_t)w + (size_t)x0) * (size_t)ch,
                       list + pos + (size_t)y * row, row);
        pos += bytes;
    }
    return pos == n ? (int)ntiles : -1;
}

int framedec_apply_tiles(const uint8_t *list, size_t n, int w, int h, int channels, uint8_t *ref)
{
    if (walk_tiles(list, n, w, h, channels, NULL) < 0)
        return -1;
    return walk_tiles(list, n, w, h, channels, ref);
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
        size_t bound = 8 + 4 * (size_t)h->width * (size_t)h->height + raw;
        if (grow(&f->scratch, &f->scratch_cap, bound) != 0) {
            *why = "out of memory for a delta frame";
            return -1;
        }
        uLongf got = (uLongf)bound;
        uLong used = (uLong)h->nbytes;
        int tiles = -1;
        if (uncompress2(f->scratch, &got, payload, &used) == Z_OK && used == h->nbytes)
            tiles = framedec_apply_tiles(f->scratch, got, h->width, h->height, ch, f->ref);
        if (tiles < 0) {
            *why = "corrupt delta frame";
            return -1;
        }
        memcpy(pixels, f->ref, raw);
        f->last_tiles = tiles;
        return 0;
    }
    default:
        if (frame_decode(h, payload, pixels) != 0) {
            *why = "corrupt FRAME payload";
            return -1;
        }
        /* Every lossless full frame is the new reference. */
        if (grow(&f->ref, &f->ref_cap, raw) != 0) {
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
