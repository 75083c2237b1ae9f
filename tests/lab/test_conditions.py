"""diagnose's operating conditions ("where the error is") pick out the ticks they name: a steer
reversal is a turn of the steer, not a flip of the sign of a noisy rate estimate (which was true of
93-100 % of the ticks, so its ratio said nothing)."""
import numpy as np
import pytest

from ev3bike.lab.diagnose import conditions, split_masks, steer_turns
from ev3bike.logs import read_log
from ev3bike.lab.predict import predict
from ev3bike.physics.model import nominal_model
from ev3bike.testing import rides as ridegen


def test_steer_turns_are_the_extremes_of_a_swing_not_the_encoders_flicker():
    t = np.arange(2000) * 0.01
    swing = 6.0 * np.sin(2 * np.pi * 0.5 * t)                 # 20 s at 0.5 Hz: 20 extremes
    rng = np.random.default_rng(1)
    flicker = rng.integers(0, 2, size=len(t))                 # one count of jitter on every tick
    angle = np.floor(swing) + flicker
    turns = steer_turns(angle, 2.0)
    assert len(turns) == 20
    # each at an extreme of the swing, within a tenth of its period
    peaks = np.round((np.arange(20) * 1.0 + 0.5) / 0.01).astype(int)
    assert np.all(np.abs(np.array(turns) - peaks) <= 20), (turns, peaks)
    # the flicker alone turns the steer nowhere; a one-count hysteresis would see a turn at every flicker
    assert steer_turns(np.floor(0.3 * np.ones(len(t))) + flicker, 2.0) == []
    assert len(steer_turns(flicker.astype(float), 1.0)) > 500


def _reversal(log):
    pred = predict(log, nominal_model(), (1, 10))
    _, _, scored = split_masks(log)
    conds, _ = conditions(log, pred, scored)
    (c,) = [c for c in conds if c["condition"].startswith("steer reversal")]
    return c, conds


@pytest.mark.slow
def test_steer_reversals_are_a_minority_that_carries_the_error_of_a_steer_play(ride_dir):
    """On a ride with steer play (the motor crosses the gap after each reversal) the condition holds on
    a minority of ticks and their 10-step error is the largest of any condition's; on nominal rides,
    with and without the dither, it holds on fewer ticks still and the error there is near the rest's."""
    play = read_log(ridegen.runtime_ride(ride_dir, ("backlash:width_rad=0.06",), seed=3, duration_s=40.0,
                                         amplitude=0.1))
    c, conds = _reversal(play)
    assert c["share"] < 0.5 and c["ratio"] > 1.5, conds
    assert c["ratio"] == max(x["ratio"] for x in conds if x["ratio"] is not None), conds
    for amplitude in (0.1, 0.0):
        nominal = read_log(ridegen.runtime_ride(ride_dir, (), seed=11, duration_s=40.0, amplitude=amplitude))
        c, conds = _reversal(nominal)
        assert c["share"] < 0.3 and c["ratio"] < 1.5, (amplitude, conds)
