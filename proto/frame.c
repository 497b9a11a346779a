#include "proto/frame.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <zlib.h>

#include "proto/vocab.h"

/* The names are the vocabulary's (proto/vocab.c), in the enums' order. */
const char *frame_pixfmt_name(int pixfmt) { return vocab_pixfmts.names[pixfmt]; }
const char *frame_encoding_name(int enc) { return vocab_frame_encodings.names[enc]; }

/* Exact case: FRAME headers are written by the server in lower case. */
static int parse_name(const char *name, const vocab_names *set)
{
    for (int i = 0; i < set->n; i++)
        if (strcmp(name, set->names[i]) == 0)
            return i;
    return -1;
}

int frame_pixfmt_parse(const char *name) { return parse_name(name, &vocab_pixfmts); }
int frame_encoding_parse(const char *name) { return parse_name(name, &vocab_frame_encodings); }

int frame_pixfmt_channels(int pixfmt)
{
    return pixfmt == PIX_RGBA8 ? 4 : pixfmt == PIX_GRAY8 ? 1 : 3;
}

void frame_convert(const uint8_t *rgba, int w, int h, int pixfmt, uint8_t *out)
{
    size_t n = (size_t)w * (size_t)h;
    switch (pixfmt) {
    case PIX_RGBA8:
        memcpy(out, rgba, n * 4);
        break;
    case PIX_RGB8:
        for (size_t i = 0; i < n; i++) {
            out[3 * i] = rgba[4 * i];
            out[3 * i + 1] = rgba[4 * i + 1];
            out[3 * i + 2] = rgba[4 * i + 2];
        }
        break;
    default: /* gray8: Rec. 601 luma, integer weights summing to 1024 */
        for (size_t i = 0; i < n; i++)
            out[i] = (uint8_t)((306u * rgba[4 * i] + 601u * rgba[4 * i + 1] +
                                117u * rgba[4 * i + 2] + 512u) >> 10);
        break;
    }
}

int frame_encode(const uint8_t *pixels, size_t n, int enc, int level, uint8_t **payload,
                 size_t *len)
{
    if (enc == ENC_RAW) {
        *payload = malloc(n ? n : 1);
        if (!*payload)
            return -1;
        memcpy(*payload, pixels, n);
        *len = n;
        return 0;
    }
    uLongf cap = compressBound((uLong)n);
    uint8_t *buf = malloc(cap);
    if (!buf)
        return -1;
    if (compress2(buf, &cap, pixels, (uLong)n, level) != Z_OK) {
        free(buf);
        return -1;
    }
    *payload = buf;
    *len = cap;
    return 0;
}

int frame_header(char *buf, size_t bufsize, unsigned long id, int w, int h, int pixfmt, int enc,
                 size_t nbytes)
{
    return snprintf(buf, bufsize, "FRAME %lu %d %d %s %s %zu\n", id, w, h,
                    frame_pixfmt_name(pixfmt), frame_encoding_name(enc), nbytes);
}

size_t frame_payload_bound(int w, int h, int pixfmt, int enc)
{
    size_t px = (size_t)w * (size_t)h, raw = px * (size_t)frame_pixfmt_channels(pixfmt);
    switch (enc) {
    case ENC_RAW: return raw;
    case ENC_JPEG: return (size_t)(w + 15) * (size_t)(h + 15) * 6 + 2048;
    /* 8 bytes of header, then at worst every 1x1 tile with its index. */
    case ENC_DELTA: return compressBound((uLong)(8 + 4 * px + raw)) + 64;
    default: return compressBound((uLong)raw) + 64;
    }
}

int frame_parse_header(const char *line, frame_header_info *out)
{
    char fmt[16], enc[16];
    unsigned long id;
    int w, h;
    size_t nbytes;
    char tail;
    if (sscanf(line, "FRAME %lu %d %d %15s %15s %zu%c", &id, &w, &h, fmt, enc, &nbytes, &tail) != 6)
        return -1;
    int pf = frame_pixfmt_parse(fmt), en = frame_encoding_parse(enc);
    if (pf < 0 || en < 0 || w < 1 || h < 1 || w > VOCAB_IMAGE_MAX || h > VOCAB_IMAGE_MAX)
        return -1;
    size_t raw = (size_t)w * (size_t)h * (size_t)frame_pixfmt_channels(pf);
    if (en == ENC_RAW && nbytes != raw)
        return -1;
    if (nbytes > frame_payload_bound(w, h, pf, en))
        return -1;
    out->id = id;
    out->width = w;
    out->height = h;
    out->pixfmt = pf;
    out->encoding = en;
    out->nbytes = nbytes;
    return 0;
}

int frame_decode(const frame_header_info *h, const uint8_t *payload, uint8_t *pixels)
{
    size_t raw = (size_t)h->width * (size_t)h->height * (size_t)frame_pixfmt_channels(h->pixfmt);
    if (h->encoding != ENC_RAW && h->encoding != ENC_ZLIB)
        return -1;
    if (h->encoding == ENC_RAW) {
        if (h->nbytes != raw)
            return -1;
        memcpy(pixels, payload, raw);
        return 0;
    }
    if (h->encoding != ENC_ZLIB)
        return -1;
    uLongf got = (uLongf)raw;
    if (uncompress(pixels, &got, payload, (uLong)h->nbytes) != Z_OK || got != raw)
        return -1;
    return 0;
}

static uint32_t get_le(const uint8_t *p, int n)
{
    uint32_t v = 0;
    for (int i = n - 1; i >= 0; i--)
        v = v << 8 | p[i];
    return v;
}

int frame_apply_delta(const frame_header_info *h, const uint8_t *payload, uint8_t *pixels)
{
    if (h->encoding != ENC_DELTA)
        return -1;
    const size_t ch = (size_t)frame_pixfmt_channels(h->pixfmt);
    const size_t raw = (size_t)h->width * (size_t)h->height * ch;
    /* The header first, then (now that the tile size is known) at most
     * every tile with its index. */
    uint8_t hd[8];
    z_stream zs;
    memset(&zs, 0, sizeof zs);
    if (inflateInit(&zs) != Z_OK)
        return -1;
    zs.next_in = (Bytef *)payload;
    zs.avail_in = (uInt)h->nbytes;
    zs.next_out = hd;
    zs.avail_out = sizeof hd;
    int zr = inflate(&zs, Z_SYNC_FLUSH);
    const int tw = (int)get_le(hd, 2), th = (int)get_le(hd + 2, 2);
    if ((zr != Z_OK && zr != Z_STREAM_END) || zs.avail_out != 0 || tw < 1 || th < 1) {
        inflateEnd(&zs);
        return -1;
    }
    const uint32_t ntiles = get_le(hd + 4, 4);
    const int ntx = (h->width + tw - 1) / tw, nty = (h->height + th - 1) / th;
    if ((uint64_t)ntiles > (uint64_t)ntx * (uint64_t)nty) {
        inflateEnd(&zs);
        return -1;
    }
    size_t cap = 4 * (size_t)ntiles + raw + 1, got_len = 8;
    uint8_t *buf = malloc(cap + 8);
    if (!buf) {
        inflateEnd(&zs);
        return -1;
    }
    memcpy(buf, hd, 8);
    zs.next_out = buf + 8;
    zs.avail_out = (uInt)cap;
    zr = zr == Z_STREAM_END ? zr : inflate(&zs, Z_FINISH);
    got_len += cap - zs.avail_out;
    inflateEnd(&zs);
    int rc = -1;
    if (zr != Z_STREAM_END || zs.avail_in != 0)
        goto out;
    size_t pos = 8;
    long last = -1;
    for (uint32_t k = 0; k < ntiles; k++) {
        if (got_len - pos < 4)
            goto out;
        uint32_t idx = get_le(buf + pos, 4);
        pos += 4;
        if ((long)idx <= last || idx >= (uint32_t)ntx * (uint32_t)nty)
            goto out;
        last = (long)idx;
        int x0 = (int)(idx % (uint32_t)ntx) * tw, y0 = (int)(idx / (uint32_t)ntx) * th;
        int cw = h->width - x0 < tw ? h->width - x0 : tw;
        int chh = h->height - y0 < th ? h->height - y0 : th;
        size_t row = (size_t)cw * ch;
        if ((got_len - pos) / row < (size_t)chh)
            goto out;
        for (int y = 0; y < chh; y++, pos += row)
            memcpy(pixels + ((size_t)(y0 + y) * (size_t)h->width + (size_t)x0) * ch, buf + pos,
                   row);
    }
    rc = pos == got_len ? 0 : -1;
out:
    free(buf);
    return rc;
}
