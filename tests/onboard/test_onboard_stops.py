"""Each "off" is an explicit stop action, the Back button is a clean stop, and the latency column."""
import pandas as pd

from onboard_scripted import ScriptedHardware
from test_onboard_statemachine import _ride, _writes
from ev3bike.onboard.statemachine import StopRequest


def _steer_writes_between(hw, t0, t1):
    return [(t, p) for t, p in _writes(hw, "steer") if t0 <= t < t1]


def test_the_steer_cut_is_a_coast_stop_once_not_duty_zero_every_tick(tmp_path, gains_doc):
    steer = lambda t: 0 if t < 4.0 else 250
    hw, r, df = _ride(tmp_path, gains_doc, hw=ScriptedHardware(steer=steer, obstacle_m=None), time_limit_s=2.0)
    cut = df[(df.phase == "run") & (df.steer_cut == 1)]
    assert len(cut) > 50
    t0, t1 = cut.t_us.iloc[0] * 1e-6, cut.t_us.iloc[-1] * 1e-6
    stops = [s for s in hw.stops if s[1] == "steer" and t0 - 0.005 <= s[0] <= t1]
    assert [s[2] for s in stops] == ["coast"]                       # once, at the cut's start
    # the interface's default turns that stop into one duty 0; no other steer write while cut
    assert [p for _, p in _steer_writes_between(hw, t0 + 0.005, t1 + 0.005)] == []
    assert (cut.steer_latency_us == -1).all()


def test_kickstand_up_is_held_and_the_drive_cut_brakes(tmp_path, gains_doc):
    hw, r, df = _ride(tmp_path, gains_doc, hw=ScriptedHardware(obstacle_m=1.5))
    assert r.reason == "obstacle"
    assert ("kickstand", "hold") in [s[1:] for s in hw.stops]       # up: the driver's position loop
    assert ("drive", "brake") in [s[1:] for s in hw.stops]          # cut at the obstacle: stops rolling
    assert ("steer", "coast") in [s[1:] for s in hw.stops]          # idle on the kickstand


def test_the_back_button_is_a_controlled_stop(tmp_path, gains_doc):
    request = StopRequest()

    class Pressed(ScriptedHardware):
        def sleep_until(self, t):
            if t >= 5.0 and request.reason is None:
                request.reason = "back"         # what ButtonWatch sets when Back is pressed
            ScriptedHardware.sleep_until(self, t)

    hw, r, df = _ride(tmp_path, gains_doc, hw=Pressed(obstacle_m=None), time_limit_s=None, stop_request=request)
    assert r.reason == "back" and not r.fault
    stop = df[df.phase == "stop"]
    drive = stop.drive_pct.values
    assert drive[0] > 0 and drive[-1] == 0 and (drive[:-1] >= drive[1:]).all()     # ramped, not cut
    assert stop.kick_up.values[-1] == 0                                             # the stand is down
    with open(r.log_path) as f:
        assert "# end: reason=back fault=0" in f.read()


def test_back_while_calibrating_ends_before_the_drive_starts(tmp_path, gains_doc):
    request = StopRequest()
    request.reason = "back"
    hw, r, df = _ride(tmp_path, gains_doc, stop_request=request)
    assert r.reason == "back" and not r.fault
    assert (df.drive_pct == 0).all()


def test_the_latency_column_is_when_the_steer_duty_was_written(tmp_path, gains_doc):
    # access_cost_s: each device access takes simulated time, so the write ends after the reads
    hw, r, df = _ride(tmp_path, gains_doc, hw=ScriptedHardware(obstacle_m=None, access_cost_s=0.0005),
                      time_limit_s=3.0)
    assert str(df.steer_latency_us.dtype).startswith("int")
    balancing = df[(df.phase == "run") & (df.kick_up == 1)]
    assert len(balancing) > 100
    # gyro read, steer read, maybe a slow read or the kickstand's, the steer write: 3 to 5 accesses of 0.5 ms
    # (the lift-off tick decided on the stand, where nothing was written: -1)
    assert set(balancing.steer_latency_us.unique()) <= {-1, 1500, 2000, 2500}
    assert (balancing.steer_latency_us == 1500).mean() > 0.6 and (balancing.steer_latency_us == -1).sum() <= 1
    assert (df[df.phase == "calibrate"].steer_latency_us == -1).all()
    assert (balancing.steer_latency_us <= balancing.duration_us).all()


def test_the_fake_backend_logs_the_latency_it_applies(tmp_path):
    import io
    import glob
    from ev3bike.onboard.main import main
    for latency_s, us in ((None, 2000), ("0.006", 6000)):
        logs = tmp_path / ("l%s" % us)
        argv = ["--once", "--backend", "fake", "--seed", "1", "--log-dir", str(logs)]
        if latency_s:
            argv += ["--world", "steer_latency_s=" + latency_s]
        assert main(argv, out=io.StringIO(), err=io.StringIO(), stdin=io.StringIO("")) == 0
        (path,) = glob.glob(str(logs / "*.csv"))
        df = pd.read_csv(path, comment="#")
        balancing = df[(df.phase == "run") & (df.kick_up == 1)].iloc[1:]     # after the lift-off tick
        assert len(balancing) > 300 and (balancing.steer_latency_us == us).all(), balancing.steer_latency_us.unique()
