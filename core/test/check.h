/* A minimal test harness for the C tests: checks inside named tests, a closing "N passed, N failed" line. */
#ifndef IMUARM_CHECK_H
#define IMUARM_CHECK_H

#include <stddef.h>
#include <stdint.h>

/** Record a failed check of the current test and print where and what. */
void check_fail(const char *file, int line, const char *what);

/** Start a test named `name` (printf-style); checks until check_end() belong to it. */
void check_begin(const char *fmt, ...);

/** End the current test, counting it as passed when none of its checks failed. */
void check_end(void);

/** Run fn as one test named `name`. */
void check_run(const char *name, void (*fn)(void));

/** Print "N passed, N failed" and return the process exit code (0 only when nothing failed and something ran). */
int check_summary(void);

/** Compare n bytes; on a difference print both as hex and fail. */
int check_bytes(const char *file, int line, const uint8_t *got, size_t got_len, const uint8_t *want, size_t want_len);

/** Compare two integers; on a difference print both and fail. */
int check_int(const char *file, int line, const char *what, long long got, long long want);

/** Check |got - want| <= tol; otherwise print both (17 significant digits) and fail. */
int check_near(const char *file, int line, const char *what, double got, double want, double tol);

#define CHECK(cond) ((cond) ? 1 : (check_fail(__FILE__, __LINE__, #cond), 0))
#define CHECK_INT(got, want) check_int(__FILE__, __LINE__, #got, (long long)(got), (long long)(want))
#define CHECK_NEAR(got, want, tol) check_near(__FILE__, __LINE__, #got, (double)(got), (double)(want), (tol))
#define CHECK_BYTES(got, got_len, want, want_len)                                                                      \
    check_bytes(__FILE__, __LINE__, (got), (size_t)(got_len), (want), (size_t)(want_len))

#endif /* IMUARM_CHECK_H */
