/* A plain C client of the shim: publishes frames and reads each one's residual back from a service.
 * Usage: roundtrip PREFIX FRAMES. Exits 0 when every frame was answered, and each answer is that
 * publish's (its sequence and its measured north position). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sitl_shim.h"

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
        SitlFrame frame;
        memset(&frame, 0, sizeof frame);
        frame.frame_count = k;
        frame.time_us = 1000000u + 833u * k;
        frame.pwm_count = 16;
        for (int i = 0; i < 4; i++) frame.pwm[i] = 1500;
        frame.valid = SITL_VALIDITY_POSITION | SITL_VALIDITY_VELOCITY | SITL_VALIDITY_GYRO | SITL_VALIDITY_ACCEL |
                      SITL_VALIDITY_ATTITUDE;
        frame.position_ned[0] = (double)k;
        frame.accel_body[2] = -9.81;
        if (sitl_shim_publish(shim, &frame) != SITL_SHIM_OK) {
            fprintf(stderr, "publish %u failed: %s\n", k, sitl_shim_last_error());
            return 1;
        }
        SitlResidual residual;
        int rc = sitl_shim_wait_residual(shim, k, 0, &residual);
        const uint32_t expected = k == 1 ? SITL_STATUS_INITIALISING : SITL_STATUS_OK;
        if (rc != SITL_SHIM_OK || residual.frame_count != k || residual.sequence != k || residual.status != expected ||
            residual.y[0] != (double)k) {
            fprintf(stderr, "frame %u: rc %d, answered %u\n", k, rc, residual.frame_count);
            return 1;
        }
    }
    SitlShimStats stats = sitl_shim_stats_init();
    sitl_shim_stats(shim, &stats);
    sitl_shim_close(shim);
    printf("c roundtrip ok: %llu published, %llu residuals\n", (unsigned long long)stats.published,
           (unsigned long long)stats.residuals);
    return stats.published == frames ? 0 : 1;
}
