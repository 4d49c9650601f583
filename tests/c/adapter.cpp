// The ArduPilot adapter against stand-ins of ArduPilot's own types (Vector3 with public x, y, z;
// Matrix3 with to_euler), compiled with ArduPilot's flags: the frame it fills, and a publish through
// the process link with no service running. Usage: adapter (with SITL_SHIM_PREFIX set).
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

    check(sitl_shim_ardupilot::link().publish(frame) == SITL_SHIM_OK, "publish with no service running");
    SitlResidual residual;
    check(sitl_shim_ardupilot::link().poll(residual) == SITL_SHIM_NO_DATA, "no residual without a service");
    if (failures == 0) {
        printf("adapter ok\n");
    }
    return failures == 0 ? 0 : 1;
}
