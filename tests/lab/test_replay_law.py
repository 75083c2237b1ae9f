"""The replays (the lab's null rides) run the brick's own law: the gains file's kind and compensations.

The replays used to run their own copy of the thesis's law
(``u = -K x + e``, ``xb+ = Ad xb + Bd u + L (y - C xb)``), which on a ``gains/delay.yaml`` ride
(``controller.kind: lqr_delay``) dropped ``-K_u u[k-1]`` and ``Bd_prev u[k-1]``: RMS 1.13 % duty off
the brick's command. Here the replay's controller and estimator (:func:`ev3bike.lab.replay.replay_laws`)
are fed what the brick logged and must give the command the brick wrote.
"""
import copy
import os

import numpy as np
import pytest

from ev3bike.errors import UserError
from ev3bike.lab.closedloop import brick_offset_rps, schedule_speed_mps
from ev3bike.logs import read_log
from ev3bike.lab.replay import replay_gains, replay_latency_s, replay_laws
from ev3bike.onboard.laws import lqr_delay
from ev3bike.physics.model import nominal_model
from ev3bike.testing import rides as ridegen

STATE = ("theta_urad", "delta_urad", "theta_dot_uradps", "delta_dot_uradps")


@pytest.fixture(scope="module")
def default_log(ride_dir):
    """A short ride on the shipped gains/delay.yaml (lqr_delay, the default until 2026-12-21), through the
    real runtime (the current-estimate law's replay: tests/lab/test_closedloop.py)."""
    return read_log(ridegen.runtime_ride(ride_dir, (), seed=21, duration_s=5.0, gains="delay"))


def _free_ticks(log):
    a, b = log.segments()[0]
    return np.arange(a + 1, b - 1)


def _law(log):
    model = nominal_model()
    gains = replay_gains(log, model, model.speed_mps)
    (pair,), _ = replay_laws(gains, 0.0, 1, 0.0)         # writes at 0 ms: a by-latency file's lowest sheet
    return gains, pair


def test_the_replays_ride_the_logs_own_law_kind(default_log):
    gains, (ctl, est) = _law(default_log)
    assert gains.sha256 == default_log.meta["gains_sha256"]
    assert ctl.law is lqr_delay and est.law is lqr_delay


def test_the_replays_law_on_the_logged_states_gives_the_logged_command(default_log):
    """Per tick: the logged estimate x[k|k-1], the brick's schedule speed and the replay law's own
    previous duty give the logged command (``u_ppm``) and duty (``steer_pct``)."""
    log = default_log
    s = _free_ticks(log)
    _, (ctl, _) = _law(log)
    speed = schedule_speed_mps(log)
    x = np.column_stack([log[c] for c in STATE]) * 1e-6
    exc = log["exc_ppm"] * 1e-6
    ctl.reset(float(log.u[s[0] - 1]))
    got = np.zeros((len(s), 2))
    for n, i in enumerate(s.tolist()):
        ctl.set_speed(float(speed[i]))
        u, pct, _ = ctl.command(x[i].tolist(), float(exc[i]), 0)
        got[n] = u, pct
    # the log holds u in ppm and the state in urad (truncated): a few 1e-5 of duty
    assert np.max(np.abs(got[:, 0] - log.u_cmd[s])) < 1e-4
    pct_err = got[:, 1] - log["steer_pct"][s]
    assert np.sqrt(np.mean(pct_err ** 2)) < 0.05          # % duty; the old copy of the law: ~1.1
    assert np.count_nonzero(pct_err) <= 0.01 * len(s)     # a command at a rounding edge, at most


def test_the_replays_law_run_on_the_logged_measurements_tracks_the_brick(default_log):
    """The replay's controller and estimator closed on the brick's own readings from the first free
    tick (as a replay runs them on its simulated readings) write the brick's duties."""
    log = default_log
    s = _free_ticks(log)
    _, (ctl, est) = _law(log)
    speed = schedule_speed_mps(log)
    exc = log["exc_ppm"] * 1e-6
    off = brick_offset_rps(log)
    i0 = int(s[0])
    ctl.reset(float(log.u[i0 - 1]))
    est.reset(float(log.u[i0 - 1]))
    est.x = [log[c][i0] * 1e-6 for c in STATE]
    pct = np.zeros(len(s))
    for n, i in enumerate(s.tolist()):
        ctl.set_speed(float(speed[i]))
        est.set_speed(float(speed[i]))
        pct[n] = ctl.command(est.x, float(exc[i]), 0)[1]
        est.update(pct[n] * 0.01, float(log.steer_rad[i]), float(log.gyro_raw_rps[i] - off))
    rms = np.sqrt(np.mean((pct - log["steer_pct"][s]) ** 2))
    assert np.std(log["steer_pct"][s]) > 1.0      # the ride commands something to compare
    assert rms < 0.1                              # % duty (1.13 with the replays' own copy of the law)


def test_a_gains_file_changed_since_the_ride_is_refused_not_replaced(default_log):
    log = copy.copy(default_log)
    log.meta = dict(default_log.meta, gains_sha256="0" * 64)
    with pytest.raises(UserError, match="has changed since the ride"):
        replay_gains(log, nominal_model(), 0.5)
    log.meta = dict(default_log.meta, gains=default_log.meta["gains"] + ".gone")
    with pytest.raises(UserError):
        replay_gains(log, nominal_model(), 0.5)


def test_without_a_gains_header_the_replays_ride_the_models_design(default_log):
    log = copy.copy(default_log)
    log.meta = {k: v for k, v in default_log.meta.items() if k not in ("gains", "gains_sha256")}
    gains = replay_gains(log, nominal_model(), 0.5)
    assert [e.speed_mps for e in gains.schedule] == [0.5]


GAINS_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "gains")


def _by_latency_file():
    """The shipped default, the design tool's ``controller.kind: lqr_current_by_latency`` file: its 2-ms sheet
    the tuned law, its 9-ms sheet the Riccati one."""
    import yaml
    path = os.path.join(GAINS_DIR, "default.yaml")
    with open(path) as f:
        doc = yaml.safe_load(f)
    assert doc["controller"]["kind"] == "lqr_current_by_latency"
    assert sorted(set(e["latency_s"] for e in doc["schedule"])) == [0.002, 0.009]
    return path


def test_a_law_scheduled_on_the_latency_replays_at_the_latency_the_brick_measured(tmp_path):
    """The shipped latency-scheduled file (sheets at 2 and 9 ms) ridden on a bike whose writes take 9 ms: the
    replay's law is at the latency the brick's log says its law settled on (9 ms, not the file's lowest), and
    on the logged states it gives the logged command at every tick after that."""
    import glob
    import io
    from ev3bike.lab.closedloop import schedule_latency_s
    from ev3bike.lab.predict import logged_latency_s
    from ev3bike.onboard.main import main
    gains_path = _by_latency_file()
    status = main(["--once", "--backend", "fake", "--gains", gains_path, "--seed", "21", "--obstacle-m", "none",
                   "--time-limit", "6", "--log-dir", str(tmp_path / "logs"), "--world", "steer_latency_s=0.009"],
                  stdin=io.StringIO(), out=io.StringIO(), err=io.StringIO())
    assert status == 0
    log = read_log(glob.glob(os.path.join(str(tmp_path / "logs"), "*.csv"))[0])
    model = nominal_model()
    gains = replay_gains(log, model, model.speed_mps)
    used = schedule_latency_s(log, gains)
    assert used[-1] == pytest.approx(0.009)
    assert replay_latency_s(gains, logged_latency_s(log)) == pytest.approx(used[-1])
    (pair,), _ = replay_laws(gains, 0.0, 1, logged_latency_s(log))
    (lowest,), _ = replay_laws(gains, 0.0, 1, 0.0)     # writes at 0 ms: the file's lowest sheet
    s = _free_ticks(log)
    s = s[used[s] == used[-1]]
    assert len(s) > 200
    speed = schedule_speed_mps(log)
    x = np.column_stack([log[c] for c in STATE]) * 1e-6
    exc = log["exc_ppm"] * 1e-6
    # the current-estimate law takes the tick's readings (u = -K (x + M (y - C x)) - K_u u_prev)
    y_steer, y_gyro = log.steer_rad, log.gyro_raw_rps - brick_offset_rps(log)
    got = {}
    for name, (ctl, _) in (("replay", pair), ("lowest", lowest)):
        got[name] = np.zeros(len(s))
        for n, i in enumerate(s.tolist()):
            ctl.reset(float(log.u[i - 1]))
            ctl.set_speed(float(speed[i]), ctl.latency_s)
            got[name][n] = ctl.command(x[i].tolist(), float(exc[i]), 0, float(y_steer[i]), float(y_gyro[i]))[0]
    assert np.max(np.abs(got["replay"] - log.u_cmd[s])) < 1e-4
    assert np.max(np.abs(got["lowest"] - log.u_cmd[s])) > 1e-3       # the 2-ms sheet commands otherwise


def test_a_law_not_scheduled_on_the_latency_has_no_replay_latency(default_log):
    gains = replay_gains(default_log, nominal_model(), 0.5)
    assert replay_latency_s(gains, 0.009) is None
