/* Frame encodings on the frame's threads (server/daemon/encode.h; docs/daemon.md,
 * "The remote path"). */
#include "server/daemon/encode.h"

#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <turbojpeg.h>
#include <zlib.h>

#include "proto/frame.h"
#include "server/data/vcache.h"
#include "server/parallel/render_frame.h"
#include "shared/timing.h"

/* ---- parallel zlib ------------------------------------------------------- */

/* Bands of at least this many bytes: below it the per-band set-up (a
 * deflate state, the dictionary) costs more than the band. */
#define PZ_MIN_BAND (32 * 1024)
/* Bands a thread: measured on 512x512 neghip with 2 threads (bench_encode),
 * 2 a thread gave 1.33-1.66 ms, 4 1.42-1.45, 8 1.08-1.15: a thread that
 * finishes a light band (flat background) takes another, so the threads
 * end together. */
#define PZ_BANDS_PER_THREAD 8
/* A band is primed with this much of what precedes it (deflate's window
 * is 32 KiB): for pixels two rows, so that the band's first row matches the
 * rows above as in one stream, at least 4 KiB.  Priming costs hashing every
 * byte of it, which level 1 does not do for the bytes it compresses (long
 * matches are not inserted): a 32 KiB dictionary made each band cost about
 * 0.05 ms more, for 0.2% of the size. */
#define PZ_DICT_MIN 4096
#define PZ_DICT_MAX 32768

typedef struct pz_job {
    const uint8_t *data;
    size_t len, band_len, cap; /* cap: a band's slot in buf */
    int level, nbands;
    size_t dict;               /* bytes of dictionary a band is primed with */
    uint8_t *buf;              /* 2-byte header, then nbands slots of cap bytes */
    size_t *out_len;
    uLong *adler;
    atomic_int next, failed;
} pz_job;

static int pz_bands_for(size_t len, int threads)
{
    if (threads <= 1 || len < 2 * PZ_MIN_BAND)
        return 1;
    size_t n = len / PZ_MIN_BAND;
    size_t want = (size_t)threads * PZ_BANDS_PER_THREAD;
    return (int)(n < want ? n : want);
}

static void pz_free(pz_job *j)
{
    if (!j)
        return;
    free(j->buf);
    free(j->out_len);
    free(j->adler);
    free(j);
}

static pz_job *pz_new(const uint8_t *data, size_t len, size_t row, int level, int nbands)
{
    pz_job *j = calloc(1, sizeof *j);
    if (!j)
        return NULL;
    j->data = data;
    j->len = len;
    j->level = level;
    j->dict = 2 * row < PZ_DICT_MIN ? PZ_DICT_MIN : 2 * row > PZ_DICT_MAX ? PZ_DICT_MAX : 2 * row;
    j->nbands = nbands < 1 ? 1 : nbands;
    j->band_len = (len + (size_t)j->nbands - 1) / (size_t)j->nbands;
    if (j->band_len == 0)
        j->band_len = 1;
    /* a raw stream of band_len bytes, its flush marker and final block */
    j->cap = compressBound((uLong)j->band_len) + 32;
    j->buf = malloc(2 + j->cap * (size_t)j->nbands + 4);
    j->out_len = calloc((size_t)j->nbands, sizeof *j->out_len);
    j->adler = calloc((size_t)j->nbands, sizeof *j->adler);
    atomic_init(&j->next, 0);
    atomic_init(&j->failed, 0);
    if (!j->buf || !j->out_len || !j->adler) {
        pz_free(j);
        return NULL;
    }
    return j;
}

/* A deflate state per thread, kept between frames (deflateReset): making
 * one allocates and clears about 270 KB, which cost more than compressing
 * a band of a typical frame (0.3-0.4 ms here, page faults included).
 * Freed when its thread exits. */
typedef struct pz_stream {
    z_stream zs;
    int level;
} pz_stream;

/* Process-wide on purpose: a pthread key names one slot in every thread, so
 * it exists once per process, made on first use (pthread_once) by whichever
 * encoding thread comes first; what it holds is per thread.  No struct could
 * own it: the threads that encode are the frame's render threads and the job
 * threads, which outlive any one encoder. */
static pthread_key_t pz_key;
static pthread_once_t pz_once = PTHREAD_ONCE_INIT;
static int pz_key_ok;

static void pz_stream_free(void *p)
{
    pz_stream *s = p;
    deflateEnd(&s->zs);
    free(s);
}

static void pz_key_init(void)
{
    pz_key_ok = pthread_key_create(&pz_key, pz_stream_free) == 0;
}

/* The calling thread's deflate state at level, reset; NULL on failure. */
static z_stream *pz_stream_get(int level)
{
    pthread_once(&pz_once, pz_key_init);
    pz_stream *s = pz_key_ok ? pthread_getspecific(pz_key) : NULL;
    if (s && s->level == level) {
        if (deflateReset(&s->zs) == Z_OK)
            return &s->zs;
    }
    if (s) {
        pthread_setspecific(pz_key, NULL);
        pz_stream_free(s);
    }
    s = calloc(1, sizeof *s);
    if (!s)
        return NULL;
    if (deflateInit2(&s->zs, level, Z_DEFLATED, -15, 8, Z_DEFAULT_STRATEGY) != Z_OK) {
        free(s);
        return NULL;
    }
    s->level = level;
    if (!pz_key_ok || pthread_setspecific(pz_key, s) != 0) {
        pz_stream_free(s);
        return NULL;
    }
    return &s->zs;
}

/* Band i: an independent raw deflate stream, primed with the 32 KiB before
 * it (so that it matches as well as one stream would at its start), ended
 * on a byte boundary by Z_SYNC_FLUSH, or by Z_FINISH for the last band. */
static int pz_band(pz_job *j, int i)
{
    size_t lo = (size_t)i * j->band_len;
    size_t hi = lo + j->band_len < j->len ? lo + j->band_len : j->len;
    if (lo > hi)
        lo = hi;
    bool last = i == j->nbands - 1;
    z_stream *zs = pz_stream_get(j->level);
    if (!zs)
        return -1;
    if (lo > 0 && j->level > 0) {
        size_t d = lo < j->dict ? lo : j->dict;
        if (deflateSetDictionary(zs, j->data + lo - d, (uInt)d) != Z_OK)
            return -1;
    }
    uint8_t *out = j->buf + 2 + (size_t)i * j->cap;
    zs->next_in = (Bytef *)(j->data + lo);
    zs->avail_in = (uInt)(hi - lo);
    zs->next_out = out;
    zs->avail_out = (uInt)j->cap;
    int zr = deflate(zs, last ? Z_FINISH : Z_SYNC_FLUSH);
    int ok = last ? zr == Z_STREAM_END : (zr == Z_OK && zs->avail_in == 0 && zs->avail_out > 0);
    j->out_len[i] = j->cap - zs->avail_out;
    j->adler[i] = adler32(adler32(0L, Z_NULL, 0), j->data + lo, (uInt)(hi - lo));
    return ok ? 0 : -1;
}

/* On every thread: takes bands until none is left. */
static void pz_work(pz_job *j)
{
    for (;;) {
        int i = atomic_fetch_add_explicit(&j->next, 1, memory_order_relaxed);
        if (i >= j->nbands)
            return;
        if (pz_band(j, i) != 0)
            atomic_store(&j->failed, 1);
    }
}

/* After every band is done: one zlib header, the bands' data moved
 * together in order, the combined adler32.  The buffer becomes the
 * payload (*out, *outlen); j keeps nothing. */
static int pz_join(pz_job *j, uint8_t **out, size_t *outlen)
{
    if (atomic_load(&j->failed))
        return -1;
    /* RFC 1950: CMF 0x78 (deflate, 32 KiB window); FLG with zlib's FLEVEL
     * for the level and the check bits. */
    static const uint8_t flg[4] = {0x01, 0x5e, 0x9c, 0xda};
    int lv = j->level;
    j->buf[0] = 0x78;
    j->buf[1] = flg[lv < 2 ? 0 : lv < 6 ? 1 : lv == 6 ? 2 : 3];
    size_t pos = 2;
    uLong adler = adler32(0L, Z_NULL, 0);
    for (int i = 0; i < j->nbands; i++) {
        uint8_t *src = j->buf + 2 + (size_t)i * j->cap;
        if (src != j->buf + pos)
            memmove(j->buf + pos, src, j->out_len[i]);
        pos += j->out_len[i];
        size_t lo = (size_t)i * j->band_len;
        size_t hi = lo + j->band_len < j->len ? lo + j->band_len : j->len;
        adler = i == 0 ? j->adler[0]
                       : adler32_combine(adler, j->adler[i], (z_off_t)(hi > lo ? hi - lo : 0));
    }
    j->buf[pos++] = (uint8_t)(adler >> 24);
    j->buf[pos++] = (uint8_t)(adler >> 16);
    j->buf[pos++] = (uint8_t)(adler >> 8);
    j->buf[pos++] = (uint8_t)adler;
    uint8_t *shrunk = realloc(j->buf, pos);
    *out = shrunk ? shrunk : j->buf;
    *outlen = pos;
    j->buf = NULL;
    return 0;
}

int pz_compress(const uint8_t *data, size_t len, int level, int nbands, uint8_t **out,
                size_t *outlen)
{
    pz_job *j = pz_new(data, len, 0, level, nbands);
    if (!j)
        return -1;
    pz_work(j);
    int rc = pz_join(j, out, outlen);
    pz_free(j);
    return rc;
}

/* ---- the delta reference -------------------------------------------------- */

void frame_ref_drop(frame_ref *r)
{
    if (r->px && r->budget)
        vcache_uncharge(r->budget, r->bytes);
    free(r->px);
    r->px = NULL;
    r->bytes = 0;
}

/* The reference becomes px (taken over), when its bytes fit in the memory
 * budget; else there is none (the next frame is full). */
static void ref_set(frame_ref *r, uint8_t *px, int w, int h, int pixfmt, size_t bytes)
{
    frame_ref_drop(r);
    if (r->budget) {
        sp_err err;
        if (vcache_charge(r->budget, bytes, &err) != 0) {
            free(px);
            return;
        }
    }
    r->px = px;
    r->w = w;
    r->h = h;
    r->pixfmt = pixfmt;
    r->bytes = bytes;
}

/* ---- the encoder ------------------------------------------------------------ */

typedef struct jpeg_job jpeg_job;
static void jpeg_job_free(jpeg_job *j);

int frame_encoder_init(frame_encoder *e, const uint8_t *rgba, int w, int h, int pixfmt,
                       int encoding, int level, int quality, bool delta, frame_ref *ref)
{
    memset(e, 0, sizeof *e);
    e->rgba = rgba;
    e->w = w;
    e->h = h;
    e->pixfmt = pixfmt;
    e->encoding = encoding;
    e->level = level;
    e->quality = quality;
    e->delta = delta && encoding != ENC_JPEG;
    e->ref = ref;
    e->delta_tiles = -1;
    e->raw_len = (size_t)w * (size_t)h * (size_t)frame_pixfmt_channels(pixfmt);
    atomic_init(&e->failed, 0);
    /* rgb8 JPEG reads the RGBA image as it is (TJPF_RGBX) */
    if (!(encoding == ENC_JPEG && pixfmt == PIX_RGB8)) {
        e->pixels = malloc(e->raw_len ? e->raw_len : 1);
        if (!e->pixels)
            return -1;
    }
    if (pool_barrier_init(&e->sync) != 0) {
        free(e->pixels);
        e->pixels = NULL;
        return -1;
    }
    return 0;
}

void frame_encoder_destroy(frame_encoder *e)
{
    free(e->pixels);
    free(e->draw);
    free(e->payload);
    pz_free(e->job[0]);
    pz_free(e->job[1]);
    jpeg_job_free(e->jpeg);
    e->jpeg = NULL;
    e->pixels = e->draw = e->payload = NULL;
    e->job[0] = e->job[1] = NULL;
    pool_barrier_destroy(&e->sync);
}

/* ---- JPEG ------------------------------------------------------------------ */

/* A TurboJPEG compressor per thread, kept like the deflate states (and its
 * key process-wide for the same reason as pz_key). */
static pthread_key_t tj_key;
static pthread_once_t tj_once = PTHREAD_ONCE_INIT;
static int tj_key_ok;

static void tj_free(void *h)
{
    tjDestroy(h);
}

static void tj_key_init(void)
{
    tj_key_ok = pthread_key_create(&tj_key, tj_free) == 0;
}

static tjhandle tj_get(void)
{
    pthread_once(&tj_once, tj_key_init);
    tjhandle h = tj_key_ok ? pthread_getspecific(tj_key) : NULL;
    if (h)
        return h;
    h = tjInitCompress();
    if (h && (!tj_key_ok || pthread_setspecific(tj_key, h) != 0)) {
        tjDestroy(h);
        h = NULL;
    }
    return h;
}

/* JPEG in bands: each band of JPEG_BAND_ROWS rows (a multiple of the
 * 16-row MCU of 4:2:0) is compressed as an image of its own by TurboJPEG,
 * with the same quality, so the same tables; the bands' entropy-coded
 * data are then joined into ONE baseline JPEG: band 0's headers with the
 * frame's height in SOF0 and a DRI (restart interval = one band's MCUs),
 * band 0's scan data, RST0, band 1's, RST1, ... (RSTn mod 8), EOI.  A
 * restart resets the DC predictors and the bit buffer, as a new image
 * starts, so the joined scan decodes to the bands' pixels. */
#define JPEG_BAND_ROWS 64
#define JPEG_MAX_BANDS 256

typedef struct jpeg_job {
    int nbands;
    unsigned char *out[JPEG_MAX_BANDS];
    unsigned long len[JPEG_MAX_BANDS];
    atomic_int next, failed;
} jpeg_job;

static int jpeg_band(frame_encoder *e, int i, unsigned char **out, unsigned long *len)
{
    tjhandle tj = tj_get();
    if (!tj)
        return -1;
    bool gray = e->pixfmt == PIX_GRAY8;
    int y0 = i * JPEG_BAND_ROWS, rows = e->h - y0 < JPEG_BAND_ROWS ? e->h - y0 : JPEG_BAND_ROWS;
    if (e->jpeg && e->jpeg->nbands == 1)
        rows = e->h;
    size_t pitch = (size_t)e->w * (gray ? 1 : 4);
    const uint8_t *src = (gray ? e->pixels : e->rgba) + (size_t)y0 * pitch;
    *out = NULL;
    *len = 0;
    if (tjCompress2(tj, src, e->w, (int)pitch, rows, gray ? TJPF_GRAY : TJPF_RGBX, out, len,
                    gray ? TJSAMP_GRAY : TJSAMP_420, e->quality, 0) != 0) {
        tjFree(*out);
        *out = NULL;
        return -1;
    }
    return 0;
}

static void jpeg_work(frame_encoder *e)
{
    jpeg_job *j = e->jpeg;
    for (;;) {
        int i = atomic_fetch_add_explicit(&j->next, 1, memory_order_relaxed);
        if (i >= j->nbands)
            return;
        if (jpeg_band(e, i, &j->out[i], &j->len[i]) != 0)
            atomic_store(&j->failed, 1);
    }
}

/* The scan of one band's image: [*s0, *s1) between its SOS header and its
 * EOI; hdr_end is where the SOS marker starts.  -1 if it is not laid out
 * as TurboJPEG writes (SOI, segments, SOS, data, EOI). */
static int jpeg_scan(const unsigned char *b, unsigned long n, size_t *sos, size_t *s0, size_t *s1,
                     size_t *sof)
{
    if (n < 4 || b[0] != 0xff || b[1] != 0xd8 || b[n - 2] != 0xff || b[n - 1] != 0xd9)
        return -1;
    size_t p = 2;
    *sof = 0;
    while (p + 4 <= n) {
        if (b[p] != 0xff)
            return -1;
        unsigned m = b[p + 1];
        size_t seg = (size_t)b[p + 2] << 8 | b[p + 3];
        if (m == 0xc0)
            *sof = p;
        if (m == 0xda) {
            *sos = p;
            *s0 = p + 2 + seg;
            *s1 = n - 2;
            return *sof && *s0 <= *s1 ? 0 : -1;
        }
        p += 2 + seg;
    }
    return -1;
}

static int jpeg_join(frame_encoder *e)
{
    jpeg_job *j = e->jpeg;
    if (atomic_load(&j->failed))
        return -1;
    if (j->nbands == 1) {
        e->len = j->len[0];
        e->payload = malloc(e->len ? e->len : 1);
        if (!e->payload)
            return -1;
        memcpy(e->payload, j->out[0], e->len);
        return 0;
    }
    size_t sos, s0, s1, sof, total = 0;
    for (int i = 0; i < j->nbands; i++) {
        if (jpeg_scan(j->out[i], j->len[i], &sos, &s0, &s1, &sof) != 0)
            return -1;
        total += i == 0 ? s1 : s1 - s0;
        total += 2; /* RSTn or EOI */
    }
    total += 6; /* DRI */
    uint8_t *o = malloc(total);
    if (!o)
        return -1;
    const unsigned char *b0 = j->out[0];
    jpeg_scan(b0, j->len[0], &sos, &s0, &s1, &sof);
    /* headers up to SOS, with the frame's height in SOF0 (after its
     * length and precision: bytes 5, 6 of the segment) */
    memcpy(o, b0, sos);
    o[sof + 5] = (uint8_t)(e->h >> 8);
    o[sof + 6] = (uint8_t)e->h;
    /* MCUs: 16 x 16 pixels in 4:2:0, 8 x 8 in gray */
    const int mcu = e->pixfmt == PIX_GRAY8 ? 8 : 16;
    const unsigned mcus = (unsigned)((e->w + mcu - 1) / mcu) * (unsigned)(JPEG_BAND_ROWS / mcu);
    size_t p = sos;
    const uint8_t dri[6] = {0xff, 0xdd, 0x00, 0x04, (uint8_t)(mcus >> 8), (uint8_t)mcus};
    memcpy(o + p, dri, 6);
    p += 6;
    memcpy(o + p, b0 + sos, s1 - sos);
    p += s1 - sos;
    for (int i = 1; i < j->nbands; i++) {
        o[p++] = 0xff;
        o[p++] = (uint8_t)(0xd0 + (i - 1) % 8);
        jpeg_scan(j->out[i], j->len[i], &sos, &s0, &s1, &sof);
        memcpy(o + p, j->out[i] + s0, s1 - s0);
        p += s1 - s0;
    }
    o[p++] = 0xff;
    o[p++] = 0xd9;
    e->payload = o;
    e->len = p;
    return 0;
}

static void jpeg_job_free(jpeg_job *j)
{
    if (!j)
        return;
    for (int i = 0; i < j->nbands; i++)
        tjFree(j->out[i]);
    free(j);
}

/* Thread 0: the bands (one with one thread; gray8 MCUs are 8 rows, so 64
 * rows suit both). */
static int jpeg_plan(frame_encoder *e, int T)
{
    jpeg_job *j = calloc(1, sizeof *j);
    if (!j)
        return -1;
    int n = (e->h + JPEG_BAND_ROWS - 1) / JPEG_BAND_ROWS;
    /* a restart interval is at most 65535 MCUs */
    bool fits = (size_t)((e->w + 7) / 8) * (JPEG_BAND_ROWS / 8) <= 65535;
    j->nbands = T <= 1 || n <= 1 || n > JPEG_MAX_BANDS || !fits ? 1 : n;
    atomic_init(&j->next, 0);
    atomic_init(&j->failed, 0);
    e->jpeg = j;
    return 0;
}

static void put_le(uint8_t *p, uint32_t v, int n)
{
    for (int i = 0; i < n; i++, v >>= 8)
        p[i] = (uint8_t)v;
}

/* The delta's content (docs/protocol.md, "Delta frames") against the
 * reference: tile_w, tile_h, ntiles, then each changed tile's index and
 * rows.  Returns 1 when a delta is worth trying (a reference of this size
 * and pixfmt, at most three quarters of the tiles changed), 0 when not, -1
 * out of memory. */
static int build_delta(frame_encoder *e)
{
    const frame_ref *r = e->ref;
    if (!e->delta || !r || !r->px || r->w != e->w || r->h != e->h || r->pixfmt != e->pixfmt)
        return 0;
    const size_t ch = (size_t)frame_pixfmt_channels(e->pixfmt);
    const int ntx = (e->w + DELTA_TILE_W - 1) / DELTA_TILE_W;
    const int nty = (e->h + DELTA_TILE_H - 1) / DELTA_TILE_H;
    const size_t stride = (size_t)e->w * ch;
    e->draw = malloc(8 + 4 * (size_t)ntx * (size_t)nty + e->raw_len);
    if (!e->draw)
        return -1;
    size_t pos = 8;
    uint32_t n = 0;
    for (int ty = 0; ty < nty; ty++) {
        int y0 = ty * DELTA_TILE_H, th = e->h - y0 < DELTA_TILE_H ? e->h - y0 : DELTA_TILE_H;
        for (int tx = 0; tx < ntx; tx++) {
            int x0 = tx * DELTA_TILE_W, tw = e->w - x0 < DELTA_TILE_W ? e->w - x0 : DELTA_TILE_W;
            size_t off = (size_t)y0 * stride + (size_t)x0 * ch, row = (size_t)tw * ch;
            bool same = true;
            for (int y = 0; y < th && same; y++)
                same = memcmp(e->pixels + off + (size_t)y * stride, r->px + off + (size_t)y * stride,
                              row) == 0;
            if (same)
                continue;
            put_le(e->draw + pos, (uint32_t)(ty * ntx + tx), 4);
            pos += 4;
            for (int y = 0; y < th; y++, pos += row)
                memcpy(e->draw + pos, e->pixels + off + (size_t)y * stride, row);
            n++;
        }
    }
    /* Most tiles changed (the camera moved): the delta would save only the
     * unchanged tiles, which zlib packs to almost nothing in a full frame
     * anyway (a flat background), so it is not worth compressing twice:
     * the full frame alone (a rotating lossless client took twice the
     * encode time trying both). */
    if ((uint64_t)n * 4 > (uint64_t)ntx * (uint64_t)nty * 3)
        return 0;
    put_le(e->draw, DELTA_TILE_W, 2);
    put_le(e->draw + 2, DELTA_TILE_H, 2);
    put_le(e->draw + 4, n, 4);
    e->draw_len = pos;
    e->delta_tiles = (int)n;
    return 1;
}

/* Thread 0, once the frame is encoded: a lossless frame sent with delta on
 * becomes the reference (the pixels are taken over, not copied, unless a
 * raw payload is those pixels); anything else leaves none. */
static void update_ref(frame_encoder *e)
{
    if (!e->ref)
        return;
    if (!e->delta || e->enc_out == ENC_JPEG) {
        frame_ref_drop(e->ref);
        return;
    }
    uint8_t *px = e->pixels;
    if (e->payload == e->pixels) {
        px = malloc(e->raw_len ? e->raw_len : 1);
        if (!px) {
            frame_ref_drop(e->ref);
            return;
        }
        memcpy(px, e->pixels, e->raw_len);
    } else {
        e->pixels = NULL;
    }
    ref_set(e->ref, px, e->w, e->h, e->pixfmt, e->raw_len);
}

static size_t stride_of(const frame_encoder *e)
{
    return (size_t)e->w * (size_t)frame_pixfmt_channels(e->pixfmt);
}

/* Thread 0 between the phases; sets e->job[k] for the next phase. */
static void plan_first(frame_encoder *e, int T)
{
    int d = build_delta(e);
    if (d < 0) {
        e->rc = -1;
        return;
    }
    if (d == 1) {
        e->job[0] = pz_new(e->draw, e->draw_len, 0, e->level, pz_bands_for(e->draw_len, T));
        e->need_full = true;
    } else if (e->encoding == ENC_ZLIB) {
        e->job[0] = pz_new(e->pixels, e->raw_len, stride_of(e), e->level,
                           pz_bands_for(e->raw_len, T));
    } else {
        e->payload = e->pixels; /* raw: the pixels are the payload */
        e->len = e->raw_len;
        e->enc_out = ENC_RAW;
        return;
    }
    if (!e->job[0])
        e->rc = -1;
}

static void plan_second(frame_encoder *e, int T)
{
    if (e->rc || !e->job[0])
        return;
    uint8_t *out;
    size_t len;
    if (pz_join(e->job[0], &out, &len) != 0) {
        e->rc = -1;
        return;
    }
    pz_free(e->job[0]);
    e->job[0] = NULL;
    e->payload = out;
    e->len = len;
    if (!e->need_full) {
        e->enc_out = ENC_ZLIB;
        return;
    }
    e->enc_out = ENC_DELTA;
    if (e->encoding == ENC_RAW)
        return; /* the full frame's size is known: compared in finish */
    /* Deflate codes 258 bytes in no less than 2 bits (a length and a
     * distance code), so a zlib stream of n bytes is at least (n - 1) /
     * 1032 + 6 bytes long: a delta shorter than that is smaller than the
     * full frame without compressing it. */
    if (len < (e->raw_len > 0 ? (e->raw_len - 1) / 1032 : 0) + 6) {
        e->need_full = false;
        return;
    }
    e->job[1] = pz_new(e->pixels, e->raw_len, stride_of(e), e->level, pz_bands_for(e->raw_len, T));
    if (!e->job[1])
        e->rc = -1;
}

static void finish(frame_encoder *e)
{
    if (e->rc)
        return;
    if (e->need_full) {
        /* the delta (e->payload) against the full frame: the smaller goes */
        uint8_t *full = NULL;
        size_t flen = e->raw_len;
        int enc = ENC_RAW;
        if (e->job[1]) {
            if (pz_join(e->job[1], &full, &flen) != 0) {
                e->rc = -1;
                return;
            }
            pz_free(e->job[1]);
            e->job[1] = NULL;
            enc = ENC_ZLIB;
        }
        if (e->len >= flen) {
            free(e->payload);
            e->payload = enc == ENC_RAW ? e->pixels : full;
            e->len = flen;
            e->enc_out = enc;
            e->delta_tiles = -1;
        } else {
            free(full);
        }
    }
    update_ref(e);
    if (e->payload == e->pixels)
        e->pixels = NULL; /* handed over with the payload */
}

/* Frames smaller than this are encoded by thread 0 alone (the others
 * return at once): at 256 x 256 rgb8 zlib 1 takes ~0.7 ms on one thread,
 * and the phases' barriers cost more than they save when the frame's other
 * thread is not running (a loaded machine: render threads run at nice +5). */
#define ENC_PARALLEL_MIN_BYTES (256 * 1024)

void frame_encode_task(void *arg, int t, int T)
{
    frame_encoder *e = arg;
    if (T > 1 && e->raw_len < ENC_PARALLEL_MIN_BYTES) {
        if (t != 0)
            return;
        T = 1;
    }
    /* 1: the pixel format, by rows (rgb8 JPEG reads the RGBA image) */
    if (e->pixels) {
        int y0 = (int)((long)e->h * t / T), y1 = (int)((long)e->h * (t + 1) / T);
        size_t ch = (size_t)frame_pixfmt_channels(e->pixfmt);
        frame_convert(e->rgba + (size_t)y0 * (size_t)e->w * 4, e->w, y1 - y0, e->pixfmt,
                      e->pixels + (size_t)y0 * (size_t)e->w * ch);
    }
    if (e->encoding == ENC_JPEG) {
        /* JPEG bands on every thread, joined by thread 0 */
        if (t == 0 && jpeg_plan(e, T) != 0)
            e->rc = -1;
        pool_barrier_wait(&e->sync, T);
        if (e->jpeg)
            jpeg_work(e);
        pool_barrier_wait(&e->sync, T);
        if (t == 0) {
            if (e->rc == 0 && jpeg_join(e) != 0)
                e->rc = -1;
            e->enc_out = ENC_JPEG;
            update_ref(e);
        }
        return;
    }
    pool_barrier_wait(&e->sync, T);
    /* 2: the delta's tiles, then the first stream's bands */
    if (t == 0)
        plan_first(e, T);
    pool_barrier_wait(&e->sync, T);
    if (e->job[0])
        pz_work(e->job[0]);
    pool_barrier_wait(&e->sync, T);
    /* 3: a delta that may not be smaller: the full frame's bands too */
    if (t == 0)
        plan_second(e, T);
    pool_barrier_wait(&e->sync, T);
    if (e->job[1]) {
        pz_work(e->job[1]);
        pool_barrier_wait(&e->sync, T);
    }
    if (t == 0)
        finish(e);
}

/* The encoder's result handed to out (the payload taken), or the error. */
static int take_encoded(frame_encoder *fe, encoded_frame *out, sp_err *err)
{
    int rc = 0;
    if (fe->rc != 0) {
        rc = sp_fail(err, SP_INTERNAL, "frame encoding failed");
    } else {
        out->payload = fe->payload;
        out->len = fe->len;
        out->raw_len = fe->raw_len;
        out->enc_out = fe->enc_out;
        fe->payload = NULL;
    }
    frame_encoder_destroy(fe);
    return rc;
}

int frame_render_encoded(render_context *ctx, const volume *v, const render_params *p,
                         uint8_t *rgba, const frame_format *f, render_stats *st,
                         encoded_frame *out, sp_err *err)
{
    memset(out, 0, sizeof *out);
    frame_encoder fe;
    if (frame_encoder_init(&fe, rgba, p->view.width, p->view.height, f->pixfmt, f->encoding,
                           f->level, f->quality, f->delta, f->ref) != 0)
        return sp_fail(err, SP_TOO_LARGE, "out of memory for a %dx%d image", p->view.width,
                       p->view.height);
    render_post post = {frame_encode_task, &fe, 0};
    int rc = render_frame_post(ctx, v, p, rgba, &post, st, err);
    out->encode_ms = post.ms;
    if (rc) {
        frame_encoder_destroy(&fe);
        return rc;
    }
    return take_encoded(&fe, out, err);
}

int frame_encode_now(const uint8_t *rgba, int w, int h, const frame_format *f, encoded_frame *out,
                     sp_err *err)
{
    memset(out, 0, sizeof *out);
    frame_encoder fe;
    if (frame_encoder_init(&fe, rgba, w, h, f->pixfmt, f->encoding, f->level, f->quality, f->delta,
                           f->ref) != 0)
        return sp_fail(err, SP_TOO_LARGE, "out of memory for a %dx%d image", w, h);
    double t0 = now_ms();
    frame_encode_task(&fe, 0, 1);
    out->encode_ms = now_ms() - t0;
    return take_encoded(&fe, out, err);
}
