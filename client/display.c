/* The image area: the last frame converted through the visual's tables
 * into the XImage (MIT-SHM or not) and put into the back buffer; a banner
 * over it while the server is gone. */
#include <stdio.h>

#include "client/app.h"
#include "client/trace.h"
#include "proto/vocab.h"
#include "shared/timing.h"

int display_resize(app *a)
{
    rect r = a->region[RG_IMAGE];
    /* the image is at most as large as SIZE allows (proto/vocab.h) */
    int w = r.w > VOCAB_IMAGE_MAX ? VOCAB_IMAGE_MAX : r.w;
    int h = r.h > VOCAB_IMAGE_MAX ? VOCAB_IMAGE_MAX : r.h;
    if (a->img_ok && a->img.w == w && a->img.h == h)
        return 0;
    if (a->img_ok)
        ximage_destroy(&a->img, &a->vis);
    a->img_ok = ximage_create(&a->img, &a->vis, w, h, !a->args.no_shm) == 0;
    a->image_fresh = false;
    if (!a->img_ok) {
        app_message(a, true, "cannot create a %dx%d image", w, h);
        return -1;
    }
    trace("image %dx%d via %s", w, h, a->img.use_shm ? "MIT-SHM XShmPutImage" : "XPutImage");
    a->m.width = w < 16 ? 16 : w;
    a->m.height = h < 16 ? 16 : h;
    return 0;
}

bool display_ready(app *a) { return !a->img_ok || ximage_ready(&a->img); }

static void banner(app *a, rect r, const char *text, int col)
{
    int h = a->d.fh + 8;
    drw_rect(&a->d, r.x, r.y, r.w, h, COL_BLACK, 1);
    drw_text(&a->d, r.x + 6, r.y, r.w - 12, h, col, ALIGN_LEFT, text);
}

void display_image(app *a)
{
    rect r = a->region[RG_IMAGE];
    if (!a->img_ok || a->img.busy)
        return;
    if (a->have_frame) {
        if (a->frame_new || !a->image_fresh) {
            if (a->fw < a->img.w || a->fh < a->img.h)
                ximage_fill(&a->img, a->d.col[COL_BG]);
            ximage_convert(&a->img, &a->vis, a->frame, a->fpix, a->fw, a->fh);
            a->image_fresh = true;
        }
        ximage_put(&a->img, &a->vis, a->back, a->d.gc, r.x, r.y, r.w, r.h);
        if (r.w > a->img.w || r.h > a->img.h) {
            drw_rect(&a->d, r.x + a->img.w, r.y, r.w - a->img.w, r.h, COL_BG, 1);
            drw_rect(&a->d, r.x, r.y + a->img.h, r.w, r.h - a->img.h, COL_BG, 1);
        }
    } else {
        drw_rect(&a->d, r.x, r.y, r.w, r.h, COL_BLACK, 1);
        drw_text(&a->d, r.x, r.y, r.w, r.h, COL_DIM, ALIGN_CENTER,
                 a->connected ? "waiting for the first frame" : "not connected");
    }
    if (!a->connected && a->ever_connected)
        banner(a, r, "server gone: the last frame is kept; press Reconnect", COL_ERROR);
    if (a->frame_new) {
        a->frame_new = false;
        a->frame_times[a->nframe_times % FRAME_TIMES] = now_ms();
        a->frame_bytes_in[a->nframe_times % FRAME_TIMES] = a->net.bytes_in;
        a->nframe_times++;
        trace("shown frame %lu %dx%d via %s", a->frame_id, a->fw, a->fh,
              a->img.use_shm ? "shm" : "putimage");
    }
}
