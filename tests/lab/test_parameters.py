"""Issue 11: a wrong parameter of the bike file is a candidate beside the effects.

The simulated bike rides with a modified bike file (``--params``) through the real runtime;
the lab sees the log and the nominal ``lego`` model only. Rides are 40 s with the tests'
0.1-duty PRBS dither; where that ride cannot decide (the effect of the parameter on the
k-step errors is near the sensors' noise, or another parameter moves them alike), the test
checks that the lab says so and rides what its advice says.
"""
import re

import numpy as np
import pytest
import yaml

from ev3bike.lab.add import bike_file_path, fit_and_add, write_model
from ev3bike.lab.diagnose import diagnose
from ev3bike.logs import read_log
from ev3bike.physics.corrections import BETA_IDENTIFICATION_FACTOR, PARAMETERS, corrected_params, write_bike_file
from ev3bike.physics.model import load_model, nominal_model
from ev3bike.physics.params import load_params
from ev3bike.physics.statespace import state_space
from ev3bike.testing import rides as ridegen

AMPLITUDE = 0.1


def test_a_correction_scales_the_file_value_and_nothing_else():
    p = load_params("lego")
    for name, par in PARAMETERS.items():
        q = corrected_params(p, {name: 1.2})
        assert par.file_value(q.raw) == pytest.approx(1.2 * par.file_value(p.raw)), name
        others = [o for o in PARAMETERS.values() if o is not par and o.path[:2] != par.path[:2]]
        for o in others:
            assert o.file_value(q.raw) == o.file_value(p.raw), (name, o.name)
        assert par.file_value(p.raw) == par.file_value(load_params("lego").raw)    # the input untouched


def test_the_inertia_correction_scales_the_tensor_and_the_motor_ones_the_plant():
    p = load_params("lego")
    q = corrected_params(p, {"inertia": 1.5})
    assert np.allclose(q.bodies["rear_frame"].inertia, 1.5 * p.bodies["rear_frame"].inertia)
    assert q.bodies["rear_frame"].mass == p.bodies["rear_frame"].mass
    b = corrected_params(p, {"beta": 2.0})
    assert b.motor.beta == pytest.approx(2 * p.motor.beta)
    assert not np.allclose(state_space(b, 0.5).A, state_space(p, 0.5).A)
    k = corrected_params(p, {"k": 0.5})
    assert np.allclose(state_space(k, 0.5).B, 0.5 * state_space(p, 0.5).B)


def test_a_corrected_bike_file_reads_back_and_designs(tmp_path):
    from ev3bike.design.schedule import design_schedule
    q = corrected_params(load_params("lego"), {"com_height": 1.1, "trail": 0.9})
    path = write_bike_file(q, str(tmp_path / "bike.yaml"), "test")
    r = load_params(path)
    assert r.trail == pytest.approx(0.9 * 0.0237)
    assert r.bodies["rear_frame"].com[2] == pytest.approx(1.1 * -0.1005)
    assert design_schedule(r, speeds=[r.design.design_speed]).designs[0].K.shape[-1] == 4


def _hidden_ride(ride_dir, name, scale, amplitude=AMPLITUDE, duration_s=40.0, seed=3):
    bike = write_bike_file(corrected_params(load_params("lego"), {name: scale}),
                           "%s/bike-%s-%g.yaml" % (ride_dir, name, scale), "hidden %s x%g" % (name, scale))
    return read_log(ridegen.runtime_ride(ride_dir, (), seed=seed, duration_s=duration_s, amplitude=amplitude,
                                         params=bike))


def _named(d, name):
    """The parameter or its identifiable group is named first."""
    top = d.ranking[0]
    group = {top.name} | set(g for g, _, _ in getattr(top, "group", ()))
    equivalent = PARAMETERS[name].equivalent_effect
    return name in group or top.name == equivalent


# parameter, factor: decided on the tests' 0.1-duty ride. The damping also at the thesis's own
# motor mismatch, the other way round from the test below (a motor slower than its constants:
# damping x2.80, inside the plausible range by its 10 % margin); the lab names beta, not the Coulomb
# friction that takes 72 % off on that ride too
DECIDED = [("beta", 2.5), ("beta", BETA_IDENTIFICATION_FACTOR), ("J", 2.0), ("k", 0.6)]


@pytest.mark.slow
@pytest.mark.parametrize("name,scale", DECIDED, ids=["%s%.3g" % c for c in DECIDED])
def test_wrong_parameter_named_recovered_and_error_falls(ride_dir, name, scale):
    log = _hidden_ride(ride_dir, name, scale)
    d = diagnose(log, nominal_model())
    assert _named(d, name), d.summary()
    assert d.best is d.ranking[0], d.summary()
    assert d.best.value == pytest.approx(scale, rel=0.25), d.summary()
    new, f = fit_and_add(log, nominal_model(), name)
    assert f.value == pytest.approx(scale, rel=0.25)
    assert f.reduction >= 1.0 / 3.0, f
    if PARAMETERS[name].equivalent_effect is None:
        assert "wrong parameter: %s" % PARAMETERS[name].title in d.verdict, d.verdict
        assert PARAMETERS[name].meaning(scale) in d.verdict


# parameter, factor: the 0.1-duty ride does not decide them; the advice's ride does
ADVISED = [("beta", 0.4), ("com_height", 1.15), ("trail", 0.8)]


@pytest.mark.slow
@pytest.mark.parametrize("name,scale", ADVISED, ids=["%s%g" % c for c in ADVISED])
def test_an_undecided_parameter_gets_a_ride_that_decides_it(ride_dir, name, scale):
    log = _hidden_ride(ride_dir, name, scale)
    d = diagnose(log, nominal_model())
    if d.decided and d.best.name == name and d.best.value == pytest.approx(scale, rel=0.25):
        _, f = fit_and_add(log, nominal_model(), name)
        if f.reduction >= 1.0 / 3.0:
            return                       # this ride decides it after all
    # this ride does not decide: nothing significant, a rival it cannot beat, or less than a third off
    assert d.advice_ride is not None and "python3 -m ev3bike --once" in d.advice, d.summary()
    ride = d.advice_ride
    assert ride["amplitude"] > AMPLITUDE
    log2 = _hidden_ride(ride_dir, name, scale, amplitude=ride["amplitude"], duration_s=ride["seconds"])
    d2 = diagnose(log2, nominal_model())
    assert d2.best is not None and d2.best.name == name, d2.summary()
    assert d2.best.value == pytest.approx(scale, rel=0.25), d2.summary()
    _, f = fit_and_add(log2, nominal_model(), name)
    assert f.reduction >= 1.0 / 3.0, f


@pytest.mark.slow
def test_lab_add_param_writes_the_model_and_a_bike_file(ride_dir, tmp_path):
    from ev3bike.cli import main as ev3bike_main
    log = _hidden_ride(ride_dir, "beta", 2.5)
    out = str(tmp_path / "models" / "beta.yaml")
    status = ev3bike_main(["lab", "add", log.source, "--param", "beta", "--out", out])
    assert status == 0
    m = load_model(out)
    assert m.params.motor.beta == pytest.approx(2.5 * load_params("lego").motor.beta, rel=0.1)
    with open(out) as f:
        data = yaml.safe_load(f)
    assert data["params"] == "beta-bike.yaml" and data["fit"]["beta"]["value"] == pytest.approx(2.5, rel=0.1)
    assert load_params(bike_file_path(out)).motor.beta == m.params.motor.beta
    # the corrected model explains the ride: no finding left
    assert diagnose(log, m).best is None


def test_the_dampings_plausible_range_is_the_thesiss_own_identification_error():
    """Table 2.1 (13.09 rad/s at D = 40 %) against the script's k D / beta (k = 10 x 0.007806 N m,
    beta = 0.006689 N m s/rad): the thesis's own step-response identification is off by 2.80x."""
    from ev3bike.physics.corrections import BETA_IDENTIFICATION_FACTOR, BETA_PLAUSIBLE_MARGIN
    lo, hi = PARAMETERS["beta"].plausible
    p = load_params("lego")
    record = 13.09 / (p.motor.k * 0.4 / p.motor.beta)
    assert BETA_IDENTIFICATION_FACTOR == pytest.approx(record, rel=1e-3) == pytest.approx(2.80, abs=0.01)
    # the record itself lies inside, with the margin for the fit's bias on both sides
    assert lo < 1.0 / record < record < hi == pytest.approx(BETA_PLAUSIBLE_MARGIN * record)
    assert lo == pytest.approx(1.0 / hi)


@pytest.mark.slow
def test_a_damping_as_far_off_as_the_thesiss_is_named_beta(ride_dir):
    """A bike whose steer motor is as much faster than its constants as the thesis's own (Table 2.1's
    13.09 rad/s against the constants' 4.67: damping x1/2.80), on a full-duty ride: the lab names the
    damping, not the lag or delay that a faster motor also looks like. Its fit comes out a few per cent
    under 1/2.80, which is why the plausible range has a margin beyond the record."""
    from ev3bike.physics.corrections import BETA_IDENTIFICATION_FACTOR
    scale = 1.0 / BETA_IDENTIFICATION_FACTOR
    log = _hidden_ride(ride_dir, "beta", scale, amplitude=1.0)
    d = diagnose(log, nominal_model(), parameters=("beta",))
    assert d.best is not None and d.best.name == "beta", d.summary()
    assert d.best.plausible and d.best.value == pytest.approx(scale, rel=0.25), d.summary()


@pytest.mark.slow
def test_a_coulomb_friction_is_told_from_a_damping_by_the_ride_not_by_the_range(ride_dir, monkeypatch):
    """On the tests' 0.1-duty ride a hidden Coulomb friction (0.006 N m) and a steer damping ~3x the
    file's explain the error alike (below its smoothing rate the friction is a damping): there only
    the damping's size, outside what the thesis's identification is off by, leaves the friction named.
    On a full-duty ride the steer turns fast enough for the two to differ, and the friction is named
    with the damping's range opened to 0.1-10x."""
    log = read_log(ridegen.runtime_ride(ride_dir, ("coulomb:torque_nm=0.006",), seed=3, duration_s=40.0,
                                        amplitude=AMPLITUDE))
    d = diagnose(log, nominal_model(), parameters=("beta",))
    beta = [f for f in d.ranking if f.name == "beta"][0]
    assert d.best is not None and d.best.name == "coulomb", d.summary()
    assert beta.value > PARAMETERS["beta"].plausible[1] and not beta.plausible, d.summary()
    assert beta.reduction > d.best.reduction - 0.1, d.summary()          # alike: the range decides here
    monkeypatch.setattr(PARAMETERS["beta"], "plausible", (0.1, 10.0))
    strong = read_log(ridegen.runtime_ride(ride_dir, ("coulomb:torque_nm=0.006",), seed=3, duration_s=40.0,
                                           amplitude=1.0))
    d = diagnose(strong, nominal_model(), parameters=("beta",))
    assert d.best is not None and d.best.name == "coulomb", d.summary()
    assert d.best.value == pytest.approx(0.006, rel=0.25)
    assert "beta" not in [f.name for f in d.rivals], d.summary()
