"""k-step predictions with the brick's own controller and estimator in the loop.

Why: :func:`ev3bike.lab.predict.predict` drives the k-step runs with the
*measured* future duty. In closed loop that duty reacted to the future sensor
noise (``u[t+j] = -K x_brick[t+j|t+j-1]``, and the brick's estimate took in
``y[t+1..t+j-1]``), so the measured-input prediction carries information the
predictor should not have, a bias that for small effects outweighs the effect
(docs/lab.md). Here the future duty is what the brick *would* have commanded
had it read the model's predicted sensors: for every start tick ``t`` the brick's own
controller and estimator (:class:`ev3bike.onboard.controller.SteerController`,
:class:`ev3bike.onboard.estimator.KalmanPredictor`, running the gains file's law from
:mod:`ev3bike.onboard.laws`) are set where the brick had them at ``t`` and stepped on:

    u[t+j]     = the law's command on xb[t+j] and e[t+j] (rounded to the brick's duty)    (j >= 1)
    xb[t+j+1]  = the law's update with u[t+j] and yb[t+j]
    yb[t+j]    = [steer_hat(t+j), gyro_hat_raw(t+j) - gyro_offset]

(``lqr``: ``u = -K x + e``, ``xb+ = Ad xb + Bd u + L (yb - C xb)``; ``lqr_delay`` adds the
previous duties), with the schedule interpolated where the brick had it at the start tick
(:func:`schedule_speed_mps`), ``e`` the logged excitation (``exc_ppm``, a known input),
``xb[t]`` and the duties before ``t`` as logged (they depend on measurements up to ``t - 1``).
The plant is the model's own (the same discrete plant and duty-path effects as
:func:`predict`); the motor cut and the fall stop are not modelled.
"""
import math

import numpy as np

from ev3bike.errors import UserError
from ev3bike.logs import gyro_offset_rps
from ev3bike.physics.effectbase import DutyEffect, of_stage
from ev3bike.lab.predict import (HORIZONS, Prepared, estimate_states, friction_step, rows_times, finish_prediction,
                                 log_plant, segment_starts)

#: ticks of logged duty before a start that the duty-path effects see (lag, delay)
HISTORY_TICKS = 100

_GAINS = {}


def brick_gains(log):
    """The gains file the ride used (header ``# gains: PATH``), the very one: its sha256 must be the header's.

    Kept by content (the hash), so a file edited since the ride is read again, and refused:
    replaying other gains than the brick ran would blame the model for the difference.
    """
    from ev3bike.onboard.gains import load_gains
    path = log.meta.get("gains")
    if not path:
        raise UserError("%s: no '# gains:' header line: the closed-loop prediction needs the "
                        "brick's gains file" % log.source)
    gains = load_gains(path)
    ridden = log.meta.get("gains_sha256")
    if ridden and gains.sha256 != ridden:
        raise UserError("%s: the gains file %s has changed since the ride (sha256 %s..., the ride's %s...): "
                        "the closed-loop prediction needs the gains the brick ran"
                        % (log.source, path, gains.sha256[:12], ridden[:12]))
    return _GAINS.setdefault(gains.sha256, gains)


def brick_laws(gains, speeds_mps, states, duties, applied=None, latencies_s=None):
    """The brick's controller and estimator, one pair per start: ``[(SteerController, KalmanPredictor)]``.

    Start ``n`` has the schedule at ``speeds_mps[n]``, the estimate ``states[n]`` (x[t|t-1]) and
    the duties applied before it ``duties[n]`` (u[t-1] first, as many as the law keeps, see
    :func:`past_duties`). ``applied[n]``, if given, is the duty of tick t itself, already
    written (the logged one): the controller's next command goes on from it, the estimator
    still has to take it in (its ``update``). With the gains file's compensations (dead zone,
    friction) the controller writes the compensated duty and keeps the law's own in ``u_model``,
    which is what the law's state and the estimator take (as on the brick), so ``duties`` and
    ``applied`` are then the law's duties (:func:`law_duties`). ``latencies_s[n]``, for a law
    scheduled on the measured latency, is the latency start ``n``'s law used (:func:`schedule_latency_s`;
    None: the law's default). The steer cut is not modelled: the commands are given a straight fork.
    """
    from ev3bike.onboard.controller import SteerController
    from ev3bike.onboard.estimator import KalmanPredictor
    pairs = []
    cutoff = gains.machine.steer_cutoff_deg
    speeds = np.asarray(speeds_mps, dtype=float).tolist()
    duties = np.asarray(duties, dtype=float).tolist()
    applied = [None] * len(speeds) if applied is None else np.asarray(applied, dtype=float).tolist()
    latencies = [None] * len(speeds) if latencies_s is None else [float(d) for d in latencies_s]
    for v, x, past, u, d in zip(speeds, np.asarray(states, dtype=float).tolist(), duties, applied, latencies):
        ctl = SteerController(gains.schedule, cutoff, 1.0, speed_mps=v, compensation=gains.controller,
                              output_matrix=gains.output_matrix, latency_s=d)
        est = KalmanPredictor(gains.schedule, gains.output_matrix, speed_mps=v, latency_s=d)
        if u is None:
            ctl.reset(past[0], past[1:])
        else:
            ctl.reset(u, past[:-1])
        est.reset(past[0], past[1:])
        est.x = x
        pairs.append((ctl, est))
    return pairs


def law_duties(log, gains):
    """The duty the brick's law and estimator took at each tick, as a fraction.

    The written duty (``steer_pct / 100``), or with compensations in the gains file the law's own
    before them: ``round(100 u)`` of the logged command (``u_ppm``; 0 while cut), as
    :class:`ev3bike.onboard.controller.SteerController` keeps it in ``u_model``. ``u_ppm`` is
    truncated to 1 ppm, so a command within 1e-4 of a rounding edge may round the other way.
    """
    from ev3bike.onboard.controller import compensates, duty_pct
    if not compensates(gains.controller):
        return log.u
    pct = np.array([duty_pct(u) for u in log.u_cmd.tolist()], dtype=float)    # the brick's rounding
    return np.where(log["steer_cut"] != 0, 0.0, pct) * 0.01


def past_duties(gains):
    """How many applied duties the gains file's law keeps in its state (1 at least: ``u[t-1]``)."""
    from ev3bike.onboard.laws import law_of
    return max(1, law_of(gains.schedule).past_duties(gains.schedule[0]))


def schedule_speed_mps(log):
    """The speed the brick's schedule was interpolated at, tick by tick.

    The runtime re-forms its matrices only when the measured speed moved by
    ``SCHEDULE_STEP_MMPS`` from the one in use (the brick's own rule,
    :meth:`ev3bike.onboard.speedmeter.SpeedMeter.follow`, runs here on the logged speed),
    and only after the tick's steer write: a speed read at tick ``i`` (logged in
    that tick's ``speed_mmps``) is the schedule's from tick ``i + 1`` on. Before
    the first read the schedule stands at 0 m/s, as the runtime starts it.
    """
    from ev3bike.onboard.speedmeter import SpeedMeter

    def make():
        out = np.empty(len(log))
        meter = SpeedMeter(wheel_radius_m=1.0)   # only its step rule (follow) runs here
        for i, mmps in enumerate(log["speed_mmps"].tolist()):
            used = meter.schedule_mmps
            out[i] = 0.0 if used is None else used * 0.001
            meter.follow(mmps)
        return out
    return log.derived("schedule_speed_mps", make)


def latency_rule(gains):
    """The brick's rule for the measured steer latency of ``gains``' law, or None for a law not scheduled on it:
    ``rule(latency_us, ticks)``, the latency (s) the law uses at each of ``ticks`` whose drive slots' writes took
    ``latency_us`` (-1: no write; :func:`ev3bike.onboard.laws.lqr_current_by_latency.used_latencies_s` with the
    file's ``machine.slow_read_every`` and the loop's drive slot). A log's (:func:`schedule_latency_s`) and a
    replay's (:func:`ev3bike.lab.replay.replay_latency_s`)."""
    from ev3bike.onboard.laws import law_of
    from ev3bike.onboard.loop import SLOT_DRIVE
    law = law_of(gains.schedule)
    if getattr(law, "MeasuredLatency", None) is None:
        return None

    def rule(latency_us, ticks):
        return law.used_latencies_s(gains.schedule, latency_us, ticks, gains.machine.slow_read_every, SLOT_DRIVE)
    return rule


def schedule_latency_s(log, gains):
    """The measured steer latency (s) the brick's law used, tick by tick, or None for a law not scheduled on it.

    The brick's own rule (:func:`latency_rule`) on the log's ``steer_latency_us`` column: each drive slot's
    latency after its write is a sample, the median of the last samples the law's from the next tick on.
    """
    rule = latency_rule(gains)
    if rule is None:
        return None
    if "steer_latency_us" not in log.columns:
        # the column is not one every log must have (older logs lack it), but this law's replay needs it
        raise UserError("%s: no steer_latency_us column: a ride of %s is replayed at the latency the brick "
                        "measured" % (log.source, gains.controller["kind"]))

    def make():
        return np.array(rule(log["steer_latency_us"].astype(int).tolist(), log["tick"].astype(int).tolist()),
                        dtype=float)
    return log.derived("schedule_latency_s", make)


def brick_offset_rps(log):
    """The gyro offset the brick subtracted (rad/s): its ``# calibration:`` line's ``gyro_offset_dps``,
    else :func:`ev3bike.logs.gyro_offset_rps` (the mean reading over the ``calibrate`` phase)."""
    cal = log.meta.get("calibration", "")
    for word in cal.split():
        if word.startswith("gyro_offset_dps="):
            try:
                return math.radians(float(word.split("=", 1)[1]))
            except ValueError:
                break
    return gyro_offset_rps(log)


def predict_closed_loop(log, model, horizons=HORIZONS, plant=None, stride=1, plant_starts=None):
    """As :func:`ev3bike.lab.predict.predict`, with the brick's controller and estimator in the loop."""
    horizons = tuple(sorted(set(int(k) for k in horizons)))
    plant = plant or log_plant(log, model)
    prep = Prepared(log, model, plant)
    if prep.physics is not None:
        raise UserError("the closed-loop prediction has no form for steer play (backlash) yet")
    gains = brick_gains(log)
    xf = estimate_states(prep, plant)
    N, kmax = prep.n, max(horizons)
    yhat = {k: np.full((N, 2), np.nan) for k in horizons}
    lean = {k: np.full(N, np.nan) for k in horizons}
    starts = [ticks for _, _, ticks in segment_starts(prep, kmax, stride)]
    starts = np.concatenate(starts) if starts else np.zeros(0, dtype=int)
    if len(starts):
        _run(model, prep, plant, log, gains, xf, starts, horizons, yhat, lean)
    return finish_prediction(log, model, horizons, yhat, xf, starts, prep, plant, lean)


def _sensors(prep, plant, X, idx):
    """(steer rad, raw-scale gyro rad/s minus the lab's offset) the model predicts at ticks ``idx``."""
    gyro = rows_times(X, plant.C[1:2])[:, 0]
    if prep.gyro_effects:
        raw = gyro + prep.gyro_offset
        for e in prep.gyro_effects:
            raw = e.gyro_forward(raw, prep.t[idx])
        gyro = raw
    return X[:, 1], gyro


def _run(model, prep, plant, log, gains, xf, s, horizons, yhat, lean):
    kmax = max(horizons)
    xb = np.column_stack([log[c][s] for c in ("theta_urad", "delta_urad", "theta_dot_uradps",
                                               "delta_dot_uradps")]) * 1e-6
    # the duties the brick's law took the h ticks before t, u[t-1] first
    taken = law_duties(log, gains)
    compensated = taken is not log.u
    past = np.column_stack([taken[np.clip(s - 1 - i, 0, None)] for i in range(past_duties(gains))])
    # u[t] is the logged duty: the controller goes on from it, the estimator takes it in at j = 1
    latency = schedule_latency_s(log, gains)
    pairs = brick_laws(gains, schedule_speed_mps(log)[s], xb, past, applied=taken[s],
                       latencies_s=None if latency is None else latency[s])
    exc = log["exc_ppm"] * 1e-6
    duty_effects = of_stage(model.effects, DutyEffect)
    lab_off = gyro_offset_rps(log)
    brick_off = brick_offset_rps(log)
    # the duty history each start's duty-path effects see, filled with the simulated duty as it goes
    W = HISTORY_TICKS
    hist_idx = np.clip(s[:, None] + np.arange(-W, 0)[None, :], 0, None)
    U = np.concatenate([log.u[hist_idx], np.zeros((len(s), kmax))], axis=1)
    battery = log.battery_v[s][:, None]
    X = xf[s]
    Ad, Bd = plant.Ad, plant.Bd
    y_b = np.column_stack([log.steer_rad[s], log.gyro_raw_rps[s] - brick_off])   # measured at t
    late = prep.u_prev is not None
    u_before = prep.u_prev[s] if late else None      # u_eff a tick earlier: it drives for the latency
    for j in range(1, kmax + 1):
        tick = s + (j - 1)
        if j == 1:
            u_app = log.u[s]
            u_law = taken[s]
            u_eff = prep.u_eff[s]
        else:
            e = exc[tick].tolist()
            # the brick's command (its law, rounded to the int duty, compensated) on its own estimate
            # ... with this tick's readings, as the brick gives them (a current-estimate law uses them)
            ys_b, yg_b = y_b[:, 0].tolist(), y_b[:, 1].tolist()
            u_app = np.array([ctl.command(est.x, e[n], 0, ys_b[n], yg_b[n])[1]
                              for n, (ctl, est) in enumerate(pairs)]) * 0.01
            u_law = np.array([ctl.u_model for ctl, _ in pairs]) if compensated else u_app
            U[:, W + j - 1] = u_app
            u_eff = U[:, :W + j]
            for e in duty_effects:
                u_eff = e.duty_sequence(u_eff, prep.dt, battery)
            u_eff = u_eff[:, -1]
        if j == 1:
            U[:, W] = u_app
        # the brick's estimator takes in this tick's readings and duty
        for (_, est), u, ys, yg in zip(pairs, u_law.tolist(), y_b[:, 0].tolist(), y_b[:, 1].tolist()):
            est.update(u, ys, yg)
        Xn = rows_times(X, Ad) + u_eff[:, None] * Bd
        if prep.torque_effects:
            Xn += friction_step(prep, plant, X, u_eff, u_before if late else None, plant.rate_sd(j - 1))
        if late:
            Xn += u_before[:, None] * plant.Bd_prev
            u_before = u_eff
        X = Xn
        steer, gyro = _sensors(prep, plant, X, s + j)
        if j in yhat:
            yhat[j][s + j, 0] = steer
            yhat[j][s + j, 1] = gyro
            lean[j][s + j] = X[:, 0]
        # what the brick would read at t + j (its own offset removed)
        raw_gyro = gyro + (lab_off if not prep.gyro_effects else 0.0)
        y_b = np.column_stack([steer, raw_gyro - brick_off])
