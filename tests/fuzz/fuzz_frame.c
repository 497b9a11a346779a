/* Fuzz harness: the FRAME decoding the client does (docs/testing.md,
 * "Fuzzing").  The input is what a server sends; it goes, in pieces of
 * varying size, through one end of a socket pair into splatview's own
 * input state machine (client/net.c: lines, FRAME headers parsed with
 * frame_parse_header, payloads gathered and decoded by client/framedec.c:
 * zlib, raw, jpeg, delta onto the previous frame),
 * then the sending end is closed.  Every decoded frame's pixels are read;
 * every line handed over must be one line. */
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>

#include "client/net.h"
#include "proto/frame.h"
#include "proto/tokenize.h"
#include "tests/fuzz/fuzz_util.h"

static unsigned long frames, lines;
static bool down, verbose;

static void on_line(void *ctx, char *line)
{
    (void)ctx;
    size_t n = strlen(line);
    if (n > PROTO_MAX_LINE + 1 || memchr(line, '\n', n)) {
        fprintf(stderr, "fuzz_frame: the client handed over a bad line\n");
        abort();
    }
    lines++;
}

static void on_frame(void *ctx, const frame_header_info *h, const uint8_t *pixels)
{
    (void)ctx;
    if (h->width < 1 || h->height < 1 || h->width > 4096 || h->height > 4096 || h->pixfmt < 0 ||
        h->pixfmt > 2 || h->encoding < 0 || h->encoding > 3) {
        fprintf(stderr, "fuzz_frame: frame header out of its limits\n");
        abort();
    }
    size_t n = (size_t)h->width * (size_t)h->height * (size_t)frame_pixfmt_channels(h->pixfmt);
    volatile unsigned sum = 0;
    for (size_t i = 0; i < n; i += 61)
        sum += pixels[i];
    sum += pixels[n - 1];
    (void)sum;
    frames++;
}

static void on_down(void *ctx, const char *why)
{
    (void)ctx;
    (void)why;
    down = true;
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    signal(SIGPIPE, SIG_IGN);
    verbose = getenv("FUZZ_VERBOSE") != NULL;
    return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    int sv[2];
    if (socketpair(AF_UNIX, SOCK_STREAM, 0, sv) != 0)
        fuzz_die("socketpair");
    fcntl(sv[0], F_SETFL, fcntl(sv[0], F_GETFL) | O_NONBLOCK);
    fcntl(sv[1], F_SETFL, fcntl(sv[1], F_GETFL) | O_NONBLOCK);
    net_callbacks cb = {.line = on_line, .frame = on_frame, .down = on_down};
    net_conn c;
    net_init(&c, &cb, NULL);
    c.fd = sv[0];        /* as net_connect leaves it once connected */
    c.state = NET_UP;
    down = false;

    /* Piece sizes vary with the bytes (a frame split across reads). */
    size_t off = 0;
    unsigned piece = 1;
    while (off < size && !down) {
        size_t want = size - off;
        size_t chunk = (size_t)(piece % 5 == 0 ? 1 : piece % 5 == 1 ? 7 : 65536);
        if (chunk < want)
            want = chunk;
        ssize_t w = send(sv[1], data + off, want, MSG_NOSIGNAL);
        if (w > 0) {
            off += (size_t)w;
            piece += data[off - 1];
        } else if (w < 0 && errno != EAGAIN && errno != EINTR) {
            break;
        }
        net_handle(&c, POLLIN);
    }
    close(sv[1]);
    while (!down && c.state == NET_UP)
        net_handle(&c, POLLIN);  /* reads the rest, then EOF */
    net_free(&c);
    if (verbose)
        fprintf(stderr, "fuzz_frame: %lu frames, %lu lines so far\n", frames, lines);
    return 0;
}
