"""The closed-loop k-step predictor: the brick's controller and estimator replayed on real runtime logs.

The replay runs the brick's own law (``ev3bike.onboard.laws`` through SteerController and
KalmanPredictor, :func:`ev3bike.lab.closedloop.brick_laws`); these tests check that, set where
the brick was at a tick (schedule speed, logged estimate, logged past duties), it gives the
command and the next estimate the brick logged.
"""
import numpy as np
import pytest

from ev3bike.testing import rides as ridegen
from ev3bike.lab.closedloop import (brick_offset_rps, brick_gains, brick_laws, law_duties, past_duties,
                                    predict_closed_loop, schedule_latency_s, schedule_speed_mps)
from ev3bike.lab.diagnose import SCORE_HORIZONS, ErrorScale, split_masks
from ev3bike.logs import read_log
from ev3bike.onboard.laws import law_of
from ev3bike.physics.model import nominal_model
from ev3bike.lab.predict import predict
from ev3bike.physics.effects import make_effect

STATE = ("theta_urad", "delta_urad", "theta_dot_uradps", "delta_dot_uradps")


def _free_ticks(log):
    a, b = log.segments()[0]
    return np.arange(a + 1, b - 1)


def _replay(log, s, duties=None):
    """The brick's law at ticks ``s`` as it stood there: schedule, logged estimate, logged past duties (and,
    for a law scheduled on the measured steer latency, the latency it used, from the log)."""
    g = brick_gains(log)
    xb = np.column_stack([log[c][s] for c in STATE]) * 1e-6
    if duties is None:
        duties = np.column_stack([log.u[s - 1 - i] for i in range(past_duties(g))])
    latency = schedule_latency_s(log, g)
    return brick_laws(g, schedule_speed_mps(log)[s], xb, duties, latencies_s=None if latency is None else latency[s])


def _commands(log, s, pairs):
    exc = (log["exc_ppm"][s] * 1e-6).tolist()
    return np.array([ctl.command(est.x, e, 0)[0] for (ctl, est), e in zip(pairs, exc)])


def _next_states(log, s, pairs):
    yb = np.column_stack([log.steer_rad[s], log.gyro_raw_rps[s] - brick_offset_rps(log)])
    return np.array([est.update(u, ys, yg) for (_, est), u, (ys, yg) in zip(pairs, log.u[s].tolist(), yb.tolist())])


def _logged_next(log, s):
    return np.column_stack([log[c][s + 1] for c in STATE]) * 1e-6


def test_replayed_controller_gives_the_logged_command(nominal_ride):
    log = read_log(nominal_ride)
    s = _free_ticks(log)
    assert brick_gains(log).controller["kind"] == "lqr"
    u = _commands(log, s, _replay(log, s))
    # the log holds u in ppm and the state in urad (truncated): a few 1e-5 of duty
    assert np.max(np.abs(u - log.u_cmd[s])) < 1e-4


def test_replayed_estimator_gives_the_logged_next_state(nominal_ride):
    log = read_log(nominal_ride)
    s = _free_ticks(log)
    x_next = _next_states(log, s, _replay(log, s))
    logged = _logged_next(log, s)
    scale = np.std(logged, axis=0)
    err = np.max(np.abs(x_next - logged), axis=0)
    assert np.all(err < 1e-3 * scale + 1e-5)


def test_replayed_delay_law_gives_the_logged_command_and_state(ride_dir):
    """A ride on gains/delay.yaml (controller.kind lqr_delay): the replayed law and predictor
    include the previous duty (u = -K x - K_u u_prev; x+ = ... + Bd_prev u_prev)."""
    log = read_log(ridegen.runtime_ride(ride_dir, (), seed=12, duration_s=15.0, gains="delay"))
    g = brick_gains(log)
    assert g.controller["kind"] == "lqr_delay"
    s = _free_ticks(log)
    assert np.max(np.abs(_commands(log, s, _replay(log, s)) - log.u_cmd[s])) < 1e-4
    # the previous-duty term matters: the same law told the previous duties were 0 misses the log
    without = _commands(log, s, _replay(log, s, duties=np.zeros((len(s), past_duties(g)))))
    assert np.max(np.abs(without - log.u_cmd[s])) > 1e-3
    logged = _logged_next(log, s)
    x_next = _next_states(log, s, _replay(log, s))
    assert np.all(np.max(np.abs(x_next - logged), axis=0) < 1e-3 * np.std(logged, axis=0) + 1e-5)


def test_replayed_current_law_gives_the_logged_command_from_the_ticks_readings(ride_dir):
    """A ride on the default gains (a current-estimate law: lqr_current, or since session 10 lqr_current_by_latency):
    the replayed command takes the tick's readings, as the brick's does (u = -K (x + M (y - C x)) - K_u u_prev);
    without them it misses the log."""
    log = read_log(ridegen.runtime_ride(ride_dir, (), seed=12, duration_s=15.0, gains="default"))
    # lqr_current, or since the default's switch lqr_current scheduled on the measured latency: either takes
    # the tick's readings
    assert law_of(brick_gains(log).schedule).READS_NOW
    s = _free_ticks(log)
    yb = np.column_stack([log.steer_rad[s], log.gyro_raw_rps[s] - brick_offset_rps(log)]).tolist()
    exc = (log["exc_ppm"][s] * 1e-6).tolist()
    pairs = _replay(log, s)
    u = np.array([ctl.command(est.x, e, 0, y[0], y[1])[0] for (ctl, est), e, y in zip(pairs, exc, yb)])
    assert np.max(np.abs(u - log.u_cmd[s])) < 1e-4
    assert np.max(np.abs(_commands(log, s, _replay(log, s)) - log.u_cmd[s])) > 1e-3


def test_one_step_is_the_open_loop_one(nominal_ride):
    # within one step the duty is the logged one: both predictors are the same there
    log = read_log(nominal_ride)
    m = nominal_model()
    a, b = predict(log, m, (1, 5)), predict_closed_loop(log, m, (1, 5))
    ok = ~np.isnan(a.yhat[1][:, 0])
    assert np.count_nonzero(ok) > 3000
    assert np.allclose(a.yhat[1][ok], b.yhat[1][ok], rtol=0, atol=1e-12)
    assert not np.allclose(a.yhat[5][ok], b.yhat[5][ok])


def test_delay_sequence_on_a_batch_is_row_by_row():
    rng = np.random.default_rng(0)
    u = rng.normal(size=(3, 40))
    e = make_effect("delay", delay_s=0.025)
    batch = e.duty_sequence(u, 0.01)
    for row in range(3):
        assert np.array_equal(batch[row], e.duty_sequence(u[row], 0.01))


@pytest.mark.slow
def test_true_gyro_scale_no_longer_scores_worse(ride_dir):
    # docs/lab.md: with measured future duty the true gyro scale raises the held-out k-step error
    # (closed-loop bias); with the brick in the loop it lowers it, if only by a few per cent
    path = ridegen.runtime_ride(ride_dir, ("gyro_scale:scale=1.1",), seed=3, duration_s=40.0, amplitude=0.1)
    log = read_log(path)
    nom = nominal_model()
    true = nom.with_effect(make_effect("gyro_scale", scale=1.1))
    fit, test, _ = split_masks(log)
    errors = {}
    for name, fn in (("open", predict), ("closed", predict_closed_loop)):
        scale = ErrorScale(fn(log, nom, SCORE_HORIZONS), test)
        errors[name] = scale.relative(fn(log, true, SCORE_HORIZONS))
    assert errors["open"] > 1.03, errors
    assert errors["closed"] < 0.995, errors


def _with_gains(log_path, gains_path, out):
    """The same ride's log, its header naming ``gains_path`` (and keeping the ride's own sha256 line)."""
    lines = open(log_path).read().splitlines(True)
    out.write_text("".join("# gains: %s\n" % gains_path if l.startswith("# gains: ") else l for l in lines))
    return str(out)


def test_the_replay_refuses_gains_other_than_the_ride_ran(nominal_ride, tmp_path):
    import yaml
    from ev3bike.errors import UserError
    log = read_log(nominal_ride)
    path = log.meta["gains"]
    doc = yaml.safe_load(open(path))
    doc["schedule"][0]["K"][0] *= 1.01          # edited since the ride
    edited = tmp_path / "edited.yaml"
    edited.write_text(yaml.safe_dump(doc))
    with pytest.raises(UserError, match="has changed since the ride"):
        brick_gains(read_log(_with_gains(nominal_ride, str(edited), tmp_path / "a.csv")))


def test_a_ride_with_compensations_is_replayed_with_them(tmp_path):
    """Gains with a dead-zone compensation: the brick writes the law's duty plus the compensation and
    its law and estimator take the law's own (u_model); the replay does the same, from the log."""
    import io
    import yaml
    from ev3bike.onboard.main import main
    gains = ridegen.identification_gains(str(tmp_path / "comp.yaml"), duration_s=15.0)
    doc = yaml.safe_load(open(gains))
    doc.setdefault("controller", {"kind": "lqr"})["deadzone"] = 0.05
    open(gains, "w").write(yaml.safe_dump(doc))
    status = main(["--once", "--backend", "fake", "--gains", gains, "--seed", "5", "--obstacle-m", "none",
                   "--world", "steer_latency_s=0", "--effect", "deadzone:width=0.05",
                   "--log-dir", str(tmp_path / "logs")], stdin=io.StringIO(), out=io.StringIO(), err=io.StringIO())
    assert status == 0
    (name,) = [n for n in (tmp_path / "logs").iterdir()]
    log = read_log(str(name))
    g = brick_gains(log)
    assert g.controller["deadzone"] == 0.05
    s = _free_ticks(log)
    taken = law_duties(log, g)
    assert np.mean(np.abs(taken[s] - log.u[s]) > 0.04) > 0.5       # the compensation moved most duties
    duties = np.column_stack([taken[s - 1 - i] for i in range(past_duties(g))])
    pairs = _replay(log, s, duties)
    exc = (log["exc_ppm"][s] * 1e-6).tolist()
    pct = np.array([ctl.command(est.x, e, 0)[1] for (ctl, est), e in zip(pairs, exc)])
    assert np.mean(pct == log.columns["steer_pct"][s]) > 0.99     # rounding edges aside (u_ppm is truncated)
    assert np.max(np.abs(np.array([ctl.u_model for ctl, _ in pairs]) - taken[s])) < 0.0101
    # the estimator took the law's duty, not the written one
    yb = np.column_stack([log.steer_rad[s], log.gyro_raw_rps[s] - brick_offset_rps(log)])
    x_next = np.array([est.update(u, ys, yg) for (_, est), u, (ys, yg) in zip(_replay(log, s, duties), taken[s].tolist(),
                                                                             yb.tolist())])
    logged = _logged_next(log, s)
    assert np.all(np.max(np.abs(x_next - logged), axis=0) < 1e-3 * np.std(logged, axis=0) + 1e-5)
    # and the k-step prediction runs with it; within one step it is the open-loop one
    m = nominal_model()
    a, b = predict(log, m, (1, 5)), predict_closed_loop(log, m, (1, 5))
    ok = ~np.isnan(a.yhat[1][:, 0])
    assert np.count_nonzero(ok) > 500 and np.allclose(a.yhat[1][ok], b.yhat[1][ok], rtol=0, atol=1e-12)


def test_the_replayed_schedule_speeds_are_the_ones_the_brick_took(ride_dir, monkeypatch, schedule_speeds):
    """The lab replays the brick's schedule-step rule (SpeedMeter.follow) on the logged speed: the
    speeds it finds, in order, are those the runtime handed its estimator during the ride."""
    taken = schedule_speeds
    log = read_log(ridegen.runtime_ride(ride_dir, (), seed=13, duration_s=8.0))
    monkeypatch.undo()
    replay = schedule_speed_mps(log).tolist()
    found = [v for i, v in enumerate(replay) if i and v != replay[i - 1]]
    brick = [v for i, v in enumerate(taken) if i and v != taken[i - 1]]
    assert len(found) > 3
    assert found == brick
