// SIM_JSON's loop as ArduPilot runs it, in C++ with ArduPilot's flags: at the physics rate, the
// frame counter is remembered before output_servos; after recv_fdm a frame is published only if
// the counter advanced (a resend after SITL's 1.1 s timeout repeats a frame_count and is not
// published again); then the residual of that frame is read back within the frame period.
// Usage: sim_json_loop PREFIX FRAMES RATE_HZ. Exits 0 when every published frame was answered, at
// most 1 % of them after their period (a shared machine may preempt either process now and then).
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "sitl_shim.h"

namespace {

struct Aircraft {
    uint64_t time_now_us = 0;
    double position[3] = {0.0, 0.0, -100.0};
    double velocity_ef[3] = {0.0, 0.0, 0.0};
    double gyro[3] = {0.0, 0.0, 0.0};
    double accel_body[3] = {0.0, 0.0, -9.80665};
    double euler[3] = {0.0, 0.0, 0.0};
};

void sleep_until(const timespec &deadline) {
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &deadline, nullptr) != 0) {
    }
}

}  // namespace

int main(int argc, char **argv) {
    if (argc != 4) {
        fprintf(stderr, "usage: sim_json_loop PREFIX FRAMES RATE_HZ\n");
        return 2;
    }
    const unsigned frames = static_cast<unsigned>(strtoul(argv[2], nullptr, 10));
    const long period_ns = 1000000000L / strtol(argv[3], nullptr, 10);

    SitlShimOptions options = sitl_shim_options_init();
    options.instance = 0;
    options.wait_for_residuals = 1;
    options.timeout_us = 2000000;
    options.prefix = argv[1];
    SitlShim *shim = nullptr;
    if (sitl_shim_open(&options, &shim) != SITL_SHIM_OK) {
        fprintf(stderr, "open failed: %s\n", sitl_shim_last_error());
        return 1;
    }

    Aircraft aircraft;
    uint32_t frame_counter = 0;
    unsigned published = 0, answered = 0, late = 0;
    timespec next;
    clock_gettime(CLOCK_MONOTONIC, &next);
    for (unsigned step = 1; step <= frames; step++) {
        const uint32_t before = frame_counter;  // remembered before output_servos
        // recv_fdm: every 50th packet stands for a resend, which does not advance the counter
        if (step % 50 != 0) {
            frame_counter++;
            aircraft.time_now_us += static_cast<uint64_t>(period_ns / 1000);
            aircraft.position[0] += 0.001;
        }
        if (frame_counter != before) {
            SitlFrame frame;
            memset(&frame, 0, sizeof frame);
            frame.frame_count = frame_counter;
            frame.time_us = aircraft.time_now_us;
            frame.pwm_count = 16;
            for (int i = 0; i < 4; i++) frame.pwm[i] = 1550;
            memcpy(frame.position_ned, aircraft.position, sizeof frame.position_ned);
            memcpy(frame.velocity_ned, aircraft.velocity_ef, sizeof frame.velocity_ned);
            memcpy(frame.gyro, aircraft.gyro, sizeof frame.gyro);
            memcpy(frame.accel_body, aircraft.accel_body, sizeof frame.accel_body);
            memcpy(frame.attitude, aircraft.euler, sizeof frame.attitude);
            // what the autopilot's libraries read: here, the true state itself
            memcpy(frame.imu_gyro[0], aircraft.gyro, sizeof frame.imu_gyro[0]);
            memcpy(frame.imu_accel[0], aircraft.accel_body, sizeof frame.imu_accel[0]);
            memcpy(frame.gps_position_ned, aircraft.position, sizeof frame.gps_position_ned);
            memcpy(frame.gps_velocity_ned, aircraft.velocity_ef, sizeof frame.gps_velocity_ned);
            frame.gps_status = 3;
            frame.baro_altitude = -aircraft.position[2];
            memcpy(frame.ahrs_attitude, aircraft.euler, sizeof frame.ahrs_attitude);
            frame.valid = SITL_VALIDITY_POSITION | SITL_VALIDITY_VELOCITY | SITL_VALIDITY_GYRO |
                          SITL_VALIDITY_ACCEL | SITL_VALIDITY_ATTITUDE | SITL_VALIDITY_IMU1 | SITL_VALIDITY_GPS |
                          SITL_VALIDITY_BARO | SITL_VALIDITY_AHRS;
            if (sitl_shim_publish(shim, &frame) != SITL_SHIM_OK) {
                fprintf(stderr, "publish failed: %s\n", sitl_shim_last_error());
                return 1;
            }
            published++;
            SitlResidual residual;
            const int rc = sitl_shim_wait_residual(shim, frame_counter, static_cast<uint64_t>(period_ns / 1000), &residual);
            if (rc == SITL_SHIM_OK && residual.frame_count == frame_counter) {
                answered++;
            } else if (rc == SITL_SHIM_TIMEOUT) {
                late++;
            } else {
                fprintf(stderr, "wait failed: %d %s\n", rc, sitl_shim_last_error());
                return 1;
            }
        }
        next.tv_nsec += period_ns;
        while (next.tv_nsec >= 1000000000L) {
            next.tv_nsec -= 1000000000L;
            next.tv_sec++;
        }
        sleep_until(next);
    }
    sitl_shim_close(shim);
    printf("sim_json loop: %u steps, %u published, %u answered within the period, %u late\n", frames, published,
           answered, late);
    return (published > 0 && answered + late == published && late * 100 <= published) ? 0 : 1;
}
