"""``ev3bike design MODEL.yaml``: the lab's model of a ride into the design and the brick's compensations."""
import io

import numpy as np
import pytest
import yaml

from ev3bike.cli import main
from ev3bike.design.schedule import DesignSettings, design_schedule
from ev3bike.onboard.controller import SteerController
from ev3bike.onboard.gains import load_gains
from ev3bike.physics import load_params

MODEL = """\
format: ev3bike-model/1
name: nominal+gain+delay+deadzone+coulomb+backlash
params: lego
effects:
  - {name: gain, gain: 0.6}
  - {name: delay, delay_s: 0.02}
  - {name: deadzone, width: 0.08}
  - {name: coulomb, torque_nm: 0.005}
  - {name: backlash, width_rad: 0.05}
"""


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    d = tmp_path_factory.mktemp("frommodel")
    model = d / "ride-model.yaml"
    model.write_text(MODEL)
    out = d / "g.yaml"
    import contextlib
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["design", str(model), "--speeds", "0.4,0.531", "--out", str(out)]) == 0
    return out, buf.getvalue()


def test_linear_effects_go_into_the_design_model(designed):
    out, _ = designed
    g = load_gains(str(out))
    p = load_params("lego")
    # the same design by hand: 2 ms brick latency + the model's 20 ms, B scaled by the gain 0.6
    settings = DesignSettings.from_params(p)
    settings.latency_s = p.design.latency_s + 0.02
    plain = design_schedule(p, [0.4, 0.531], settings=settings)
    for entry, d in zip(g.schedule, plain.designs):
        assert len(entry.K_u) == 3                      # 22 ms: u[k-1], u[k-2], u[k-3] in the state
        # Bd_prev is linear in B: the model's is 0.6 times the unit-gain plant's
        np.testing.assert_allclose(np.array(entry.Bd_prev), 0.6 * np.asarray(d.Bd_prev).T, rtol=1e-9, atol=1e-15)
        assert not np.allclose(entry.K, d.K.ravel(), rtol=0.05)      # and the gains answer the weaker motor


def test_nonlinear_effects_become_compensations_and_the_rest_is_named(designed):
    out, printed = designed
    g = load_gains(str(out))
    k = load_params("lego").motor.k
    assert g.controller["kind"] == "lqr_delay"
    assert g.controller["deadzone"] == 0.08
    assert g.controller["friction_duty"] == pytest.approx(0.005 / k, rel=1e-12)
    assert "backlash: not used" in printed and "dead-zone inverse" in printed
    # 22 ms is more than a tick: the law on the prediction, which carries past duties, and the summary says why
    assert "the law on the prediction (lqr_delay" in printed and "a tick or more" in printed
    assert 'lab_model: "' in out.read_text()


def test_brick_adds_the_compensations_and_feeds_the_predictor_the_law_s_duty(designed):
    out, _ = designed
    g = load_gains(str(out))
    plain = SteerController(g.schedule, 200, 1.0, speed_mps=0.5)
    comp = SteerController(g.schedule, 200, 1.0, speed_mps=0.5, compensation=g.controller)
    fed = []
    update = comp.feeding(lambda u, a, b: fed.append(u))
    fd = g.controller["friction_duty"]
    for x in ([0.01, 0.0, 0.05, 0.2], [-0.004, 0.01, -0.02, -0.01], [0.0, 0.0, 0.0, 0.0]):
        u0, pct0, _ = plain.command(x, 0.0, 0)
        u1, pct1, cut = comp.command(x, 0.0, 0)
        assert u1 == u0 and not cut                     # the law is the same
        r = max(-1.0, min(1.0, x[3] / 0.05))
        expect = pct0 * 0.01 + (0.08 if pct0 > 0 else (-0.08 if pct0 < 0 else 0.0)) + fd * r
        assert pct1 == int(np.floor(100 * expect + 0.5))
        update(pct1 * 0.01, 0.0, 0.0)
        assert fed[-1] == pct0 * 0.01                  # the predictor sees the law's duty


def test_unknown_compensation_key_is_refused(tmp_path, designed):
    out, _ = designed
    doc = yaml.safe_load(out.read_text())
    doc["controller"]["backlash"] = 0.05
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(doc))
    from ev3bike.errors import ConfigError
    with pytest.raises(ConfigError, match="controller.backlash"):
        load_gains(str(bad))


def test_a_ride_on_the_compensated_gains_writes_the_law_plus_the_dead_zone(designed, tmp_path):
    """Through the runtime on the simulated bike (with the dead zone hidden in it): the logged duty is the
    law's (u_ppm) rounded plus 8 % and the friction's share, never inside the dead zone once steering."""
    import csv
    import glob
    from ev3bike.onboard.main import main as ride
    out, _ = designed
    doc = yaml.safe_load(out.read_text())
    doc["machine"]["time_limit_s"] = 6.0
    gains = tmp_path / "ride.yaml"
    gains.write_text(yaml.safe_dump(doc))
    status = ride(["--once", "--backend", "fake", "--gains", str(gains), "--obstacle-m", "none", "--seed", "3",
                   "--effect", "deadzone:width=0.08", "--log-dir", str(tmp_path / "logs")],
                  stdin=io.StringIO(), out=io.StringIO(), err=io.StringIO())
    assert status == 0
    log = glob.glob(str(tmp_path / "logs" / "*.csv"))[0]
    rows = [r for r in csv.DictReader(line for line in open(log) if not line.startswith("#"))
            if r["phase"] == "run" and r["kick_up"] == "1" and r["steer_cut"] == "0"]
    assert len(rows) > 100
    fd = doc["controller"]["friction_duty"]
    worst, steered = 0, 0
    for r in rows:
        law_pct = int(np.floor(int(r["u_ppm"]) / 1e4 + 0.5))        # the law's duty as the brick rounds it
        dz = 0.08 if law_pct > 0 else (-0.08 if law_pct < 0 else 0.0)
        ff = fd * max(-1.0, min(1.0, int(r["delta_dot_uradps"]) * 1e-6 / 0.05))
        expect = np.clip(100 * (law_pct * 0.01 + dz + ff), -100, 100)
        worst = max(worst, abs(int(r["steer_pct"]) - expect))
        steered += law_pct != 0
    assert steered > 50 and worst <= 1.0     # the log's u and state are truncated to ppm / urad


def test_a_design_the_brick_would_refuse_is_not_written(tmp_path, capsys):
    """A Coulomb friction of 0.05 N m needs a feed-forward of 0.64 of the duty (k = 0.078 N m): beyond
    the 0.5 the brick's loader accepts, so the design refuses in one line and writes nothing."""
    from ev3bike.cli import main
    model = tmp_path / "coulomb.yaml"
    model.write_text("format: ev3bike-model/1\nparams: lego\neffects:\n- {name: coulomb, torque_nm: 0.05}\n")
    out = tmp_path / "gains.yaml"
    assert main(["design", str(model), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "brick would refuse" in err[0] and "controller.friction_duty" in err[0]
    assert not out.exists()


def test_a_model_within_the_tick_gets_the_default_law(tmp_path, capsys):
    """A model whose delay keeps the latency within the tick (gain 0.6, delay 0.005 s: 7 ms) is designed with
    the default law, the current estimate (lqr_current), for B scaled by 0.6 and the 7-ms latency; asking for
    the current estimate with a model of 22 ms is refused in one line."""
    model = tmp_path / "m.yaml"
    model.write_text("format: ev3bike-model/1\nparams: lego\neffects:\n- {name: gain, gain: 0.6}\n"
                     "- {name: delay, delay_s: 0.005}\n")
    out = tmp_path / "g.yaml"
    assert main(["design", str(model), "--speeds", "0.531", "--out", str(out)]) == 0
    capsys.readouterr()
    g = load_gains(str(out))
    assert g.controller["kind"] == "lqr_current"
    p = load_params("lego")
    settings = DesignSettings.from_params(p, current=True)
    settings.latency_s = p.design.latency_s + 0.005
    import dataclasses
    from ev3bike.physics import state_space
    # the model's motor written out here: B times 0.6 (the design's own scaling is the thing tested)
    weaker = lambda q, v: dataclasses.replace(state_space(q, v), B=0.6 * np.asarray(state_space(q, v).B))  # noqa: E731
    want = design_schedule(p, [0.531], settings=settings, state_space=weaker)
    np.testing.assert_allclose(g.schedule[0].K, want.designs[0].K.ravel(), rtol=1e-12)
    np.testing.assert_allclose(g.schedule[0].M, want.designs[0].M, rtol=1e-12, atol=1e-15)
    long = tmp_path / "long.yaml"
    long.write_text(MODEL)
    assert main(["design", str(long), "--speeds", "0.531", "--current-estimate", "--out", str(tmp_path / "x.yaml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--current-estimate" in err[0] and "a tick or more" in err[0]
    assert not (tmp_path / "x.yaml").exists()
