// sitl_shim_ardupilot.h: fills a SitlFrame from SIM_JSON's Aircraft members and publishes it.
//
// Header-only, C++11, no exceptions: include it in libraries/SITL/SIM_JSON.cpp and call it from
// JSON::update() as client-sitl-shim/ardupilot/README.md shows. It needs no ArduPilot header: the
// vector and matrix types are template parameters (ArduPilot's Vector3 has public x, y, z; its
// Matrix3 has to_euler(float*, float*, float*)).
#pragma once

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sitl_shim.h"

namespace sitl_shim_ardupilot {

// The frame of one physics step: the true state after recv_fdm and the PWM that produced it.
template <typename Vector3P, typename Vector3F, typename Matrix3F>
inline void fill_frame(SitlFrame &frame, uint32_t instance, uint32_t frame_count, uint64_t time_now_us,
                       const Vector3P &position, const Vector3F &velocity_ef, const Vector3F &gyro,
                       const Vector3F &accel_body, const Matrix3F &dcm, const uint16_t *servos,
                       uint32_t servo_count) {
    memset(&frame, 0, sizeof frame);
    frame.instance = instance;
    frame.frame_count = frame_count;
    frame.time_us = time_now_us;
    frame.pwm_count = servo_count < 32 ? servo_count : 32;
    memcpy(frame.pwm, servos, frame.pwm_count * sizeof(uint16_t));
    const double p[3] = {double(position.x), double(position.y), double(position.z)};
    const double v[3] = {double(velocity_ef.x), double(velocity_ef.y), double(velocity_ef.z)};
    const double w[3] = {double(gyro.x), double(gyro.y), double(gyro.z)};
    const double a[3] = {double(accel_body.x), double(accel_body.y), double(accel_body.z)};
    memcpy(frame.position_ned, p, sizeof p);
    memcpy(frame.velocity_ned, v, sizeof v);
    memcpy(frame.gyro, w, sizeof w);
    memcpy(frame.accel_body, a, sizeof a);
    float roll = 0.0f, pitch = 0.0f, yaw = 0.0f;
    dcm.to_euler(&roll, &pitch, &yaw);
    frame.attitude[0] = roll;
    frame.attitude[1] = pitch;
    frame.attitude[2] = yaw;
    frame.valid = SITL_VALIDITY_POSITION | SITL_VALIDITY_VELOCITY | SITL_VALIDITY_GYRO | SITL_VALIDITY_ACCEL |
                  SITL_VALIDITY_ATTITUDE;
}

// The process's link to the observer: opened on first use, for SITL instance $SITL_SHIM_INSTANCE
// (default 0) under iceoryx2 prefix $SITL_SHIM_PREFIX (default: none). If opening fails it says so
// once on stderr and tries again at most once a second; SITL runs on either way.
class Link {
public:
    Link() = default;
    Link(const Link &) = delete;
    Link &operator=(const Link &) = delete;
    ~Link() { sitl_shim_close(shim_); }

    uint32_t instance() const { return instance_; }

    // Publishes one frame; returns a SITL_SHIM_* code. Never blocks.
    int publish(const SitlFrame &frame) {
        if (!ensure_open(frame.time_us)) {
            return SITL_SHIM_ERR_TRANSPORT;
        }
        return sitl_shim_publish(shim_, &frame);
    }

    // The newest answer to this link's publishes: SITL_SHIM_OK if it answers the latest publish,
    // SITL_SHIM_STALE if an earlier one (its sequence says which), SITL_SHIM_NO_DATA if none has
    // arrived. Never blocks.
    int poll(SitlResidual &out) {
        return shim_ == nullptr ? SITL_SHIM_NO_DATA : sitl_shim_poll_residual(shim_, &out);
    }

private:
    bool ensure_open(uint64_t now_us) {
        if (shim_ != nullptr) {
            return true;
        }
        if (tried_ && now_us < last_try_us_ + 1000000u) {
            return false;
        }
        tried_ = true;
        last_try_us_ = now_us;
        const char *instance = getenv("SITL_SHIM_INSTANCE");
        instance_ = instance != nullptr ? uint32_t(strtoul(instance, nullptr, 10)) : 0u;
        SitlShimOptions options = sitl_shim_options_init();
        options.instance = instance_;
        options.wait_for_residuals = 1;
        options.timeout_us = 1000;
        options.prefix = getenv("SITL_SHIM_PREFIX");
        if (sitl_shim_open(&options, &shim_) != SITL_SHIM_OK) {
            if (!reported_) {
                fprintf(stderr, "sitl_shim: cannot open the observer link: %s\n", sitl_shim_last_error());
                reported_ = true;
            }
            return false;
        }
        return true;
    }

    SitlShim *shim_ = nullptr;
    uint32_t instance_ = 0;
    bool tried_ = false;
    bool reported_ = false;
    uint64_t last_try_us_ = 0;
};

// The one link of this process.
inline Link &link() {
    static Link the_link;
    return the_link;
}

}  // namespace sitl_shim_ardupilot
