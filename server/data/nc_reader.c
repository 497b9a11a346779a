/* The reader process of a netCDF dataset (contract in nc_reader.h).
 *
 * Wire (a SOCK_STREAM socket pair, one request at a time): the daemon sends
 * a fixed-size reader_request (an open's with the file's descriptor,
 * SCM_RIGHTS); the reader answers a reader_reply, followed for an open by
 * the metadata message (ds_meta.h) and for a load by the volume's nx*ny*nz
 * float values and then as many validity bytes, written straight from its
 * buffers and read straight into the daemon's volume.  The daemon waits with poll and a deadline; EOF on
 * the socket means the reader died (it never closes it otherwise), and
 * waitpid says how. */
/* memfd_create (the warm-up) */
#define _GNU_SOURCE
#include "server/data/nc_reader.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <netcdf.h>
#include <netcdf_mem.h>
#ifdef __linux__
#include <sys/prctl.h>
#endif

#include "server/data/dataset_internal.h"
#include "server/data/ds_meta.h"
#include "server/data/hdf5_guard.h"
#include "shared/timing.h"

extern char **environ;

/* A reader is started as READER_EXE READER_FLAG <fd> <parent pid>; its
 * environment has CHILD_ENV set, so that a program started so which lacks
 * the entry call (and so runs its own main instead) cannot start readers
 * of its own in turn. */
#define READER_FLAG "--reader-child"
#define CHILD_ENV "SPLATD_NC_READER_CHILD"
#define READER_EXE "/proc/self/exe"
#define DEFAULT_TIMEOUT_S 30.0
/* A load may take nc_reader_timeout_s() plus one second per this many
 * bytes of volume: generous for inflating chunks from a slow disk, still a
 * bound on a reader that loops. */
#define LOAD_BYTES_PER_S (16.0 * 1024 * 1024)
#define REQUEST_MAGIC 0x6e637271u /* "ncrq" */
#define REPLY_MAGIC 0x6e637270u   /* "ncrp" */
#define READY_MAGIC 0x6e637279u   /* "ncry": the reader's first word, once it is up */
/* A load's progress, sent before its reply (a reader_reply with this magic,
 * count planes done of total): at most every PROGRESS_EVERY_MS, and at the
 * last plane. */
#define PROGRESS_MAGIC 0x6e637067u /* "ncpg" */
#define PROGRESS_EVERY_MS 50.0
/* For tests only (docs/data.md, "Hostile files: the reader process",
 * Failures): a reader started with this variable set exits with status 1
 * before it says it is ready, as one that cannot start (its libraries fail
 * to load, memory runs out) does. */
#define TEST_FAIL_START_ENV "SPLATD_TEST_READER_FAIL_START"

enum { REQ_OPEN = 1, REQ_LOAD = 2, REQ_FAULT = 3 };

typedef struct reader_request {
    uint32_t magic, op;
    int32_t var;
    uint32_t pad;
    uint64_t t;
    uint64_t extra[16];     /* REQ_LOAD: extra dimensions' indices, by position (INDEX) */
    uint32_t stride, pad2;  /* REQ_LOAD: a preview's stride (0, 1: all) */
    int32_t slab_axis;      /* REQ_LOAD: -1 all, else one slab along this axis (ds_slab) */
    uint32_t pad3;
    uint64_t slab_lo, slab_hi;
    /* REQ_OPEN (which carries the file's descriptor, SCM_RIGHTS): the file
     * as the daemon's fstat saw it at OPEN */
    uint64_t dev, ino;
    int64_t size, mtime_s, mtime_ns, ctime_s, ctime_ns;
    char relpath[sizeof ((dataset *)0)->relpath];
} reader_request;

typedef struct reader_reply {
    uint32_t magic;
    int32_t rc;
    /* rc 0: what follows.  REQ_LOAD: count floats and count validity
     * bytes; REQ_OPEN: the file's metadata, a message of count bytes
     * (ds_meta.h).  PROGRESS_MAGIC: count planes of total read. */
    uint64_t count, total;
    char text[sizeof ((sp_err *)0)->text];
} reader_reply;

struct nc_reader {
    /* guarded by readers.registry_lock: */
    int refs;               /* datasets using it: those of one file share it */
    struct nc_reader *next;
    pthread_mutex_t lock;   /* one request at a time */
    pid_t pid;              /* -1: not running (never started, died, killed) */
    int fd;                 /* the daemon's end of the socket pair, non-blocking */
    unsigned char *meta;    /* the first start's metadata message (ds_meta.h), for every sharer */
    size_t meta_len;
    int file_fd;            /* the file, as OPEN opened it (ds_open_file): each start gets a copy */
    reader_request open;    /* the REQ_OPEN that (re)starts it */
};

double nc_reader_timeout_s(void)
{
    const char *env = getenv("SPLATD_READER_TIMEOUT");
    if (env && *env) {
        char *end;
        double s = strtod(env, &end);
        if (*end == '\0' && s > 0 && s < 1e6)
            return s;
    }
    return DEFAULT_TIMEOUT_S;
}

/* ======================================================= the reader side */

static int write_full(int fd, const void *buf, size_t len)
{
    const char *p = buf;
    while (len) {
        ssize_t w = write(fd, p, len);
        if (w < 0 && errno == EINTR)
            continue;
        if (w <= 0)
            return -1;
        p += w;
        len -= (size_t)w;
    }
    return 0;
}

/* read_full for a request: a descriptor that comes with it (REQ_OPEN's
 * file) is put in *passed (the first; any other is closed). */
static int read_request(int fd, reader_request *req, int *passed)
{
    char *p = (char *)req;
    size_t len = sizeof *req;
    while (len) {
        union {
            struct cmsghdr h;
            char space[CMSG_SPACE(sizeof(int) * 4)];
        } ctl;
        struct iovec iov = {.iov_base = p, .iov_len = len};
        struct msghdr msg = {.msg_iov = &iov, .msg_iovlen = 1, .msg_control = ctl.space,
                             .msg_controllen = sizeof ctl.space};
        ssize_t r = recvmsg(fd, &msg, MSG_CMSG_CLOEXEC);
        if (r < 0 && errno == EINTR)
            continue;
        if (r <= 0)
            return -1;
        for (struct cmsghdr *c = CMSG_FIRSTHDR(&msg); c; c = CMSG_NXTHDR(&msg, c)) {
            if (c->cmsg_level != SOL_SOCKET || c->cmsg_type != SCM_RIGHTS)
                continue;
            size_t n = (c->cmsg_len - CMSG_LEN(0)) / sizeof(int);
            for (size_t i = 0; i < n; i++) {
                int got;
                memcpy(&got, CMSG_DATA(c) + i * sizeof(int), sizeof got);
                if (*passed < 0)
                    *passed = got;
                else
                    close(got);
            }
        }
        p += r;
        len -= (size_t)r;
    }
    return 0;
}

/* A reader owns only what it opens: every inherited descriptor but the
 * standard ones and its socket is closed (a copy of another reader's
 * socket end would hide that reader's death from the daemon). */
static void close_inherited(int keep)
{
    DIR *d = opendir("/proc/self/fd");
    if (!d) {
        for (int fd = 3; fd < 1024; fd++)
            if (fd != keep)
                close(fd);
        return;
    }
    int fds[1024], n = 0;
    struct dirent *e;
    while ((e = readdir(d)) && n < (int)(sizeof fds / sizeof fds[0])) {
        if (e->d_name[0] < '0' || e->d_name[0] > '9')
            continue;
        int fd = atoi(e->d_name);
        if (fd > 2 && fd != keep && fd != dirfd(d))
            fds[n++] = fd;
    }
    closedir(d);
    for (int i = 0; i < n; i++)
        close(fds[i]);
}

/* A crash ends the reader by the signal itself, which the daemon reports:
 * no sanitizer report or other handler (a sanitizer runtime installs its
 * own at start-up).  Its stderr goes nowhere: nothing a hostile file makes
 * the libraries say reaches the daemon's log. */
static void reader_setup(int keep)
{
    static const int sigs[] = {SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGABRT, SIGTRAP, SIGSYS};
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = SIG_DFL;
    sigemptyset(&sa.sa_mask);
    for (size_t i = 0; i < sizeof sigs / sizeof sigs[0]; i++)
        sigaction(sigs[i], &sa, NULL);
    /* Ctrl-C at the daemon's terminal reaches its whole process group: the
     * daemon stops its readers itself. */
    sa.sa_handler = SIG_IGN;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGQUIT, &sa, NULL);
    sigset_t none; /* the spawning thread's mask is inherited */
    sigemptyset(&none);
    sigprocmask(SIG_SETMASK, &none, NULL);
    int devnull = open("/dev/null", O_WRONLY | O_CLOEXEC);
    if (devnull >= 0) {
        dup2(devnull, STDERR_FILENO);
        close(devnull);
    }
    /* A header that makes the library allocate without bound gets the
     * reader, not the daemon, killed when memory runs out. */
    int oom = open("/proc/self/oom_score_adj", O_WRONLY | O_CLOEXEC);
    if (oom >= 0) {
        ssize_t ignored = write(oom, "1000", 4);
        (void)ignored;
        close(oom);
    }
    close_inherited(keep);
}

/* Done while the reader waits as the spare, not when a file comes:
 * libnetcdf's start-up (HDF5, dispatch tables, rc files), then a small
 * chunked, deflated netCDF-4 file made and read back in memory, which runs
 * (and so pages in) much of the library code an OPEN and a load need.  On
 * the reference machine a page fault costs ~25 us, and this takes the
 * reader's first OPEN of the WRF file from ~30 ms to ~19 ms. */
static void warm_up(void)
{
    nc_initialize();
    int ncid, dims[4], var;
    if (nc_create_mem("warm-up", NC_NETCDF4, 0, &ncid) != NC_NOERR)
        return;
    static const char *names[4] = {"time", "z", "y", "x"};
    for (int i = 0; i < 4; i++)
        nc_def_dim(ncid, names[i], i ? 4 : NC_UNLIMITED, &dims[i]);
    nc_def_var(ncid, "v", NC_FLOAT, 4, dims, &var);
    nc_def_var_deflate(ncid, var, 1, 1, 1);
    nc_put_att_text(ncid, var, "units", 1, "K");
    float data[2 * 4 * 4 * 4] = {0};
    size_t start[4] = {0, 0, 0, 0}, count[4] = {2, 4, 4, 4};
    nc_put_vara_float(ncid, var, start, count, data);
    NC_memio mem = {0};
    if (nc_close_memio(ncid, &mem) != NC_NOERR)
        return;
    /* The HDF5 guard's walk, too, on the same bytes (a memory file: the
     * guard reads through a descriptor). */
    int mfd = memfd_create("warm-up", MFD_CLOEXEC);
    if (mfd >= 0) {
        sp_err ignored;
        if (write_full(mfd, mem.memory, mem.size) == 0)
            hdf5_guard_check(mfd, "warm-up", &ignored);
        close(mfd);
    }
    if (nc_open_mem("warm-up", NC_NOWRITE, mem.size, mem.memory, &ncid) == NC_NOERR) {
        char name[NC_MAX_NAME + 1], text[8];
        nc_type type;
        int nd, dimids[NC_MAX_VAR_DIMS], natts;
        size_t len;
        nc_inq_var(ncid, var, name, &type, &nd, dimids, &natts);
        nc_inq_dim(ncid, dimids[0], name, &len);
        if (nc_inq_attname(ncid, var, 0, name) == NC_NOERR && nc_inq_att(ncid, var, name, &type, &len) == NC_NOERR &&
            len < sizeof text)
            nc_get_att_text(ncid, var, name, text);
        count[0] = 1;
        nc_get_vara_float(ncid, var, start, count, data);
        nc_close(ncid);
    }
    free(mem.memory);
}

/* The file comes as a descriptor the daemon opened (file_fd), never as a
 * name: ds_open_in_reader checks it against the daemon's fstat at OPEN
 * (409 for a file rewritten since), runs the HDF5 guard on it and has
 * libnetcdf read that same file. */
static int reader_open(const reader_request *req, int file_fd, dataset **ds, sp_err *err)
{
    if (file_fd < 0)
        return sp_fail(err, SP_INTERNAL, "reader: no file came with the request");
    struct stat then;
    memset(&then, 0, sizeof then);
    then.st_dev = (dev_t)req->dev;
    then.st_ino = (ino_t)req->ino;
    then.st_size = (off_t)req->size;
    then.st_mtim.tv_sec = (time_t)req->mtime_s;
    then.st_mtim.tv_nsec = (long)req->mtime_ns;
    then.st_ctim.tv_sec = (time_t)req->ctime_s;
    then.st_ctim.tv_nsec = (long)req->ctime_ns;
    int rc = ds_new(req->relpath, "", &then, ds, err);
    return rc ? rc : ds_open_in_reader(*ds, file_fd, &then, err);
}

/* The reader's side of a load's progress: a PROGRESS_MAGIC reply on the
 * socket (a write that fails is the daemon gone: the reply's write says). */
typedef struct reader_progress {
    int fd;
    double last_ms;
} reader_progress;

static void send_progress(void *ctx, uint64_t done, uint64_t total)
{
    reader_progress *rp = ctx;
    double now = now_ms();
    if (done < total && now - rp->last_ms < PROGRESS_EVERY_MS)
        return;
    rp->last_ms = now;
    reader_reply rep;
    memset(&rep, 0, sizeof rep);
    rep.magic = PROGRESS_MAGIC;
    rep.count = done;
    rep.total = total;
    (void)write_full(rp->fd, &rep, sizeof rep);
}

static int reader_main(int fd)
{
    dataset *ds = NULL;
    int fault = 0; /* nc_reader_test_fault */
    reader_request req;
    int file_fd = -1;
    while (read_request(fd, &req, &file_fd) == 0) {
        if (req.magic != REQUEST_MAGIC)
            return 2;
        req.relpath[sizeof req.relpath - 1] = '\0';
        reader_reply rep;
        memset(&rep, 0, sizeof rep);
        rep.magic = REPLY_MAGIC;
        sp_err err = {0};
        volume *v = NULL;
        if (req.op == REQ_FAULT) {
            fault = req.var;
            if (fault == NC_READER_FAULT_EXIT_NOW)
                return 0;
            continue; /* no reply */
        }
        if (req.op == REQ_LOAD && fault == NC_READER_FAULT_CRASH_ON_LOAD)
            raise(SIGSEGV);
        while (req.op == REQ_LOAD && fault == NC_READER_FAULT_HANG_ON_LOAD)
            pause();
        if (req.op == REQ_OPEN)
            rep.rc = ds ? sp_fail(&err, SP_INTERNAL, "reader: already open") : reader_open(&req, file_fd, &ds, &err);
        if (file_fd >= 0) {
            close(file_fd); /* libnetcdf has its own open of it */
            file_fd = -1;
        }
        else if (req.op == REQ_LOAD && ds)
        {
            reader_progress rp = {.fd = fd, .last_ms = now_ms()};
            ds_progress prog = {.fn = send_progress, .ctx = &rp};
            ds_slab slab = {req.slab_axis, (size_t)req.slab_lo, (size_t)req.slab_hi};
            rep.rc = ds_load_in_reader(ds, req.var, (size_t)req.t, req.extra, req.stride,
                                       req.slab_axis >= 0 ? &slab : NULL, &prog, &v, &err);
        }
        else
            rep.rc = sp_fail(&err, SP_INTERNAL, "reader: bad request");
        /* An open's answer is the metadata, so the daemon reads none of the
         * file itself. */
        unsigned char *meta = NULL;
        size_t meta_len = 0;
        if (!rep.rc && req.op == REQ_OPEN && ds_meta_encode(ds, &meta, &meta_len) != 0)
            rep.rc = sp_fail(&err, SP_INTERNAL, "out of memory describing %s", req.relpath);
        if (rep.rc)
            memcpy(rep.text, err.text, sizeof rep.text);
        size_t n = v ? (size_t)v->nx * (size_t)v->ny * (size_t)v->nz : 0;
        rep.count = meta ? meta_len : n;
        int bad = write_full(fd, &rep, sizeof rep);
        if (!bad && v)
            bad = write_full(fd, v->value, n * sizeof *v->value) || write_full(fd, v->valid, n);
        if (!bad && meta)
            bad = write_full(fd, meta, meta_len);
        free(meta);
        volume_free(v);
        if (bad)
            return 3;
    }
    return 0; /* the daemon closed the dataset (or died) */
}

void nc_reader_entry(int argc, char **argv)
{
    if (argc < 2 || strcmp(argv[1], READER_FLAG) != 0)
        return;
    /* From here on this process is a reader and never returns to the
     * caller's main.  It ends with _exit: no atexit handlers, no leak
     * report. */
    char *end;
    long fd = argc == 4 ? strtol(argv[2], &end, 10) : -1;
    if (fd < 3 || fd > INT_MAX || *end)
        _exit(2);
    long parent = strtol(argv[3], &end, 10);
    if (*end)
        _exit(2);
#ifdef __linux__
    /* No reader outlives its daemon, even one that was killed. */
    prctl(PR_SET_PDEATHSIG, SIGKILL);
#endif
    if ((long)getppid() != parent)
        _exit(1);
    reader_setup((int)fd);
    warm_up();
    const char *fail = getenv(TEST_FAIL_START_ENV);
    if (fail && strcmp(fail, "1") == 0)
        _exit(1);
    /* Up: from here on a death is the file's doing (nc_reader.h). */
    uint32_t ready = READY_MAGIC;
    if (write_full((int)fd, &ready, sizeof ready) != 0)
        _exit(3);
    _exit(reader_main((int)fd));
}

/* ======================================================= the daemon side */

/* The process's readers: the one state of this file, named here.  It is
 * process-wide by what it holds, not for convenience: readers are this
 * process's children (waitpid, PR_SET_PDEATHSIG), started from its one
 * executable; the spawn lock guards descriptors every thread of the
 * process inherits alike; and the registry exists so that every session
 * of the process that opens one file shares one reader, which a pool per
 * caller would defeat.  So there is one, and no caller passes it. */
static struct reader_pool {
    /* Serialises spawns: between socketpair and posix_spawn the reader's
     * end is inheritable, and only that reader may get it.  Guards the
     * spare, too. */
    pthread_mutex_t spawn_lock;
    /* One reader kept started ahead of need: starting one (exec, dynamic
     * linking, library initialisation) costs ~25 ms on the reference
     * machine, which an OPEN then does not wait for. */
    pid_t spare_pid;
    int spare_fd;
    /* The readers in use, so that datasets of one file (clients viewing
     * the same data, a client opening its file again) share one warm
     * reader. */
    pthread_mutex_t registry_lock;
    nc_reader *registry;
} readers = {
    .spawn_lock = PTHREAD_MUTEX_INITIALIZER,
    .spare_pid = -1,
    .spare_fd = -1,
    .registry_lock = PTHREAD_MUTEX_INITIALIZER,
    .registry = NULL,
};

/* Starts a reader process; the spawn lock is held. */
static int spawn_locked(pid_t *pid_out, int *fd_out, sp_err *err)
{
    if (getenv(CHILD_ENV))
        return sp_fail(err, SP_BUSY, "cannot start a reader process: this process was itself started as "
                       "one, and its program does not call nc_reader_entry first");
    size_t nenv = 0;
    while (environ[nenv])
        nenv++;
    char **envp = malloc((nenv + 2) * sizeof *envp);
    if (!envp)
        return sp_fail(err, SP_INTERNAL, "out of memory");
    size_t k = 0;
    for (size_t i = 0; i < nenv; i++)
        if (strncmp(environ[i], CHILD_ENV "=", sizeof CHILD_ENV) != 0)
            envp[k++] = environ[i];
    char child_var[] = CHILD_ENV "=1";
    envp[k++] = child_var;
    envp[k] = NULL;
    char name[] = "splatd-nc-reader", flag[] = READER_FLAG, fd_arg[24], parent_arg[24];
    char *argv[] = {name, flag, fd_arg, parent_arg, NULL};

    int sv[2], e = 0;
    pid_t pid = -1;
    if (socketpair(AF_UNIX, SOCK_STREAM, 0, sv) != 0) {
        e = errno;
    } else {
        fcntl(sv[0], F_SETFD, FD_CLOEXEC);
        snprintf(fd_arg, sizeof fd_arg, "%d", sv[1]);
        snprintf(parent_arg, sizeof parent_arg, "%ld", (long)getpid());
        e = posix_spawn(&pid, READER_EXE, NULL, NULL, argv, envp);
        close(sv[1]);
        if (e)
            close(sv[0]);
    }
    free(envp);
    if (e)
        return sp_fail(err, SP_BUSY, "cannot start a reader process: %s", strerror(e));
    fcntl(sv[0], F_SETFL, O_NONBLOCK);
    *pid_out = pid;
    *fd_out = sv[0];
    return 0;
}

/* Gives r a running reader: the spare when it is alive, else a new one;
 * then starts the next spare. */
static int spawn_reader(nc_reader *r, sp_err *err)
{
    int rc = 0, status;
    pthread_mutex_lock(&readers.spawn_lock);
    if (readers.spare_pid > 0) {
        if (waitpid(readers.spare_pid, &status, WNOHANG) == 0) {
            r->pid = readers.spare_pid;
            r->fd = readers.spare_fd;
        } else {
            close(readers.spare_fd);
        }
        readers.spare_pid = -1;
        readers.spare_fd = -1;
    }
    if (r->pid < 0)
        rc = spawn_locked(&r->pid, &r->fd, err);
    if (!rc) {
        sp_err ignored;
        spawn_locked(&readers.spare_pid, &readers.spare_fd, &ignored);
    }
    pthread_mutex_unlock(&readers.spawn_lock);
    return rc;
}

void nc_reader_prestart(void)
{
    pthread_mutex_lock(&readers.spawn_lock);
    if (readers.spare_pid < 0) {
        sp_err ignored;
        spawn_locked(&readers.spare_pid, &readers.spare_fd, &ignored);
    }
    pthread_mutex_unlock(&readers.spawn_lock);
}

/* Waits for fd to be ready for events (POLLIN or POLLOUT), at most until
 * deadline and at most a second (the caller tries its call again either
 * way): 0, or -2 once the deadline has passed. */
static int wait_ready(int fd, short events, double deadline)
{
    double left = deadline - now_ms();
    if (left <= 0)
        return -2;
    struct pollfd pfd = {.fd = fd, .events = events};
    poll(&pfd, 1, left > 1000 ? 1000 : (int)left + 1);
    return 0;
}

/* 0 done, -1 the reader closed the socket (died), -2 deadline passed. */
static int io_with_deadline(int fd, void *buf, size_t len, bool sending, double deadline)
{
    char *p = buf;
    while (len) {
        ssize_t n = sending ? send(fd, p, len, MSG_NOSIGNAL) : recv(fd, p, len, 0);
        if (n > 0) {
            p += n;
            len -= (size_t)n;
            continue;
        }
        if (n == 0 && !sending)
            return -1;
        if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)
            return -1;
        if (wait_ready(fd, sending ? POLLOUT : POLLIN, deadline))
            return -2;
    }
    return 0;
}

/* Sends the first bytes of buf with descriptor pass_fd attached (the
 * reader receives it with them), the rest as io_with_deadline does. */
static int send_with_fd(int fd, const void *buf, size_t len, int pass_fd, double deadline)
{
    for (;;) {
        union {
            struct cmsghdr h;
            char space[CMSG_SPACE(sizeof(int))];
        } ctl;
        memset(&ctl, 0, sizeof ctl);
        struct iovec iov = {.iov_base = (void *)buf, .iov_len = len};
        struct msghdr msg = {.msg_iov = &iov, .msg_iovlen = 1, .msg_control = ctl.space,
                             .msg_controllen = sizeof ctl.space};
        struct cmsghdr *c = CMSG_FIRSTHDR(&msg);
        c->cmsg_level = SOL_SOCKET;
        c->cmsg_type = SCM_RIGHTS;
        c->cmsg_len = CMSG_LEN(sizeof(int));
        memcpy(CMSG_DATA(c), &pass_fd, sizeof pass_fd);
        ssize_t n = sendmsg(fd, &msg, MSG_NOSIGNAL);
        if (n > 0)
            return io_with_deadline(fd, (char *)buf + n, len - (size_t)n, true, deadline);
        if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)
            return -1;
        if (wait_ready(fd, POLLOUT, deadline))
            return -2;
    }
}

/* Ends the reader: kill (a no-op for one that died), reap, forget. */
static int reap(nc_reader *r)
{
    int status = 0;
    if (r->pid > 0) {
        kill(r->pid, SIGKILL);
        while (waitpid(r->pid, &status, 0) < 0 && errno == EINTR)
            ;
    }
    if (r->fd >= 0)
        close(r->fd);
    r->pid = -1;
    r->fd = -1;
    return status;
}

/* Sends req and reads the reply (and a load's payload into v; an open's
 * metadata into r->meta the first time, and read past after a restart).
 * On a dead or stuck reader, reaps it and says what happened. */
static int request(nc_reader *r, const reader_request *req, int pass_fd, const char *relpath, const char *doing,
                   double timeout_s, int timeout_code, volume *v, const ds_progress *prog, sp_err *err)
{
    const char *sep = doing[0] ? " " : "";
    double deadline = now_ms() + timeout_s * 1e3;
    reader_reply rep;
    int io = pass_fd >= 0 ? send_with_fd(r->fd, req, sizeof *req, pass_fd, deadline)
                          : io_with_deadline(r->fd, (void *)req, sizeof *req, true, deadline);
    /* A load's progress comes first (PROGRESS_MAGIC), then its reply. */
    while (!io && !(io = io_with_deadline(r->fd, &rep, sizeof rep, false, deadline)) &&
           rep.magic == PROGRESS_MAGIC && req->op == REQ_LOAD) {
        if (prog && prog->fn && rep.count <= rep.total)
            prog->fn(prog->ctx, rep.count, rep.total);
    }
    size_t n = v ? (size_t)v->nx * (size_t)v->ny * (size_t)v->nz : 0;
    if (!io && rep.magic != REPLY_MAGIC)
        io = -1;
    if (!io && rep.rc == 0 && req->op == REQ_OPEN) {
        if (rep.count == 0 || rep.count > DS_META_MAX_BYTES) {
            reap(r);
            return sp_fail(err, SP_INTERNAL, "%s: the reader sent %llu bytes of metadata", relpath,
                           (unsigned long long)rep.count);
        }
        unsigned char *meta = malloc((size_t)rep.count);
        if (!meta) {
            reap(r);
            return sp_fail(err, SP_INTERNAL, "out of memory reading the metadata of %s", relpath);
        }
        io = io_with_deadline(r->fd, meta, (size_t)rep.count, false, deadline);
        if (!io && !r->meta) {
            r->meta = meta;
            r->meta_len = (size_t)rep.count;
        } else {
            free(meta);
        }
    }
    if (!io && rep.rc == 0 && v) {
        if (rep.count != n) {
            reap(r);
            return sp_fail(err, SP_INTERNAL, "%s: the reader sent %llu voxels, not %zu", relpath,
                           (unsigned long long)rep.count, n);
        }
        io = io_with_deadline(r->fd, v->value, n * sizeof *v->value, false, deadline);
        if (!io)
            io = io_with_deadline(r->fd, v->valid, n, false, deadline);
    }
    if (io == -2) {
        reap(r);
        return sp_fail(err, timeout_code,
                       "%s: the reader did not finish%s%s within %g s and was stopped (a damaged file can "
                       "make it loop)",
                       relpath, sep, doing, timeout_s);
    }
    if (io == -1) {
        /* It has closed its end, so it is dead or dying: wait for it. */
        int status = 0;
        while (waitpid(r->pid, &status, 0) < 0 && errno == EINTR)
            ;
        r->pid = -1;
        reap(r);
        if (WIFSIGNALED(status))
            return sp_fail(err, SP_BAD_REQUEST, "%s: damaged netCDF file (the reader crashed%s%s: signal %d)",
                           relpath, sep, doing, WTERMSIG(status));
        return sp_fail(err, SP_BAD_REQUEST, "%s: damaged netCDF file (the reader crashed%s%s: exit status %d)",
                       relpath, sep, doing, WIFEXITED(status) ? WEXITSTATUS(status) : -1);
    }
    if (rep.rc == 0)
        return 0;
    rep.text[sizeof rep.text - 1] = '\0';
    bool known = rep.rc == SP_BAD_REQUEST || rep.rc == SP_FORBIDDEN || rep.rc == SP_NOT_FOUND ||
                 rep.rc == SP_CONFLICT || rep.rc == SP_TOO_LARGE || rep.rc == SP_INTERNAL;
    return sp_fail(err, known ? rep.rc : SP_INTERNAL, "%s", rep.text);
}

/* Waits for the word a reader sends once it is up (after its set-up and
 * warm-up, before any request).  One that dies or stays silent before it
 * has not started: it is reaped and that is 503, the machine's state (out
 * of processes, memory or descriptors), not the file's. */
static int await_ready(nc_reader *r, const char *relpath, sp_err *err)
{
    double timeout_s = nc_reader_timeout_s();
    uint32_t word = 0;
    int io = io_with_deadline(r->fd, &word, sizeof word, false, now_ms() + timeout_s * 1e3);
    if (io == 0 && word == READY_MAGIC)
        return 0;
    if (io == -2) {
        reap(r);
        return sp_fail(err, SP_BUSY,
                       "cannot start a reader process for %s: it was not ready within %g s; try again later",
                       relpath, timeout_s);
    }
    int status = 0;
    if (io == -1) {
        /* EOF: it is dead or dying; wait for it to say how. */
        while (waitpid(r->pid, &status, 0) < 0 && errno == EINTR)
            ;
        r->pid = -1;
    }
    reap(r);
    if (io == -1 && WIFSIGNALED(status))
        return sp_fail(err, SP_BUSY,
                       "cannot start a reader process for %s: it was killed by signal %d before it was ready; "
                       "try again later",
                       relpath, WTERMSIG(status));
    if (io == -1 && WIFEXITED(status))
        return sp_fail(err, SP_BUSY,
                       "cannot start a reader process for %s: it exited with status %d before it was ready; "
                       "try again later",
                       relpath, WEXITSTATUS(status));
    return sp_fail(err, SP_BUSY, "cannot start a reader process for %s: it sent no greeting; try again later",
                   relpath);
}

/* Starts the process and has it open the file (relpath: as the dataset
 * starting it names it); on failure it is reaped.  r->lock is held.  A
 * reader that does not come up is replaced once (the spare may have died
 * while it waited, the OOM killer's first choice): two failures in a row
 * are 503. */
static int start(nc_reader *r, const char *relpath, sp_err *err)
{
    snprintf(r->open.relpath, sizeof r->open.relpath, "%s", relpath);
    int rc = 0;
    for (int attempt = 0; attempt < 2; attempt++) {
        rc = spawn_reader(r, err);
        if (rc)
            return rc;
        if (!(rc = await_ready(r, relpath, err)))
            break;
    }
    if (rc)
        return rc;
    rc = request(r, &r->open, r->file_fd, relpath, "", nc_reader_timeout_s(), SP_BAD_REQUEST, NULL, NULL, err);
    if (rc)
        reap(r);
    return rc;
}

static bool same_file(const nc_reader *r, const struct stat *st)
{
    return r->open.dev == (uint64_t)st->st_dev && r->open.ino == (uint64_t)st->st_ino &&
           r->open.size == (int64_t)st->st_size && r->open.mtime_s == (int64_t)st->st_mtim.tv_sec &&
           r->open.mtime_ns == (int64_t)st->st_mtim.tv_nsec && r->open.ctime_s == (int64_t)st->st_ctim.tv_sec &&
           r->open.ctime_ns == (int64_t)st->st_ctim.tv_nsec;
}

/* Ends a reader no dataset uses any more. */
static void release(nc_reader *r)
{
    pthread_mutex_lock(&readers.registry_lock);
    bool last = --r->refs == 0;
    if (last)
        for (nc_reader **p = &readers.registry; *p; p = &(*p)->next)
            if (*p == r) {
                *p = r->next;
                break;
            }
    pthread_mutex_unlock(&readers.registry_lock);
    if (last) {
        reap(r);
        if (r->file_fd >= 0)
            close(r->file_fd);
        free(r->meta);
        pthread_mutex_destroy(&r->lock);
        free(r);
    }
}

int nc_reader_start(const dataset *ds, int file_fd, const struct stat *st, nc_reader **out, sp_err *err)
{
    *out = NULL;
    pthread_mutex_lock(&readers.registry_lock);
    nc_reader *r = readers.registry;
    while (r && !same_file(r, st))
        r = r->next;
    if (r) {
        r->refs++;
        close(file_fd); /* it has a descriptor of the same file */
    } else if ((r = calloc(1, sizeof *r))) {
        r->refs = 1;
        pthread_mutex_init(&r->lock, NULL);
        r->pid = -1;
        r->fd = -1;
        r->file_fd = file_fd;
        r->open.magic = REQUEST_MAGIC;
        r->open.op = REQ_OPEN;
        r->open.dev = (uint64_t)st->st_dev;
        r->open.ino = (uint64_t)st->st_ino;
        r->open.size = (int64_t)st->st_size;
        r->open.mtime_s = (int64_t)st->st_mtim.tv_sec;
        r->open.mtime_ns = (int64_t)st->st_mtim.tv_nsec;
        r->open.ctime_s = (int64_t)st->st_ctim.tv_sec;
        r->open.ctime_ns = (int64_t)st->st_ctim.tv_nsec;
        r->next = readers.registry;
        readers.registry = r;
    }
    pthread_mutex_unlock(&readers.registry_lock);
    if (!r) {
        close(file_fd);
        return sp_fail(err, SP_INTERNAL, "out of memory");
    }
    /* A new reader opens the file; a shared one that has died since is
     * started again now, so that the file's errors come with the OPEN. */
    pthread_mutex_lock(&r->lock);
    int status, rc = 0;
    if (r->pid > 0 && waitpid(r->pid, &status, WNOHANG) == r->pid) {
        r->pid = -1;
        reap(r);
    }
    if (r->pid < 0)
        rc = start(r, ds->relpath, err);
    pthread_mutex_unlock(&r->lock);
    if (rc) {
        release(r);
        return rc;
    }
    *out = r;
    return 0;
}

int nc_reader_load(nc_reader *r, const dataset *ds, int var, size_t t, const uint64_t extra[16],
                   uint32_t stride, const ds_slab *slab, volume *v, const ds_progress *prog,
                   sp_err *err)
{
    pthread_mutex_lock(&r->lock);
    /* One that ended while idle (the OOM killer, or the death of the thread
     * that started it: PR_SET_PDEATHSIG follows threads) is started again
     * without a word; only a death during a request is the file's fault. */
    int status;
    if (r->pid > 0 && waitpid(r->pid, &status, WNOHANG) == r->pid) {
        r->pid = -1;
        reap(r);
    }
    int rc = r->pid > 0 ? 0 : start(r, ds->relpath, err);
    if (!rc) {
        reader_request req;
        memset(&req, 0, sizeof req);
        req.magic = REQUEST_MAGIC;
        req.op = REQ_LOAD;
        req.var = var;
        req.t = t;
        memcpy(req.extra, extra, sizeof req.extra);
        req.stride = stride;
        req.slab_axis = slab ? slab->axis : -1;
        req.slab_lo = slab ? slab->lo : 0;
        req.slab_hi = slab ? slab->hi : 0;
        char doing[320];
        snprintf(doing, sizeof doing, "reading %s at time %zu", ds->vars[var].name, t);
        double bytes = (double)v->nx * v->ny * v->nz * (sizeof(float) + 1);
        rc = request(r, &req, -1, ds->relpath, doing, nc_reader_timeout_s() + bytes / LOAD_BYTES_PER_S, SP_INTERNAL, v,
                     prog, err);
    }
    pthread_mutex_unlock(&r->lock);
    return rc;
}

int nc_reader_test_fault(nc_reader *r, int fault)
{
    reader_request req;
    memset(&req, 0, sizeof req);
    req.magic = REQUEST_MAGIC;
    req.op = REQ_FAULT;
    req.var = fault;
    pthread_mutex_lock(&r->lock);
    int rc = r->pid > 0 ? io_with_deadline(r->fd, &req, sizeof req, true, now_ms() + 1e3) : -1;
    pthread_mutex_unlock(&r->lock);
    return rc ? -1 : 0;
}

void nc_reader_metadata(const nc_reader *r, const unsigned char **buf, size_t *len)
{
    *buf = r->meta;
    *len = r->meta_len;
}

pid_t nc_reader_pid(nc_reader *r)
{
    pthread_mutex_lock(&r->lock);
    pid_t pid = r->pid;
    pthread_mutex_unlock(&r->lock);
    return pid;
}

void nc_reader_stop(nc_reader *r)
{
    if (r)
        release(r);
}
