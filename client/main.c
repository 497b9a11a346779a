/* splatview: the scientist's side of splatd.  A thin Xlib client (no
 * toolkit) that talks protocol v1 over one outbound TCP connection, shows
 * the frames splatd streams, and draws its own control panels.
 * See docs/splatview.1. */
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <X11/Xlib.h>
#include <X11/Xutil.h>

#include "client/app.h"
#include "client/config.h"
#include "client/trace.h"

/* SIGTERM and SIGINT end the main loop through the self-pipe, so that the
 * client exits through its normal cleanup. */
static void on_signal(int sig)
{
    (void)sig;
    int saved = errno;
    ssize_t n = write(app_signal_pipe[1], "x", 1);
    (void)n;
    errno = saved;
}

static int read_token(const char *path, char *out, size_t n, char *err, size_t errlen)
{
    FILE *f = fopen(path, "r");
    if (!f) {
        snprintf(err, errlen, "cannot read token file %s: %s", path, strerror(errno));
        return -1;
    }
    if (!fgets(out, (int)n, f))
        out[0] = '\0';
    fclose(f);
    out[strcspn(out, "\r\n")] = '\0';
    if (!out[0]) {
        snprintf(err, errlen, "token file %s is empty", path);
        return -1;
    }
    return 0;
}

static int open_window(app *a, char *err, size_t errlen)
{
    int x = 0, y = 0;
    unsigned w = 1000, h = 740;
    int flags = XParseGeometry(a->args.geometry, &x, &y, &w, &h);
    if (!(flags & (WidthValue | HeightValue)) && !(flags & (XValue | YValue))) {
        snprintf(err, errlen, "bad -geometry '%s'", a->args.geometry);
        return -1;
    }
    if (w < 400)
        w = 400;
    if (h < 400)
        h = 400;
    if (w > 4096)
        w = 4096;
    if (h > 4096)
        h = 4096;
    if (flags & XNegative)
        x += DisplayWidth(a->dpy, a->screen) - (int)w;
    if (flags & YNegative)
        y += DisplayHeight(a->dpy, a->screen) - (int)h;
    XSetWindowAttributes wa = {0};
    wa.colormap = a->vis.cmap;
    wa.border_pixel = 0;
    wa.background_pixel = a->vis.ui[COL_BG];
    wa.event_mask = ExposureMask | KeyPressMask | ButtonPressMask | ButtonReleaseMask |
                    ButtonMotionMask | StructureNotifyMask;
    a->win = XCreateWindow(a->dpy, RootWindow(a->dpy, a->screen), x, y, w, h, 0, a->vis.depth,
                           InputOutput, a->vis.visual,
                           CWColormap | CWBorderPixel | CWBackPixel | CWEventMask, &wa);
    a->win_w = (int)w;
    a->win_h = (int)h;
    char title[300];
    snprintf(title, sizeof title, "splatview %s:%d", a->args.host, a->args.port);
    XStoreName(a->dpy, a->win, title);
    XClassHint ch = {.res_name = "splatview", .res_class = "Splatview"};
    XSetClassHint(a->dpy, a->win, &ch);
    XSizeHints *sh = XAllocSizeHints();
    if (sh) {
        sh->flags = PMinSize | ((flags & (XValue | YValue)) ? USPosition : 0) | USSize;
        sh->min_width = sh->min_height = 400;
        sh->x = x;
        sh->y = y;
        sh->width = (int)w;
        sh->height = (int)h;
        XSetWMNormalHints(a->dpy, a->win, sh);
        XFree(sh);
    }
    a->wm_delete = XInternAtom(a->dpy, "WM_DELETE_WINDOW", False);
    XSetWMProtocols(a->dpy, a->win, &a->wm_delete, 1);
    a->back = XCreatePixmap(a->dpy, a->win, w, h, (unsigned)a->vis.depth);
    if (drw_init(&a->d, a->dpy, a->back, &a->vis) != 0) {
        snprintf(err, errlen, "cannot load the font %s or %s", SV_FONT, SV_FONT_FALLBACK);
        return -1;
    }
    return 0;
}

static void cleanup(app *a)
{
    net_free(&a->net);
    if (a->dpy) {
        if (a->img_ok)
            ximage_destroy(&a->img, &a->vis);
        drw_free(&a->d);
        if (a->back)
            XFreePixmap(a->dpy, a->back);
        if (a->win)
            XDestroyWindow(a->dpy, a->win);
        visual_close(&a->vis);
        XCloseDisplay(a->dpy);
    }
    strlist *lists[] = {&a->collect, &a->files, &a->file_paths, &a->vars, &a->var_units,
                        &a->var_names, &a->info, &a->stats};
    for (unsigned i = 0; i < sizeof lists / sizeof lists[0]; i++)
        strlist_free(lists[i]);
    free(a->frame);
    for (int i = 0; i < 2; i++)
        if (app_signal_pipe[i] >= 0)
            close(app_signal_pipe[i]);
}

int main(int argc, char **argv)
{
    app *a = calloc(1, sizeof *a);
    if (!a) {
        fprintf(stderr, "splatview: out of memory\n");
        return 1;
    }
    char err[512];
    int rc = args_parse(argc, argv, &a->args, err, sizeof err);
    if (rc != 0) {
        if (rc < 0)
            fprintf(stderr, "splatview: %s\n", err);
        args_usage(argv[0]);
        free(a);
        return rc < 0 ? 2 : 0;
    }
    trace_enabled = a->args.verbose;
    signal(SIGPIPE, SIG_IGN);
    if (pipe(app_signal_pipe) != 0) {
        fprintf(stderr, "splatview: pipe: %s\n", strerror(errno));
        free(a);
        return 1;
    }
    for (int i = 0; i < 2; i++) {
        fcntl(app_signal_pipe[i], F_SETFL, fcntl(app_signal_pipe[i], F_GETFL) | O_NONBLOCK);
        fcntl(app_signal_pipe[i], F_SETFD, FD_CLOEXEC);
    }
    struct sigaction sa = {0};
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    if (a->args.token_file) {
        if (read_token(a->args.token_file, a->token, sizeof a->token, err, sizeof err) != 0) {
            fprintf(stderr, "splatview: %s\n", err);
            free(a);
            return 1;
        }
        a->have_token = true;
    }
    a->dpy = XOpenDisplay(a->args.display);
    if (!a->dpy) {
        fprintf(stderr, "splatview: cannot open display %s\n",
                a->args.display ? a->args.display : "(DISPLAY unset)");
        free(a);
        return 1;
    }
    a->screen = DefaultScreen(a->dpy);
    model_defaults(&a->m);
    session_init(a);
    rc = 1;
    static const unsigned ui_colours[NCOLOURS] = SV_COLOUR_TABLE;
    if (visual_open(&a->vis, a->dpy, a->screen, a->args.visual_mode, a->args.private_cmap,
                    ui_colours, NCOLOURS, err, sizeof err) != 0) {
        fprintf(stderr, "splatview: %s\n", err);
        goto out;
    }
    trace("visual %s (id 0x%lx)", a->vis.desc, (unsigned long)XVisualIDFromVisual(a->vis.visual));
    /* A grey display needs no colour: ask for gray8 (a third of the bytes). */
    if (a->vis.kind == VK_GREY)
        a->m.pixfmt = PIX_GRAY8;
    a->shm_event = a->args.no_shm ? -1 : ximage_completion_event(a->dpy);
    if (open_window(a, err, sizeof err) != 0) {
        fprintf(stderr, "splatview: %s\n", err);
        goto out;
    }
    trace("window 0x%lx", (unsigned long)a->win);
    panels_build(a);
    panels_layout(a);
    display_resize(a);
    XMapWindow(a->dpy, a->win);
    a->running = true;
    session_connect(a);
    rc = app_run(a);
out:
    cleanup(a);
    free(a);
    return rc;
}
