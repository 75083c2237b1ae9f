"""A fork left turned is straightened on the kickstand before lift-off (ev3bike.onboard.statemachine).

The steer encoder counts from the fork at program start; a fork turned since then (by
hand, or where a resident-mode ride left it) reads as turned. On the simulated bike a
lift-off with the fork 8 deg off falls (6 deg rides on), so the run phase turns it back
while the stand holds the bike. Real runtime, fake backend, the fork turned in the world
(``--world steer_turned_deg=...``).
"""
import io
import os

import pandas as pd
import pytest

from ev3bike.onboard.main import main
from ev3bike.onboard.forkcentring import LIFT_STRAIGHT_DEG


def _ride(tmp_path, *world, effect=None):
    argv = ["--once", "--backend", "fake", "--seed", "1", "--log-dir", str(tmp_path)]
    for w in world:
        argv += ["--world", w]
    if effect:
        argv += ["--effect", effect]
    out = io.StringIO()
    status = main(argv, stdin=io.StringIO(), out=out, err=out)
    (name,) = [n for n in os.listdir(str(tmp_path)) if n.endswith(".csv")]
    return status, out.getvalue(), pd.read_csv(os.path.join(str(tmp_path), name), comment="#")


@pytest.mark.parametrize("turned", [30, -12, 60])
def test_a_turned_fork_is_straightened_before_the_kickstand_goes_up(tmp_path, turned):
    status, out, log = _ride(tmp_path, "steer_turned_deg=%d" % turned)
    assert status == 0 and "stopped: obstacle" in out, out         # no fall at lift-off
    run = log[log.phase == "run"]
    # it starts turned (not just as far: with the steer motor off the fork moves on the stand) ...
    assert run.steer_deg.iloc[0] * turned > 0 and abs(run.steer_deg.iloc[0]) > LIFT_STRAIGHT_DEG + 5
    on_stand = run[run.kick_up == 0]
    assert (on_stand.steer_pct * turned < 0).any()                 # ... is driven back ...
    lift = run[run.kick_up == 1].index[0]                          # (the tick that decided it)
    assert abs(log.steer_deg[lift]) <= LIFT_STRAIGHT_DEG           # ... and is straight at lift-off
    assert (log[log.phase == "calibrate"].steer_pct == 0).all()    # not while the gyro calibrates


def test_a_straight_fork_gets_no_duty_on_the_stand(tmp_path):
    status, out, log = _ride(tmp_path)
    assert status == 0
    before_lift = log[(log.kick_up == 0) & (log.phase != "stop")]
    assert (before_lift.steer_pct == 0).all()


def test_a_fork_that_cannot_be_straightened_stops_the_ride(tmp_path):
    # a steer motor that gives at most 5 % (a saturation effect): too weak to turn the fork back
    status, out, log = _ride(tmp_path, "steer_turned_deg=30", effect="saturation:limit=0.05")
    assert status == 1
    assert "stopped: steer_not_straight (the fork stayed" in out, out
    assert (log[log.phase == "run"].kick_up == 0).all()             # it never lifted off
    assert (log[log.phase == "stop"].drive_pct == 0).all()          # the drive cut at once
    last = log.iloc[-1]
    assert last.steer_pct == 0 and last.drive_pct == 0


@pytest.mark.parametrize("gear,reason", [(1.0, "steer_not_straight"), (2.0, "obstacle")])
def test_straight_is_judged_in_fork_degrees(tmp_path, gains_doc, gear, reason):
    # a scripted HAL whose steer encoder is stuck at 5 motor degrees: 5 deg of fork with gear 1
    # (too far to lift off), 2.5 deg with gear 2 (within LIFT_STRAIGHT_DEG)
    import copy
    from onboard_scripted import ScriptedHardware
    from ev3bike.onboard.gains import parse_gains
    from ev3bike.onboard.statemachine import Ride
    doc = copy.deepcopy(gains_doc)
    doc["hardware"]["steer"]["gear"] = gear
    g = parse_gains(doc, "test-gains.yaml")
    g.sha256 = "0" * 64
    hw = ScriptedHardware(steer=lambda t: 5)
    r = Ride(hw, g, str(tmp_path)).run()
    assert r.reason == reason
    if reason == "steer_not_straight":
        assert r.fault and "stayed 5 deg off straight" in r.detail
        assert any(m == "steer" and pct < 0 for _, m, pct in hw.writes)    # it tried
