/* The test harness of check.h: counts tests, prints failures with file and line. */
#include "check.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>

static struct {
    unsigned passed;
    unsigned failed;
    int current_failed;
    char name[160];
} g_check;

void check_fail(const char *file, int line, const char *what) {
    g_check.current_failed = 1;
    printf("FAIL %s\n  %s:%d: %s\n", g_check.name, file, line, what);
}

void check_begin(const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(g_check.name, sizeof g_check.name, fmt, ap);
    va_end(ap);
    g_check.current_failed = 0;
}

void check_end(void) {
    if (g_check.current_failed) {
        g_check.failed++;
    } else {
        g_check.passed++;
    }
}

void check_run(const char *name, void (*fn)(void)) {
    check_begin("%s", name);
    fn();
    check_end();
}

int check_summary(void) {
    printf("%u passed, %u failed\n", g_check.passed, g_check.failed);
    return (g_check.failed == 0u && g_check.passed > 0u) ? 0 : 1;
}

/** Print n bytes as hex after a label. */
static void print_hex(const char *label, const uint8_t *b, size_t n) {
    size_t i;
    printf("    %s (%zu B): ", label, n);
    for (i = 0; i < n; i++) {
        printf("%02x", b[i]);
    }
    printf("\n");
}

int check_bytes(const char *file, int line, const uint8_t *got, size_t got_len, const uint8_t *want, size_t want_len) {
    size_t i;
    int same = got_len == want_len;
    for (i = 0; same && i < got_len; i++) {
        same = got[i] == want[i];
    }
    if (!same) {
        check_fail(file, line, "bytes differ");
        print_hex("got ", got, got_len);
        print_hex("want", want, want_len);
    }
    return same;
}

int check_int(const char *file, int line, const char *what, long long got, long long want) {
    if (got != want) {
        char msg[200];
        snprintf(msg, sizeof msg, "%s is %lld, expected %lld", what, got, want);
        check_fail(file, line, msg);
        return 0;
    }
    return 1;
}

int check_near(const char *file, int line, const char *what, double got, double want, double tol) {
    char msg[240];
    if (fabs(got - want) <= tol) {
        return 1;
    }
    snprintf(msg, sizeof msg, "%s is %.17g, expected %.17g (tolerance %.3g)", what, got, want, tol);
    check_fail(file, line, msg);
    return 0;
}
