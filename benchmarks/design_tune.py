"""A fixed-structure tuning of the law's numbers at each riding speed, beyond what Riccati weights reach.

The design tool's law is ``u = -K x - K_u u[k-1]`` with the Kalman predictor's gain ``L``; Riccati
weights (``benchmarks/design_search.py``) reach only the ``K, K_u, L`` that are optimal for some
quadratic cost. Here the 13 numbers themselves are free at each speed: starting from the Riccati
design of ``--weights`` (the predictor's model ``Ad, Bd, Bd_prev`` stays the design's), Nelder-Mead
(scipy, adaptive, ``--rounds`` restarts of ``--evals`` evaluations from the last point; deterministic)
moves the relative changes ``theta`` (``K = K0 (1 + theta[0:4])``, ``K_u = K_u0 (1 + theta[4])``,
``L = L0 (1 + theta[5:13])`` element-wise) to minimise

    J = max(rho(0.4, 2 ms), rho(1, 9 ms), min over g in {0.45, 0.55, 0.65, 0.75} of rho(g, 42 ms))
        + 5 (max(0, s2 - S) + max(0, s9 - S) + max(0, lean - 1.2 lean_thesis) + max(0, d2 - D) + max(0, d9 - D))

``rho(g, t)`` the largest ``|eig|`` of the loop with the motor at ``g`` times its gain and the duty
acting ``t`` after the sensors are read (``ev3bike.design.envelope``); ``s2, s9`` the Gaussian
sign-change shares and ``d2, d9`` the duty RMS at 2 and 9 ms, ``lean`` the lean RMS at 2 ms, all
under the simulated bike's noise; ``S = --sign-max``, ``D = --duty-max``. The three loops are the
issue's goals (gain 0.4, chatter up to 9 ms, a delay of 0.04 s on the brick's 2 ms; the last through
``saturated_window``'s argument: a saturating duty is a weaker motor). The gain-2.5 goal is left to
the duty's saturation, which holds it in the rides (docs/design.md).

Entries below ``--below`` (the speed-up after the kickstand comes up) are the Riccati design of
``--low``; the file is written with the design tool's writer after its stability check
(``--force`` writes a failing one). Then ride it:

    python benchmarks/design_tune.py --out /tmp/tuned.yaml            # 23-31 s CPU per tuned entry
    python benchmarks/control.py --envelope --seeds 2 --jobs 1 --gains tuned=/tmp/tuned.yaml
    python benchmarks/control.py --seeds 3 --hidden '' --latencies-ms 0,9 --gains tuned=/tmp/tuned.yaml

docs/design.md ("The speed-up, the +40 ms window and a fixed-structure tuning") has what it gave.
"""
import argparse
import math
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import scipy.optimize  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)
# The sibling benchmarks by path (ev3bike.testing.benchmark_scripts): through sys.path, benchmarks/control.py
# would hide python-control from every later `import control`.
from ev3bike.testing.benchmark_scripts import load  # noqa: E402
design_search = load("design_search")

from ev3bike.design import envelope  # noqa: E402
from ev3bike.design.tune import perturbed  # noqa: E402
from ev3bike.design.schedule import (DesignSettings, Schedule, bike_plant, check_stability,  # noqa: E402
                                     default_speeds, design_at)
from ev3bike.errors import UserError  # noqa: E402
from ev3bike.physics import load_params, state_space  # noqa: E402

BRICK_S, CHATTER_S, DELAYED_S = 0.002, 0.009, 0.042
WINDOW = (0.45, 0.55, 0.65, 0.75)
START = "53.8,161.7,0.003,0.995;0.657;7.0e-8,4.6e-9;1"     # design_search's gain-0.4 row
THESIS_2MS = "10,5,10,1;0;1e-7,1e-7;1"                     # the thesis's weights, the brick's latency
N_THETA = 13                                               # lqr_delay, one past duty: n_theta


class Criterion:
    """``J`` of the module docstring for laws on one speed's plant (the plants sampled once)."""

    def __init__(self, d0, lean_cap_deg, W, V, sign_max, duty_max):
        self.lean_cap_deg, self.W, self.V, self.sign_max, self.duty_max = lean_cap_deg, W, V, sign_max, duty_max
        self.plants = {t: envelope.true_plant(d0, 1.0, t) for t in (BRICK_S, CHATTER_S, DELAYED_S)}

    def plant(self, gain, latency_s):
        Ad, Bd, Bp = self.plants[latency_s]
        return Ad, gain * Bd, gain * Bp

    def rho(self, d, gain, latency_s):
        return float(np.max(np.abs(np.linalg.eigvals(envelope.loop_on(d, self.plant(gain, latency_s))[0]))))

    def parts(self, d):
        rhos = (self.rho(d, 0.4, BRICK_S), self.rho(d, 1.0, CHATTER_S), min(self.rho(d, g, DELAYED_S) for g in WINDOW))
        f2 = envelope.noise_figures(d, self.W, self.V, plant=self.plant(1.0, BRICK_S))
        f9 = envelope.noise_figures(d, self.W, self.V, plant=self.plant(1.0, CHATTER_S))
        return rhos, f2, f9

    def __call__(self, d):
        rhos, f2, f9 = self.parts(d)
        if f2 is None or f9 is None:
            return 10.0 + max(rhos)
        over = (max(0.0, f2.sign_change_share - self.sign_max) + max(0.0, f9.sign_change_share - self.sign_max)
                + max(0.0, math.degrees(f2.lean_rms_rad) - self.lean_cap_deg)
                + max(0.0, f2.duty_rms - self.duty_max) + max(0.0, f9.duty_rms - self.duty_max))
        return max(rhos) + 5.0 * over


def tune(p, v, start, sign_max, duty_max, evals, rounds):
    """``(design, theta, J at theta = 0, J)`` at speed ``v`` from the Riccati design of the settings ``start``."""
    ss = state_space(p, v)
    d0 = design_at(ss, start, v)
    W, V = envelope.simulated_bike_noise(p)
    thesis = design_at(ss, DesignSettings.from_params(p, thesis=True), v)
    cap = 1.2 * math.degrees(envelope.noise_figures(thesis, W, V, latency_s=BRICK_S).lean_rms_rad)
    crit = Criterion(d0, cap, W, V, sign_max, duty_max)

    def J(theta):
        return crit(perturbed(d0, theta))
    theta = np.zeros(N_THETA)
    for _ in range(rounds):
        theta = scipy.optimize.minimize(J, theta, method="Nelder-Mead",
                                        options=dict(maxfev=evals, xatol=1e-5, fatol=1e-7, adaptive=True)).x
    d = perturbed(d0, theta)
    return d, theta, J(np.zeros(N_THETA)), J(theta), crit


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--weights", default=START, help="the Riccati design tuned from (design_search's --ride form)")
    ap.add_argument("--low", default=THESIS_2MS, help="the weights of the entries below --below")
    ap.add_argument("--below", type=float, default=0.5, help="m/s (default 0.5)")
    ap.add_argument("--sign-max", type=float, default=0.16, help="Gaussian sign-change share allowed (default 0.16)")
    ap.add_argument("--duty-max", type=float, default=0.05, help="duty RMS allowed, fraction (default 0.05)")
    ap.add_argument("--evals", type=int, default=3000, help="Nelder-Mead evaluations per round (default 3000)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--out", required=True, help="gains file to write")
    ap.add_argument("--force", action="store_true", help="write it even if the stability check fails")
    args = ap.parse_args(argv)
    from ev3bike.design.gainsfile import write_gains
    try:
        p = load_params("lego")
        upper, lower = (design_search.weights_settings(w, p) for w in (args.weights, args.low))
        if upper.kind != "lqr_delay" or lower.kind != "lqr_delay":
            raise UserError("--weights and --low must both be latency-aware designs (lqr_delay)")
        designs = []
        for v in default_speeds(p):
            if v < args.below:
                designs.append(design_at(state_space(p, v), lower, v))
                print("%.3f m/s  Riccati (--low)" % v, flush=True)
                continue
            t0 = time.process_time()
            d, theta, j0, j, crit = tune(p, v, upper, args.sign_max, args.duty_max, args.evals, args.rounds)
            rhos, f2, f9 = crit.parts(d)
            print("%.3f m/s  J %.4f -> %.4f  rho(0.4, 2 ms) %.4f  rho(1, 9 ms) %.4f  window 42 ms %.4f  sign %.3f / %.3f"
                  "  duty %.1f / %.1f %%  lean %.4f deg  (%.0f s CPU)" % (
                      v, j0, j, rhos[0], rhos[1], rhos[2], f2.sign_change_share, f9.sign_change_share,
                      100 * f2.duty_rms, 100 * f9.duty_rms, math.degrees(f2.lean_rms_rad), time.process_time() - t0),
                  flush=True)
            print("           theta %s" % " ".join("%.4g" % t for t in theta), flush=True)
            designs.append(d)

        def plant_at(v):
            return bike_plant(p, v, upper.sample_time_s, upper.latency_s)
        schedule = Schedule(p, upper, designs, check_stability(designs, plant_at))
        for c in schedule.failures:
            print("stability check fails: %s" % c.describe())
        write_gains(args.out, schedule, command="python benchmarks/design_tune.py " + " ".join(argv or sys.argv[1:]),
                    force=args.force)
    except UserError as exc:
        print("design_tune.py: error: %s" % exc, file=sys.stderr)
        return 2
    print("wrote %s" % args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
