"""A small scripted HAL for the state-machine tests (not a bike model: the state machine is under test).

Motors are integrators (steer and kickstand turn at a rate proportional to the
duty, the drive rolls at a speed proportional to it), the kickstand stalls on
the ground at ``kick_ground_deg``, the gyro reads a constant offset (or a
script ``gyro(t)``), the ultrasonic sees an obstacle ``obstacle_m`` ahead of
the start. Every duty written is recorded with its time. Faults on demand:
``fail={"steer_deg": t}`` makes that method raise DeviceLost (or ``fail_exc``)
from time t; ``speed_factor(t)`` scales the drive's speed (a slope, a brake);
``access_cost_s`` spends simulated time on every device access.

``realtime=True`` uses the real monotonic clock (for subprocess signal tests)
and ``journal`` (a path) gets one line per duty written, flushed at once, so a
parent process can see what the motors were told after it killed the child.
"""
import math
import time

from ev3bike.hal.interface import DeviceLost, Hardware


class ScriptedHardware(Hardware):
    name = "scripted"

    def __init__(self, gyro_offset_dps=3, gyro=None, obstacle_m=2.0, kick_start_deg=20,
                 kick_ground_deg=0, kick_top_deg=120, kick_dps_per_pct=10.0,
                 steer_dps_per_pct=2.0, speed_mps_per_pct=0.0059, wheel_radius_m=0.041,
                 fail=None, fail_exc=None, access_cost_s=0.0, realtime=False, journal=None,
                 steer=None, speed_factor=None):
        self.t = 0.0
        self.gyro_offset_dps = gyro_offset_dps
        self.gyro = gyro
        self.steer_script = steer
        self.obstacle_m = obstacle_m
        self.kick = float(kick_start_deg)
        self.kick_ground = kick_ground_deg
        self.kick_top = kick_top_deg
        self.kick_rate = kick_dps_per_pct
        self.steer_rate = steer_dps_per_pct
        self.speed_per_pct = speed_mps_per_pct
        self.radius = wheel_radius_m
        self.fail = dict(fail or {})
        self.fail_exc = fail_exc or DeviceLost
        self.speed_factor = speed_factor
        self.access_cost_s = access_cost_s
        self.realtime = realtime
        self.journal = open(journal, "a", buffering=1) if journal else None
        self.steer = 0.0
        self.travel_m = 0.0
        self.duty = {"steer": 0, "drive": 0, "kick": 0}
        self.writes = []          # (t, motor, pct)
        self.stops = []           # (t, role, action) of stop_motor
        self.reads = []           # (t, what) for the slow signals
        self.calls = []           # every method name, in order
        self.stop_all_calls = 0
        self.opened = None
        if realtime:
            self._t0 = time.monotonic()

    # -- world ----------------------------------------------------------------
    def _advance(self, t):
        dt = t - self.t
        if dt <= 0:
            return
        self.steer += self.duty["steer"] * self.steer_rate * dt
        v = self.duty["drive"] * self.speed_per_pct
        if self.speed_factor is not None:
            v *= self.speed_factor(self.t)
        self.travel_m += v * dt
        self.kick += self.duty["kick"] * self.kick_rate * dt
        self.kick = min(max(self.kick, self.kick_ground), self.kick_top)
        self.t = t

    def _access(self, what):
        self.calls.append(what)
        if self.access_cost_s:
            self._advance(self.t + self.access_cost_s)
        at = self.fail.get(what)
        if at is not None and self.now() >= at:
            raise self.fail_exc("%s lost at t=%.3f" % (what, at))

    def open(self, hardware_config, roles=None):
        self.calls.append("open")
        self.opened = hardware_config

    def new_ride(self):
        self.calls.append("new_ride")

    def now(self):
        if self.realtime:
            self._advance(time.monotonic() - self._t0)
        return self.t

    def sleep_until(self, t):
        if self.realtime:
            delay = t - self.now()
            if delay > 0:
                time.sleep(delay)
            self.now()
        else:
            self._advance(t)

    # -- devices ----------------------------------------------------------------
    def gyro_dps(self):
        self._access("gyro_dps")
        if self.gyro is not None:
            return self.gyro(self.t)
        return self.gyro_offset_dps

    def steer_deg(self):
        self._access("steer_deg")
        if self.steer_script is not None:
            return self.steer_script(self.t)
        return int(round(self.steer))

    def drive_deg(self):
        self._access("drive_deg")
        self.reads.append((self.t, "drive"))
        return int(math.floor(self.travel_m / self.radius * 180.0 / math.pi))

    def kick_deg(self):
        self._access("kick_deg")
        self.reads.append((self.t, "kick"))
        return int(round(self.kick))

    def dist_mm(self):
        self._access("dist_mm")
        self.reads.append((self.t, "dist"))
        if self.obstacle_m is None:
            return 2550
        return max(0, min(2550, int((self.obstacle_m - self.travel_m) * 1000)))

    def battery_uv(self):
        self._access("battery_uv")
        self.reads.append((self.t, "battery"))
        return 7900000

    def _set(self, motor, pct, name):
        self._access(name)
        if not isinstance(pct, int) or isinstance(pct, bool) or not -100 <= pct <= 100:
            raise AssertionError("%s duty must be an int in -100..100, got %r" % (motor, pct))
        self.duty[motor] = pct
        self.writes.append((self.t, motor, pct))
        if self.journal:
            self.journal.write("%.4f %s %d\n" % (self.t, motor, pct))

    def set_steer_pct(self, pct):
        self._set("steer", pct, "set_steer_pct")

    def set_drive_pct(self, pct):
        self._set("drive", pct, "set_drive_pct")

    def set_kick_pct(self, pct):
        self._set("kick", pct, "set_kick_pct")

    def stop_motor(self, role, action):
        """Recorded in ``stops`` as ``(t, role, action)``; the motor's duty is then 0 (as the interface's default)."""
        self.calls.append("stop_motor")
        self.stops.append((self.t, role, action))
        Hardware.stop_motor(self, role, action)

    def stop_all(self):
        self.calls.append("stop_all")
        self.stop_all_calls += 1
        for motor in self.duty:
            self.duty[motor] = 0
        if self.journal:
            self.journal.write("%.4f stop_all 0\n" % self.t)

    def close(self):
        self.stop_all()
        self.calls.append("close")

    def describe(self):
        return {"backend": self.name, "script": "tests/onboard/scripted.py"}

    # -- what the tests look at -------------------------------------------------------
    def last_duty(self, motor):
        for _, m, pct in reversed(self.writes):
            if m == motor:
                return pct
        return None
