"""The current-estimate law on the simulated bike: an experiment, not a law the brick has (docs/design.md, "Session 6").

The brick's laws compute the duty from the prediction ``x[k|k-1]``, made from the previous tick's
readings; the tick gives its new gyro and encoder readings to the predictor only after the duty is
written. The current estimate uses them at once (Franklin, Powell & Workman, *Digital Control of
Dynamic Systems*, the current estimator):

    u[k]   = clip(-K x[k|k] - K_u u[k-1], -1, 1),   x[k|k] = x[k|k-1] + M (y[k] - C x[k|k-1]),
    M      = P C' (C P C' + Rn)^-1

with the design's own ``K, K_u`` (``lqr_delay``, one past duty), its predictor unchanged (``P``, ``Rn``
the design's) and ``M`` designed at each scheduled speed and interpolated in speed like ``K``.

How it rides without being a law: in this process ``ev3bike.onboard.laws.lqr_delay``'s ``command_at``
and ``command`` are replaced by the current-estimate ones, the fake backend's ``gyro_dps`` is wrapped
to keep the tick's raw reading, and the ride's ``gyro_offset`` and ``steer_rad_per_deg`` (what the
tick removes and scales before its update) are read from the ride object. Everything else is
``benchmarks/control.py``'s rides (60 s, the fake backend through the runtime). A law of the brick
would need the tick to hand this tick's readings to the law's ``command`` (docs/design.md says what
that touches).

    python benchmarks/current_estimate.py --ride default
    python benchmarks/current_estimate.py --latencies-ms 0,3,6,9 \\
        --ride "1967.15,76.4574,0.330198,1.00175;1.15306;1.88755e-07,9.97889e-09;0.992372"
    python benchmarks/current_estimate.py --analytic --ride default     # the loop's figures at 0.531 m/s, no ride

``--ride`` takes ``benchmarks/design_search.py``'s weights string (or ``default``). ``--effects`` are
ridden on ``--seeds`` seeds (stopping at the first fall), the latencies on ``--chatter-seeds``; each
line is the seeds' figures: reversals (``control.reversal_share``), duty RMS, true lean RMS, up.
"""
import argparse
import math
import os
import shutil
import sys
import tempfile

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import scipy.linalg  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import design_search  # noqa: E402
from ev3bike.design import envelope  # noqa: E402
from ev3bike.design.schedule import DesignSettings, default_speeds, design_at  # noqa: E402
from ev3bike.physics import load_params, state_space  # noqa: E402


def filter_gain(design, Rn):
    """``M = P C' (C P C' + Rn)^-1``: the predictor's covariance ``P`` corrected by this tick's readings."""
    C, P = design.C, design.P
    return P @ C.T @ np.linalg.inv(C @ P @ C.T + Rn)


def current_loop(design, M, plant):
    """``(T, Bw, h)``: the loop of the true ``plant = (Ad, Bd, Bd_prev)`` closed by the current-estimate law.

    State ``[x; u[k-1..k-h]; xh]`` (``xh = x[k|k-1]``, the order of ``schedule.observer_loop``), noise
    ``[w; v]`` (torque through the design's ``Gd``, sensors ``y = C x + v``)::

        u    = -K (xh + M (C x + v - C xh)) - K_u . p
        x+   = Ad x + Bd u + Bd_prev p + Gd w
        xh+  = Adh xh + Bdh u + Bph p + L (C x + v - C xh)
        p_1+ = u,   p_(i+1)+ = p_i

    With ``M = 0`` it is ``envelope.loop_on``'s loop (tests/design/test_current_estimate.py).
    """
    Ad, Bd, Bp = plant
    Bp = np.asarray(Bp, dtype=float).reshape(4, -1)
    Ku = np.atleast_1d(np.asarray(design.K_u, dtype=float)).reshape(1, -1)
    Bph = np.asarray(design.Bd_prev, dtype=float).reshape(4, -1)
    h = max(Bp.shape[1], Bph.shape[1], Ku.shape[1])

    def pad(X):
        return np.hstack([X, np.zeros((X.shape[0], h - X.shape[1]))])

    Bp, Bph, Ku = pad(Bp), pad(Bph), pad(Ku)
    K, C, L = np.asarray(design.K, dtype=float).reshape(1, 4), design.C, design.L
    Bd, Bdh = np.asarray(Bd, dtype=float).reshape(4, 1), np.asarray(design.Bd, dtype=float).reshape(4, 1)
    N = 8 + h
    u_of = np.hstack([-K @ M @ C, -Ku, -K @ (np.eye(4) - M @ C)])      # u over [x; p; xh]
    u_v = -K @ M                                                        # u over v
    T = np.zeros((N, N))
    T[:4, :4] = Ad
    T[:4, 4:4 + h] = Bp
    T[:4] += Bd @ u_of
    T[4] = u_of[0]
    for i in range(1, h):
        T[4 + i, 4 + i - 1] = 1.0
    T[4 + h:, :4] = L @ C
    T[4 + h:, 4:4 + h] = Bph
    T[4 + h:, 4 + h:] = design.Ad - L @ C
    T[4 + h:] += Bdh @ u_of
    Bw = np.zeros((N, 4))
    Bw[:4, :2] = design.Gd
    Bw[:4, 2:] = Bd @ u_v
    Bw[4, 2:] = u_v[0]
    Bw[4 + h:, 2:] = L + Bdh @ u_v
    return T, Bw, h


def _rho(T):
    return float(np.max(np.abs(np.linalg.eigvals(T))))


def analytic(design, M, W, V, latency_s=0.002):
    """The current loop's figures as ``design_search.figures`` gives the brick's: gain band low, the +30 and
    +40 ms windows (``envelope.WINDOW_GAINS``), and at 2 and 9 ms the Gaussian sign share, duty and lean RMS."""
    def rho(gain, lat):
        return _rho(current_loop(design, M, envelope.true_plant(design, gain, lat))[0])

    if rho(1.0, latency_s) >= 1.0:
        return None
    inside, outside = 1.0, 0.1                   # the weakest motor it holds: bisection, geometric midpoints
    if rho(outside, latency_s) < 1.0:
        inside = outside
    else:
        for _ in range(40):
            mid = math.sqrt(inside * outside)
            inside, outside = (mid, outside) if rho(mid, latency_s) < 1.0 else (inside, mid)
    out = {"gain_low": inside}
    for extra in (0.03, 0.04):
        out["window%d" % round(1000 * extra)] = min(rho(g, latency_s + extra) for g in envelope.WINDOW_GAINS)
    for lat, key in ((latency_s, "2ms"), (0.009, "9ms")):
        T, Bw, h = current_loop(design, M, envelope.true_plant(design, 1.0, lat))
        if _rho(T) >= 1.0:
            return None
        X = scipy.linalg.solve_discrete_lyapunov(T, Bw @ scipy.linalg.block_diag(W, V) @ Bw.T)
        u, u_v = T[4], Bw[4, 2:]
        var = float(u @ X @ u + u_v @ V @ u_v)
        cov = float(u @ X[:, 4])                   # the sensors' noise is white: none of it in u[k-1] and u[k]
        out["sign_" + key] = float(np.arccos(np.clip(cov / var, -1.0, 1.0)) / np.pi)
        out["duty_rms_" + key] = math.sqrt(var)
        out["lean_rms_deg_" + key] = math.degrees(math.sqrt(X[0, 0]))
    return out


def _install(gains_file, settings, params):
    """Replace ``lqr_delay``'s command by the current-estimate one in this process (module docstring)."""
    import ev3bike.onboard.laws.lqr_delay as law
    import ev3bike.onboard.statemachine as statemachine
    import ev3bike.sim.backend as fake
    from ev3bike.onboard.gains import load_gains
    speeds = [e.speed_mps for e in load_gains(gains_file).schedule]
    designs = [design_at(state_space(params, v), settings, v) for v in speeds]
    Ms = np.array([filter_gain(d, settings.Rn) for d in designs])
    c0, c1 = (row.tolist() for row in designs[0].C)                     # y = C x, the same at every speed
    seen = {"raw_dps": 0.0, "ride": None}
    init, command_at, from_args = statemachine.Ride.__init__, law.command_at, fake.from_args

    def ride_init(self, *args, **kwargs):
        init(self, *args, **kwargs)
        seen["ride"] = self

    def current_command_at(ctl, schedule, speed_mps):
        command_at(ctl, schedule, speed_mps)
        ctl.M = [[float(np.interp(speed_mps, speeds, Ms[:, i, j])) for j in range(2)] for i in range(4)]

    def current_command(ctl, x, excitation, steer_deg):
        ride = seen["ride"]
        # y - C x: this tick's readings as the tick scales them for its update, against the prediction
        e0 = steer_deg * ride.steer_rad_per_deg - sum(c * xi for c, xi in zip(c0, x))
        e1 = math.radians(seen["raw_dps"] - ride.gyro_offset) - sum(c * xi for c, xi in zip(c1, x))
        xc = [x[i] + ctl.M[i][0] * e0 + ctl.M[i][1] * e1 for i in range(4)]
        k0, k1, k2, k3 = ctl.neg_k
        u = k0 * xc[0] + k1 * xc[1] + k2 * xc[2] + k3 * xc[3] + ctl.neg_ku * ctl.u_prev + excitation
        u = max(-1.0, min(1.0, u))
        if steer_deg > ctl.cutoff_motor_deg or -steer_deg > ctl.cutoff_motor_deg:
            ctl.u_prev = 0.0
            return u, 0, True
        v = 100.0 * u
        pct = int(v + 0.5) if v >= 0.0 else -int(0.5 - v)
        ctl.u_prev = pct * 0.01
        return u, pct, False

    def current_from_args(args):
        hw = from_args(args)
        read = hw.gyro_dps

        def gyro_dps():
            seen["raw_dps"] = read()
            return seen["raw_dps"]
        hw.gyro_dps = gyro_dps
        return hw

    statemachine.Ride.__init__ = ride_init
    law.command_at, law.command, fake.from_args = current_command_at, current_command, current_from_args


def _row(ms):
    return ("reversals %.1f %%, duty RMS %.2f %%, lean RMS %.3f deg, up %d/%d" % (
        100 * np.mean([m["sign_changes"] for m in ms]), np.mean([m["duty_rms_pct"] for m in ms]),
        np.mean([m["lean_rms_deg"] for m in ms]), sum(m["up"] for m in ms), len(ms)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ride", required=True, metavar="WEIGHTS", help="design_search.py's weights string, or default")
    ap.add_argument("--analytic", action="store_true", help="the loop's figures at --speed only, no ride")
    ap.add_argument("--speed", type=float, default=0.531)
    ap.add_argument("--latencies-ms", default="0,9")
    ap.add_argument("--effects", default="gain:gain=0.4;delay:delay_s=0.03;delay:delay_s=0.04")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--chatter-seeds", type=int, default=3)
    args = ap.parse_args(argv)
    params = load_params("lego")
    settings = design_search.weights_settings(args.ride, params)
    if settings.kind != "lqr_delay" or settings.latency_s >= settings.sample_time_s:
        ap.error("--ride must design an lqr_delay law with one past duty (a latency within the tick)")
    if args.analytic:
        W, V = envelope.simulated_bike_noise(params)
        d = design_at(state_space(params, args.speed), settings, args.speed)
        laws = (("predictor (the brick's)", np.zeros((4, 2))), ("current estimate", filter_gain(d, settings.Rn)))
        for name, M in laws:
            f = analytic(d, M, W, V, settings.latency_s)
            print("%-24s %s" % (name, "unstable" if f is None else ", ".join(
                "%s %.4g" % (k, v) for k, v in sorted(f.items()))))
        return 0
    control = design_search._control_benchmark()
    work = tempfile.mkdtemp(prefix="ev3bike-current-")
    try:
        gains, _ = design_search.design_gains(args.ride, work)
        _install(gains, settings, params)
        ride_file = control.ride_gains(gains, 60.0, work)
        for spec in [s for s in args.effects.split(";") if s]:
            ms = []
            for seed in range(1, args.seeds + 1):
                ms.append(control.ride_metrics((ride_file, seed, [spec], work, ())))
                if not ms[-1]["up"]:
                    break
            print("%-24s %s" % (spec, "stays up" if all(m["up"] for m in ms) else "falls (seed %d)" % len(ms)),
                  flush=True)
        for ms_ in [float(v) for v in args.latencies_ms.split(",") if v]:
            world = ["steer_latency_s=%g" % (ms_ / 1000.0)]
            ms = [control.ride_metrics((ride_file, seed, [], work, world)) for seed in range(1, args.chatter_seeds + 1)]
            print("%-24s %s" % ("latency %g ms" % ms_, _row(ms)), flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
