"""``benchmarks/control.py``'s verdicts on issue 10's goals: each design against the thesis gains' rows.

The goals (issue 10, "Measured"): at every latency the duty reverses on at most 10 % of ticks and its RMS is
at most 8 %, the lean RMS at most 1.2 times the thesis gains' at zero latency; the bike stays up for 60 s
with each effect of the envelope at its goal size (a motor gain down to 0.4 counts downwards).
"""
import math

import pytest

from benchmark_modules import load

control = load("control")


def _row(case, design, flips=0.05, duty=3.0, lean=0.09, up="3/3"):
    return {"case": case, "design": design, "sign_changes": flips, "duty_rms_pct": duty, "lean_rms_deg": lean,
            "up": up}


def _table(**default_at_6ms):
    rows = []
    for ms in (0, 3, 6, 9):
        rows.append(_row("latency %d ms" % ms, "thesis", flips=0.5, duty=20.0, lean=0.1))
        rows.append(_row("latency %d ms" % ms, "default", **(default_at_6ms if ms == 6 else {})))
    rows.append(_row("hidden gain:gain=0.6", "default", flips=0.5, duty=50.0, lean=5.0, up="0/3"))   # not a latency
    return rows


def test_a_design_within_every_goal_meets_them_and_hidden_rows_do_not_count():
    g = control.latency_goals(_table())
    assert list(g) == ["default"]                                 # the thesis is the reference, not judged
    assert [v[0] for v in g["default"].values()] == [True] * 4
    assert g["default"]["lean_x_thesis"][1] == pytest.approx(0.9)
    assert "MISSED" not in control.describe_goals("default", g["default"])


@pytest.mark.parametrize("worse, goal, figure", [
    (dict(flips=0.1001), "reversals", 0.1001),       # the 10 % is the mean's: 10.01 % misses it
    (dict(duty=8.01), "duty_rms_pct", 8.01),
    (dict(lean=0.1201), "lean_x_thesis", 1.201),     # 1.2 x the thesis's 0.1 deg at 0 ms
    (dict(up="2/3"), "up", 1),
])
def test_one_row_over_a_goal_misses_it_and_is_named(worse, goal, figure):
    g = control.latency_goals(_table(**worse))["default"]
    assert g[goal][0] is False and g[goal][1] == pytest.approx(figure) and g[goal][2] == "latency 6 ms"
    assert [k for k, v in g.items() if not v[0]] == [goal]
    line = control.describe_goals("default", g)
    assert line.count("MISSED") == 1
    assert ("up: MISSED (latency 6 ms)" if goal == "up" else "MISSED (worst") in line


def test_a_ride_that_fell_before_riding_free_is_the_worst_row_not_skipped():
    g = control.latency_goals(_table(flips=float("nan"), up="0/3"))["default"]
    assert g["reversals"][0] is False and math.isnan(g["reversals"][1]) and g["reversals"][2] == "latency 6 ms"


def test_without_the_thesis_at_zero_latency_the_lean_is_not_judged():
    rows = [r for r in _table() if not (r["design"] == "thesis" and r["case"] == "latency 0 ms")]
    assert "lean_x_thesis" not in control.latency_goals(rows)["default"]


@pytest.mark.parametrize("key, best, met", [
    ("delay", 0.03, False), ("delay", 0.04, True), ("gain_low", 0.5, False), ("gain_low", 0.4, True),
    ("gain_low", 0.3, True), ("gain_high", 3, True), ("backlash", 0.05, False), ("coulomb", None, False),
])
def test_the_envelope_verdict_counts_a_low_gain_downwards(key, best, met):
    assert control.envelope_met(key, best) is met


def _lab(effect, design, lean, duty, flips, up="3/3"):
    return {"effect": effect, "design": design, "fit": "", "lean_rms_deg": lean, "duty_rms_pct": duty,
            "sign_changes": flips, "up": up}


def test_the_lab_model_goal_needs_every_figure_better_than_the_thesis_s():
    rows = [_lab("deadzone:width=0.08", "thesis", 0.194, 19.8, 0.503), _lab("deadzone:width=0.08", "default", 0.44, 12.6, 0.014),
            _lab("deadzone:width=0.08", "lab model", 0.086, 10.4, 0.099),
            _lab("delay:delay_s=0.02", "thesis", 0.256, 53.3, 0.272),
            _lab("delay:delay_s=0.02", "lab model", 0.131, 53.3, 0.138),                      # a tie is not better
            _lab("gain:gain=0.6", "thesis", 0.129, 17.4, 0.526),
            _lab("gain:gain=0.6", "lab model", float("nan"), 5.3, 0.083, up="2/3")]           # a fall
    g = control.lab_model_goal(rows)
    assert g["deadzone:width=0.08"] == (True, [])                  # the default's worse lean is not the goal's
    assert g["delay:delay_s=0.02"] == (False, ["duty_rms_pct"])
    assert g["gain:gain=0.6"] == (False, ["lean_rms_deg", "up"])
    assert control.lab_model_goal(rows[:2]) == {}                  # no lab-model row: nothing judged
