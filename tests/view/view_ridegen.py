"""Synthetic ride logs for the replay's tests, written by the real log writer.

The motion is made up (not a simulation): calibrate with the kickstand down,
run with the speed ramping up, the kickstand going up at 0.30 m/s, lean and
steer wobbling and a steady steer bias that makes the bike curve to the right,
then stop. What matters to the replay is that the file is exactly what the
brick writes (``ev3bike.onboard.log.LogWriter``), so the view reads a real log.
"""
import math

import numpy as np

from ev3bike.onboard.log import LogWriter, row_values


def write_ride(log_dir, duration_s=8.0, rate_hz=100, calibrate_s=1.0, stop_s=1.0, steer_bias_rad=0.02,
               seed=1, reason="time_limit", provenance=None):
    """Write a ride log into ``log_dir``; return its path.

    ``provenance`` is the text of the ``# gains_provenance:`` line the runtime
    writes (``... params=lego params_sha256=...``); none when not given.
    """
    rng = np.random.default_rng(seed)
    header = [("version", "ev3bike test"), ("backend", "synthetic (tests/view/view_ridegen.py)"),
              ("gains", "none"), ("rate_hz", rate_hz)]
    if provenance is not None:
        header.append(("gains_provenance", provenance))
    log = LogWriter.create(str(log_dir), header)
    n = int(round(duration_s * rate_hz))
    kick_zero = -7
    drive = 0.0
    t_run0, t_stop0 = calibrate_s, duration_s - stop_s
    kick_up = False
    for k in range(n):
        t = k / float(rate_hz)
        if t < t_run0:
            phase, v = "calibrate", 0.0
        elif t < t_stop0:
            phase, v = "run", min(0.53, 0.53 * (t - t_run0) / 1.0)
        else:
            phase, v = "stop", max(0.0, 0.53 * (1.0 - (t - t_stop0) / (0.8 * stop_s)))
        if phase == "run" and v > 0.30:
            kick_up = True
        if phase == "stop" and v < 0.22:
            kick_up = False
        kick_deg = kick_zero + (30 if kick_up else 0)
        wob = math.exp(-0.2 * max(0.0, t - t_run0)) if phase != "calibrate" else 0.0
        theta = 0.08 * wob * math.sin(2 * math.pi * 0.9 * t) + rng.normal(0, 0.002)
        delta = (steer_bias_rad if phase == "run" else 0.0) + 0.15 * wob * math.sin(2 * math.pi * 0.9 * t + 1.0)
        delta_dot = 0.15 * wob * 2 * math.pi * 0.9 * math.cos(2 * math.pi * 0.9 * t + 1.0)
        drive += v / 0.041 / rate_hz
        steer_pct = int(max(-100, min(100, round(-40 * theta - 20 * delta))))
        row = {
            "tick": k, "t_us": int(round(t * 1e6)), "phase": phase, "gyro_dps": int(round(rng.normal(0, 2))),
            "steer_deg": int(round(math.degrees(delta))), "drive_deg": int(round(math.degrees(drive))),
            "kick_deg": kick_deg, "dist_mm": 2550, "battery_mv": 7900, "speed_mmps": int(round(1000 * v)),
            "steer_pct": steer_pct, "drive_pct": 90 if phase == "run" else 0, "kick_pct": 0,
            "u_ppm": steer_pct * 10000, "exc_ppm": 0, "theta_urad": int(round(theta * 1e6)),
            "delta_urad": int(round(delta * 1e6)), "theta_dot_uradps": 0,
            "delta_dot_uradps": int(round(delta_dot * 1e6)), "kick_up": int(kick_up), "steer_cut": 0,
            "duration_us": 1500, "late_us": 0, "overruns": 0,
            "steer_latency_us": 1200 if phase != "calibrate" else -1,
        }
        log.row(row_values(row))
        if phase == "calibrate" and (k + 1) / float(rate_hz) >= t_run0:
            log.comment("calibration", "gyro_offset_dps=0.4 kick_zero_deg=%d" % kick_zero)
    log.close("end", "reason=%s ticks=%d" % (reason, n))
    return log.path


if __name__ == "__main__":
    import sys
    print(write_ride(sys.argv[1] if len(sys.argv) > 1 else ".",
                     duration_s=float(sys.argv[2]) if len(sys.argv) > 2 else 8.0))
