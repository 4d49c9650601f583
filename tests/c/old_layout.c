/* Callers built against other headers than the library's. Usage: old_layout PREFIX, with a service
 * running there. Options and counters of the first sized layouts (before spin_us and foreign) are
 * placed against an unreadable page, so that a library that read or wrote past their end would
 * crash; options of the layout before sizes were carried (instance first) are refused with a
 * reason; a newer caller's larger options are read when their unknown tail is zero and refused when
 * it is not. Prints "old layouts ok" and exits 0 when all of that holds. */
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

#include "sitl_shim.h"
#include "test_frame.h"

struct OptionsV1 {
    uint32_t size, instance, wait_for_residuals, reserved;
    uint64_t timeout_us;
    const char *prefix;
};

struct StatsV1 {
    uint32_t size, reserved;
    uint64_t published, unobserved, residuals, timeouts;
};

struct Unsized {
    uint32_t instance, wait_for_residuals;
    uint64_t timeout_us;
    const char *prefix;
    uint64_t spin_us;
};

struct Newer {
    SitlShimOptions known;
    uint64_t future_option;
};

static int failures = 0;

static void check(int ok, const char *what) {
    if (!ok) {
        fprintf(stderr, "failed: %s (%s)\n", what, sitl_shim_last_error());
        failures++;
    }
}

/* size bytes that end where an unreadable, unwritable page begins */
static void *against_a_guard_page(size_t size) {
    long page = sysconf(_SC_PAGESIZE);
    char *two = mmap(NULL, 2 * (size_t)page, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (two == MAP_FAILED || mprotect(two + page, (size_t)page, PROT_NONE) != 0) {
        perror("mmap");
        return NULL;
    }
    memset(two, 0, (size_t)page);
    return two + page - size;
}

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: old_layout PREFIX\n");
        return 2;
    }
    struct OptionsV1 *v1 = against_a_guard_page(sizeof *v1);
    struct StatsV1 *stats = against_a_guard_page(sizeof *stats);
    if (v1 == NULL || stats == NULL) return 1;
    v1->size = sizeof *v1;
    v1->wait_for_residuals = 1;
    v1->timeout_us = 2000000;
    v1->prefix = argv[1];
    SitlShim *shim = NULL;
    check(sitl_shim_open((const SitlShimOptions *)v1, &shim) == SITL_SHIM_OK, "open with first-layout options");
    for (uint32_t k = 1; shim != NULL && k <= 20; k++) {
        SitlFrame f = test_frame(k);
        SitlResidual r;
        check(sitl_shim_publish(shim, &f) == SITL_SHIM_OK, "publish");
        check(sitl_shim_wait_residual(shim, k, 0, &r) == SITL_SHIM_OK && r.frame_count == k, "answer");
    }
    stats->size = sizeof *stats;
    check(sitl_shim_stats(shim, (SitlShimStats *)stats) == SITL_SHIM_OK, "stats into first-layout counters");
    check(stats->size == sizeof *stats && stats->published == 20 && stats->residuals == 20, "first-layout counters");
    sitl_shim_close(shim);

    struct Unsized before = {0, 1, 2000000, argv[1], 0};
    shim = NULL;
    check(sitl_shim_open((const SitlShimOptions *)&before, &shim) == SITL_SHIM_ERR_INVALID && shim == NULL,
          "options without a size are refused");
    check(strstr(sitl_shim_last_error(), "size is 0") != NULL, "the refusal names the size");

    struct Newer newer;
    memset(&newer, 0, sizeof newer);
    newer.known = sitl_shim_options_init();
    newer.known.size = sizeof newer;
    newer.known.prefix = argv[1];
    newer.future_option = 1;
    check(sitl_shim_open((const SitlShimOptions *)&newer, &shim) == SITL_SHIM_ERR_INVALID,
          "an option this library does not know is refused");
    check(strstr(sitl_shim_last_error(), "does not know") != NULL, "the refusal says why");
    newer.future_option = 0;
    check(sitl_shim_open((const SitlShimOptions *)&newer, &shim) == SITL_SHIM_OK, "a zero unknown tail is read");
    sitl_shim_close(shim);

    if (failures == 0) printf("old layouts ok\n");
    return failures == 0 ? 0 : 1;
}
