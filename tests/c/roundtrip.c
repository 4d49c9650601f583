/* A plain C client of the shim: publishes frames and reads each one's residual back from a service.
 * Usage: roundtrip PREFIX FRAMES. Exits 0 when every frame was answered, and each answer is that
 * publish's (its sequence and its measured north position). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sitl_shim.h"
#include "test_frame.h"

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: roundtrip PREFIX FRAMES\n");
        return 2;
    }
    /* every call is null-safe */
    if (sitl_shim_open(NULL, NULL) != SITL_SHIM_ERR_NULL || sitl_shim_publish(NULL, NULL) != SITL_SHIM_ERR_NULL ||
        sitl_shim_last_error()[0] == '\0') {
        fprintf(stderr, "null arguments were not refused\n");
        return 1;
    }
    sitl_shim_close(NULL);

    SitlShimOptions options = sitl_shim_options_init();
    options.wait_for_residuals = 1;
    options.timeout_us = 2000000;
    options.prefix = argv[1];
    SitlShim *shim = NULL;
    if (sitl_shim_open(&options, &shim) != SITL_SHIM_OK) {
        fprintf(stderr, "open failed: %s\n", sitl_shim_last_error());
        return 1;
    }
    unsigned frames = (unsigned)strtoul(argv[2], NULL, 10);
    for (unsigned k = 1; k <= frames; k++) {
        SitlFrame frame = test_frame(k);
        if (sitl_shim_publish(shim, &frame) != SITL_SHIM_OK) {
            fprintf(stderr, "publish %u failed: %s\n", k, sitl_shim_last_error());
            return 1;
        }
        SitlResidual residual;
        int rc = sitl_shim_wait_residual(shim, k, 0, &residual);
        /* the first frame starts the observer, or starts it again after an earlier client's run */
        const int status_ok = k == 1 ? residual.status == SITL_STATUS_INITIALISING || residual.status == SITL_STATUS_REINITIALISED
                                     : residual.status == SITL_STATUS_OK;
        if (rc != SITL_SHIM_OK || residual.frame_count != k || residual.sequence != k || !status_ok ||
            residual.y[0] != (double)k) {
            fprintf(stderr, "frame %u: rc %d, answered %u\n", k, rc, residual.frame_count);
            return 1;
        }
        if (k == 1) {
            /* for a test that kills this client in mid-flight, not while it starts */
            printf("flying\n");
            fflush(stdout);
        }
    }
    SitlShimStats stats = sitl_shim_stats_init();
    sitl_shim_stats(shim, &stats);
    sitl_shim_close(shim);
    printf("c roundtrip ok: %llu published, %llu residuals\n", (unsigned long long)stats.published,
           (unsigned long long)stats.residuals);
    return stats.published == frames ? 0 : 1;
}
