/* Logging to stderr: one line per event, with a level and a timestamp.
 * Thread-safe (one fprintf per line). */
#ifndef SPLATD_LOG_H
#define SPLATD_LOG_H

enum log_level { LOG_ERROR = 0, LOG_WARN = 1, LOG_INFO = 2, LOG_DEBUG = 3 };

/* Messages above level are dropped from then on (default LOG_INFO).  Set
 * once, before any thread starts (main's --log-level, a fuzz harness). */
void log_set_level(enum log_level level);

/* Parses "error", "warn", "info", "debug"; returns -1 if unknown. */
int log_level_parse(const char *name);

void log_msg(enum log_level level, const char *fmt, ...)
    __attribute__((format(printf, 2, 3)));

/* Rate-limited logging for one cause (failed accepts, wrong tokens,
 * refused clients): at most LOG_LIMIT_LINES lines per LOG_LIMIT_WINDOW_MS,
 * then one line saying how many were not logged.  A hostile client cannot
 * fill the disk through the log.  Not thread-safe: one limiter per thread
 * (the event loop's are in the server struct). */
#define LOG_LIMIT_LINES 10
#define LOG_LIMIT_WINDOW_MS 10000.0
typedef struct log_limit {
    int max_lines;            /* per window; 0: LOG_LIMIT_LINES */
    double window_start_ms;
    int lines;
    unsigned long suppressed;
} log_limit;

void log_limited(log_limit *l, enum log_level level, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

#endif
