"""Flies ArduCopter SITL over MAVLink as a ground station would: waits for the EKF to use the GPS,
arms in GUIDED, takes off, flies a mission of position targets with turns, sets SITL's fault
parameters when the plan says so, lands and waits for the disarm.

usage: fly.py PORT PLAN.json

The plan: {"altitude": 10, "waypoints": [[north, east, yaw_deg], ...], "hold_s": 3,
"laps": 2, "params": {"SIM_VIB_MOT_MASK": 15}, "faults": [{"name": "baro-drift", "at_s": 20,
"for_s": 10, "params": {"SIM_BARO_DRIFT": 0.5}, "off": {...}}, ...], "after_faults_s": 5}: the
waypoints in metres from the take-off point, flown `laps` times (1 unless said), `params` set
before arming, each fault's `params` set `at_s` seconds of the autopilot's clock after the
take-off and set back (to 0, or to `off`'s values) `for_s` later; the mission goes round again
until the last fault has ended `after_faults_s` ago.
An autopilot that lands and disarms by itself (a failsafe) ends the flight early
({"event": "landed early"}).
Each line it prints is one JSON object: {"event": ..., "boot_ms": ...}, `boot_ms` the autopilot's
time_boot_ms when it happened; the last is {"event": "landed"}. It exits non-zero, saying why on
stderr, when a step does not happen in time (timeouts are in the autopilot's time, so a slow
machine only makes the flight longer in wall time).
"""

import json
import math
import sys
import time

from pymavlink import mavutil

MAV = mavutil.mavlink
# SET_POSITION_TARGET_LOCAL_NED: use the position and the yaw, ignore the rest
POSITION_AND_YAW = 0b0000_1001_1111_1000


class Flight:
    def __init__(self, port):
        self.m = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=250, retries=60)
        self.boot_ms = 0
        self.position = None
        self.armed = False
        self.texts = []
        self.m.wait_heartbeat(timeout=120)
        for message, hz in [("LOCAL_POSITION_NED", 20), ("SYSTEM_TIME", 50), ("HEARTBEAT", 2)]:
            msg_id = getattr(MAV, f"MAVLINK_MSG_ID_{message}")
            self.m.mav.command_long_send(
                self.m.target_system, self.m.target_component, MAV.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                msg_id, 1e6 / hz, 0, 0, 0, 0, 0)

    def say(self, event, **fields):
        print(json.dumps({"event": event, "boot_ms": self.boot_ms, **fields}), flush=True)

    def pump(self, seconds=0.05):
        """Reads what arrived for up to `seconds` of wall time."""
        end = time.monotonic() + seconds
        while True:
            msg = self.m.recv_match(blocking=True, timeout=max(0.0, end - time.monotonic()))
            if msg is None:
                return
            kind = msg.get_type()
            if hasattr(msg, "time_boot_ms"):
                self.boot_ms = max(self.boot_ms, msg.time_boot_ms)
            if kind == "LOCAL_POSITION_NED":
                self.position = (msg.x, msg.y, msg.z)
            elif kind == "HEARTBEAT" and msg.get_srcSystem() == self.m.target_system:
                self.armed = bool(msg.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)
            elif kind == "STATUSTEXT":
                self.texts.append(msg.text)
                self.say("text", text=msg.text)
            if time.monotonic() >= end:
                return

    def until(self, what, condition, within_s, act=None, every_s=1.0, airborne=False):
        """Pumps until `condition()` holds, calling `act()` every `every_s` of autopilot time;
        fails after `within_s` of autopilot time (or 20x that of wall time). With `airborne`, a
        disarm on the way (the autopilot landed by itself) ends the flight."""
        start_ms, wall = self.boot_ms, time.monotonic()
        last_act = None
        while not condition():
            if airborne and not self.armed:
                self.say("landed early", texts=self.texts[-3:])
                sys.exit(0)
            if act is not None and (last_act is None or self.boot_ms - last_act >= every_s * 1000):
                act()
                last_act = self.boot_ms
            self.pump()
            if self.boot_ms - start_ms > within_s * 1000 or time.monotonic() - wall > within_s * 20:
                sys.exit(f"fly.py: no {what} within {within_s} s (autopilot time {self.boot_ms} ms)")

    def command(self, cmd, *params):
        params = list(params) + [0] * (7 - len(params))
        self.m.mav.command_long_send(self.m.target_system, self.m.target_component, cmd, 0, *params)

    def set_mode(self, name):
        mode = self.m.mode_mapping()[name]
        self.m.mav.set_mode_send(self.m.target_system, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def set_param(self, name, value):
        self.m.mav.param_set_send(self.m.target_system, self.m.target_component, name.encode(),
                                  float(value), MAV.MAV_PARAM_TYPE_REAL32)

    def go(self, north, east, down, yaw_deg):
        self.m.mav.set_position_target_local_ned_send(
            0, self.m.target_system, self.m.target_component, MAV.MAV_FRAME_LOCAL_NED,
            POSITION_AND_YAW, north, east, down, 0, 0, 0, 0, 0, 0, math.radians(yaw_deg), 0)

    def near(self, target, tolerance=1.0):
        return self.position is not None and math.dist(self.position, target) < tolerance


def main():
    port, plan_path = int(sys.argv[1]), sys.argv[2]
    with open(plan_path) as f:
        plan = json.load(f)
    flight = Flight(port)
    flight.say("connected")
    for name, value in plan.get("params", {}).items():
        flight.set_param(name, value)
        flight.say("param", name=name, value=value)
    # the EKF uses the GPS about 40 s after the start; arming succeeds once the pre-arm checks pass
    flight.until("GUIDED mode and arming", lambda: flight.armed, 180,
                 act=lambda: (flight.set_mode("GUIDED"),
                              flight.command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1)), every_s=2.0)
    flight.say("armed")
    altitude = plan["altitude"]
    flight.command(MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, altitude)
    home = flight.position or (0.0, 0.0, 0.0)
    flight.until("take-off", lambda: flight.position is not None
                 and -flight.position[2] > altitude - 0.5, 60)
    takeoff_ms = flight.boot_ms
    flight.say("airborne")

    faults = sorted(plan.get("faults", []), key=lambda f: f["at_s"])
    pending = [(f["at_s"], "on", f) for f in faults] + [(f["at_s"] + f["for_s"], "off", f) for f in faults]
    pending.sort(key=lambda p: p[0])

    def faults_due():
        while pending and flight.boot_ms - takeoff_ms >= pending[0][0] * 1000:
            _, state, fault = pending.pop(0)
            for name, value in fault["params"].items():
                flight.set_param(name, value if state == "on" else fault.get("off", {}).get(name, 0))
            flight.say(f"fault {state}", params=fault["params"], name=fault.get("name", ""))

    def waiting(condition):
        def check():
            faults_due()
            return condition()
        return check

    legs = plan["waypoints"]
    last_fault_s = max((p[0] for p in pending), default=0.0)
    laps = 0
    while True:
        for north, east, yaw in legs:
            target = (home[0] + north, home[1] + east, home[2] - altitude)
            flight.until("a waypoint", waiting(lambda: flight.near(target)), 90,
                         act=lambda: flight.go(*target, yaw), every_s=0.5, airborne=True)
            hold_until = flight.boot_ms + plan.get("hold_s", 2) * 1000
            flight.until("a hold", waiting(lambda: flight.boot_ms >= hold_until), 30,
                         act=lambda: flight.go(*target, yaw), every_s=0.5, airborne=True)
            flight.say("waypoint", north=north, east=east, yaw=yaw)
        laps += 1
        # the mission goes round again for its laps, and while a fault is still to come or to end
        if laps >= plan.get("laps", 1) and \
                flight.boot_ms - takeoff_ms >= last_fault_s * 1000 + plan.get("after_faults_s", 0) * 1000:
            break
    flight.set_mode("LAND")
    flight.say("landing")
    flight.until("landing and disarm", lambda: not flight.armed, 120,
                 act=lambda: flight.set_mode("LAND"), every_s=5.0)
    flight.say("landed")


if __name__ == "__main__":
    main()
