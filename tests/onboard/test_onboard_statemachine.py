"""The ride's state machine on a scripted HAL: phases, thresholds from the gains file, every way out."""
import copy
import csv
import math
import os

import pandas as pd
import pytest

from onboard_scripted import ScriptedHardware
from ev3bike.onboard.gains import parse_gains
from ev3bike.onboard.log import COLUMNS
from ev3bike.onboard.statemachine import Ride, StopRequest
from ev3bike.onboard import speedmeter


def _gains(doc, **machine):
    doc = copy.deepcopy(doc)
    doc["machine"].update(machine)
    g = parse_gains(doc, "test-gains.yaml")
    g.sha256 = "0" * 64
    return g


def _ride(tmp_path, doc, hw=None, time_limit_s="gains", stop_request=None, **machine):
    hw = hw or ScriptedHardware()
    g = _gains(doc, **machine)
    result = Ride(hw, g, str(tmp_path), time_limit_s=time_limit_s, stop_request=stop_request).run()
    df = pd.read_csv(result.log_path, comment="#")
    return hw, result, df


def _writes(hw, motor):
    return [(t, pct) for t, m, pct in hw.writes if m == motor]


def _assert_safe_end(hw):
    assert hw.calls[-1] == "stop_all" and hw.stop_all_calls == 1
    assert hw.last_duty("steer") == 0 and hw.last_duty("drive") == 0


def test_a_ride_to_an_obstacle(tmp_path, gains_doc):
    hw, r, df = _ride(tmp_path, gains_doc)
    assert r.reason == "obstacle" and not r.fault
    phases = list(dict.fromkeys(df.phase))
    assert phases == ["calibrate", "run", "stop"]
    # calibrate lasts calibrate_s = 3 s: 300 ticks
    assert (df.phase == "calibrate").sum() == 300
    assert r.calibration["ok"] and r.calibration["gyro_offset_dps"] == pytest.approx(3.0)
    assert r.calibration["kick_zero_deg"] == 0           # the scripted ground
    # drive on at drive_pct when the run starts, cut at once (no ramp) at the obstacle
    drive = _writes(hw, "drive")
    assert drive[0] == (0.0, 0) and drive[1][1] == 90 and drive[1][0] == pytest.approx(2.99)
    stop_t = df.t_us[df.phase == "stop"].iloc[0] / 1e6
    after = [(t, p) for t, p in drive if t >= stop_t - 0.01 - 1e-9]
    assert [p for _, p in after] == [0] and after[0][0] < stop_t + 1e-9
    assert (df.drive_pct[df.phase == "stop"] == 0).all()
    # stopped because the ultrasonic read less than obstacle_cm
    first_stop = df[df.phase == "stop"].index[0]
    assert df.dist_mm[first_stop - 1] < 400 <= df.dist_mm[first_stop - 12]
    # kickstand: pressed down, raised 30 deg once the speed passed 0.3 m/s, pressed down at the stop
    kick = [p for _, p in _writes(hw, "kick")]
    assert kick == [-20, 20, 0, -20]
    raise_row = df[df.kick_pct == 20].index[0]
    assert df.speed_mmps[raise_row] > 300 and df.speed_mmps[raise_row - 1] == 0 or \
        df.speed_mmps[raise_row] > 300
    assert df.kick_deg.max() >= 30
    assert df.kick_up.iloc[-1] == 0
    _assert_safe_end(hw)


def test_the_time_limit_ramps_the_drive_down(tmp_path, gains_doc):
    """Unlike an obstacle, the time limit ramps the drive to zero over stop_ramp_s (1 s)."""
    hw = ScriptedHardware(obstacle_m=None)
    hw, r, df = _ride(tmp_path, gains_doc, hw=hw, time_limit_s=2.0)
    assert r.reason == "time_limit"
    stop_t = df.t_us[df.phase == "stop"].iloc[0] / 1e6
    ramp = [(t, p) for t, p in _writes(hw, "drive") if t >= stop_t - 1e-9]
    pcts = [p for _, p in ramp]
    assert pcts == sorted(pcts, reverse=True) and pcts[-1] == 0 and len(pcts) > 20 and 40 < pcts[len(pcts) // 2] < 50
    assert ramp[-1][0] - stop_t == pytest.approx(1.0, abs=0.02)
    _assert_safe_end(hw)


def test_rows_are_integers_with_the_architecture_columns(tmp_path, gains_doc):
    hw, r, df = _ride(tmp_path, gains_doc)
    assert tuple(df.columns) == COLUMNS
    with open(r.log_path) as f:
        rows = list(csv.reader(l for l in f if not l.startswith("#")))[1:]
    for row in rows:
        for name, value in zip(COLUMNS, row):
            if name != "phase":
                int(value)          # raises on '1.5', 'nan', ''
    assert list(df.tick) == list(range(len(df)))
    assert (df.t_us.diff().dropna() == 10000).all()
    with open(r.log_path) as f:
        text = f.read()
    assert "# calibration: gyro_offset_dps=3.0 kick_zero_deg=0" in text
    assert "\n# end: reason=obstacle fault=0" in text
    assert "# gains: test-gains.yaml" in text and "# backend: scripted" in text


def test_at_most_one_slow_read_per_tick_and_each_signal_every_n(tmp_path, gains_doc):
    hw, r, df = _ride(tmp_path, gains_doc, slow_read_every=8)
    per_tick = {}
    for t, what in hw.reads:
        per_tick.setdefault(round(t * 100), []).append(what)
    assert max(len(v) for v in per_tick.values()) == 1
    drive_ticks = sorted(k for k, v in per_tick.items() if v == ["drive"])
    assert set(b - a for a, b in zip(drive_ticks, drive_ticks[1:])) == {8}
    assert sorted(k % 8 for k, v in per_tick.items() if v == ["dist"]) [0] == 1
    # the kickstand is read only while it moves
    kick_ticks = [k for k, v in per_tick.items() if v == ["kick"]]
    assert len(kick_ticks) < len(df) / 4


def test_thresholds_come_from_the_gains_file(tmp_path, gains_doc):
    hw, r, df = _ride(tmp_path, gains_doc, calibrate_s=2.0, obstacle_cm=80, drive_pct=70,
                      kick_up_deg=45, kick_down_pct=30)
    assert (df.phase == "calibrate").sum() == 200
    assert 90 not in df.drive_pct.values and 70 in df.drive_pct.values
    first_stop = df[df.phase == "stop"].index[0]
    assert df.dist_mm[first_stop - 1] < 800
    assert df.kick_deg.max() >= 45
    assert set(df.kick_pct) == {-30, 30, 0}


def test_time_limit_from_gains_and_overridden(tmp_path, gains_doc):
    gains_doc["machine"]["time_limit_s"] = 2.0
    _, r, df = _ride(tmp_path, gains_doc, hw=ScriptedHardware(obstacle_m=None))
    assert r.reason == "time_limit" and (df.phase == "run").sum() == 200
    _, r, df = _ride(tmp_path, gains_doc, hw=ScriptedHardware(obstacle_m=None), time_limit_s=1.5)
    assert r.reason == "time_limit" and (df.phase == "run").sum() == 150


def test_kickstand_hysteresis(tmp_path, gains_doc):
    # full speed 0.53 m/s, halved (0.27: between the thresholds) at 5 s, quartered (0.13) at 7 s
    factor = lambda t: 1.0 if t < 5 else (0.5 if t < 7 else 0.25)
    hw = ScriptedHardware(obstacle_m=None, speed_factor=factor)
    hw, r, df = _ride(tmp_path, gains_doc, hw=hw, time_limit_s=7.0)
    kick = _writes(hw, "kick")
    assert [p for _, p in kick] == [-20, 20, 0, -20]
    t_down = kick[3][0]
    assert 7.0 < t_down < 7.3        # not at 5 s (0.27 > 0.22 m/s), soon after 7 s
    assert r.reason == "time_limit"


@pytest.mark.parametrize("speed_pct,raised", [(45, False), (60, True)])
def test_kickstand_goes_up_only_above_kick_up_speed(tmp_path, gains_doc, speed_pct, raised):
    hw, r, df = _ride(tmp_path, gains_doc, hw=ScriptedHardware(obstacle_m=None), drive_pct=speed_pct,
                      time_limit_s=3.0)
    assert (20 in df.kick_pct.values) == raised      # 45 % -> 0.27 m/s < 0.30 m/s


def test_steer_is_cut_beyond_steer_cutoff(tmp_path, gains_doc):
    steer = lambda t: 0 if t < 4.0 else 250
    hw, r, df = _ride(tmp_path, gains_doc, hw=ScriptedHardware(steer=steer, obstacle_m=None),
                      time_limit_s=2.0)
    run = df[df.phase == "run"]
    cut = run[run.steer_deg == 250]
    assert len(cut) > 50 and (cut.steer_cut == 1).all() and (cut.steer_pct == 0).all()
    assert (run[run.steer_deg == 0].steer_cut == 0).all()


def test_excitation_is_added_and_logged(tmp_path, gains_doc):
    gains_doc["excitation"] = {"kind": "prbs", "amplitude": 0.05, "period_ticks": 5, "seed": 1}
    hw, r, df = _ride(tmp_path, gains_doc)
    # dither while balancing (kickstand off the ground) in the run phase, nowhere else
    # (kick_up is the state at the end of a tick: a tick balances when the previous one ended up)
    balancing = df.kick_up.shift(1, fill_value=0) == 1
    run = df[(df.phase == "run") & balancing]
    assert len(run) > 200 and set(run.exc_ppm) == {50000, -50000}
    assert (df[(df.phase != "run") | ~balancing].exc_ppm == 0).all()
    # u (before rounding) = -K x + e, from the logged estimate (1e-6 units: within rounding)
    K = gains_doc["schedule"][0]["K"]
    x = run[["theta_urad", "delta_urad", "theta_dot_uradps", "delta_dot_uradps"]].values
    u = -(x @ K) + run.exc_ppm.values
    inside = abs(u) < 1e6
    assert inside.mean() > 0.5
    assert abs(run.u_ppm.values[inside] - u[inside]).max() < 200
    assert (run.steer_pct.values[inside] == [round(v / 1e4) for v in run.u_ppm.values[inside]]).mean() > 0.99


# -- every way out ---------------------------------------------------------------
def _kick_pressed_after(hw, t):
    return any(m == "kick" and pct < 0 and when >= t for when, m, pct in hw.writes)


def test_fall_with_the_kickstand_up(tmp_path, gains_doc):
    gyro = lambda t: 3 if t < 5.0 else 103       # 100 deg/s once riding on two wheels
    hw, r, df = _ride(tmp_path, gains_doc, hw=ScriptedHardware(gyro=gyro, obstacle_m=None))
    assert r.reason == "fall" and r.fault
    # the tick that decides a stop is the last row of its phase
    fall_row = df[(df.phase == "stop")].index[0] - 1
    assert abs(df.theta_urad[fall_row - 1]) <= math.radians(45) * 1e6 < abs(df.theta_urad[fall_row])
    assert df.steer_pct[fall_row] == 0 and df.kick_up[fall_row] == 1
    assert _kick_pressed_after(hw, 5.0)
    _assert_safe_end(hw)


def test_nan_in_the_estimate(tmp_path, gains_doc):
    gyro = lambda t: 3 if t < 4.0 else float("nan")
    hw, r, df = _ride(tmp_path, gains_doc, hw=ScriptedHardware(gyro=gyro, obstacle_m=None))
    assert r.reason == "nan" and r.fault
    stop = df[df.phase == "stop"]
    # the first NaN reading (t >= 4 s) makes x[k+1|k] NaN; the next tick sees it and stops
    first_nan = df[df.gyro_dps != 3].index[0]
    assert df.t_us[first_nan] / 1e6 == pytest.approx(4.0, abs=0.011)
    assert stop.index[0] == first_nan + 2
    assert (stop.steer_pct == 0).all()
    assert _kick_pressed_after(hw, 4.0)
    _assert_safe_end(hw)


def test_a_streak_of_overruns(tmp_path, gains_doc):
    # each device access costs 4 ms of (simulated) time: every tick overruns
    hw, r, df = _ride(tmp_path, gains_doc, hw=ScriptedHardware(access_cost_s=0.004), overrun_limit=5)
    assert r.reason == "overruns" and r.fault
    assert df.overruns[df[df.phase == "stop"].index[0] - 1] == 5
    assert (df.duration_us > 10000).any() and (df.late_us > 0).any()
    _assert_safe_end(hw)


@pytest.mark.parametrize("exc", [None, OSError], ids=["DeviceLost", "OSError"])
def test_a_device_lost_mid_run(tmp_path, gains_doc, exc):
    hw = ScriptedHardware(fail={"steer_deg": 5.0}, fail_exc=exc, obstacle_m=None)
    hw, r, df = _ride(tmp_path, gains_doc, hw=hw)
    assert r.reason == "device_lost" and "steer_deg" in r.detail
    assert _kick_pressed_after(hw, 5.0)            # the kickstand still answers: pressed down
    _assert_safe_end(hw)
    with open(r.log_path) as f:
        assert "# end: reason=device_lost fault=1" in f.read()


def test_the_kickstand_itself_lost(tmp_path, gains_doc):
    hw = ScriptedHardware(fail={"set_kick_pct": 5.0, "kick_deg": 5.0}, obstacle_m=2.7)
    hw, r, df = _ride(tmp_path, gains_doc, hw=hw)
    assert r.reason == "device_lost"
    _assert_safe_end(hw)


def test_an_exception_in_the_tick(tmp_path, gains_doc):
    hw = ScriptedHardware(fail={"battery_uv": 4.0}, fail_exc=ZeroDivisionError, obstacle_m=None)
    hw, r, df = _ride(tmp_path, gains_doc, hw=hw)
    assert r.reason == "error" and "ZeroDivisionError" in r.detail
    _assert_safe_end(hw)


def test_a_stop_request_from_a_signal(tmp_path, gains_doc):
    request = StopRequest()

    def gyro(t):
        if t >= 4.5:
            request.reason = "SIGTERM"
        return 3
    hw, r, df = _ride(tmp_path, gains_doc, hw=ScriptedHardware(gyro=gyro, obstacle_m=None),
                      stop_request=request)
    assert r.reason == "SIGTERM"
    assert df.t_us[df.phase == "stop"].iloc[0] / 1e6 == pytest.approx(4.5, abs=0.011)
    assert (df[df.phase == "stop"].steer_pct == 0).all() and (df[df.phase == "stop"].drive_pct == 0).all()
    assert _kick_pressed_after(hw, 4.5)
    _assert_safe_end(hw)


def test_calibration_fails_when_the_kickstand_never_settles(tmp_path, gains_doc):
    hw = ScriptedHardware(kick_ground_deg=-100000)      # no ground: it never stalls
    hw, r, df = _ride(tmp_path, gains_doc, hw=hw)
    assert r.reason == "calibration_failed" and r.fault
    assert 90 not in df.drive_pct.values and set(df.drive_pct) == {0}
    assert (df.steer_pct == 0).all()
    _assert_safe_end(hw)


def test_the_log_reaches_the_file_at_least_once_a_second_of_ride_time(tmp_path, gains_doc):
    """Slow ticks (6 ms per device access, so 12-24 ms a tick): flushes follow the clock, not the row count."""
    import glob
    lags = []

    def gyro(t):
        paths = glob.glob(str(tmp_path / "ride-*.csv"))
        if paths:
            with open(paths[0]) as f:
                rows = [l for l in f if l[:1].isdigit()]
            last = int(rows[-1].split(",")[1]) / 1e6 if rows else 0.0
            lags.append(t - last)
        return 3
    hw = ScriptedHardware(gyro=gyro, access_cost_s=0.006, obstacle_m=None)
    hw, r, df = _ride(tmp_path, gains_doc, hw=hw, overrun_limit=100000, time_limit_s=4.0)
    assert r.reason == "time_limit" and df.late_us.max() > 0 and len(df) < 500
    assert max(lags) < 1.0 + 0.05        # one second plus a tick or two
    assert max(lags) > 0.5               # (the rows did wait in memory in between)


def test_two_gyros_float_mean_is_logged_as_an_integer(tmp_path, gains_doc):
    gains_doc["hardware"]["gyros"] = [{"port": "in2", "sign": 1}, {"port": "in3", "sign": 1}]
    hw, r, df = _ride(tmp_path, gains_doc, hw=ScriptedHardware(gyro=lambda t: 2.5 if t < 3.5 else -1.5))
    assert r.calibration["gyro_offset_dps"] == pytest.approx(2.5)     # the mean keeps its half
    # Python's round(): half to even
    assert set(df.gyro_dps[df.t_us < 3400000]) == {2} and set(df.gyro_dps[df.t_us > 3600000]) == {-2}


def test_the_gains_follow_the_speed_in_steps_not_on_every_encoder_flicker(tmp_path, gains_doc, schedule_speeds):
    speeds = schedule_speeds
    from ev3bike.sim.backend import FakeHardware     # the simulated bike: a 1-degree drive encoder
    hw, r, df = _ride(tmp_path, gains_doc, hw=FakeHardware(seed=0))
    measured = df.speed_mmps[df.phase == "run"]
    changes = int((measured.diff().fillna(0) != 0).sum())
    steps = [b - a for a, b in zip(speeds[1:], speeds[2:])]
    assert changes > 10                                   # the raw estimate flickers ...
    assert 1 < len(speeds) < changes                      # ... the schedule follows it less often
    assert all(abs(s) >= speedmeter.SCHEDULE_STEP_MMPS * 1e-3 - 1e-12 for s in steps)


@pytest.mark.parametrize("name", ["delay.yaml", "default.yaml"])
def test_a_second_lift_off_starts_the_delayed_law_from_the_duty_held_on_the_stand(tmp_path, name):
    """With past duties in the law's state (``lqr_delay``; the default's, ``lqr_current`` or its schedule on the
    measured latency, ``lqr_current_by_latency``: each file's own kind), a lift-off after the
    stand came down and went up again starts from what the steer motor holds on the stand, not from the last
    duty the law wrote before the stand came down (a jolt of ``K_u`` times that duty at lift-off)."""
    import importlib
    import yaml
    from onboard_helpers import REPO

    with open(os.path.join(REPO, "gains", name)) as f:
        doc = yaml.safe_load(f)
    kind = doc["controller"]["kind"]
    assert kind in (("lqr_delay",) if name == "delay.yaml" else ("lqr_current", "lqr_current_by_latency"))
    law = importlib.import_module("ev3bike.onboard.laws." + kind)
    seen = []          # (time, u_prev the law starts the tick from, duty it writes)
    original = law.command             # the law's tick with one past duty, bound to the controller

    def watched(self, x, excitation, steer_deg, y_steer_rad=0.0, y_gyro_radps=0.0):
        before = self.u_prev
        u, pct, cut = original(self, x, excitation, steer_deg, y_steer_rad, y_gyro_radps)
        seen.append((hw.t, before, pct))
        return u, pct, cut

    law.command = watched
    try:
        # fast, then slow enough for the stand to come down (4-6 s), then fast again
        factor = lambda t: 0.25 if 4.0 < t < 6.0 else 1.0
        hw = ScriptedHardware(obstacle_m=None, speed_factor=factor, gyro=lambda t: 3 + 20 * math.sin(7 * t))
        hw, r, df = _ride(tmp_path, doc, hw=hw, time_limit_s=8.0)
    finally:
        law.command = original
    gaps = [i for i in range(1, len(seen)) if seen[i][0] - seen[i - 1][0] > 0.5]
    assert len(gaps) == 1, "the stand came down and went up once more"
    before_stand, after_stand = seen[gaps[0] - 1], seen[gaps[0]]
    assert before_stand[2] != 0                        # the law was steering when the stand came down
    assert after_stand[1] == 0.0                       # the fork is straight on the stand: motor off


def test_a_new_schedule_speed_is_taken_after_the_ticks_steer_write(tmp_path, gains_doc, monkeypatch):
    """Re-interpolating the gains costs many times a tick's law (the emulated brick: up to ~10x the
    median read-to-write path); it must come after the duty is written, not between read and write."""
    from ev3bike.onboard.estimator import KalmanPredictor
    hw = ScriptedHardware(obstacle_m=None)
    original = KalmanPredictor.set_speed

    def marked(self, speed_mps, latency_s=None):
        hw.calls.append("set_speed")
        original(self, speed_mps, latency_s)

    monkeypatch.setattr(KalmanPredictor, "set_speed", marked)
    hw, r, df = _ride(tmp_path, gains_doc, hw=hw, time_limit_s=3.0)
    calls = hw.calls
    balancing = [i for i, c in enumerate(calls) if c == "set_speed" and "set_steer_pct" in calls[max(0, i - 12):i]]
    assert balancing, "the schedule moved while the bike balanced"
    for i in balancing:
        tick = calls[max(0, i - 12):i]
        last_read = max(j for j, c in enumerate(tick) if c == "drive_deg")
        assert "set_steer_pct" in tick[last_read:], tick      # read speed, write duty, then re-interpolate
