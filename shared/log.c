#include "shared/log.h"

#include <stdarg.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

/* A process-wide global, on purpose: the log is the process's stderr, and
 * its level is set once by main before any thread starts and only read after
 * (so no lock).  Passing it down instead would add a parameter to every
 * function in every module that may log, for a value that never changes. */
static int log_threshold = LOG_INFO;

void log_set_level(enum log_level level)
{
    log_threshold = (int)level;
}

static const char *const level_names[] = {"error", "warn", "info", "debug"};

int log_level_parse(const char *name)
{
    for (int i = 0; i < 4; i++)
        if (strcmp(name, level_names[i]) == 0)
            return i;
    return -1;
}

static void log_vmsg(enum log_level level, const char *fmt, va_list ap)
{
    if ((int)level > log_threshold)
        return;
    char line[1024];
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    struct tm tm;
    gmtime_r(&ts.tv_sec, &tm);
    int n = snprintf(line, sizeof line, "%04d-%02d-%02dT%02d:%02d:%02d.%03ldZ splatd %s: ",
                     tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min,
                     tm.tm_sec, ts.tv_nsec / 1000000, level_names[level]);
    if (n > 0 && (size_t)n < sizeof line)
        vsnprintf(line + n, sizeof line - (size_t)n, fmt, ap);
    /* One fputs per line keeps lines from different threads whole. */
    size_t len = strlen(line);
    if (len + 1 < sizeof line) {
        line[len] = '\n';
        line[len + 1] = '\0';
    }
    fputs(line, stderr);
}

void log_msg(enum log_level level, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    log_vmsg(level, fmt, ap);
    va_end(ap);
}

void log_limited(log_limit *l, enum log_level level, const char *fmt, ...)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    double now = (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec / 1e6;
    if (l->lines == 0 || now - l->window_start_ms > LOG_LIMIT_WINDOW_MS) {
        if (l->suppressed)
            log_msg(level, "(%lu more lines like the next were not logged)", l->suppressed);
        l->window_start_ms = now;
        l->lines = 0;
        l->suppressed = 0;
    }
    if (l->lines >= (l->max_lines > 0 ? l->max_lines : LOG_LIMIT_LINES)) {
        l->suppressed++;
        return;
    }
    l->lines++;
    va_list ap;
    va_start(ap, fmt);
    log_vmsg(level, fmt, ap);
    va_end(ap);
}
