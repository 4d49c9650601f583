/* test_frame.h: the frame the C test clients publish. */
#pragma once

#include <string.h>

#include "sitl_shim.h"

/* Frame k of a level flight at 1200 Hz: hover PWM, the true state and the sensors valid, north
 * position k m from the GPS (so that an answer shows which frame it measured). */
static inline SitlFrame test_frame(uint32_t k) {
    SitlFrame frame;
    memset(&frame, 0, sizeof frame);
    frame.frame_count = k;
    frame.time_us = 1000000u + 833u * k;
    frame.pwm_count = 16;
    for (int i = 0; i < 4; i++) frame.pwm[i] = 1500;
    frame.valid = SITL_VALIDITY_POSITION | SITL_VALIDITY_VELOCITY | SITL_VALIDITY_GYRO | SITL_VALIDITY_ACCEL |
                  SITL_VALIDITY_ATTITUDE | SITL_VALIDITY_IMU1 | SITL_VALIDITY_GPS | SITL_VALIDITY_BARO |
                  SITL_VALIDITY_AHRS;
    frame.position_ned[0] = (double)k;
    frame.accel_body[2] = -9.81;
    frame.gps_position_ned[0] = (double)k;
    frame.gps_status = 3;
    frame.imu_accel[0][2] = -9.81;
    return frame;
}
