"""Adds the observer shim's call to ArduPilot's libraries/SITL/SIM_JSON.cpp, as README.md shows it.

usage: python3 patch_sim_json.py PATH/TO/SIM_JSON.cpp

It adds the adapter's include after the file's includes, remembers `frame_counter` before
`output_servos(input)` in `JSON::update`, and after `recv_fdm(input)` publishes the frame (the true
state, the PWM the autopilot commanded, what its sensor libraries read) and polls the residual for
the DataFlash log and the ground station. A file it has patched already is left as it is; a file
without those calls (another ArduPilot version) is refused with one line, and left as it is:
edit it by hand as README.md shows.
"""

import sys

MARK = "sitl_shim_ardupilot.h"

INCLUDES = """#include <AP_AHRS/AP_AHRS.h>
#include <AP_Baro/AP_Baro.h>
#include <AP_GPS/AP_GPS.h>
#include <AP_InertialSensor/AP_InertialSensor.h>
#include <GCS_MAVLink/GCS.h>
#include <AP_HAL_SITL/AP_HAL_SITL.h>
#include "sitl_shim_ardupilot.h"  // sitl-observer: the observer shim's adapter
extern const HAL_SITL &hal_sitl;  // sitl-observer: SITL's own instance (-I N)
"""

BEFORE = "    const uint32_t shim_frame_before = frame_counter;  // sitl-observer\n"

AFTER = """    if (frame_counter != shim_frame_before) {  // sitl-observer: a fresh frame was applied
        SitlFrame shim_frame;
        sitl_shim_ardupilot::fill_frame(shim_frame, sitl_shim_ardupilot::link(hal_sitl.get_instance()).instance(), frame_counter,
                                        time_now_us, get_position_relhome(), velocity_ef, gyro, accel_body, dcm,
                                        input.servos, 16);  // 32 with SERVO_32_ENABLE=1
        sitl_shim_ardupilot::fill_commanded(shim_frame, *hal.rcout);
        sitl_shim_ardupilot::fill_sensors(shim_frame, AP::ins(), AP::baro(), AP::gps(), AP::ahrs(), home);
        sitl_shim_ardupilot::link().publish(shim_frame);
        sitl_shim_ardupilot::reporter().poll(
            sitl_shim_ardupilot::link(), AP::logger(),
            [](bool raised, const char *text) {
                GCS_SEND_TEXT(raised ? MAV_SEVERITY_WARNING : MAV_SEVERITY_INFO, "%s", text);
            },
            AP_HAL::micros64());
    }
"""


def patched(text):
    lines = text.splitlines(keepends=True)
    includes = [i for i, line in enumerate(lines) if line.startswith("#include ")]
    update = next((i for i, line in enumerate(lines) if line.startswith("void JSON::update(")), None)
    if not includes or update is None:
        return None
    body = range(update, len(lines))
    output = next((i for i in body if lines[i].strip() == "output_servos(input);"), None)
    receive = next((i for i in body if lines[i].strip() == "recv_fdm(input);"), None)
    if output is None or receive is None or receive < output:
        return None
    # from the last line up, so that the earlier indices stay where they are
    lines.insert(receive + 1, AFTER)
    lines.insert(output, BEFORE)
    lines.insert(includes[-1] + 1, INCLUDES)
    return "".join(lines)


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: patch_sim_json.py PATH/TO/SIM_JSON.cpp")
    path = sys.argv[1]
    with open(path) as f:
        text = f.read()
    if MARK in text:
        print(f"{path} calls the observer shim already")
        return
    new = patched(text)
    if new is None:
        sys.exit(f"{path}: no JSON::update with output_servos(input) then recv_fdm(input), and no "
                 "#include: another ArduPilot version? add the calls by hand as README.md shows")
    with open(path, "w") as f:
        f.write(new)
    print(f"{path} now calls the observer shim")


if __name__ == "__main__":
    main()
