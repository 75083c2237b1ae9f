"""``benchmarks/control.py``'s chatter figure counts reversals through a zero tick.

A duty +3 -> 0 -> -3 reverses the motor and takes up the gears' play the other way as surely
as +3 -> -3 does; the strict count of adjacent ticks of opposite sign (the figure before
session 6) saw none there, so a law that parks the duty at 0 between reversals looked smooth.
"""

import numpy as np
import pytest

from benchmark_modules import load

control = load("control")


def _by_hand(duty):
    """The definition, one tick at a time: compare each tick's sign with the last non-zero one before it."""
    last, flips = 0, 0
    for a, b in zip(duty[:-1], duty[1:]):
        if a != 0:
            last = 1 if a > 0 else -1
        if b != 0 and last != 0 and (b > 0) != (last > 0):
            flips += 1
    return flips / (len(duty) - 1)


@pytest.mark.parametrize("duty, share", [
    ([3, 0, -3], 0.5),             # one reversal over two tick pairs: the strict count says 0
    ([3, -3, 3], 1.0),
    ([0, 0, 2, 0, 0, 2], 0.0),     # no reversal, however many zeros
    ([0, -1, 0, 0, 0, 1, 0, -1], 2 / 7),
    ([5, 5, 5, 5], 0.0),
])
def test_a_reversal_through_zero_ticks_is_counted_once(duty, share):
    assert control.reversal_share(duty) == pytest.approx(share)


def test_it_agrees_with_the_tick_by_tick_definition_and_is_never_below_the_strict_count():
    rng = np.random.RandomState(3)
    duty = np.round(rng.normal(0, 1.2, 5000)).astype(int)          # many zeros, as a rounded small duty has
    s = np.sign(duty)
    strict = np.mean(s[1:] * s[:-1] < 0)
    assert control.reversal_share(duty) == pytest.approx(_by_hand(list(duty)), abs=1e-12)
    assert control.reversal_share(duty) > strict + 0.05           # the zeros hid reversals


def test_the_rides_metrics_carry_both_figures():
    n = 6
    cols = {"phase": ["run"] * n, "kick_up": ["1"] * n, "steer_pct": ["4", "0", "-2", "0", "0", "3"]}
    m = control.metrics(cols, np.zeros(n), "reason=time")
    assert m["sign_changes"] == pytest.approx(2 / 5) and m["sign_changes_strict"] == 0.0


def test_a_ride_that_falls_before_riding_free_gives_a_row_of_nans_not_a_key_error():
    # a fall on the kickstand's lift-off leaves fewer than two free-riding ticks (review #1 of session 6)
    cols = {"phase": ["run", "run"], "kick_up": ["0", "1"], "steer_pct": ["0", "5"]}
    m = control.metrics(cols, np.zeros(2), "reason=fall")
    assert m["up"] is False and m["ticks"] == 1
    row = control._mean_row([m, control.metrics({"phase": ["run"] * 3, "kick_up": ["1"] * 3,
                                                 "steer_pct": ["2", "-2", "2"]}, np.zeros(3), "reason=time")])
    assert np.isnan(row["sign_changes"]) and np.isnan(row["sign_changes_strict"]) and row["up"] == "1/2"


def test_a_row_gives_each_seed_s_reversals_and_their_standard_error():
    # three rides reversing on 1/5, 2/5 and 3/5 of their tick pairs: mean 0.4, sample sd 0.2, se 0.2 / sqrt(3)
    rides = [control.metrics({"phase": ["run"] * 6, "kick_up": ["1"] * 6, "steer_pct": duty}, np.zeros(6), "reason=time")
             for duty in (["1", "-1", "-1", "-1", "-1", "-1"], ["1", "-1", "1", "1", "1", "1"],
                          ["1", "-1", "1", "-1", "-1", "-1"])]
    row = control._mean_row(rides)
    assert row["sign_changes_per_seed"] == pytest.approx([0.2, 0.4, 0.6])
    assert row["sign_changes"] == pytest.approx(0.4)
    assert row["sign_changes_se"] == pytest.approx(0.2 / np.sqrt(3), rel=1e-12)
    assert control._mean_row(rides[:1])["sign_changes_se"] is None      # one seed: no spread to give
