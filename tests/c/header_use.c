/* Every macro, enum constant and initialiser of sitl_shim.h, used as a C (and C++) program uses
 * them: a header whose definitions do not compile, or whose values are not the library's, fails
 * here. (tests/tests/header_use.rs checks that this file names every one the header defines.)
 * Usage: header_use PREFIX. Prints "ready", then waits up to 5 s for one alarm event on the setup
 * PREFIX, and prints what it was. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "sitl_shim.h"

#define CHECK(cond)                                                                                \
    do {                                                                                           \
        if (!(cond)) {                                                                             \
            fprintf(stderr, "%s:%d: %s\n", __FILE__, __LINE__, #cond);                           \
            return 1;                                                                              \
        }                                                                                          \
    } while (0)

static int codes_and_counts(void) {
    const int32_t codes[] = {SITL_SHIM_OK,         SITL_SHIM_NO_DATA,          SITL_SHIM_TIMEOUT,
                             SITL_SHIM_STALE,      SITL_SHIM_ERR_NULL,         SITL_SHIM_ERR_INVALID,
                             SITL_SHIM_ERR_TRANSPORT, SITL_SHIM_ERR_INCOMPATIBLE, SITL_SHIM_ERR_INTERNAL};
    for (size_t i = 0; i < sizeof codes / sizeof codes[0]; i++) {
        /* the successes are 0 and up, the errors below 0, all distinct */
        CHECK((i < 4) == (codes[i] >= 0));
        for (size_t j = 0; j < i; j++) {
            CHECK(codes[i] != codes[j]);
        }
    }
    const SitlStatus statuses[] = {SITL_STATUS_INITIALISING, SITL_STATUS_OK, SITL_STATUS_REJECTED,
                                   SITL_STATUS_REINITIALISED};
    for (uint32_t i = 0; i < 4; i++) {
        CHECK((uint32_t)statuses[i] == i);
    }
    const SitlRejectReason reasons[] = {
        SITL_REJECT_REASON_NONE,           SITL_REJECT_REASON_NON_FINITE,
        SITL_REJECT_REASON_PWM_OUT_OF_RANGE, SITL_REJECT_REASON_UNDRIVEN_MOTOR,
        SITL_REJECT_REASON_TIME_BACKWARDS, SITL_REJECT_REASON_FRAME_COUNT_DECREASED,
        SITL_REJECT_REASON_FRAME_GAP,      SITL_REJECT_REASON_REPEATED,
        SITL_REJECT_REASON_SENSOR_MISSING};
    CHECK(sizeof reasons / sizeof reasons[0] == SitlRejectReason_COUNT);
    for (uint32_t i = 0; i < SitlRejectReason_COUNT; i++) {
        CHECK((uint32_t)reasons[i] == i);
    }
    const SitlValidity groups[] = {SITL_VALIDITY_POSITION, SITL_VALIDITY_VELOCITY, SITL_VALIDITY_GYRO,
                                   SITL_VALIDITY_ACCEL,    SITL_VALIDITY_ATTITUDE, SITL_VALIDITY_GPS,
                                   SITL_VALIDITY_BARO,     SITL_VALIDITY_IMU1,     SITL_VALIDITY_IMU2,
                                   SITL_VALIDITY_AHRS,     SITL_VALIDITY_EKF};
    for (uint32_t i = 0; i < sizeof groups / sizeof groups[0]; i++) {
        CHECK((uint32_t)groups[i] == 1u << i);
    }
    const SitlAlarm alarms[] = {SITL_ALARM_GPS,      SITL_ALARM_BARO,     SITL_ALARM_GYRO,
                                SITL_ALARM_ACCEL,    SITL_ALARM_ATTITUDE, SITL_ALARM_ACTUATOR,
                                SITL_ALARM_UNEXPLAINED};
    CHECK(sizeof alarms / sizeof alarms[0] == SitlAlarm_COUNT);
    for (uint32_t i = 0; i < SitlAlarm_COUNT; i++) {
        CHECK((uint32_t)alarms[i] == 1u << i);
    }
    const SitlAlarmTest tests[] = {SITL_ALARM_TEST_NONE, SITL_ALARM_TEST_JUMP, SITL_ALARM_TEST_CUSUM,
                                   SITL_ALARM_TEST_VARIANCE, SITL_ALARM_TEST_ONSET};
    for (uint32_t i = 0; i < sizeof tests / sizeof tests[0]; i++) {
        CHECK((uint32_t)tests[i] == i);
    }
    return 0;
}

static int initialisers(void) {
    SitlShimOptions options = sitl_shim_options_init();
    CHECK(options.size == sizeof options && options.instance == 0 && options.prefix == NULL &&
          options.timeout_us == 0 && options.spin_us == 0 && options.wait_for_residuals == 0);
    SitlShimStats stats = sitl_shim_stats_init();
    CHECK(stats.size == sizeof stats && stats.published == 0 && stats.foreign == 0);
    return 0;
}

int main(int argc, char **argv) {
    if (argc != 2) {
        fprintf(stderr, "usage: header_use PREFIX\n");
        return 2;
    }
    if (codes_and_counts() != 0 || initialisers() != 0) {
        return 1;
    }
    SitlAlarmEvent event;
    memset(&event, 0, sizeof event);
    CHECK(sitl_shim_poll_alarm(NULL, &event) == SITL_SHIM_ERR_NULL);

    SitlShimOptions options = sitl_shim_options_init();
    options.prefix = argv[1];
    options.timeout_us = 2000000;
    SitlShim *publish_only = NULL;
    CHECK(sitl_shim_open(&options, &publish_only) == SITL_SHIM_OK);
    CHECK(sitl_shim_poll_alarm(publish_only, &event) == SITL_SHIM_ERR_INVALID);
    CHECK(strstr(sitl_shim_last_error(), "wait_for_residuals") != NULL);
    sitl_shim_close(publish_only);

    options.wait_for_residuals = 1;
    SitlShim *shim = NULL;
    CHECK(sitl_shim_open(&options, &shim) == SITL_SHIM_OK);
    CHECK(sitl_shim_poll_alarm(shim, NULL) == SITL_SHIM_ERR_NULL);
    printf("ready\n");
    fflush(stdout);
    int rc = SITL_SHIM_NO_DATA;
    for (int waited_ms = 0; rc == SITL_SHIM_NO_DATA && waited_ms < 5000; waited_ms++) {
        rc = sitl_shim_poll_alarm(shim, &event);
        if (rc == SITL_SHIM_NO_DATA) {
            struct timespec pause = {0, 1000000};
            nanosleep(&pause, NULL);
        }
    }
    CHECK(rc == SITL_SHIM_OK);
    CHECK(event.alarm == SITL_ALARM_BARO && event.raised == 1 && event.alarms == SITL_ALARM_BARO);
    /* the evidence: the onset test of the barometer's channel (6 in SitlResidual.y's order) */
    CHECK(event.test == SITL_ALARM_TEST_ONSET && event.signal == 6 && event.candidates == 0);
    CHECK(event.statistic > event.threshold && event.threshold > 0.0);
    printf("alarm baro raised at frame %u, %.3f s, onset %.2f over %.2f\n", event.frame_count,
           event.time_us * 1e-6, event.statistic, event.threshold);
    /* the ground station's texts of it: the event, then its evidence */
    char text[51];
    CHECK(sitl_shim_alarm_text(&event, 0, text, sizeof text) == SITL_SHIM_OK);
    CHECK(strncmp(text, "observer: baro alarm raised at ", 31) == 0);
    CHECK(sitl_shim_alarm_text(&event, 1, text, sizeof text) == SITL_SHIM_OK);
    CHECK(strncmp(text, "observer: baro onset baro_alt ", 30) == 0);
    CHECK(sitl_shim_alarm_text(&event, 2, text, sizeof text) == SITL_SHIM_NO_DATA && text[0] == 0);
    CHECK(sitl_shim_alarm_text(NULL, 0, text, sizeof text) == SITL_SHIM_ERR_NULL);
    CHECK(sitl_shim_poll_alarm(shim, &event) == SITL_SHIM_NO_DATA);
    sitl_shim_close(shim);
    return 0;
}
