// The ArduPilot adapter against stand-ins of ArduPilot's own types (Vector3 with public x, y, z;
// Matrix3 with to_euler; AP_InertialSensor, AP_Baro, AP_GPS, AP_AHRS and Location with the
// accessors of shared/reference/ardupilot-sitl.md), compiled with ArduPilot's flags: the frame it
// fills, and a publish through the process link with no service running. Usage: adapter (with
// SITL_SHIM_PREFIX set).
#include <math.h>
#include <stdarg.h>
#include <stdio.h>

#include <string>
#include <vector>

#include "sitl_shim_ardupilot.h"

namespace {

template <typename T>
struct Vector3 {
    T x, y, z;
};

struct Matrix3f {
    float r, p, y;
    void to_euler(float *roll, float *pitch, float *yaw) const {
        *roll = r;
        *pitch = p;
        *yaw = y;
    }
};

// Stand-ins of ArduPilot's sensor libraries, with the accessors the adapter calls.
struct Location {
    double north_m, east_m, down_m;  // stands for lat/lng/alt: NED of a point from home
    Vector3<double> get_distance_NED_double(const Location &to) const {
        return {to.north_m - north_m, to.east_m - east_m, to.down_m - down_m};
    }
};

struct InertialSensor {
    uint8_t count;
    Vector3<float> get_gyro(uint8_t i) const { return {0.1f * (i + 1), 0.2f, 0.3f}; }
    Vector3<float> get_accel(uint8_t i) const { return {0.5f, -0.25f * (i + 1), -9.75f}; }
    uint8_t get_gyro_count() const { return count; }
    uint8_t get_accel_count() const { return count; }
};

struct Baro {
    bool is_healthy;
    bool healthy() const { return is_healthy; }
    float get_altitude() const { return 42.5f; }
};

enum class GPS_Status { NO_GPS = 0, NO_FIX = 1, GPS_OK_FIX_2D = 2, GPS_OK_FIX_3D = 3, RTK_FIXED = 6 };

struct Gps {
    GPS_Status fix;
    GPS_Status status() const { return fix; }
    Location location() const { return {110.0, -20.0, -40.0}; }
    Vector3<float> velocity() const { return {3.0f, -1.0f, 0.5f}; }
};

struct Ahrs {
    bool has_ekf;
    float get_roll_rad() const { return 0.125f; }
    float get_pitch_rad() const { return -0.25f; }
    float get_yaw_rad() const { return 1.5f; }
    bool get_variances(float &vel, float &pos, float &hgt, Vector3<float> &mag, float &tas) const {
        if (!has_ekf) {
            return false;
        }
        vel = 0.25f;
        pos = 0.5f;
        hgt = 1.25f;
        mag = {0.125f, 0.0625f, 0.5f};
        tas = 0.0f;
        return true;
    }
};

int failures = 0;

// AP_Logger's Write(name, labels, fmt, ...) with ArduPilot's limits, keeping each message as text.
struct Logger {
    std::vector<std::string> messages;
    bool within_limits = true;
    void Write(const char *name, const char *labels, const char *fmt, ...) {
        size_t fields = 1;
        for (const char *c = labels; *c; c++) fields += *c == ',';
        within_limits = within_limits && strlen(name) <= 4 && strlen(labels) <= 64 && strlen(fmt) <= 16 &&
                        fields == strlen(fmt) && fields <= 16 && strncmp(labels, "TimeUS,", 7) == 0 && fmt[0] == 'Q';
        std::string text = std::string(name);
        va_list args;
        va_start(args, fmt);
        for (const char *f = fmt; *f; f++) {
            char value[40];
            switch (*f) {
                case 'Q': snprintf(value, sizeof value, " %llu", (unsigned long long)va_arg(args, uint64_t)); break;
                case 'I': snprintf(value, sizeof value, " %u", va_arg(args, uint32_t)); break;
                case 'B': snprintf(value, sizeof value, " %d", va_arg(args, int)); break;   // uint8_t, promoted
                case 'f': snprintf(value, sizeof value, " %g", va_arg(args, double)); break;  // float, promoted
                default: snprintf(value, sizeof value, " ?"); within_limits = false;
            }
            text += value;
        }
        va_end(args);
        messages.push_back(text);
    }
};

// GCS_SEND_TEXT as the call site wraps it: the texts, and their severities.
struct Texts {
    std::vector<std::string> *sent;
    void operator()(bool raised, const char *text) const {
        sent->push_back(std::string(raised ? "WARNING " : "INFO ") + text);
        if (strlen(text) > 50) sent->push_back("too long");
    }
};

void check(bool ok, const char *what) {
    if (!ok) {
        fprintf(stderr, "adapter: %s\n", what);
        failures++;
    }
}

void check_reporter() {
    sitl_shim_ardupilot::Reporter reporter;
    Logger logger;
    std::vector<std::string> sent;
    SitlResidual r;
    memset(&r, 0, sizeof r);
    r.link = 7;
    r.frame_count = 72060;
    r.time_us = 60026000;
    r.status = SITL_STATUS_OK;
    r.compute_ns = 2500;
    r.round_trip_ns = 1250000;
    for (int i = 0; i < 28; i++) r.r[i] = i < 16 ? 0.5 * (i + 1) : NAN;
    for (uint64_t seq = 1; seq <= 3; seq++) {
        r.sequence = seq;
        r.alarms = seq == 2 ? SITL_ALARM_GPS | SITL_ALARM_UNEXPLAINED : 0;
        reporter.report(r, logger, 1000 + seq);
        reporter.report(r, logger, 2000 + seq);  // the same answer polled again
    }
    check(reporter.logged() == 3 && logger.messages.size() == 9, "each new residual logged once, in 3 messages");
    check(logger.within_limits, "names, labels and formats within AP_Logger's limits");
    check(logger.messages[0] == "SOBS 1001 60026000 72060 1 0 0 2.5 1250", "the status message");
    check(logger.messages[1] == "SOBG 1001 72060 0.5 1 1.5 2 2.5 3 3.5", "the GPS and baro residuals");
    check(logger.messages[2] == "SOBI 1001 72060 4 4.5 5 5.5 6 6.5 7 7.5 8", "the IMU and AHRS residuals");
    check(logger.messages[3] == "SOBS 1002 60026000 72060 1 0 65 2.5 1250", "the alarm bits");
    check(sent.empty(), "no text from residuals: the alarm events say what changed");
    // the events: a GPS raise with its evidence, an unexplained raise with two candidates and a
    // long evidence (cut to a STATUSTEXT's 50 characters), a clear
    SitlAlarmEvent gps;
    memset(&gps, 0, sizeof gps);
    gps.frame_count = 72060;
    gps.time_us = 60026000;
    gps.alarm = SITL_ALARM_GPS;
    gps.raised = 1;
    gps.test = SITL_ALARM_TEST_JUMP;
    gps.signal = 16;  // gps_step_n
    gps.statistic = 9.125;
    gps.threshold = 4.0;
    SitlAlarmEvent unexplained = gps;
    unexplained.alarm = SITL_ALARM_UNEXPLAINED;
    unexplained.test = SITL_ALARM_TEST_VARIANCE;
    unexplained.signal = 12;  // accel_z
    unexplained.statistic = 1234.5;
    unexplained.threshold = 123.375;
    unexplained.candidates = SITL_ALARM_ACCEL | SITL_ALARM_ACTUATOR;
    SitlAlarmEvent clear = gps;
    clear.raised = 0;
    clear.test = SITL_ALARM_TEST_NONE;
    clear.signal = UINT32_MAX;
    clear.statistic = clear.threshold = NAN;
    reporter.report_alarm(gps, logger, Texts{&sent}, 3001);
    reporter.report_alarm(unexplained, logger, Texts{&sent}, 3002);
    reporter.report_alarm(clear, logger, Texts{&sent}, 3003);
    check(reporter.events() == 3 && logger.messages.size() == 12, "one log message per event");
    check(logger.within_limits, "the event message within AP_Logger's limits");
    check(logger.messages[9] == "SOBA 3001 60026000 72060 1 1 1 16 9.125 4 0", "the raise's message");
    check(logger.messages[10] == "SOBA 3002 60026000 72060 64 1 3 12 1234.5 123.375 40", "the candidates");
    check(logger.messages[11] == "SOBA 3003 60026000 72060 1 0 0 255 nan nan 0", "the clear's message");
    check(sent.size() == 5 && reporter.texts() == 5, "two texts per raise with evidence, one per clear");
    check(sent.size() == 5 && sent[0] == "WARNING observer: gps alarm raised at 60.03 s" &&
              sent[1] == "WARNING observer: gps jump gps_step_n 9.1/4.0" &&
              sent[2] == "WARNING observer: unexplained alarm raised at 60.03 s" &&
              sent[3] == "WARNING observer: accel|actuator? variance accel_z 1234.5/" &&
              sent[4] == "INFO observer: gps alarm cleared at 60.03 s",
          "the texts");
    char none[51] = "x";
    check(sitl_shim_alarm_text(&clear, 1, none, sizeof none) == SITL_SHIM_NO_DATA && none[0] == 0,
          "no evidence line for a clear");
    check(sitl_shim_alarm_text(&gps, 0, none, 0) == SITL_SHIM_ERR_INVALID, "no room");
    // a restarted link: its first answer is new even at an old sequence
    r.link = 8;
    r.sequence = 3;
    reporter.report(r, logger, 4000);
    check(reporter.logged() == 4, "a new link's answer is logged");
    // with no service the poll finds nothing and logs nothing
    sitl_shim_ardupilot::reporter().poll(sitl_shim_ardupilot::link(), logger, Texts{&sent}, 5000);
    check(sitl_shim_ardupilot::reporter().logged() == 0 && sitl_shim_ardupilot::reporter().events() == 0 &&
              logger.messages.size() == 15,
          "nothing without a service");
}

}  // namespace

// hal.rcout: what the autopilot commanded on each channel; channel 20 not driven
struct RCOutput {
    uint16_t read(uint8_t ch) const { return ch == 20 ? 0xFFFF : uint16_t(1600 + ch); }
};

int main() {
    // the instance is known before the link opens, for the first frame's fill_frame
    // SITL's own instance (7 here), unless SITL_SHIM_INSTANCE says otherwise
    const bool from_environment = getenv("SITL_SHIM_INSTANCE") != nullptr;
    check(sitl_shim_ardupilot::link(7).instance() == (from_environment ? 3u : 7u),
          "the instance of SITL_SHIM_INSTANCE, else SITL's, before the first publish");
    check(sitl_shim_ardupilot::link().instance() == sitl_shim_ardupilot::link(7).instance(), "one link");
    RCOutput rcout;
    const Vector3<double> position = {10.5, -3.25, -100.0};
    const Vector3<float> velocity = {1.0f, 2.0f, -0.5f};
    const Vector3<float> gyro = {0.01f, -0.02f, 0.03f};
    const Vector3<float> accel = {0.1f, 0.2f, -9.8f};
    const Matrix3f dcm = {0.05f, -0.1f, 3.0f};
    uint16_t servos[32] = {1500, 1510, 1490, 1505};
    servos[20] = 1900;

    SitlFrame frame;
    sitl_shim_ardupilot::fill_frame(frame, 2, 77, 123456789u, position, velocity, gyro, accel, dcm, servos, 16);
    check(frame.instance == 2 && frame.frame_count == 77 && frame.time_us == 123456789u, "header fields");
    check(frame.pwm_count == 16 && frame.pwm[1] == 1510 && frame.pwm[20] == 0, "16 channels copied, not 32");
    check(frame.position_ned[0] == 10.5 && frame.position_ned[1] == -3.25 && frame.position_ned[2] == -100.0,
          "position");
    check(frame.velocity_ned[2] == -0.5 && frame.accel_body[2] == double(-9.8f), "velocity and accel");
    check(fabs(frame.attitude[2] - 3.0) < 1e-6 && fabs(frame.attitude[1] + 0.1) < 1e-6, "attitude from to_euler");
    check(frame.valid == (SITL_VALIDITY_POSITION | SITL_VALIDITY_VELOCITY | SITL_VALIDITY_GYRO |
                          SITL_VALIDITY_ACCEL | SITL_VALIDITY_ATTITUDE),
          "validity");
    sitl_shim_ardupilot::fill_frame(frame, 2, 78, 123457622u, position, velocity, gyro, accel, dcm, servos, 40);
    check(frame.pwm_count == 32 && frame.pwm[20] == 1900, "at most 32 channels");
    // the commanded PWM replaces what the physics got (SIM_ENGINE_MUL scales the latter)
    sitl_shim_ardupilot::fill_commanded(frame, rcout);
    check(frame.pwm[0] == 1600 && frame.pwm[3] == 1603 && frame.pwm[20] == 0 && frame.pwm[31] == 1631,
          "the commanded PWM, 0xFFFF read as 0");

    // the sensor groups, each from its library, valid only when the library has it
    const Location home = {10.0, 0.0, 2.0};
    sitl_shim_ardupilot::fill_sensors(frame, InertialSensor{2}, Baro{true}, Gps{GPS_Status::RTK_FIXED},
                                      Ahrs{true}, home);
    const uint32_t truth = SITL_VALIDITY_POSITION | SITL_VALIDITY_VELOCITY | SITL_VALIDITY_GYRO |
                           SITL_VALIDITY_ACCEL | SITL_VALIDITY_ATTITUDE;
    check(frame.valid == (truth | SITL_VALIDITY_IMU1 | SITL_VALIDITY_IMU2 | SITL_VALIDITY_GPS |
                          SITL_VALIDITY_BARO | SITL_VALIDITY_AHRS | SITL_VALIDITY_EKF),
          "every group valid");
    check(frame.imu_gyro[0][0] == double(0.1f) && frame.imu_gyro[1][0] == double(0.2f), "gyros per IMU");
    check(frame.imu_accel[1][1] == -0.5 && frame.imu_accel[0][2] == -9.75, "accels per IMU");
    check(frame.gps_position_ned[0] == 100.0 && frame.gps_position_ned[1] == -20.0 &&
              frame.gps_position_ned[2] == -42.0,
          "GPS position as NED from home");
    check(frame.gps_velocity_ned[0] == 3.0 && frame.gps_velocity_ned[2] == 0.5, "GPS velocity");
    check(frame.gps_status == 6, "GPS status as AP_GPS reports it");
    check(frame.baro_altitude == 42.5, "baro altitude");
    check(frame.ahrs_attitude[0] == 0.125 && frame.ahrs_attitude[1] == -0.25 && frame.ahrs_attitude[2] == 1.5,
          "AHRS attitude");
    check(frame.ekf_velocity_ratio == 0.25 && frame.ekf_position_ratio == 0.5 && frame.ekf_height_ratio == 1.25 &&
              frame.ekf_magnetometer_ratio[2] == 0.5,
          "EKF test ratios");
    // one IMU, a 2D fix, a sick barometer, no EKF: those groups stay invalid
    sitl_shim_ardupilot::fill_frame(frame, 2, 79, 123458455u, position, velocity, gyro, accel, dcm, servos, 16);
    sitl_shim_ardupilot::fill_sensors(frame, InertialSensor{1}, Baro{false}, Gps{GPS_Status::GPS_OK_FIX_2D},
                                      Ahrs{false}, home);
    check(frame.valid == (truth | SITL_VALIDITY_IMU1 | SITL_VALIDITY_AHRS), "only what the libraries have");
    check(frame.gps_status == 2 && frame.gps_position_ned[0] == 0.0, "a 2D fix is not a position");

    check(sitl_shim_ardupilot::link().publish(frame) == SITL_SHIM_OK, "publish with no service running");
    SitlResidual residual;
    check(sitl_shim_ardupilot::link().poll(residual) == SITL_SHIM_NO_DATA, "no residual without a service");
    check_reporter();
    if (failures == 0) {
        printf("adapter ok\n");
    }
    return failures == 0 ? 0 : 1;
}
