"""The gain schedule and its stability check, on the lego bike (``state_space(load_params("lego"), V)``)."""
import numpy as np
import pytest
import yaml

from ev3bike.design.gainsfile import write_gains
from ev3bike.design.schedule import DesignSettings, design_at, design_schedule, parse_speeds, require_stable
from ev3bike.errors import ConfigError, UserError
from ev3bike.physics import load_params, state_space


@pytest.fixture(scope="module")
def lego():
    return load_params("lego")


@pytest.fixture(scope="module")
def schedule(lego):
    """The thesis's design (these tests pin its properties; the default design's are in test_design_delay.py)."""
    return design_schedule(lego, thesis=True)


def test_default_speeds_span_the_range_and_include_the_design_speed(schedule):
    speeds = schedule.speeds
    assert speeds == sorted(speeds)
    assert speeds[0] <= 0.25 and speeds[-1] >= 0.65
    assert 0.531 in speeds


def test_gain_at_0p3_is_about_twice_the_gain_at_0p531(schedule):
    """The thesis script's designs (tests/data/thesis): the gain at 0.3 m/s is about twice the gain at 0.531 m/s.

    The lean and lean-rate gains dominate u; their ratio and the norm ratio are ~2.
    """
    K = {d.speed_mps: d.K.ravel() for d in schedule.designs}
    ratio = np.linalg.norm(K[0.3]) / np.linalg.norm(K[0.531])
    assert 1.8 < ratio < 2.5
    assert 1.8 < K[0.3][0] / K[0.531][0] < 2.5
    assert 1.8 < K[0.3][2] / K[0.531][2] < 2.5


def test_open_loop_unstable_closed_loop_stable_everywhere(schedule):
    """The open-loop plant (thesis script's output): two unstable real poles near +9 and +3 1/s at 0.531 m/s; the design makes all |z| < 1."""
    d = {d.speed_mps: d for d in schedule.designs}[0.531]
    unstable = sorted(z.real for z in d.open_loop_eig if z.real > 0)
    assert len(unstable) == 2
    assert abs(unstable[0] - 3.0) < 0.1 and abs(unstable[1] - 9.0) < 0.1
    assert schedule.stable
    for c in schedule.checks:
        assert c.max_abs_eig < 1
    assert len([c for c in schedule.checks if c.kind == "between"]) == len(schedule.designs) - 1


def test_separation_principle_at_scheduled_speeds(lego, schedule):
    """At a scheduled speed the 8x8 observer-based loop has exactly the controller's and estimator's eigenvalues."""
    d = schedule.designs[3]
    C = d.C
    loop = np.block([[d.Ad, -d.Bd @ d.K], [d.L @ C, d.Ad - d.Bd @ d.K - d.L @ C]])
    got = np.sort(np.abs(np.linalg.eigvals(loop)))
    want = np.sort(np.abs(np.concatenate([d.closed_loop_eig, d.estimator_eig])))
    assert np.allclose(got, want, rtol=1e-8)


def test_too_coarse_schedule_is_refused_naming_speed_and_eig(lego):
    """Two entries 0.05 and 5 m/s: half-way (2.525 m/s) the interpolated gains do not stabilise the model."""
    bad = design_schedule(lego, [0.05, 5.0])
    assert not bad.stable
    worst = bad.failures[0]
    assert worst.speed_mps == pytest.approx(2.525)
    assert worst.max_abs_eig > 1
    with pytest.raises(UserError) as err:
        require_stable(bad)
    msg = str(err.value)
    assert "2.525 m/s" in msg and ("%.6f" % worst.max_abs_eig) in msg and "\n" not in msg


def test_force_records_itself(lego, tmp_path):
    bad = design_schedule(lego, [0.05, 5.0])
    path = str(tmp_path / "forced.yaml")
    text = write_gains(path, bad, force=True)
    g = yaml.safe_load(open(path))
    assert g["provenance"]["forced"] is True
    assert "# FORCED (--force)" in text
    assert "#   speed 2.525 m/s" in text


def test_force_on_a_stable_design_is_not_recorded_as_forced(schedule, tmp_path):
    path = str(tmp_path / "ok.yaml")
    write_gains(path, schedule, force=True)
    assert yaml.safe_load(open(path))["provenance"]["forced"] is False


def test_one_speed_only(lego):
    s = design_schedule(lego, [0.531])
    assert s.speeds == [0.531] and s.stable and len(s.checks) == 1


@pytest.mark.parametrize("speeds,fragment", [
    ([], "at least one"), (["abc"], "not a number"), ([0.3, -0.1], "not a positive"), ([0.0], "not a positive"),
    ([float("nan")], "finite"), (["inf"], "finite"), ([0.3, 0.3], "twice")])
def test_bad_speed_lists(speeds, fragment):
    with pytest.raises(ConfigError) as err:
        parse_speeds(speeds)
    assert fragment in str(err.value)


def test_bad_weights_are_refused_naming_the_key(lego):
    ss = state_space(lego, 0.531)
    ok = DesignSettings.from_params(lego)
    for key, value, fragment in [("R", np.array([[0.0]]), "positive definite"),
                                 ("Q", -np.eye(4), "semi-definite"),
                                 ("Rn", np.array([[1.0, 2.0], [0.0, 1.0]]), "symmetric"),
                                 ("Qn", np.full((2, 2), np.nan), "finite")]:
        s = DesignSettings(ok.sample_time_s, ok.Q, ok.R, ok.Qn, ok.Rn)
        setattr(s, key, value)
        with pytest.raises(ConfigError) as err:
            s.check()
        assert str(err.value).startswith("design.%s:" % key) and fragment in str(err.value)
    # and a sound design at one speed still works from the same settings
    assert design_at(ss, ok, 0.531).closed_loop_max_abs_eig < 1
