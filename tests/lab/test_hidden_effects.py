"""Hidden effects in rides through the real runtime are found.

Every ride is ``python3 -m ev3bike --once --backend fake`` (in-process) with a
PRBS dither of 0.1 duty on the steer command (0.05 leaves a gain error of 0.8
below the "error falls by a third" bar), 40 s, seed fixed; the lab sees the
log only; the gyro scale error on a ride with a full-duty dither (below).
Slow: about 10-40 s a ride on this machine.
"""
import numpy as np
import pytest

from ev3bike.testing import rides as ridegen
from ev3bike.lab.add import fit_and_add
from ev3bike.lab.diagnose import MIN_REDUCTION, diagnose
from ev3bike.lab.predict import logged_latency_s
from ev3bike.logs import read_log
from ev3bike.physics.model import nominal_model

AMPLITUDE = 0.1

# effect spec, the parameter's true value, extra ride settings
CASES = [
    ("deadzone:width=0.08", 0.08, {}),
    ("coulomb:torque_nm=0.006", 0.006, {}),
    ("delay:delay_s=0.02", 0.02, {}),
    ("lag:tau_s=0.03", 0.03, {}),
    ("gain:gain=0.8", 0.8, {}),
    ("saturation:limit=0.2", 0.2, {}),
    ("gyro_bias:rate_dps_per_s=0.05", 0.05, {}),
    # steer play: the lab steps the simulator's two-body plant from a Kalman filter over it
    ("backlash:width_rad=0.06", 0.06, {}),
    # a nearly flat pack (its voltage falls ~1 V over the ride): with a steady voltage the battery
    # effect is indistinguishable from a gain error, and the lab rightly prefers the gain
    ("battery:v_ref=9.0", 9.0, {"world": ("battery_drop_v_per_ah=150",)}),
]
IDS = [c[0].split(":")[0] for c in CASES]


@pytest.mark.slow
@pytest.mark.parametrize("spec,true_value,ride", CASES, ids=IDS)
def test_effect_found_recovered_and_error_falls(ride_dir, spec, true_value, ride):
    name = spec.split(":")[0]
    path = ridegen.runtime_ride(ride_dir, (spec,), seed=3, duration_s=40.0, amplitude=AMPLITUDE, **ride)
    log = read_log(path)
    # at the simulated bike's 2-ms steer latency, which the lab takes as known (predict.logged_latency_s):
    # the delay found is a delay beyond it (before, tests/lab/test_worlds.py rode that case apart)
    assert logged_latency_s(log) == pytest.approx(0.002)
    d = diagnose(log, nominal_model())
    assert d.ranking[0].name == name, d.summary()
    assert d.best is not None and d.best.name == name, d.summary()
    assert d.best.value == pytest.approx(true_value, rel=0.25), d.summary()
    new, f = fit_and_add(log, nominal_model(), name)
    assert f.reduction >= 1.0 / 3.0, f


@pytest.mark.slow
def test_speed_dependence_found(ride_dir):
    # the bike rides at drive 55 % (~0.33 m/s, just above the kickstand-up speed); the model is frozen at 0.531 m/s
    path = ridegen.runtime_ride(ride_dir, (), seed=3, duration_s=40.0, drive_pct=55, amplitude=AMPLITUDE)
    log = read_log(path)
    d = diagnose(log, nominal_model())
    assert d.best is not None and d.best.name == "speed", d.summary()
    v = float(np.mean(log.speed_mps[log.free_mask()]))
    assert d.best.value == pytest.approx(v, rel=0.25)
    assert d.best.reduction >= 1.0 / 3.0


# Nominal rides (seeds 11-13 and no dither): tests/lab/test_null.py, which diagnoses each once and
# requires both that nothing is named and that every calibrated verdict passes.


def _perturbed_bike(path, rel):
    """The lego bike file with every float in it times ``1 + rel`` (a model whose arithmetic differs
    from the file's in the last digits only), written to ``path``."""
    import yaml
    from ev3bike.physics.params import load_params

    def walk(x):
        if isinstance(x, dict):
            return {k: walk(v) for k, v in x.items()}
        if isinstance(x, list):
            return [walk(v) for v in x]
        return x * (1.0 + rel) if isinstance(x, float) else x
    with open(path, "w") as f:
        yaml.safe_dump(walk(load_params("lego").raw), f, sort_keys=False)
    return load_params(path)


def _diagnose_in_turn(log, model, stages=3):
    """Diagnose, add the finding, diagnose again, until nothing is found: the diagnoses, and the
    effects' sizes in the model after each finding was added."""
    ds, sizes = [], []
    for _ in range(stages):
        d = diagnose(log, model)
        ds.append(d)
        if d.best is None:
            break
        model, _ = fit_and_add(log, model, d.best.name)
        sizes.append({e.name: e.values[type(e).parameters[0].name] for e in model.effects})
    return ds, sizes


def _einsum_rows_times(X, M):
    return np.einsum("nj,ij->ni", X, M)


@pytest.fixture(scope="module")
def two_effect_chains(ride_dir, tmp_path_factory):
    """The dead zone + gyro drift ride (seed 4) diagnosed in turn three ways whose arithmetic differs in
    rounding only: the lab as it is, ``predict.rows_times`` as einsum's loop instead of one matrix
    product (the 1e-15 difference that flipped this verdict, 62b543d), and a bike file whose every float
    is 1e-12 relatively larger. Each rounding difference redraws the model's replays (their duties and
    readings are quantised), so what agrees here does not hang on which replays were drawn."""
    import ev3bike.lab.predict as predict_module
    specs = ("deadzone:width=0.08", "gyro_bias:rate_dps_per_s=0.05")
    log = read_log(ridegen.runtime_ride(ride_dir, specs, seed=4, duration_s=40.0, amplitude=AMPLITUDE))
    chains = {"as it is": _diagnose_in_turn(read_log(log.source), nominal_model())}
    mp = pytest.MonkeyPatch()
    try:
        mp.setattr(predict_module, "rows_times", _einsum_rows_times)
        chains["einsum"] = _diagnose_in_turn(read_log(log.source), nominal_model())
    finally:
        mp.undo()
    bike = _perturbed_bike(str(tmp_path_factory.mktemp("perturbed") / "lego.yaml"), 1e-12)
    chains["floats x(1 + 1e-12)"] = _diagnose_in_turn(read_log(log.source), nominal_model(bike))
    return chains


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["as it is", "einsum", "floats x(1 + 1e-12)"])
def test_two_effects_found_one_after_the_other(two_effect_chains, arm):
    ds, sizes = two_effect_chains[arm]
    found = [d.best.name if d.best is not None else None for d in ds]
    assert len(found) == 3 and set(found[:2]) == {"deadzone", "gyro_bias"}, [d.summary() for d in ds]
    assert found[2] is None, ds[-1].summary()
    # refitted together to convergence (diagnose.refit_jointly), both sizes come back as a single
    # effect's do (within 25 %); one pass of refits left them at 0.073 and 0.040, "unexplained" after
    assert sizes[-1]["deadzone"] == pytest.approx(0.08, rel=0.25)
    assert sizes[-1]["gyro_bias"] == pytest.approx(0.05, rel=0.25)


@pytest.mark.slow
def test_two_effect_verdicts_do_not_hang_on_rounding(two_effect_chains):
    # at every stage the same finding, and every candidate's fitted size within the larger of the two
    # standard errors stated for it (a candidate whose cost is flat, with no finite standard error,
    # states no size); the effects' sizes in the model after each finding within the standard errors
    # stated when each was found
    ref_ds, ref_sizes = two_effect_chains["as it is"]
    for arm, (ds, sizes) in two_effect_chains.items():
        assert [d.best and d.best.name for d in ds] == [d.best and d.best.name for d in ref_ds], \
            (arm, [d.summary() for d in ds])
        for d, rd in zip(ds, ref_ds):
            for f in d.ranking:
                (g,) = [x for x in rd.ranking if x.name == f.name]
                se = max(f.stderr, g.stderr)
                if np.isfinite(se):
                    assert abs(f.value - g.value) <= se, (arm, f, g)
        stated = {d.best.name: max(d.best.stderr, rd.best.stderr) for d, rd in zip(ds, ref_ds) if d.best}
        for s, rs in zip(sizes, ref_sizes):
            for name in s:
                assert abs(s[name] - rs[name]) <= stated[name], (arm, name, s, rs)


# A gyro scale error acts on the gyro reading only, in proportion to the lean rate, and on the
# 0.1-dither ride the balanced bike's lean rate is 1.9 deg/s RMS against the gyro's 0.5 deg/s of
# noise (with its 1 deg/s quantisation): there the lab fits it (1.093 +- 0.010) but cannot name it
# (held-out k-step error +7 %). Its identification ride dithers the steer with the full duty
# (lean rate ~9 deg/s RMS, steer ~15 deg RMS; docs/lab.md, "A gyro scale error").
STRONG = 1.0


@pytest.fixture(scope="module")
def gyro_scale_ride(ride_dir):
    return read_log(ridegen.runtime_ride(ride_dir, ("gyro_scale:scale=1.1",), seed=3, duration_s=40.0,
                                         amplitude=STRONG))


@pytest.mark.slow
def test_gyro_scale_found_on_a_strong_identification_ride(gyro_scale_ride):
    d = diagnose(gyro_scale_ride, nominal_model())
    assert d.ranking[0].name == "gyro_scale", d.summary()
    assert d.best is not None and d.best.name == "gyro_scale", d.summary()
    assert d.best.value == pytest.approx(1.1, rel=0.25), d.summary()
    _, f = fit_and_add(gyro_scale_ride, nominal_model(), "gyro_scale")
    assert f.reduction >= MIN_REDUCTION, f


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "near the noise: predicted from the true state (errors e independent of the gyro prediction p) "
    "the scale s cuts the gyro channel's MSE to e^2 / (e^2 + (s-1)^2 p^2), so a third off the "
    "two-channel mean needs (s-1) rms(p) >= sqrt(2) rms(e): 23-30 deg/s of lean rate RMS for s = 1.1, "
    "against ~9 here; held-out -25 %"))
def test_gyro_scale_error_falls_by_a_third(gyro_scale_ride):
    _, f = fit_and_add(gyro_scale_ride, nominal_model(), "gyro_scale")
    assert f.reduction >= 1.0 / 3.0, f


@pytest.mark.slow
def test_no_false_alarm_on_a_nominal_strong_ride(ride_dir):
    path = ridegen.runtime_ride(ride_dir, (), seed=11, duration_s=40.0, amplitude=STRONG)
    d = diagnose(read_log(path), nominal_model())
    assert d.best is None, d.summary()


@pytest.mark.slow
def test_steer_play_and_gyro_drift_found_one_after_the_other(ride_dir):
    # the play filter with a gyro effect in the model: the readings it filters are corrected first
    specs = ("backlash:width_rad=0.06", "gyro_bias:rate_dps_per_s=0.05")
    log = read_log(ridegen.runtime_ride(ride_dir, specs, seed=4, duration_s=40.0, amplitude=AMPLITUDE))
    found = []
    model = nominal_model()
    for _ in range(2):
        d = diagnose(log, model)
        assert d.best is not None and d.best.name not in found, d.summary()
        found.append(d.best.name)
        model, _ = fit_and_add(log, model, d.best.name)
    assert sorted(found) == ["backlash", "gyro_bias"]
    (play,) = [e for e in model.effects if e.name == "backlash"]
    assert play.width_rad == pytest.approx(0.06, rel=0.25)
    assert diagnose(log, model).best is None
