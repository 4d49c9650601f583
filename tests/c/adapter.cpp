// The ArduPilot adapter against stand-ins of ArduPilot's own types (Vector3 with public x, y, z;
// Matrix3 with to_euler; AP_InertialSensor, AP_Baro, AP_GPS, AP_AHRS and Location with the
// accessors of shared/reference/ardupilot-sitl.md), compiled with ArduPilot's flags: the frame it
// fills, and a publish through the process link with no service running. Usage: adapter (with
// SITL_SHIM_PREFIX set).
#include <math.h>
#include <stdio.h>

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
    double north_m, east_m, down_m;  // stands for lat/lng/alt: NED of a point from the origin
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

void check(bool ok, const char *what) {
    if (!ok) {
        fprintf(stderr, "adapter: %s\n", what);
        failures++;
    }
}

}  // namespace

int main() {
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

    // the sensor groups, each from its library, valid only when the library has it
    const Location origin = {10.0, 0.0, 2.0};
    sitl_shim_ardupilot::fill_sensors(frame, InertialSensor{2}, Baro{true}, Gps{GPS_Status::RTK_FIXED},
                                      Ahrs{true}, origin);
    const uint32_t truth = SITL_VALIDITY_POSITION | SITL_VALIDITY_VELOCITY | SITL_VALIDITY_GYRO |
                           SITL_VALIDITY_ACCEL | SITL_VALIDITY_ATTITUDE;
    check(frame.valid == (truth | SITL_VALIDITY_IMU1 | SITL_VALIDITY_IMU2 | SITL_VALIDITY_GPS |
                          SITL_VALIDITY_BARO | SITL_VALIDITY_AHRS | SITL_VALIDITY_EKF),
          "every group valid");
    check(frame.imu_gyro[0][0] == double(0.1f) && frame.imu_gyro[1][0] == double(0.2f), "gyros per IMU");
    check(frame.imu_accel[1][1] == -0.5 && frame.imu_accel[0][2] == -9.75, "accels per IMU");
    check(frame.gps_position_ned[0] == 100.0 && frame.gps_position_ned[1] == -20.0 &&
              frame.gps_position_ned[2] == -42.0,
          "GPS position as NED from the origin");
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
                                      Ahrs{false}, origin);
    check(frame.valid == (truth | SITL_VALIDITY_IMU1 | SITL_VALIDITY_AHRS), "only what the libraries have");
    check(frame.gps_status == 2 && frame.gps_position_ned[0] == 0.0, "a 2D fix is not a position");

    check(sitl_shim_ardupilot::link().publish(frame) == SITL_SHIM_OK, "publish with no service running");
    SitlResidual residual;
    check(sitl_shim_ardupilot::link().poll(residual) == SITL_SHIM_NO_DATA, "no residual without a service");
    if (failures == 0) {
        printf("adapter ok\n");
    }
    return failures == 0 ? 0 : 1;
}
