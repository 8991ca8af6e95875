/* Minimal test harness shared by the C unit tests. Each RUN(test) counts as
 * one passed or failed test; the last line a test binary prints is
 * "RESULT <passed> <failed>", which the Makefile sums. */
#ifndef GAPC_TEST_H
#define GAPC_TEST_H

#include <stdio.h>

static int gapc_tests_passed;
static int gapc_tests_failed;
static int gapc_checks_failed __attribute__((unused));
static const char *gapc_test_current __attribute__((unused)) = "";

#define TEST(name) static void name(void)
#define RUN(name)                                                                                  \
    do {                                                                                           \
        int before_ = gapc_checks_failed;                                                          \
        gapc_test_current = #name;                                                                 \
        name();                                                                                    \
        if (gapc_checks_failed == before_) {                                                       \
            gapc_tests_passed++;                                                                   \
        } else {                                                                                   \
            gapc_tests_failed++;                                                                   \
            printf("FAIL %s\n", #name);                                                            \
        }                                                                                          \
    } while (0)

/* A failed check marks the running test failed and reports the location;
 * the test continues so every mismatch is seen. */
#define CHECK(cond)                                                                                \
    do {                                                                                           \
        if (!(cond)) {                                                                             \
            printf("  %s:%d: %s: check failed: %s\n", __FILE__, __LINE__, gapc_test_current,       \
                   #cond);                                                                         \
            gapc_checks_failed++;                                                                  \
        }                                                                                          \
    } while (0)

#define CHECK_EQ_INT(a, b)                                                                         \
    do {                                                                                           \
        long long va_ = (long long)(a), vb_ = (long long)(b);                                      \
        if (va_ != vb_) {                                                                          \
            printf("  %s:%d: %s: %s is %lld, expected %s = %lld\n", __FILE__, __LINE__,            \
                   gapc_test_current, #a, va_, #b, vb_);                                           \
            gapc_checks_failed++;                                                                  \
        }                                                                                          \
    } while (0)

/* Prints the summary line and gives the process exit status. */
static int gapc_test_summary(const char *binary)
{
    printf("%s: %d passed, %d failed\n", binary, gapc_tests_passed, gapc_tests_failed);
    printf("RESULT %d %d\n", gapc_tests_passed, gapc_tests_failed);
    return gapc_tests_failed == 0 ? 0 : 1;
}

#endif
