/* Command line of splatview (docs/splatview.1). */
#ifndef SPLATVIEW_ARGS_H
#define SPLATVIEW_ARGS_H

#include <stdbool.h>
#include <stddef.h>

enum sv_visual_mode { VISUAL_AUTO = 0, VISUAL_24 = 24, VISUAL_8 = 8 };

typedef struct sv_args {
    const char *display;     /* NULL: $DISPLAY */
    const char *geometry;
    const char *host;
    int port;
    const char *token_file;  /* NULL: no AUTH */
    int visual_mode;         /* enum sv_visual_mode */
    const char *exec;        /* -e "CMD; CMD; ..." or NULL */
    bool verbose;
    bool no_shm;             /* -noshm: XPutImage even where MIT-SHM exists */
    bool private_cmap;       /* -private: 8-bit visuals get a private colormap */
    const char *save_dir;    /* -save-dir: where Save with colour bar writes (default ".") */
    bool save_cbar;          /* -cbar: Save writes frame + colour bar locally from the start */
    int jpeg_quality;        /* -jpeg Q: JPEG frames while dragging at Q 1..100; 0 never */
} sv_args;

/* Fills a from argv.  Returns 0, 1 when -h asked for usage, or -1 with a
 * message in err. */
int args_parse(int argc, char **argv, sv_args *a, char *err, size_t errlen);
void args_usage(const char *prog);

#endif
