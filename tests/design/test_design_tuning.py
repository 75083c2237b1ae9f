"""``ev3bike design --tune`` (:mod:`ev3bike.design.tune`, :mod:`ev3bike.design.sensitivity`): the tuning's gradient
is its constraints' own, a search improves its criterion from the Riccati start and meets its bounds, the whole-loop
check is the envelope's loop, and bad tuning keys or flags are refused in one line naming them.

The drift check of the file the tool writes is tests/design/test_design_default_gains.py.
"""
import copy
import os

import numpy as np
import pytest
import yaml

from ev3bike.cli import main
from ev3bike.design import envelope, sensitivity, tune
from ev3bike.design.schedule import DesignSettings, bike_plant, design_at
from ev3bike.errors import ConfigError, UserError
from ev3bike.physics import load_params, parse_params, state_space
from ev3bike.physics.params import DATA_DIR


@pytest.fixture(scope="module")
def lego():
    p = load_params("lego")
    return p, DesignSettings.from_params(p, tuned=True), tune.TuneSettings.from_params(p)


def _criterion(p, t, v, neighbour=None, long_s=0.032):
    d0 = design_at(state_space(p, v), DesignSettings.from_params(p, tuned=True), v)
    crit = tune.LoopsCriterion(p, v, t.loops, t.sign_share_max, t.lean_cap, lean_goal=True)
    crit.transient, crit.long_duty = (long_s, 0.3), (long_s, 0.15)
    crit.sample(d0)
    if neighbour is not None:
        crit.beside(neighbour)
    return crit, d0


def test_the_start_is_the_parameters_tuned_design_weights(lego):
    """lego.yaml's design.tuned_design: the current estimate at its own latency (9.26 ms, not the brick's 2 ms)
    with its weights over current_design's, the gyro's Rn with the quantisation on top."""
    p, s, t = lego
    assert s.kind == "lqr_current" and s.latency_s == 0.00926 and p.design.latency_s == 0.002
    np.testing.assert_array_equal(np.diag(s.Q), [5390, 25.65, 0.1016, 1.003])
    assert s.duty_change_weight == 1.168
    np.testing.assert_allclose(np.diag(s.Qn), np.array([1.176e-7, 2.099e-8]) / 0.01, rtol=1e-15)
    current = DesignSettings.from_params(p, current=True)
    assert s.Rn[1, 1] - current.Rn[1, 1] == pytest.approx(4.98945e-5 - 4.9425e-5, rel=1e-9)
    assert t.loops[0] == (1.0, 0.042) and t.transient == (0.042, 0.3) and t.duty_rms == (0.042, 0.15)


def test_the_exact_gradient_is_the_constraints_own(lego):
    """``sensitivity.constraints``: its values are the finite-difference round's (``LoopsCriterion``'s moduli, the
    envelope's noise figures, the transient energy), and its Jacobian their central differences, at a point off
    the Riccati design with a neighbour (the half-way loops), every bound active (32 ms: a stable loop there; the
    lean at 9 ms too, ``lean_goal``)."""
    p, s, t = lego
    d1 = tune.perturbed(design_at(state_space(p, 0.531), s, 0.531), np.full(21, 0.01))
    crit, d0 = _criterion(p, t, 0.5, neighbour=d1)
    x = 0.02 * np.random.default_rng(1).standard_normal(21)
    values, jac = sensitivity.constraints(crit, d0, x)
    d = tune.perturbed(d0, x)
    mods = np.concatenate(crit.moduli(d, sensitivity.TOP))
    np.testing.assert_allclose(-values[:len(mods)], mods, rtol=1e-13)
    f2, f9 = tune.chatter(d, crit.W, crit.V, crit.brick_s, crit.plants)
    want = 10 * np.array([crit.sign_max[0] - f2.sign_change_share, crit.sign_max[1] - f9.sign_change_share,
                          1 - f2.lean_rms_rad / crit.cap, 1 - f9.lean_rms_rad / crit.cap,
                          1 - crit.transient_energy(d) / 0.3,
                          1 - crit.long_duty_rms(d) / 0.15])
    np.testing.assert_allclose(values[len(mods):], want, rtol=1e-9)
    h = 1e-6
    fd = np.array([(sensitivity.constraints(crit, d0, x + h * e)[0] - sensitivity.constraints(crit, d0, x - h * e)[0])
                   / (2 * h) for e in np.eye(21)]).T
    scale = np.abs(fd).max(axis=1, keepdims=True)
    assert np.all(scale > 0)
    assert np.max(np.abs(jac - fd) / scale) < 1e-4


def test_a_search_improves_the_criterion_from_the_riccati_start_and_meets_its_bounds(lego):
    """A short search at the riding speed from theta = 0 on three of the goals' loops with the chatter and lean
    bounds: its largest |eig| falls, and the sign shares and the leans (2 and 9 ms) end within their bounds."""
    p, s, t = lego
    v = 0.531
    d0 = design_at(state_space(p, v), s, v)
    crit = tune.LoopsCriterion(p, v, ((1.0, 0.032), (0.4, 0.002), (1.0, 0.009)), t.sign_share_max, t.lean_cap,
                               lean_goal=True)
    crit.sample(d0)
    x0 = np.zeros(21)
    x = tune.tune_entry(crit, d0, x0, 25)
    r0, _, _ = crit.parts(d0)
    r, f2, f9 = crit.parts(tune.perturbed(d0, x))
    assert r.max() < r0.max() - 0.005, (r0.max(), r.max())
    assert f2.sign_change_share <= t.sign_share_max[0] + 1e-6 and f9.sign_change_share <= t.sign_share_max[1] + 1e-6
    assert max(f2.lean_rms_rad, f9.lean_rms_rad) <= crit.cap * (1 + 1e-6)


def test_without_the_lean_goal_the_lean_is_bounded_at_the_brick_latency_only(lego):
    """lego.yaml's tuning (``lean_goal`` false, what wrote gains/default.yaml's 2-ms sheet): the lean against the thesis's at the
    brick's latency, at that latency alone; with ``lean_goal`` against the thesis's at 0 ms and at 9 ms too."""
    p, s, t = lego
    assert t.lean_goal is False
    v = 0.531
    d0 = design_at(state_space(p, v), s, v)
    plain = tune.LoopsCriterion(p, v, ((1.0, 0.009),), 1.0, 1.2)
    goal = tune.LoopsCriterion(p, v, ((1.0, 0.009),), 1.0, 1.2, lean_goal=True)
    assert plain.cap == pytest.approx(tune.lean_cap_rad(p, v, plain.W, plain.V, 1.2, 0.002), rel=1e-15)
    assert goal.cap == pytest.approx(tune.lean_cap_rad(p, v, plain.W, plain.V, 1.2, 0.0), rel=1e-15)
    for crit in (plain, goal):
        crit.sample(d0)
    n_mods = sensitivity.TOP
    assert len(sensitivity.constraints(plain, d0, np.zeros(21))[0]) == n_mods + 3
    assert len(sensitivity.constraints(goal, d0, np.zeros(21))[0]) == n_mods + 4


def test_an_entry_unstable_in_the_long_loop_is_tuned_without_its_bounds_first(lego, monkeypatch):
    """At the Riccati start the 42-ms loop is unstable, its transient and duty RMS infinite (no slope): the first
    round leaves those bounds out, the second has them (and a third, as the start met no bound)."""
    p, s, t = lego
    v = 0.531
    d0 = design_at(state_space(p, v), s, v)
    crit = tune.LoopsCriterion(p, v, t.loops, t.sign_share_max, t.lean_cap)
    crit.transient, crit.long_duty = t.transient, t.duty_rms
    crit.sample(d0)
    assert crit.transient_energy(d0) == float("inf")
    seen = []

    def fake_round(crit_, make, x, iterations, d0_=None):
        seen.append((crit_.transient, crit_.long_duty))
        return x
    monkeypatch.setattr(tune, "epigraph_round", fake_round)
    tune.tune_entry(crit, d0, np.zeros(21), 5)
    # (the rounds that follow, a start that kept nothing met, are the same two and one with every bound)
    assert seen[:3] == [(None, None), (t.transient, t.duty_rms), (t.transient, t.duty_rms)]
    assert (crit.transient, crit.long_duty) == (t.transient, t.duty_rms)


def test_the_sweep_goes_from_the_riding_speed_outward_each_entry_after_its_neighbour():
    speeds = [0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.531, 0.6, 0.65]
    assert tune.sweep_order(speeds, 0.25, 0.531) == [
        (0.531, None), (0.6, 0.531), (0.65, 0.6), (0.5, 0.531), (0.45, 0.5), (0.4, 0.45), (0.35, 0.4), (0.3, 0.35),
        (0.25, 0.3)]
    assert tune.sweep_order(speeds, 0.45, 0.531)[-1] == (0.45, 0.5)
    with pytest.raises(UserError) as err:
        tune.sweep_order(speeds, 0.7, 0.531)
    assert "below_mps" in str(err.value)


def test_the_whole_loop_check_is_the_envelopes_loop_at_the_brick_latency(lego):
    """At an entry the check is ``envelope``'s loop of that design on the bike at the brick's 2 ms (not the design's
    9.26 ms); at the design's own latency the whole loop's eigenvalues are the controller's and the predictor's
    (the separation principle holds for any K, L, M: the estimate's error does not see the duty)."""
    p, s, t = lego
    designs = [tune.perturbed(design_at(state_space(p, v), s, v), np.full(21, 0.02 * i))
               for i, v in enumerate((0.5, 0.531))]

    def plant_at(v):
        return bike_plant(p, v, 0.01, 0.002)
    checks = tune.whole_loop_checks(designs, plant_at)
    assert [c.kind for c in checks] == ["scheduled", "whole", "between", "scheduled", "whole"]
    for d, c in zip(designs, [c for c in checks if c.kind == "whole"]):
        assert c.max_abs_eig == pytest.approx(envelope.max_abs_eig(d, 1.0, 0.002), rel=1e-12)
        own = np.sort(np.abs(np.linalg.eigvals(envelope.loop(d, 1.0, s.latency_s)[0])))[::-1]
        separate = np.sort(np.abs(np.r_[d.closed_loop_eig, d.estimator_eig]))[::-1]
        np.testing.assert_allclose(own[:len(separate)], separate, atol=1e-9)
    assert "whole loop" in checks[1].describe()
    for d, c in zip(designs, [c for c in checks if c.kind == "scheduled"]):     # the brick's own, on the model
        assert (c.controller_max_abs_eig, c.estimator_max_abs_eig) == (d.closed_loop_max_abs_eig,
                                                                        d.estimator_max_abs_eig)


def test_a_tuned_entry_the_brick_would_refuse_is_refused_by_the_tool(lego, tmp_path):
    """An entry whose predictor is the open-loop bike (L = 0: ``Ad - L C`` unstable, what the brick's loader
    refuses) fails the tool's check, so the tool refuses to write it without --force; forced, the file says so
    and the brick's loader warns about that entry's L instead of refusing it."""
    from ev3bike.design.gainsfile import write_gains
    from ev3bike.design.schedule import Schedule
    from ev3bike.onboard.gains import load_gains
    p, s, t = lego
    designs = [design_at(state_space(p, v), s, v) for v in (0.5, 0.531)]
    theta = np.zeros(21)
    theta[5:13] = -1.0
    designs[1] = tune.perturbed(designs[1], theta)
    assert designs[1].estimator_max_abs_eig > 1.0

    def plant_at(v):
        return bike_plant(p, v, 0.01, 0.002)
    schedule = Schedule(p, s, designs, tune.whole_loop_checks(designs, plant_at))
    assert not schedule.stable
    assert any(c.kind == "scheduled" and c.speed_mps == 0.531 for c in schedule.failures)
    out = tmp_path / "g.yaml"
    with pytest.raises(UserError) as err:
        write_gains(str(out), schedule)
    assert "0.531" in str(err.value) and not out.exists()
    write_gains(str(out), schedule, force=True)
    g = load_gains(str(out))
    assert g.provenance["forced"] is True and any("schedule[1].L" in w for w in g.warnings)


def _doc():
    with open(os.path.join(DATA_DIR, "lego.yaml")) as handle:
        return yaml.safe_load(handle)


@pytest.mark.parametrize("key, value, where, words", [
    ("loops", [[1, 0.042], [0.4]], "design.tuned_design.loops[1]", "2"),
    ("loops", [[0, 0.002]], "design.tuned_design.loops[0]", "motor gain must be > 0"),
    ("loops", [], "design.tuned_design.loops", "non-empty"),
    ("sign_share_max", 0.7, "design.tuned_design.sign_share_max", "out of range"),
    ("sign_share_max", [0.12, 0.7], "design.tuned_design.sign_share_max[1]", "out of range"),
    ("sign_share_max", [0.12], "design.tuned_design.sign_share_max", "2"),
    ("transient", [0.042, 0], "design.tuned_design.transient[1]", "cap must be > 0"),
    ("duty_rms", [0.2, 0.15], "design.tuned_design.duty_rms[0]", "0.1"),
    ("iterations", 1.5, "design.tuned_design.iterations", "whole number"),
    ("polish", -1, "design.tuned_design.polish", "whole number"),
    ("latency_s", 0.012, "design.tuned_design.latency_s", "below sample_time_s"),
    ("step", 3, "design.tuned_design.step", "unknown key"),
    ("lean_goal", "yes", "design.tuned_design.lean_goal", "true or false"),
])
def test_a_bad_tuning_key_is_refused_in_one_line_naming_it(key, value, where, words):
    doc = copy.deepcopy(_doc())
    doc["design"]["tuned_design"][key] = value
    with pytest.raises(ConfigError) as err:
        parse_params(doc, source="test.yaml")
    assert err.value.key == where, err.value
    assert words in str(err.value) and "\n" not in str(err.value)


def test_the_sign_share_is_one_number_for_both_latencies_or_a_pair():
    doc = copy.deepcopy(_doc())
    doc["design"]["tuned_design"]["sign_share_max"] = 0.125
    assert parse_params(doc, source="test.yaml").design.tuned_design["sign_share_max"] == (0.125, 0.125)
    doc["design"]["tuned_design"]["sign_share_max"] = [0.12, 0.11]
    p = parse_params(doc, source="test.yaml")
    assert p.design.tuned_design["sign_share_max"] == (0.12, 0.11)


def test_a_missing_loops_key_is_named():
    doc = copy.deepcopy(_doc())
    del doc["design"]["tuned_design"]["loops"]
    with pytest.raises(ConfigError) as err:
        parse_params(doc, source="test.yaml")
    assert err.value.key == "design.tuned_design.loops"


@pytest.mark.parametrize("flags, words", [
    (["--thesis"], "--tune and --thesis"),
    (["--prediction"], "--tune and --prediction"),
    (["--latency-ms", "3"], "--tune and --latency-ms"),
    (["--speed", "0.5"], "--tune and --speed"),
])
def test_tune_with_another_design_flag_is_refused_in_one_line(flags, words, tmp_path, capsys):
    out = tmp_path / "g.yaml"
    assert main(["design", "lego", "--tune", "--out", str(out)] + flags) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert not out.exists()


def test_tune_without_a_tuned_design_section_is_refused_naming_it(tmp_path, capsys):
    doc = _doc()
    del doc["design"]["tuned_design"]
    params = tmp_path / "bike.yaml"
    params.write_text(yaml.safe_dump(doc))
    out = tmp_path / "g.yaml"
    assert main(["design", str(params), "--tune", "--out", str(out)]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "design.tuned_design" in err[0], err
    assert not out.exists()


@pytest.mark.slow          # two searches of one entry: ~1 min of CPU
def test_the_drift_check_covers_the_entries_below_below_mps(tmp_path, capsys):
    """An lqr_current file tuned from 0.65 m/s up (``below_mps``): the eight entries below keep the Riccati start,
    and ``tune.retuned`` checks them too (made again: exactly the file's), not only the one it searches; a changed
    number in one of them is seen."""
    from ev3bike.onboard.gains import load_gains
    doc = _doc()
    del doc["design"]["tuned_design"]["sheets"]
    doc["design"]["tuned_design"]["below_mps"] = 0.65
    params = tmp_path / "bike.yaml"
    params.write_text(yaml.safe_dump(doc))
    out = tmp_path / "g.yaml"
    assert main(["design", str(params), "--tune", "--out", str(out)]) == 0
    capsys.readouterr()
    p = load_params(str(params))
    g = load_gains(str(out))
    rows = tune.retuned(p, g)
    assert sorted(v for _, v, _ in rows) == [e.speed_mps for e in g.schedule] and len(rows) == 9
    assert max(r[2] for r in rows if r[1] < 0.65) == 0.0 and [r[2] < 1e-6 for r in rows if r[1] == 0.65] == [True]
    k = g.schedule[0].K[0]
    edited = tmp_path / "edited.yaml"
    edited.write_text(out.read_text().replace(repr(k), repr(k * (1 + 1e-5)), 1))
    worst = max(tune.retuned(p, load_gains(str(edited))), key=lambda r: r[2])
    assert worst[1] == 0.25 and worst[2] > 0.9e-5
