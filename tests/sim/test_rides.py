"""The test ride generators (ev3bike.testing.rides) give the rides their callers expect.

``world_ride`` is the log source of the hostile-log and fuzz tests: a ride that balances for its
whole duration. Until this test it fell after 7-8 s: its World kept the default 3-m obstacle, the
bike stalled against it (speed 0, where the Whipple bike is unstable) and fell over.
"""
import math

import pytest

from ev3bike.logs import read_log
from ev3bike.testing import rides as ridegen

TICK = 0.01


def _check_stays_up(path, truth, duration_s, calibrate_s=1.0, spinup_s=1.5):
    log = read_log(path)
    n = int(round((calibrate_s + spinup_s + duration_s) / TICK))
    assert "end: reason=time" in open(path).read()
    assert len(log.columns["tick"]) == n, "the log ends at tick %d of %d" % (len(log.columns["tick"]), n)
    assert len(truth) == n
    free = [tr for tr in truth if tr.kick_support == 0.0]
    assert len(free) > 0.95 * duration_s / TICK       # the kickstand was up (clear of the ground) nearly all along
    assert not any(tr.fallen or tr.against_obstacle for tr in truth)
    # balancing, not lying or leaning on something: the true lean stays within a few degrees
    assert max(abs(tr.lean_rad) for tr in free) < math.radians(5.0)
    # and riding: the drive's 90 % speed (thesis table 0.525 m/s) all the while it is free
    assert min(tr.speed_mps for tr in free) > 0.45
    # nothing ahead: the ultrasonic sensor reads "nothing in range" on every tick
    assert set(log.columns["dist_mm"].tolist()) == {2550}


def test_world_ride_stays_up_past_where_it_used_to_fall(tmp_path):
    truth = []
    path = ridegen.world_ride(str(tmp_path / "ride.csv"), seed=4, duration_s=12.0, truth=truth)
    _check_stays_up(path, truth, 12.0)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 5, 9])
def test_world_ride_stays_up_for_its_default_minute(tmp_path, seed):
    truth = []
    path = ridegen.world_ride(str(tmp_path / "ride.csv"), seed=seed, truth=truth)
    _check_stays_up(path, truth, 60.0)
