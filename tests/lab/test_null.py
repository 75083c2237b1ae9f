"""Issue 11: residual tests calibrated on the model's own simulated rides, "unexplained", and a
second finding judged against the updated model.

The rides go through the real runtime (``ev3bike.testing.rides``); the effects the lab's library
lacks are the test-only ones of ``ev3bike.testing.hidden_effects``, carried by the simulated bike only.
"""
import numpy as np
import pytest

from ev3bike.lab.add import fit_and_add
from ev3bike.lab.compare import calibrated_test, compare, effective_dof
from ev3bike.lab.diagnose import diagnose
from ev3bike.logs import read_log
from ev3bike.lab.replay import replays
from ev3bike.physics.model import nominal_model
from ev3bike.testing import rides as ridegen
from ev3bike.testing.hidden_effects import GyroCubic, LeanFriction, SteerSpring


def test_the_calibrated_test_passes_its_own_null_and_fails_a_shift():
    rng = np.random.default_rng(0)
    L, m, n = 25, 4, 3000
    colour = 0.3 * np.exp(-np.arange(1, L + 1) / 5.0)       # coloured "whatever the model"
    null = colour + rng.standard_normal((m, L)) / np.sqrt(n)
    ps = [calibrated_test(colour + rng.standard_normal(L) / np.sqrt(n), null, n, n)[1] for _ in range(200)]
    assert np.mean(np.array(ps) < 0.01) < 0.05            # about its level on the null
    assert calibrated_test(colour + 0.05, null, n, n)[1] < 1e-6
    # the uncalibrated Ljung-Box test would fail every one of these: Q ~ n sum colour^2
    assert n * np.sum(colour ** 2) > 100


def test_the_calibrated_test_holds_its_level_with_correlated_lags_and_six_replays():
    """Neighbouring lags of the lab's statistics are correlated (a held input, a filtered innovation):
    over 40 nominal rides six replays put their covariance at 17-25 independent lags of 25
    (benchmarks/lab_calibration.py). A chi-squared with 25 degrees of freedom, the replays' spread
    taken as exact, gave p < 1 % on 5.4 % of such nulls (lag correlation 0.5: 15 independent lags)
    and failed seed 12's true model at p = 0.0002; the F tail with the effective degrees of freedom
    (compare.effective_dof) must stay near its level, and still see a shift."""
    rng = np.random.default_rng(1)
    L, m, n = 25, 6, 2500
    C = 0.5 ** np.abs(np.subtract.outer(np.arange(L), np.arange(L)))
    A = np.linalg.cholesky(C)
    colour = 0.3 * np.exp(-np.arange(1, L + 1) / 5.0)
    ps, dofs = [], []
    for _ in range(2000):
        null = colour + rng.standard_normal((m, L)) @ A.T / np.sqrt(n)
        ps.append(calibrated_test(colour + A @ rng.standard_normal(L) / np.sqrt(n), null, n, n)[1])
        dofs.append(effective_dof(null))
    lam = np.linalg.eigvalsh(C)
    assert np.median(dofs) == pytest.approx(np.sum(lam) ** 2 / np.sum(lam ** 2), rel=0.25)   # 15.3
    assert np.mean(np.array(ps) < 0.01) < 0.03
    assert np.mean(np.array(ps) < 0.001) < 0.005
    null = colour + rng.standard_normal((m, L)) @ A.T / np.sqrt(n)
    assert calibrated_test(colour + 4.0 / np.sqrt(n), null, n, n)[1] < 1e-3       # 4 sd on every lag


def test_replays_are_rides_of_the_model_with_the_logs_inputs(nominal_ride):
    log = read_log(nominal_ride)
    runs = replays(log, nominal_model())
    assert len(runs) >= 3
    for r in runs:
        assert r.segments() and np.all(np.abs(r.steer_rad[r.free_mask()]) < 0.6)
        # the same quantisation: whole degrees on the encoder and the gyro
        assert np.all(np.mod(r["steer_deg"], 1.0) == 0) and np.all(np.mod(r["gyro_dps"], 1.0) == 0)
        # the log's own excitation drives them
        free = log.free_mask()
        assert np.array_equal(r["exc_ppm"][r.free_mask()][:100], log["exc_ppm"][free][:100])
    # noise matched to the log: the lean rate scatters alike
    s_log = np.std(log.gyro_raw_rps[log.free_mask()])
    s_rep = np.mean([np.std(r.gyro_raw_rps[r.free_mask()]) for r in runs])
    assert s_rep == pytest.approx(s_log, rel=0.5)


NOMINAL = [(11, 0.1), (12, 0.1), (13, 0.1), (11, 0.0)]


@pytest.mark.slow
@pytest.mark.parametrize("seed,amplitude", NOMINAL, ids=["s%d-a%g" % c for c in NOMINAL])
def test_on_the_true_model_every_verdict_passes_and_nothing_is_found(ride_dir, seed, amplitude):
    log = read_log(ridegen.runtime_ride(ride_dir, (), seed=seed, duration_s=40.0, amplitude=amplitude))
    c = compare(log, nominal_model())
    # the uncalibrated Ljung-Box test fails the steer channel of the true model (quantised encoder)
    assert c.whiteness["steer"]["p"] < 0.01
    d = diagnose(log, nominal_model())
    assert d.best is None, d.summary()              # nothing named, on every seed
    assert c.calibrated is not None and c.passes, c.summary()
    assert d.unexplained is None, d.summary()
    assert d.verdict.startswith("no significant missing effect"), d.verdict


@pytest.mark.slow
def test_a_wrong_model_fails_the_calibrated_tests(ride_dir):
    from ev3bike.physics.corrections import corrected_params, write_bike_file
    from ev3bike.physics.params import load_params
    bike = write_bike_file(corrected_params(load_params("lego"), {"beta": 2.5}), ride_dir + "/bike-null-beta.yaml")
    log = read_log(ridegen.runtime_ride(ride_dir, (), seed=3, duration_s=40.0, amplitude=0.1, params=bike))
    c = compare(log, nominal_model())
    assert not c.passes, c.summary()
    assert "NOT as the model's own (fail)" in c.summary()


@pytest.mark.slow
def test_a_gyro_the_library_lacks_is_unexplained(ride_dir):
    log = read_log(ridegen.runtime_ride(ride_dir, (), seed=3, duration_s=40.0, amplitude=0.1,
                                        hidden=(GyroCubic(rate_ref_rps=0.15),)))
    d = diagnose(log, nominal_model())
    assert d.best is None, d.summary()
    assert d.verdict.startswith("unexplained"), d.verdict
    # the gyro's channel departs (the steer's may too: the misread lean rate feeds the estimated state)
    assert "gyro" in d.unexplained["channels"], d.unexplained
    assert "gyro" in d.verdict and "Its signature points to" in d.verdict


@pytest.mark.slow
def test_a_steer_spring_the_library_lacks_is_unexplained_not_a_parameter(ride_dir):
    log = read_log(ridegen.runtime_ride(ride_dir, (), seed=3, duration_s=40.0, amplitude=0.1,
                                        hidden=(SteerSpring(stiffness_nm_per_rad=0.01),)))
    d = diagnose(log, nominal_model())
    assert d.best is None, d.summary()
    assert d.verdict.startswith("unexplained"), d.verdict


# The friction once fitted 15-18 % low (0.00494 of 0.006 N m at the 2-ms latency: held over the tick at
# the tick's first rate, at the filter's friction-free estimate, and not averaged over the rate's
# uncertainty; docs/lab.md, "A friction over a tick"). The model with it then failed its own rides' gyro
# tests ("unexplained"), and what a second candidate gained from the part left out (a gain 0.906 taking
# 29.3 % off) stood near its bar (0.28-0.43 over six draws of six replays; diagnose.beats_null judges such a
# candidate on up to 24). Now the fit is the hidden friction to within its standard error, the model with
# it passes its own rides' residual tests and nothing is even significant. A candidate that is judged
# (another draw) must stay under its bar or, a parameter, be a part of the error only.
@pytest.mark.slow
def test_no_second_finding_after_the_right_effect(ride_dir):
    log = read_log(ridegen.runtime_ride(ride_dir, ("coulomb:torque_nm=0.006",), seed=3, duration_s=40.0,
                                        amplitude=0.1))
    model, f = fit_and_add(log, nominal_model(), "coulomb")
    assert abs(f.value - 0.006) < 3 * f.stderr, f                  # 0.00610 +- 0.00010
    d = diagnose(log, model)
    assert d.best is None, d.summary()
    assert d.unexplained is None and d.verdict.startswith("no significant missing effect"), d.summary()
    for g in [g for g in d.ranking if getattr(g, "null_reductions", None)]:
        assert g.reduction <= g.null_bar or (g.kind == "parameter" and d.partial is g), (g, d.summary())


LEAN_FRICTION = [0.005, 0.01]


@pytest.mark.slow
@pytest.mark.parametrize("torque_nm", LEAN_FRICTION, ids=["%gNm" % t for t in LEAN_FRICTION])
def test_a_lean_friction_the_library_lacks_is_unexplained(ride_dir, torque_nm):
    """A friction about the lean axis (test-only, through the plant's lean-torque hook): no effect of
    the library acts there. Without the checks a steer friction of 0.0007 N m (held-out -20 %, at
    0.005 N m) or a bike slower than the logged speed (0.40 m/s against 0.53, -23 %, at 0.01 N m)
    was named. The steer friction leaves the steer's residual tests worse than without it (it took
    error off the gyro's only); the speed is far from the one the drive logged."""
    log = read_log(ridegen.runtime_ride(ride_dir, (), seed=3, duration_s=40.0, amplitude=0.1,
                                        hidden=(LeanFriction(torque_nm=torque_nm, rate_rps=0.02),)))
    d = diagnose(log, nominal_model())
    assert d.best is None, d.summary()
    assert d.verdict.startswith("unexplained"), d.verdict


def _gain_candidate(path):
    """``(log, model, candidate, replays)``: the gain fitted on the nominal ride at ``path`` as diagnose
    fits a candidate, and the nominal model's replays of it."""
    from ev3bike.lab.diagnose import FIT_HORIZONS, PLANT_STARTS, SCORE_HORIZONS, error_scales, fit_effect, split_masks
    from ev3bike.lab.predict import predict
    log = read_log(path)
    model = nominal_model()
    fm, tm, _ = split_masks(log)
    base = predict(log, model, sorted(set(SCORE_HORIZONS) | set(FIT_HORIZONS)), plant_starts=PLANT_STARTS)
    sf, st = error_scales(log, base, fm, tm)
    return log, model, fit_effect(log, model, "gain", fm, tm, sf, st), replays(log, model)


def test_a_candidate_judged_on_fewer_than_two_replays_is_not_a_finding(nominal_ride):
    """Review finding 12: with one usable replay (the others fell, or were too short to fit and score)
    ``beats_null`` passed the candidate untested. It fails closed, and says why."""
    from ev3bike.lab.diagnose import beats_null
    log, model, f, runs = _gain_candidate(nominal_ride)
    assert not beats_null(log, model, f, runs[:1])
    assert len(f.null_reductions) == 1 and f.null_bar == float("inf")
    assert f.why_not.startswith("not judged: 1 of the model's own 1 simulated rides")
    assert not beats_null(log, model, f, [])
    # with the replays the candidate is judged against them (a finite bar)
    beats_null(log, model, f, runs[:2])
    assert len(f.null_reductions) == 2 and np.isfinite(f.null_bar)


def test_a_candidate_near_its_bar_is_judged_on_more_replays(nominal_ride):
    """Six replays know a bar roughly (on the Coulomb ride above, with the friction fitted 18 % low, six draws
    put a gain's at 0.28-0.43): a gain
    within two of the bar's standard errors of it is judged again on more replays of the same null
    (diagnose.more_replays, the log's noises), up to NULL_MAX_REPLAYS; one clear of it is not."""
    from ev3bike.lab.diagnose import (NULL_MARGIN_SE, NULL_MAX_REPLAYS, beats_null, more_replays, null_bar,
                                      null_reductions)
    log, model, f, runs = _gain_candidate(nominal_ride)
    bar, se = null_bar(log, null_reductions(model, f, runs), runs)
    asked = []
    more = more_replays(log, model, runs)

    def counted(k):
        asked.append(k)
        return more(k)
    # clear of the bar: judged on the six
    f.reduction = bar + 3 * NULL_MARGIN_SE * se
    assert beats_null(log, model, f, runs, counted) and asked == []
    assert len(f.null_reductions) == len(runs)
    # at the bar: more replays, other draws than the six (the same noises), until clear or the most
    f.reduction = bar
    beats_null(log, model, f, runs, counted)
    assert asked and asked[0] == len(runs)
    assert len(runs) < len(f.null_reductions) <= NULL_MAX_REPLAYS
    extra = more(len(runs))
    assert extra and all(r.torque_scale == runs[0].torque_scale for r in runs)
    assert not np.array_equal(extra[0]["gyro_dps"], runs[0]["gyro_dps"])
    # it stopped where the rule says: clear of the bar it ends with, or at the most replays
    _, final_se = null_bar(log, f.null_reductions, runs)
    assert len(f.null_reductions) == NULL_MAX_REPLAYS or abs(f.reduction - f.null_bar) >= NULL_MARGIN_SE * final_se


def test_a_refit_for_its_size_only_is_the_scored_refits_size(nominal_ride):
    """diagnose.refitted refits a model's effects on every replay for their sizes only (fit_effect's
    ``scored=False`` skips the standard error's and the held-out score's predictions): the same sizes as the
    scored refit, to the last digit; a refit of several passes needs the standard errors and refuses."""
    from ev3bike.lab.diagnose import FIT_HORIZONS, PLANT_STARTS, SCORE_HORIZONS, error_scales, refit_jointly, split_masks
    from ev3bike.lab.predict import predict
    from ev3bike.physics.effects import EFFECTS
    log = read_log(nominal_ride)
    model = nominal_model().with_effect(EFFECTS["deadzone"](width=0.03)).with_effect(EFFECTS["gain"](gain=0.9))
    fm, tm, _ = split_masks(log)
    base = predict(log, model, sorted(set(SCORE_HORIZONS) | set(FIT_HORIZONS)), plant_starts=PLANT_STARTS)
    sf, st = error_scales(log, base, fm, tm)
    args = (log, model, ["deadzone", "gain"], fm, tm, sf, st)
    scored, fits = refit_jointly(*args, max_passes=1)
    sizes, quick = refit_jointly(*args, max_passes=1, scored=False)
    assert [e.values for e in sizes.effects] == [e.values for e in scored.effects]
    assert all(np.isfinite(fits[n].stderr) and np.isnan(quick[n].stderr) for n in fits)
    assert sizes.effects[0].values != model.effects[0].values          # the refit moved the dead zone
    with pytest.raises(ValueError):
        refit_jointly(*args, scored=False)
