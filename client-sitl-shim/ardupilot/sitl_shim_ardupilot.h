// sitl_shim_ardupilot.h: fills a SitlFrame from SIM_JSON's Aircraft members and from what the
// autopilot's own sensor libraries read, and publishes it.
//
// Header-only, C++11, no exceptions: include it in libraries/SITL/SIM_JSON.cpp and call it from
// JSON::update() as client-sitl-shim/ardupilot/README.md shows. It needs no ArduPilot header: the
// types are template parameters (ArduPilot's Vector3 has public x, y, z; its Matrix3 has
// to_euler(float*, float*, float*); the sensor libraries are passed as AP::ins(), AP::baro(),
// AP::gps(), AP::ahrs(), and SITL's home as a Location).
#pragma once

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <type_traits>

#include "sitl_shim.h"

namespace sitl_shim_ardupilot {

// The frame of one physics step: the true state after recv_fdm (`position` from SITL's home:
// `get_position_relhome()`) and the PWM that produced it.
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

// The PWM the autopilot commanded, read back from its servo outputs (`*hal.rcout`), into the
// frame's channels. SITL's SIM_ENGINE_MUL and SIM_ENGINE_FAIL scale `input.servos`, what the
// physics receives, after the autopilot's output: a motor fault must show as the commands and the
// motion parting, so the observer is given what was commanded. A channel SITL does not drive
// (0xFFFF) reads 0, as in `input.servos`. Call it after fill_frame.
template <typename RCOutput>
inline void fill_commanded(SitlFrame &frame, RCOutput &rcout) {
    for (uint32_t i = 0; i < frame.pwm_count; i++) {
        const uint16_t pwm = rcout.read(uint8_t(i));
        frame.pwm[i] = pwm == 0xFFFF ? 0 : pwm;
    }
}

// ArduPilot's AP_GPS::GPS_OK_FIX_3D: the least fix the frame's GPS group stands for.
const int GPS_FIX_3D = 3;

template <typename Vector3>
inline void copy3(double *out, const Vector3 &v) {
    out[0] = double(v.x);
    out[1] = double(v.y);
    out[2] = double(v.z);
}

// What the autopilot's libraries read this loop, faults included (SIM_ACC*_BIAS, SIM_GYR*_RND,
// SIM_GPS1_GLTCH_*, SIM_BARO_DRIFT), into the frame's sensor groups, each marked valid only when
// its library has it: both IMUs (get_gyro(i), get_accel(i)), the GPS fix as NED metres from
// `home` (the point fill_frame's true position is measured from: SITL's home, which stays put,
// not the Aircraft's origin, which SITL moves to the vehicle once a second) with its velocity and
// status, the barometric altitude, the AHRS attitude, and the EKF's innovation test ratios
// (get_variances). Call it after fill_frame.
template <typename Ins, typename Baro, typename Gps, typename Ahrs, typename Location>
inline void fill_sensors(SitlFrame &frame, const Ins &ins, const Baro &baro, const Gps &gps, const Ahrs &ahrs,
                         const Location &home) {
    for (uint8_t i = 0; i < 2; i++) {
        if (i < ins.get_gyro_count() && i < ins.get_accel_count()) {
            copy3(frame.imu_gyro[i], ins.get_gyro(i));
            copy3(frame.imu_accel[i], ins.get_accel(i));
            frame.valid |= i == 0 ? SITL_VALIDITY_IMU1 : SITL_VALIDITY_IMU2;
        }
    }
    frame.gps_status = uint32_t(gps.status());
    if (int(gps.status()) >= GPS_FIX_3D) {
        copy3(frame.gps_position_ned, home.get_distance_NED_double(gps.location()));
        copy3(frame.gps_velocity_ned, gps.velocity());
        frame.valid |= SITL_VALIDITY_GPS;
    }
    if (baro.healthy()) {
        frame.baro_altitude = double(baro.get_altitude());
        frame.valid |= SITL_VALIDITY_BARO;
    }
    frame.ahrs_attitude[0] = double(ahrs.get_roll_rad());
    frame.ahrs_attitude[1] = double(ahrs.get_pitch_rad());
    frame.ahrs_attitude[2] = double(ahrs.get_yaw_rad());
    frame.valid |= SITL_VALIDITY_AHRS;
    float vel = 0.0f, pos = 0.0f, hgt = 0.0f, tas = 0.0f;
    // get_variances takes ArduPilot's Vector3f: the type the IMU's accessors return
    typename std::decay<decltype(ins.get_gyro(0))>::type mag;
    mag.x = mag.y = mag.z = 0.0f;
    if (ahrs.get_variances(vel, pos, hgt, mag, tas)) {
        frame.ekf_velocity_ratio = vel;
        frame.ekf_position_ratio = pos;
        frame.ekf_height_ratio = hgt;
        copy3(frame.ekf_magnetometer_ratio, mag);
        frame.ekf_airspeed_ratio = tas;
        frame.valid |= SITL_VALIDITY_EKF;
    }
}

// The process's link to the observer: for SITL instance $SITL_SHIM_INSTANCE if it is set, else
// SITL's own (`-I N`, as the call site passes it; read when the link is made, so that instance()
// is right before the first publish), opened on first use
// under iceoryx2 prefix $SITL_SHIM_PREFIX (default: none). If opening fails it says so once on
// stderr and tries again at most once a second; SITL runs on either way.
class Link {
public:
    explicit Link(uint32_t sitl_instance) : instance_(instance_from_environment(sitl_instance)) {}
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

    // The oldest alarm event (a raise or a clear, with a raise's evidence) not yet taken:
    // SITL_SHIM_OK, or SITL_SHIM_NO_DATA if there is none. Never blocks.
    int poll_alarm(SitlAlarmEvent &out) {
        return shim_ == nullptr ? SITL_SHIM_NO_DATA : sitl_shim_poll_alarm(shim_, &out);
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

    static uint32_t instance_from_environment(uint32_t otherwise) {
        const char *instance = getenv("SITL_SHIM_INSTANCE");
        return instance != nullptr ? uint32_t(strtoul(instance, nullptr, 10)) : otherwise;
    }

    SitlShim *shim_ = nullptr;
    uint32_t instance_;
    bool tried_ = false;
    bool reported_ = false;
    uint64_t last_try_us_ = 0;
};

// The one link of this process.
// The link, made on the first call: `sitl_instance` is SITL's own instance (`-I N`), which
// $SITL_SHIM_INSTANCE overrides; later calls may leave it out.
inline Link &link(uint32_t sitl_instance = 0) {
    static Link the_link(sitl_instance);
    return the_link;
}

// The observer's answers inside the autopilot's own tools: each new residual into SITL's
// DataFlash log, as three messages of names ArduPilot does not use, so that MAVExplorer and
// Mission Planner graph them beside the EKF's innovations:
//   SOBS  TimeUS,PhysUS,Frame,Stat,Why,Alarm,CompUS,RtUS
//                                                      the frame, status, reason, alarm bits, the
//                                                      service's compute time and the shim's round
//                                                      trip of an earlier publish (us, 0: none)
//   SOBG  TimeUS,Frame,GN,GE,GD,GVN,GVE,GVD,Baro      the GPS and baro residuals (m, m/s)
//   SOBI  TimeUS,Frame,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,Roll,Pitch,Yaw
//                                                      the IMU and AHRS residuals (rad/s, m/s^2, rad)
// (NaN where a channel is not measured); and each alarm event the service published (a raise or a
// clear, never per frame) as a log message and as ground-station texts:
//   SOBA  TimeUS,PhysUS,Frame,Alarm,Up,Test,Sig,Stat,Thr,Cand
//                                                      the class's bit, 1 raised / 0 cleared, a
//                                                      raise's evidence (SITL_ALARM_TEST_*, the
//                                                      residual's index in SitlAlarmEvent.signal,
//                                                      255 none; statistic, threshold) and an
//                                                      unexplained alarm's candidate bits
//   text  "observer: gps alarm raised at 61.72 s", then "observer: gps jump gps_step_n 9.1/4.0"
//                                                      (sitl_shim_alarm_text; a warning when raised)
// It polls and never waits: with no service it writes nothing.
class Reporter {
public:
    // Polls the newest residual and the alarm events on `link` and reports what is new. `logger`
    // is AP::logger(); `send_text(raised, text)` sends a text (GCS_SEND_TEXT, a warning when
    // raised); `now_us` is AP_HAL::micros64().
    template <typename Logger, typename SendText>
    void poll(Link &link, Logger &logger, SendText send_text, uint64_t now_us) {
        SitlResidual residual;
        const int rc = link.poll(residual);
        if (rc == SITL_SHIM_OK || rc == SITL_SHIM_STALE) {
            report(residual, logger, now_us);
        }
        SitlAlarmEvent event;
        while (link.poll_alarm(event) == SITL_SHIM_OK) {
            report_alarm(event, logger, send_text, now_us);
        }
    }

    // Logs `residual` if no earlier call logged it (its link and sequence say which publish it
    // answers).
    template <typename Logger>
    void report(const SitlResidual &residual, Logger &logger, uint64_t now_us) {
        if (seen_ && residual.link == link_ && residual.sequence == sequence_) {
            return;
        }
        seen_ = true;
        link_ = residual.link;
        sequence_ = residual.sequence;
        logged_++;
        const double *r = residual.r;
        logger.Write("SOBS", "TimeUS,PhysUS,Frame,Stat,Why,Alarm,CompUS,RtUS", "QQIBBIff", now_us,
                     residual.time_us, residual.frame_count, uint8_t(residual.status), uint8_t(residual.reason),
                     uint32_t(residual.alarms), float(double(residual.compute_ns) * 1e-3),
                     float(double(residual.round_trip_ns) * 1e-3));
        logger.Write("SOBG", "TimeUS,Frame,GN,GE,GD,GVN,GVE,GVD,Baro", "QIfffffff", now_us, residual.frame_count,
                     float(r[0]), float(r[1]), float(r[2]), float(r[3]), float(r[4]), float(r[5]), float(r[6]));
        logger.Write("SOBI", "TimeUS,Frame,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,Roll,Pitch,Yaw", "QIfffffffff", now_us,
                     residual.frame_count, float(r[7]), float(r[8]), float(r[9]), float(r[10]), float(r[11]),
                     float(r[12]), float(r[13]), float(r[14]), float(r[15]));
    }

    // Logs one alarm event and sends its texts.
    template <typename Logger, typename SendText>
    void report_alarm(const SitlAlarmEvent &event, Logger &logger, SendText send_text, uint64_t now_us) {
        events_++;
        logger.Write("SOBA", "TimeUS,PhysUS,Frame,Alarm,Up,Test,Sig,Stat,Thr,Cand", "QQIIBBBffI", now_us,
                     event.time_us, event.frame_count, uint32_t(event.alarm), uint8_t(event.raised),
                     uint8_t(event.test), uint8_t(event.signal < 255u ? event.signal : 255u), float(event.statistic),
                     float(event.threshold), uint32_t(event.candidates));
        char text[51];  // MAVLink's STATUSTEXT carries 50 characters
        for (uint32_t line = 0; sitl_shim_alarm_text(&event, line, text, sizeof text) == SITL_SHIM_OK; line++) {
            send_text(event.raised != 0, text);
            texts_++;
        }
    }

    // Residuals logged, alarm events reported, and texts sent, so far.
    uint32_t logged() const { return logged_; }
    uint32_t events() const { return events_; }
    uint32_t texts() const { return texts_; }

private:
    bool seen_ = false;
    uint64_t link_ = 0;
    uint64_t sequence_ = 0;
    uint32_t logged_ = 0;
    uint32_t events_ = 0;
    uint32_t texts_ = 0;
};

// The one reporter of this process.
inline Reporter &reporter() {
    static Reporter the_reporter;
    return the_reporter;
}

}  // namespace sitl_shim_ardupilot
