"""Simulated identification rides for the lab's tests, written as ``ev3bike-log/1`` CSV.

:func:`runtime_ride` rides through the real runtime (``ev3bike.onboard`` state
machine on the fake backend) when it balances (a ride a signal cuts short raises
:class:`RideCut`); :func:`world_ride` drives the simulated bike
(:class:`ev3bike.sim.World`, the one plant with its effects) with the designed
lqrd gain and Kalman predictor directly, as the runtime's run phase does, with a
PRBS dither on the steer command.
"""
import math
import os
import signal

import numpy as np

from ev3bike.logs import write_log
from ev3bike.onboard.log import COLUMNS, row_values
from ev3bike.testing.sweep import STOP_SIGNALS


class RideCut(RuntimeError):
    """The ride :func:`runtime_ride` asked for took a stopping signal (the runtime's graceful stop: the ride
    ends at its next tick, its log closed, the program's status 128 + the signal's number): its log, if any,
    is not the ride asked for. ``signal_name``; ``log_path``, where the cut log went (out of the directory's
    rides, which a later call would hand back), or None."""

    def __init__(self, signal_name, log_path):
        RuntimeError.__init__(self, "the ride took %s and stopped: %s" % (signal_name, log_path or "no log"))
        self.signal_name = signal_name
        self.log_path = log_path


def _prbs(rng, n, period):
    bits = rng.integers(0, 2, size=n // period + 1) * 2 - 1
    return np.repeat(bits, period)[:n]


def world_ride(path, effects=(), seed=1, duration_s=60.0, drive_pct=90, amplitude=0.05,
               period_ticks=5, calibrate_s=1.0, spinup_s=1.5, truth=None):
    """Ride the simulated bike with the thesis's design at its design speed; ``path``, its log.

    ``calibrate_s`` on the kickstand (the gyro offset is the mean of those readings), ``spinup_s``
    driving on it, then the kickstand up and ``duration_s`` of balancing with a PRBS dither of
    ``amplitude`` (duty fraction) held ``period_ticks``. Nothing is ahead of the bike. ``truth``: a
    list that gets the world's :data:`ev3bike.sim.world.Truth` after each tick's step.
    """
    from ev3bike.design.schedule import design_schedule
    from ev3bike.physics import load_params
    from ev3bike.sim import World, WorldConfig

    p = load_params("lego")
    # Nothing ahead: the world's default obstacle (3 m, as a default ``python3 -m ev3bike`` ride's) is
    # reached after ~6 s at 90 % drive, where the bike stalls against it and, at speed 0, falls.
    world = World(p, WorldConfig(obstacle_m=None), effects=list(effects), seed=seed)
    sched = design_schedule(p, speeds=[p.design.design_speed], thesis=True)
    d = sched.designs[0]
    # the brick's own law and predictor (ev3bike.onboard.controller, .estimator) on this design
    from ev3bike.onboard.controller import SteerController
    from ev3bike.onboard.estimator import KalmanPredictor
    from ev3bike.onboard.gains import ScheduleEntry
    entry = ScheduleEntry(speed_mps=d.speed_mps, K=d.K.ravel().tolist(), Ad=d.Ad.tolist(), Bd=d.Bd.ravel().tolist(),
                          L=d.L.tolist(), closed_loop_max_abs_eig=d.closed_loop_max_abs_eig)
    law = SteerController([entry], float("inf"), 1.0, speed_mps=d.speed_mps)
    est = KalmanPredictor([entry], d.C.tolist(), speed_mps=d.speed_mps)
    Ts = 0.01
    rng = np.random.default_rng(seed + 1000)
    n_cal, n_spin, n_run = int(calibrate_s / Ts), int(spinup_s / Ts), int(duration_s / Ts)
    dither = _prbs(rng, n_run, period_ticks) * amplitude
    cols = dict((name, []) for name in COLUMNS)
    x = np.zeros(4)
    offset = 0.0
    cal = []
    last_drive = 0.0
    fell = False
    for k in range(n_cal + n_spin + n_run):
        t = k * Ts
        world.advance_to(t)
        if truth is not None:
            truth.append(world.truth())
        g, s = world.gyro_dps(), world.steer_deg()
        phase = "calibrate" if k < n_cal else "run"
        kick_up = 0
        u = exc = 0.0
        steer_pct = 0
        if k < n_cal:
            cal.append(g)
            drive, kick = 0, -20
        else:
            if k == n_cal:
                offset = float(np.mean(cal))
            drive = drive_pct
            kick = -20 if k < n_cal + n_spin else (40 if world.kick_deg() < 30 else 0)
            kick_up = int(k >= n_cal + n_spin and world.kick_deg() >= 15)
            y = np.array([math.radians(s), math.radians(g - offset)])
            if kick_up:
                j = k - n_cal - n_spin
                exc = dither[j]
                u, steer_pct, _ = law.command(est.x, exc, 0)
                x = np.array(est.update(steer_pct / 100.0, float(y[0]), float(y[1])))
            else:
                x = np.array([0.0, y[0], 0.0, 0.0])
                est.x = x.tolist()
            if abs(x[0]) > math.radians(45):
                fell = True
        world.set_duties(steer_pct=steer_pct, drive_pct=drive, kick_pct=kick)
        dd = world.drive_deg()
        vals = dict(tick=k, t_us=int(round(t * 1e6)), phase=phase, gyro_dps=g, steer_deg=s, drive_deg=dd,
                    kick_deg=world.kick_deg(), dist_mm=world.dist_mm(), battery_mv=int(world.battery.voltage_v * 1000),
                    speed_mmps=int(round((dd - last_drive) * math.pi / 180 * p.drive.wheel_radius / Ts * 1000)),
                    steer_pct=steer_pct, drive_pct=drive, kick_pct=kick, u_ppm=int(round(u * 1e6)),
                    exc_ppm=int(round(exc * 1e6)), theta_urad=int(x[0] * 1e6), delta_urad=int(x[1] * 1e6),
                    theta_dot_uradps=int(x[2] * 1e6), delta_dot_uradps=int(x[3] * 1e6), kick_up=kick_up,
                    steer_cut=0, duration_us=0, late_us=0, overruns=0,
                    steer_latency_us=0 if kick_up else -1)     # duties act at the tick's start here
        last_drive = dd
        for name, v in zip(COLUMNS, row_values(vals)):
            cols[name].append(v)
        if fell:
            break
    write_log(path, cols, ["ev3bike-log/1", "backend: world_ride seed=%d" % seed,
                           "end: reason=%s" % ("fall" if fell else "time")])
    return path


def identification_gains(path, duration_s=40.0, drive_pct=None, amplitude=0.05, period_ticks=5, seed=1,
                         gains="thesis"):
    """A shipped gains file (``gains/<gains>.yaml``, default the thesis's) with a PRBS dither and a longer ride."""
    import yaml
    here = os.path.dirname(os.path.abspath(__file__))
    with open(os.path.join(here, "..", "..", "gains", gains + ".yaml")) as f:
        data = yaml.safe_load(f)
    data["excitation"] = ({"kind": "prbs", "amplitude": amplitude, "period_ticks": period_ticks, "seed": seed}
                          if amplitude else {"kind": "none"})
    data["machine"]["time_limit_s"] = float(duration_s)
    if drive_pct is not None:
        data["machine"]["drive_pct"] = int(drive_pct)
    with open(path, "w") as f:
        yaml.safe_dump(data, f)
    return path


def runtime_ride(directory, effects=(), seed=1, duration_s=40.0, drive_pct=None, world=(), amplitude=0.05,
                 truth=None, period_ticks=5, gains="thesis", params=None, hidden=()):
    """Ride the simulated bike through the real runtime (``python3 -m ev3bike`` in-process); the log's path.
    A ride asked for again in the same ``directory`` (every argument the same) is not ridden again: its
    log is returned (but with ``truth``, which needs the ride). A ride that takes SIGINT, SIGTERM, SIGHUP
    or SIGQUIT (the runtime's handlers have it during the ride, so the caller's never see it) raises
    :class:`RideCut`, its log moved to ``cut-<the ride's tag>/`` in ``directory``: never handed back as whole.

    ``gains``: which shipped gains file rides (``thesis`` or ``default``), dithered (:func:`identification_gains`).
    ``params``: the bike file the simulated bike is (``--params``; a wrong parameter hidden from the
    lab, which reads the log and its own model). ``hidden``: effect objects the simulated bike adds
    to ``effects`` that the lab's library does not have (:mod:`ev3bike.testing.hidden_effects`).

    ``truth``: a list that gets ``(t, state)`` at every steer-encoder read: the simulated plant's
    state array with the fork and motor angles counted from the encoder's zero, as the log's steer.
    """
    import glob
    import io
    from ev3bike.onboard.main import main

    os.makedirs(directory, exist_ok=True)
    tag = "%s-s%d-d%s-t%g-a%g%s%s" % ("_".join(e.replace(":", "-").replace("=", "") for e in effects) or "none",
                                      seed, drive_pct, duration_s, amplitude,
                                      "" if period_ticks == 5 else "-p%d" % period_ticks,
                                      "".join("-" + w.replace("=", "") for w in world))
    if gains != "thesis":
        tag += "-g" + gains
    if params is not None:
        import hashlib
        with open(str(params), "rb") as f:
            digest = hashlib.sha256(f.read()).hexdigest()[:10]
        tag += "-%s-%s" % (os.path.splitext(os.path.basename(str(params)))[0], digest)
    if hidden:
        tag += "-" + "_".join(h.spec() for h in hidden).replace(":", "-").replace("=", "").replace(",", "")
    log_dir = os.path.join(directory, "logs-" + tag)
    if truth is None:
        # the same ride again (the tag names every argument that changes it, the bike file by its bytes):
        # the simulated ride is deterministic in them, so the tests that ask for one share its log
        done = sorted(glob.glob(os.path.join(glob.escape(log_dir), "*.csv")))
        if done:
            return done[-1]
    gains = identification_gains(os.path.join(directory, "gains-%s.yaml" % tag), duration_s, drive_pct,
                                 amplitude=amplitude, period_ticks=period_ticks, gains=gains)
    argv = ["--once", "--backend", "fake", "--gains", gains, "--seed", str(seed), "--obstacle-m", "none",
            "--log-dir", log_dir]
    for e in effects:
        argv += ["--effect", e]
    # The simulated bike's own steer latency (sim.config.STEER_LATENCY_S, 2 ms, a brick's): the runtime
    # logs it (steer_latency_us) and the lab takes it as a known delay of every model
    # (lab.predict.logged_latency_s). A ride asks for another with ``world=("steer_latency_s=...",)``.
    for w in world:
        argv += ["--world", w]
    if params is not None:
        argv += ["--params", str(params)]
    out, err = io.StringIO(), io.StringIO()
    factory = None
    if hidden:
        def factory(args, backend):
            from ev3bike.sim import backend as fake
            hw = fake.from_args(args)
            return fake.FakeHardware(params=hw.params, seed=hw.seed, obstacle_m=hw.config.obstacle_m,
                                     effects=tuple(hw.effects) + tuple(hidden), config=hw.config, unplug=hw.unplug)
    if truth is not None:
        def factory(args, backend, make=factory):
            from ev3bike.sim import backend as fake
            hw = make(args, backend) if make else fake.from_args(args)
            read = hw.steer_deg

            def steer_deg():
                w = hw.world
                state = np.array(w.state, dtype=float)
                state[1] -= w.encoder_zero_rad
                if w.plant.play:
                    state[4] -= w.encoder_zero_rad
                value = read()
                truth.append((w.t, state))
                return value
            hw.steer_deg = steer_deg
            return hw
    status = main(argv, hardware_factory=factory, stdin=io.StringIO(), out=out, err=err)
    logs = sorted(glob.glob(os.path.join(glob.escape(log_dir), "*.csv")))      # a tag may hold [ ] (a --world list)
    if isinstance(status, int) and status - 128 in STOP_SIGNALS:
        moved = None
        if logs:
            cut_dir = os.path.join(directory, "cut-" + tag)
            os.makedirs(cut_dir, exist_ok=True)
            moved = os.path.join(cut_dir, os.path.basename(logs[-1]))
            os.replace(logs[-1], moved)
        raise RideCut(signal.Signals(status - 128).name, moved)
    if not logs:
        raise RuntimeError("ride wrote no log (status %s): %s %s" % (status, out.getvalue(), err.getvalue()))
    return logs[-1]
