"""Can a design stand the whole box of true delays and motor gains? Centred designs, and the best this law reaches.

Issue 10 asks one design to stay up with the brick's latency (0-9 ms), a hidden delay of 0.04 s (the
duty acting 42 ms after the sensors are read), and the motor at 0.4 and 2.5 times its gain, with the
duty reversing on <= 10 % of ticks. Every design so far was made for the brick's 2 ms, so the 0-42 ms
range sits all on one side of its model. Here the design is **centred** instead (robust centring):
the LQR and the predictor are designed for a total delay ``d_design`` (``n`` whole ticks of past duties
in the augmented state plus a fraction, Astrom & Wittenmark, *Computer-Controlled Systems*, sec. 2.3,
"longer time delays": :func:`ev3bike.design.delay.delayed_sampled_cost`) while the bike keeps its own
latency, so that the range is ``-d_design .. 42 ms - d_design`` around the model.

For each design it prints, from the linear loop of the true plant closed by the brick's law and
predictor (:func:`ev3bike.design.envelope.loop`, the sensors read at the tick, the duty ``t`` later,
the motor at ``g`` times the model's torque per duty):

- **the box**: the largest ``|eig|`` over every true delay ``t`` in ``--delays-ms`` and every gain ``g``
  in ``--gains`` at every speed of ``--speeds`` (< 1 everywhere: linearly stable over the whole box),
  and the corner that decides it;
- **the goals' loops** (one effect at a time, as the rides apply them): ``(g 1, 42 ms)``,
  ``(g 0.4, 2 ms)``, ``(g 2.5, 2 ms)`` and ``(g 1, 0-9 ms)`` per speed;
- the Gaussian sign-change share, duty RMS and lean RMS at 2 and 9 ms under the simulated bike's
  noise (:func:`ev3bike.design.envelope.noise_figures`) at ``--speed``, and the lean cap (1.2 x the
  thesis design's at 2 ms). On the rides a Gaussian share of 0.123 is 9.9 % reversals
  (``gains/default.yaml``, session 6's ``gains/current.yaml``), so the reversal goal needs about 0.12.

``--tune`` asks for the best this law can do instead: Nelder-Mead (scipy, adaptive, deterministic)
from the centred design of ``--design-latency-ms`` on the largest ``|eig|`` over the loops of
``--loops`` at ``--speed``, plus 5 x what the Gaussian sign share at 2 and 9 ms exceeds ``--sign-max``
and the relative amount the lean RMS exceeds ``--lean-cap`` x the thesis design's (1.2, the goal).
``--free riccati`` moves the Riccati weights (``Q`` diagonal, duty-change weight, lean and steer
torque noise, gyro ``Rn`` scale, logarithmically) and ``d_design`` (clipped to 0-45 ms); ``--free law`` moves the law's own numbers (relative changes of
``K``, ``K_u``, ``L`` and, for the current estimate, ``M``: a fixed-structure search, as
``benchmarks/design_tune.py`` does for ``lqr_delay``) from the Riccati design. A local search: an
optimum above 1 says this start and this law found no stable point, not that none exists; the start
matters (``--theta`` starts the law search from a point another run printed).

``--out FILE`` (with ``--free law``) does the search at every scheduled speed from ``--below`` on, each
from ``--theta``, keeps the centred Riccati design below, and writes the schedule as a gains file after
the design tool's stability check on the bike with the brick's 2 ms (``--force`` writes a failing one),
to ride with ``benchmarks/control.py --gains NAME=FILE``. The current estimate can be written only for a
``d_design`` within the tick (the brick's ``lqr_current`` takes one past duty).

    python benchmarks/design_box.py --design-latency-ms 2,9,20,30,40         # the centred current estimate
    python benchmarks/design_box.py --law delay --design-latency-ms 2,20,40  # the default's weights, lqr_delay
    python benchmarks/design_box.py --tune --free riccati --sign-max 0.12 --design-latency-ms 12
    python benchmarks/design_box.py --tune --free law --loops "1@42,0.4@2,2.5@2,1@0,1@9" --sign-max 1

``--method slsqp`` (session 8) solves the epigraph form of the same problem instead of Nelder-Mead on the penalised
sum: ``min t`` with ``|eig| <= t`` for the largest moduli of every loop and the sign share and lean bounds as
constraints (SLSQP); in 21 numbers it goes where Nelder-Mead stalls. ``--chain`` (with ``--out``) tunes from
``--speed`` outward, each entry from its neighbour's point with the loops half-way to it (the brick's
interpolated law) bounded too; ``--check FILE`` prints a gains file's loops at every entry and half-way.
``--filter POLE,ZERO,WEIGHT`` puts a filter state on the current estimate's duty (``lqr_shaped``,
:mod:`ev3bike.design.shaping`; analysis only, no brick law): ``--free riccati`` tunes its three numbers too,
``--free law`` its gain ``K_f``, pole and zero (a ``--theta`` of the law without it starts at the identity filter).

``--transient DELAY_MS:CAP`` and ``--duty-rms-at DELAY_MS:RMS`` bound the long-delay loop's duty itself, its
response to a 1-deg lean and its RMS under the simulated bike's noise: a linearly stable 42-ms loop whose duty
saturates falls (docs/design.md, "Session 8"); ``--thetas FILE`` starts each speed of ``--out`` from its own point.
``gains/robust.yaml`` is written by the command in its header.

    python benchmarks/design_box.py --tune --method slsqp --free law --weights W --design-latency-ms 9.26 --theta T
    python benchmarks/design_box.py --tune --method slsqp --free law ... --below 0.25 --chain --out /tmp/c.yaml
    python benchmarks/design_box.py --check /tmp/c.yaml --loops "1@42,1@32,0.4@2,1.5@2,2.5@2,1@0,1@9"

docs/design.md ("Session 7", "Session 8") has what it gave.
"""
import argparse
import math
import os
import shlex
import sys
import time
from dataclasses import replace

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import scipy.linalg  # noqa: E402
import scipy.optimize  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)
# The sibling benchmarks by path (ev3bike.testing.benchmark_scripts): through sys.path, benchmarks/control.py
# would hide python-control from every later `import control`.
from ev3bike.testing.benchmark_scripts import load  # noqa: E402
design_search = load("design_search")
design_tune = load("design_tune")

from ev3bike.design import envelope  # noqa: E402
from ev3bike.design.schedule import LAW_FIELDS, DesignSettings, design_at  # noqa: E402
from ev3bike.errors import UserError  # noqa: E402
from ev3bike.physics import load_params, state_space  # noqa: E402

DELAYS_MS = (0, 2, 9, 20, 30, 40, 45)
GAINS = (0.4, 0.6, 1.0, 2.5)
SPEEDS = (0.3, 0.35, 0.4, 0.45, 0.5, 0.531, 0.6, 0.65)
#: the goals' loops, one effect at a time: (gain, true delay s); 42 ms = the brick's 2 ms + the 0.04 s
GOAL_LOOPS = ((1.0, 0.042), (0.4, 0.002), (2.5, 0.002), (1.0, 0.0), (1.0, 0.009))
BRICK_S, CHATTER_S = 0.002, 0.009
MAX_DESIGN_DELAY_S = 0.045


def centred(settings, design_latency_s):
    """``settings`` designed for the total delay ``design_latency_s`` (a tick or more: past duties in the state).

    The current estimate (``lqr_current``) is allowed beyond a tick here, for the analysis: the brick's
    ``lqr_current`` takes one past duty, so such a design cannot be written to a gains file today."""
    if not 0.0 <= design_latency_s <= MAX_DESIGN_DELAY_S:
        raise UserError("design latency %g ms: must be in 0-%g ms" % (1000 * design_latency_s, 1000 * MAX_DESIGN_DELAY_S))
    return replace(settings, latency_s=float(design_latency_s))


def box(design, delays_s, gains, plants=None):
    """The largest ``|eig|`` of the loop at every ``(delay, gain)``: an array ``len(delays_s) x len(gains)``.

    ``plants``: a dict delay -> the true plant at gain 1 (the sampled plant is linear in ``B``)."""
    out = np.empty((len(delays_s), len(gains)))
    for i, t in enumerate(delays_s):
        Ad, Bd, Bp = plants[t] if plants is not None else envelope.true_plant(design, 1.0, t)
        for j, g in enumerate(gains):
            M, _ = envelope.loop_on(design, (Ad, g * Bd, g * Bp))
            out[i, j] = float(np.max(np.abs(np.linalg.eigvals(M))))
    return out


def lean_cap_rad(p, speed_mps, W, V, factor=1.2):
    """``factor`` x the thesis design's lean RMS at the brick's latency, rad (1.2: the issue's lean goal)."""
    thesis = design_at(state_space(p, speed_mps), DesignSettings.from_params(p, thesis=True), speed_mps)
    return factor * envelope.noise_figures(thesis, W, V, latency_s=BRICK_S).lean_rms_rad


def chatter(design, W, V, plants=None):
    """``(figures at 2 ms, at 9 ms)`` (:class:`envelope.NoiseFigures`, None when unstable)."""
    if plants is None:
        return tuple(envelope.noise_figures(design, W, V, latency_s=t) for t in (BRICK_S, CHATTER_S))
    return tuple(envelope.noise_figures(design, W, V, plant=plants[t]) for t in (BRICK_S, CHATTER_S))


def settings_for(law, p, weights=None, duty_filter=None):
    """The weights of the ``--law``: ``current`` (``design.current_design``, gains/default.yaml's) or ``delay``
    (the default's ``design.new_design``); or ``weights`` in ``design_search.py --ride``'s form for that law;
    ``duty_filter`` (``--filter``): the current estimate's law with that duty filter (``lqr_shaped``)."""
    if duty_filter is not None and law != "current":
        raise UserError("--filter shapes the current estimate's duty: it needs --law current")
    base = DesignSettings.from_params(p, current=(law == "current"))
    if weights is not None:
        c = design_search.parse_weights(weights)
        if c in ("default", "thesis"):
            raise UserError("--weights: give the numbers (design_search.py --ride's form), not %r" % c)
        base = replace(design_search.settings_of(c, DesignSettings.from_params(p)), current_estimate=base.current_estimate)
    return base if duty_filter is None else replace(base, duty_filter=tuple(duty_filter))


def report(args, p):
    W, V = envelope.simulated_bike_noise(p)
    delays = [t / 1000.0 for t in args.delays_ms]
    base = settings_for(args.law, p, args.weights, args.filter)
    cap = lean_cap_rad(p, args.speed, W, V)
    print("law %s (weights of %s), box: delays %s ms x gains %s at %s m/s; lean cap %.4f deg at %g m/s"
          % (base.kind, args.weights or ("design.current_design" if args.law == "current" else "design.new_design"),
             ",".join("%g" % t for t in args.delays_ms), ",".join("%g" % g for g in args.gains),
             ",".join("%g" % v for v in args.speeds), math.degrees(cap), args.speed))
    for dd_ms in args.design_latency_ms:
        s = centred(base, dd_ms / 1000.0)
        worst, rows = (0.0, None), []
        for v in args.speeds:
            d = design_at(state_space(p, v), s, v)
            b = box(d, delays, args.gains)
            i, j = np.unravel_index(int(np.argmax(b)), b.shape)
            if b[i, j] > worst[0]:
                worst = (float(b[i, j]), (v, args.delays_ms[i], args.gains[j]))
            goals = [envelope.max_abs_eig(d, g, t) for g, t in GOAL_LOOPS]
            rows.append("    %.3f m/s  box %.4f at %g ms, gain %g   goals: 42 ms %.4f  gain 0.4 %.4f  gain 2.5 %.4f"
                        "  0 ms %.4f  9 ms %.4f" % ((v, b[i, j], args.delays_ms[i], args.gains[j]) + tuple(goals)))
        f2, f9 = chatter(design_at(state_space(p, args.speed), s, args.speed), W, V)

        def fig(f):
            return "unstable" if f is None else "sign %.3f, duty %.1f %%, lean %.4f deg" % (
                f.sign_change_share, 100 * f.duty_rms, math.degrees(f.lean_rms_rad))
        print("d_design %5.1f ms: box max |eig| %.4f at %g m/s, %g ms, gain %g;  at %g m/s 2 ms: %s; 9 ms: %s"
              % ((dd_ms, worst[0]) + worst[1] + (args.speed, fig(f2), fig(f9))))
        print("\n".join(rows), flush=True)
    return 0


def schedule_loops(p, path, loops):
    """``[(speed, where, |eig| per loop)]``: a gains file's law (``lqr_current`` or ``lqr_delay``) on the true plant
    at every entry and half-way between neighbours (the brick's interpolated numbers, ``onboard.schedule.at_speed``),
    for each ``(gain, delay)`` of ``loops``. A hidden delay rides through every speed of the speed-up, not
    only the one ``--tune`` looked at."""
    from types import SimpleNamespace
    from ev3bike.onboard.gains import load_gains
    from ev3bike.onboard.schedule import at_speed
    g = load_gains(path)
    entries = g.schedule
    speeds = [e.speed_mps for e in entries]
    where = [(v, "entry") for v in speeds] + [(0.5 * (a + b), "between") for a, b in zip(speeds, speeds[1:])]
    names = LAW_FIELDS + (("M",) if hasattr(entries[0], "M") else ())
    out = []
    for v, kind in sorted(where):
        ss = state_space(p, v)
        law = dict(zip(names, (np.array(a, dtype=float) for a in at_speed(entries, v, names))))
        d = SimpleNamespace(A=ss.A, B=ss.B, C=np.array(g.output_matrix, dtype=float), sample_time_s=g.sample_time_s,
                            latency_s=BRICK_S, M=law.pop("M", None), **law)
        d.K = d.K.reshape(1, 4)
        d.L = d.L.reshape(4, 2)
        d.Bd_prev = d.Bd_prev.reshape(-1, 4).T
        out.append((v, kind, [envelope.max_abs_eig(d, gain, t) for gain, t in loops]))
    return out


def riccati_settings(base, x):
    """The settings at the point ``x`` of ``--free riccati``: log weights, the design delay in s, then (with
    a duty filter, ``--filter``) its pole and zero (clipped to [0, 0.95] and [-1, 0.9]) and log command weight."""
    q = np.exp(x[:8])
    Rn = base.Rn.copy()
    Rn[1, 1] *= q[7]
    shaped = {}
    if base.duty_filter is not None:
        shaped = dict(duty_filter=(float(np.clip(x[9], 0.0, 0.95)), float(np.clip(x[10], -1.0, 0.9)),
                                   float(np.exp(x[11]))))
    return replace(base, Q=np.diag(q[:4]), duty_change_weight=float(q[4]), Qn=np.diag(q[5:7]) / base.sample_time_s,
                   Rn=Rn, latency_s=float(np.clip(x[8], 0.0, MAX_DESIGN_DELAY_S)), **shaped)


def riccati_start(base, design_latency_s):
    """The point of ``--free riccati`` for ``base``'s weights designed for ``design_latency_s``."""
    x = np.r_[np.log(np.r_[np.diag(base.Q), max(base.duty_change_weight, 1e-6), np.diag(base.Qn) * base.sample_time_s,
                           1.0]), design_latency_s]
    if base.duty_filter is not None:
        pole, zero, weight = base.duty_filter
        x = np.r_[x, pole, zero, np.log(max(weight, 1e-9))]
    return x


class LoopsCriterion:
    """``J`` of the module docstring at one speed: the largest ``|eig|`` over ``loops`` plus the penalties.

    With :meth:`beside` also over the same loops half-way to a neighbouring entry already tuned, with the
    brick's interpolated numbers (the two laws mixed half and half, as ``onboard.schedule.at_speed`` does
    there) on the true plant of that speed: entries tuned one by one can each be stable and their mix not."""

    def __init__(self, p, speed_mps, loops, sign_max, lean_cap=1.2):
        self.p = p
        self.ss, self.speed, self.loops, self.sign_max = state_space(p, speed_mps), speed_mps, loops, sign_max
        self.W, self.V = envelope.simulated_bike_noise(p)
        self.cap = lean_cap_rad(p, speed_mps, self.W, self.V, lean_cap)
        self.plants = None
        self.neighbour = None
        self.transient = None       # (delay s, cap): --transient
        self.long_duty = None       # (delay s, cap): --duty-rms-at

    def long_duty_rms(self, d):
        """The duty's RMS under the simulated bike's noise in the loop at the ``--duty-rms-at`` delay (infinite when
        that loop is unstable): a noise-driven duty that saturates there is a weaker motor on top of the delay."""
        f = envelope.noise_figures(d, self.W, self.V, plant=self.plants[self.long_duty[0]])
        return float("inf") if f is None else f.duty_rms

    def transient_energy(self, d):
        """``sqrt(sum u[k]^2 Ts)`` of the loop at the ``--transient`` delay from a 1-deg lean, the estimate at 0
        (the kickstand's release, as the linear loop sees it): ``z0' P z0 Ts`` with ``P = T' P T + c' c``
        (discrete Lyapunov; ``c`` the duty's row). Infinite when that loop is unstable."""
        t = self.transient[0]
        T, _ = envelope.loop_on(d, self.plants[t])
        if np.max(np.abs(np.linalg.eigvals(T))) >= 1.0:
            return float("inf")
        z0 = np.zeros(T.shape[0])
        z0[0] = np.radians(1.0)
        P = scipy.linalg.solve_discrete_lyapunov(T.T, np.outer(T[4], T[4]))
        return float(np.sqrt(max(0.0, z0 @ P @ z0) * d.sample_time_s))

    def sample(self, design):
        """Sample the true plants once (they depend on the bike, not on the law)."""
        delays = (set(t for _, t in self.loops) | {BRICK_S, CHATTER_S} | ({self.transient[0]} if self.transient else set())
                  | ({self.long_duty[0]} if self.long_duty else set()))
        self.plants = {t: envelope.true_plant(design, 1.0, t) for t in delays}

    def beside(self, tuned):
        """Also bound the loops half-way between this entry and the ``tuned`` design of a neighbouring speed."""
        v = 0.5 * (self.speed + tuned.speed_mps)
        ss = state_space(self.p, v)
        mid = replace(tuned, A=np.asarray(ss.A, dtype=float), B=np.asarray(ss.B, dtype=float).reshape(-1, 1))
        delays = set(t for _, t in self.loops)
        self.neighbour = (tuned, {t: envelope.true_plant(mid, 1.0, t) for t in delays})

    def moduli(self, d, count=1):
        """The ``count`` largest ``|eig|`` of each loop (and of each loop half-way, :meth:`beside`), in order."""
        def top(design, plants):
            out = []
            for g, t in self.loops:
                Ad, Bd, Bp = plants[t]
                e = np.abs(np.linalg.eigvals(envelope.loop_on(design, (Ad, g * Bd, g * Bp))[0]))
                out.append(np.sort(e)[::-1][:count])
            return out
        mods = top(d, self.plants)
        if self.neighbour is not None:
            tuned, plants = self.neighbour
            mods += top(mixed(d, tuned), plants)
        return mods

    def parts(self, d):
        """``(|eig| per loop, figures at 2 ms, at 9 ms)``."""
        rhos = [float(m[0]) for m in self.moduli(d)]
        f2, f9 = chatter(d, self.W, self.V, self.plants)
        return np.array(rhos), f2, f9

    def __call__(self, d):
        rhos, f2, f9 = self.parts(d)
        if f2 is None or f9 is None:
            return 10.0 + float(rhos.max())
        over = (max(0.0, f2.sign_change_share - self.sign_max) + max(0.0, f9.sign_change_share - self.sign_max)
                + max(0.0, f2.lean_rms_rad / self.cap - 1.0))
        if self.transient is not None:
            over += min(10.0, max(0.0, self.transient_energy(d) / self.transient[1] - 1.0))
        if self.long_duty is not None:
            over += min(10.0, max(0.0, self.long_duty_rms(d) / self.long_duty[1] - 1.0))
        return float(rhos.max()) + 5.0 * over


#: eigenvalue moduli per loop that --method slsqp bounds (the largest few: when the largest of one loop
#: changes from one mode to another, the bound still holds on both)
EPIGRAPH_EIGS = 4


def epigraph_round(crit, make, x, iterations):
    """One round of ``--method slsqp``: the epigraph form of ``--tune``'s problem, ``min t`` over ``(x, t)``
    with ``|eig| <= t`` for the largest moduli of every loop, the Gaussian sign share at 2 and 9 ms
    ``<= --sign-max`` and the lean RMS ``<= cap`` as constraints (scipy's SLSQP, finite-difference
    gradients: D. Kraft, *A software package for sequential quadratic programming*, DFVLR-FB 88-28, 1988).
    The max of eigenvalue moduli is not smooth where two modes cross; bounding each of the largest
    moduli keeps the constraints continuous there. Returns the new ``x`` (the start if SLSQP ends worse)."""
    cache = {}

    def parts(xt):
        key = xt[:-1].tobytes()
        if key not in cache:
            try:
                d = make(xt[:-1])
            except UserError:
                cache[key] = None
            else:
                mods = np.concatenate(crit.moduli(d, EPIGRAPH_EIGS))
                f2, f9 = chatter(d, crit.W, crit.V, crit.plants)
                if f2 is not None:
                    f2 = (f2, [] if crit.transient is None else [crit.transient_energy(d) / crit.transient[1]],
                          [] if crit.long_duty is None else [crit.long_duty_rms(d) / crit.long_duty[1]])
                cache[key] = (mods, f2, f9)
        return cache[key]

    n_cons = (EPIGRAPH_EIGS * len(crit.loops) * (1 if crit.neighbour is None else 2) + 3 + (crit.transient is not None)
              + (crit.long_duty is not None))

    def cons(xt):
        got = parts(xt)
        if got is None:
            return -np.ones(n_cons)
        mods, f2, f9 = got
        n_extra = (crit.transient is not None) + (crit.long_duty is not None)
        if f2 is None or f9 is None:
            chat = [-1.0, -1.0, -1.0] + [-1.0] * n_extra
        else:
            f2, a, b = f2
            chat = [crit.sign_max - f2.sign_change_share, crit.sign_max - f9.sign_change_share,
                    1.0 - f2.lean_rms_rad / crit.cap] + [1.0 - min(r, 10.0) for r in a + b]
        return np.r_[xt[-1] - mods, 10.0 * np.array(chat)]

    start = parts(np.r_[x, 0.0])
    t0 = 2.0 if start is None else float(start[0].max())
    res = scipy.optimize.minimize(lambda xt: xt[-1], np.r_[x, t0], method="SLSQP",
                                  constraints=[dict(type="ineq", fun=cons)],
                                  options=dict(maxiter=iterations, ftol=1e-9, eps=1e-6))

    def J(xx):
        try:
            return crit(make(xx))
        except UserError:
            return 20.0
    return res.x[:-1] if J(res.x[:-1]) <= J(x) else x


def mixed(a, b):
    """The law half-way between the designs ``a`` and ``b``: their numbers averaged (``onboard.schedule.at_speed``
    at the mid speed; the filter, if any, the same in both)."""
    fields = dict((f, 0.5 * (np.asarray(getattr(a, f), dtype=float) + np.asarray(getattr(b, f), dtype=float)))
                  for f in LAW_FIELDS)
    if getattr(a, "M", None) is not None:
        fields["M"] = 0.5 * (a.M + b.M)
    if getattr(a, "K_f", None) is not None:
        fields["K_f"] = 0.5 * (a.K_f + b.K_f)
    return replace(a, **fields)


def tune_at(args, p, base, speed_mps, start=None, neighbour=None):
    """``(design, x)``: the ``--tune`` search at one speed (module docstring), its rounds printed."""
    crit = LoopsCriterion(p, speed_mps, args.loops, args.sign_max, args.lean_cap)
    crit.transient = args.transient
    crit.long_duty = args.duty_rms_at
    dd = args.design_latency_ms[0] / 1000.0
    if args.free == "riccati":
        def make(x):
            return design_at(crit.ss, riccati_settings(base, x), speed_mps)
        x = riccati_start(base, dd)
    else:
        d0 = design_at(crit.ss, centred(base, dd), speed_mps)

        def make(x):
            return design_tune.perturbed(d0, x)
        x = np.zeros(design_tune.n_theta(d0))
        if args.theta is not None:
            theta = list(args.theta)
            if base.duty_filter is not None and len(theta) == len(x) - 3:
                theta += [0.0, 0.0, 0.0]    # a point of the law without the filter: K_f, pole, zero at the start
            if len(theta) != len(x):
                raise UserError("--theta: %d numbers given, the law at d_design %g ms has %d"
                                % (len(theta), 1000 * dd, len(x)))
            x = np.array(theta)
        if start is not None:
            x = np.array(start)
    crit.sample(make(x))
    if neighbour is not None:
        crit.beside(neighbour)

    def J(x):
        try:
            return crit(make(x))
        except UserError:           # no stabilising Riccati solution at these weights
            return 20.0
    print("tune %s, law %s from d_design %g ms at %g m/s; loops %s; sign share <= %g; J at the start %.4f"
          % (args.free, base.kind, 1000 * dd, speed_mps, " ".join("%g@%gms" % (g, 1000 * t) for g, t in args.loops),
             args.sign_max, J(x)), flush=True)
    t0 = time.process_time()
    for r in range(args.rounds):
        if args.method == "slsqp":
            if J(x) >= 10.0:        # unstable at 2 or 9 ms: SLSQP's linearisation has nothing to hold on to there
                x = scipy.optimize.minimize(J, x, method="Nelder-Mead",
                                            options=dict(maxfev=10 * args.evals, xatol=1e-6, fatol=1e-8,
                                                         adaptive=True)).x
            x = epigraph_round(crit, make, x, args.evals)
        else:
            x = scipy.optimize.minimize(J, x, method="Nelder-Mead",
                                        options=dict(maxfev=args.evals, xatol=1e-6, fatol=1e-8, adaptive=True)).x
        rhos, f2, f9 = crit.parts(make(x))
        i = int(np.argmax(rhos))
        print("round %d: J %.4f; largest |eig| %.4f at gain %g, %g ms%s; %s (%.0f s CPU)" % (
            r, J(x), rhos[i], args.loops[i % len(args.loops)][0], 1000 * args.loops[i % len(args.loops)][1],
            " half-way" if i >= len(args.loops) else "",
            "unstable at 2 or 9 ms" if f2 is None or f9 is None else
            "sign %.3f / %.3f, duty %.1f / %.1f %%, lean %.4f deg (cap %.4f)" % (
                f2.sign_change_share, f9.sign_change_share, 100 * f2.duty_rms, 100 * f9.duty_rms,
                math.degrees(f2.lean_rms_rad), math.degrees(crit.cap)), time.process_time() - t0), flush=True)
    d = make(x)
    rhos, f2, f9 = crit.parts(d)     # also with --rounds 0: the figures of the start
    print("per loop: " + "  ".join("%g@%gms %.4f" % (g, 1000 * t, r) for (g, t), r in zip(args.loops, rhos)))
    if crit.transient is not None:
        print("transient at %g ms from a 1-deg lean: sqrt(sum u^2 Ts) %.4f (cap %g)"
              % (1000 * crit.transient[0], crit.transient_energy(d), crit.transient[1]))
    if crit.long_duty is not None:
        print("duty RMS at %g ms under the noise: %.2f %% (cap %g %%)"
              % (1000 * crit.long_duty[0], 100 * crit.long_duty_rms(d), 100 * crit.long_duty[1]))
    if crit.neighbour is not None:
        print("half-way to %g m/s: " % crit.neighbour[0].speed_mps + "  ".join(
            "%g@%gms %.4f" % (g, 1000 * t, r) for (g, t), r in zip(args.loops, rhos[len(args.loops):])))
    for f, t in ((f2, BRICK_S), (f9, CHATTER_S)):
        print("at %g ms: %s" % (1000 * t, "unstable" if f is None else f.describe()))
    if args.free == "riccati":
        q = np.exp(x[:8])
        print("weights: Q %s; duty_change_weight %.4g; torque_noise_power %.4g, %.4g; gyro Rn x %.4g; d_design %.2f ms"
              % (", ".join("%.4g" % v for v in q[:4]), q[4], q[5], q[6], q[7], 1000 * float(np.clip(x[8], 0, MAX_DESIGN_DELAY_S))))
        if base.duty_filter is not None:
            print("duty filter: pole %.6g, zero %.6g, command weight %.6g" % riccati_settings(base, x).duty_filter)
    else:
        print("theta: " + " ".join("%.6g" % v for v in x))
    return d, x


def tune(args, p):
    """``--tune``: at ``--speed``; with ``--out``, at every scheduled speed from ``--below`` on, written as a gains file."""
    base = settings_for(args.law, p, args.weights, args.filter)
    if args.out is None:
        tune_at(args, p, base, args.speed)
        return 0
    from ev3bike.design.delay import delayed_zoh
    from ev3bike.design.gainsfile import write_gains
    from ev3bike.design.schedule import Schedule, check_stability, default_speeds
    s = centred(base, args.design_latency_ms[0] / 1000.0)
    speeds = default_speeds(p)
    tuned = {}
    # from the riding speed outward, each entry from its neighbour's point and bounded half-way to it too
    # (--chain), so that the brick's interpolated law is what was asked for, not only the entries
    first = min((v for v in speeds if v >= args.below), key=lambda v: abs(v - args.speed))
    up = [v for v in speeds if v > first]
    down = [v for v in speeds if args.below <= v < first][::-1]
    starts = read_thetas(args.thetas) if args.thetas else {}
    tuned[first] = tune_at(args, p, base, first, start=starts.get(first))
    for side in (up, down):
        prev = first
        for v in side:
            d_prev, x_prev = tuned[prev]
            start = starts.get(v, x_prev if args.chain else None)
            tuned[v] = tune_at(args, p, base, v, start=start, neighbour=d_prev if args.chain else None)
            prev = v
    designs = []
    for v in speeds:
        if v in tuned:
            designs.append(tuned[v][0])
        else:
            designs.append(design_at(state_space(p, v), s, v))
            print("%g m/s: the centred Riccati design" % v)

    def plant_at(v):        # the check is on the bike as it is: the brick's own latency
        ss = state_space(p, v)
        return delayed_zoh(ss.A, np.asarray(ss.B, dtype=float).reshape(-1, 1), s.sample_time_s, BRICK_S)
    schedule = Schedule(p, s, designs, check_stability(designs, plant_at))
    for c in schedule.failures:
        print("stability check fails: %s" % c.describe())
    command = "python benchmarks/design_box.py " + " ".join(shlex.quote(a) for a in args.argv)
    write_gains(args.out, schedule, command=command, force=args.force)
    print("wrote %s" % args.out)
    return 0


def read_thetas(path):
    """``--thetas FILE``: ``{speed: theta}`` from lines ``SPEED THETA...`` (a run's printed points, one a speed)."""
    out = {}
    try:
        lines = open(path).read().splitlines()
    except OSError as exc:
        raise UserError("--thetas %s: %s" % (path, exc.strerror))
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            values = [float(v) for v in line.split()]
        except ValueError:
            raise UserError("--thetas %s line %d: not SPEED THETA... (numbers)" % (path, n))
        if len(values) < 2:
            raise UserError("--thetas %s line %d: a speed and its theta" % (path, n))
        out[values[0]] = np.array(values[1:])
    return out


def _numbers(text, what):
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError("%s: %r is not a comma-separated list of numbers" % (what, text))
    if not values or not all(math.isfinite(v) and v >= 0 for v in values):
        raise argparse.ArgumentTypeError("%s: %r must be one or more finite numbers >= 0" % (what, text))
    return values


def _duty_filter(text):
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError("--filter: %r is not POLE,ZERO,WEIGHT (three numbers)" % text)
    if not (0 <= values[0] < 1 and -1 <= values[1] < 1 and values[2] >= 0):
        raise argparse.ArgumentTypeError("--filter: %r needs POLE in [0, 1), ZERO in [-1, 1), WEIGHT >= 0" % text)
    return tuple(values)


def _transient(text, option="--transient"):
    t, _, cap = text.partition(":")
    try:
        t, cap = float(t) / 1000.0, float(cap)
    except ValueError:
        raise argparse.ArgumentTypeError("%s: %r is not DELAY_MS:CAP" % (option, text))
    if not (0 <= t <= 0.1 and cap > 0 and math.isfinite(cap)):
        raise argparse.ArgumentTypeError("%s: %r needs a delay in 0-100 ms and a cap > 0" % (option, text))
    return t, cap


def _loops(text):
    out = []
    for item in text.split(","):
        g, _, t = item.partition("@")
        try:
            g, t = float(g), float(t) / 1000.0
        except ValueError:
            raise argparse.ArgumentTypeError("--loops: %r is not GAIN@DELAY_MS" % item)
        if not (g > 0 and 0 <= t <= 0.1 and math.isfinite(g)):
            raise argparse.ArgumentTypeError("--loops: %r needs a gain > 0 and a delay in 0-100 ms" % item)
        out.append((g, t))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--law", choices=("current", "delay"), default="current",
                    help="current: lqr_current with design.current_design's weights (default); delay: lqr_delay, "
                         "the default's")
    ap.add_argument("--weights", metavar="WEIGHTS",
                    help="the Riccati weights instead of the law's own (design_search.py --ride's form)")
    ap.add_argument("--design-latency-ms", type=lambda s: _numbers(s, "--design-latency-ms"), default=[2.0])
    ap.add_argument("--filter", metavar="POLE,ZERO,WEIGHT", type=_duty_filter, default=None,
                    help="the current estimate with a duty filter (lqr_shaped, ev3bike/design/shaping.py): "
                         "b0 (1 - ZERO/z) / (1 - POLE/z) on the duty, WEIGHT per tick on the command squared; "
                         "--free riccati tunes the three too")
    ap.add_argument("--delays-ms", type=lambda s: _numbers(s, "--delays-ms"), default=list(DELAYS_MS))
    ap.add_argument("--gains", type=lambda s: _numbers(s, "--gains"), default=list(GAINS))
    ap.add_argument("--speeds", type=lambda s: _numbers(s, "--speeds"), default=list(SPEEDS))
    ap.add_argument("--speed", type=float, default=0.531, help="m/s: the noise figures and --tune (default 0.531)")
    ap.add_argument("--tune", action="store_true", help="search instead of report (module docstring)")
    ap.add_argument("--free", choices=("riccati", "law"), default="riccati")
    ap.add_argument("--theta", type=lambda t: [float(v) for v in t.split()], default=None,
                    help="--tune --free law: start from these relative changes (as a run prints them), not from 0")
    ap.add_argument("--loops", type=_loops, default=list(GOAL_LOOPS),
                    help="--tune: GAIN@DELAY_MS,... (default the goals': 1@42,0.4@2,2.5@2,1@0,1@9)")
    ap.add_argument("--sign-max", type=float, default=0.12, help="--tune: Gaussian sign share allowed (default 0.12)")
    ap.add_argument("--out", metavar="FILE", help="--tune --free law: tune every entry from --below on, write the gains")
    ap.add_argument("--below", type=float, default=0.45, metavar="MPS",
                    help="--out: entries below this speed are the centred Riccati design (default 0.45 m/s)")
    ap.add_argument("--force", action="store_true", help="--out: write it even if the stability check fails")
    ap.add_argument("--thetas", metavar="FILE",
                    help="--out: start each speed listed in FILE (lines SPEED THETA...) from its theta")
    ap.add_argument("--chain", action="store_true",
                    help="--out: tune from --speed outward, each entry from its neighbour's point and with the loops "
                         "half-way to it bounded too (the brick's interpolated law)")
    ap.add_argument("--check", metavar="GAINS",
                    help="print the --loops' largest |eig| of a gains file's law at every entry and half-way")
    ap.add_argument("--lean-cap", type=float, default=1.2,
                    help="--tune: the lean RMS allowed, x the thesis design's (analytic, 2 ms; default 1.2, the goal's)")
    ap.add_argument("--method", choices=("nelder-mead", "slsqp"), default="nelder-mead",
                    help="--tune: Nelder-Mead on the penalised criterion (default), or SLSQP on its epigraph form "
                         "(the loops' |eig| and the chatter bounds as constraints; --evals its iterations)")
    ap.add_argument("--transient", type=_transient, default=None, metavar="DELAY_MS:CAP",
                    help="--tune: also bound sqrt(sum u^2 Ts) of the loop at DELAY_MS from a 1-deg lean by CAP "
                         "(the kickstand's transient; LoopsCriterion.transient_energy)")
    ap.add_argument("--duty-rms-at", type=lambda t: _transient(t, "--duty-rms-at"), default=None, metavar="DELAY_MS:RMS",
                    help="--tune: also bound the duty's RMS (a fraction) under the simulated bike's noise in the loop "
                         "at DELAY_MS (LoopsCriterion.long_duty_rms)")
    ap.add_argument("--evals", type=int, default=1500)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    if args.check is not None:
        try:
            rows = schedule_loops(load_params("lego"), args.check, args.loops)
        except UserError as exc:
            print("design_box.py: error: %s" % exc, file=sys.stderr)
            return 2
        print("%s: largest |eig| of the loops %s on the true plant" % (
            args.check, " ".join("%g@%gms" % (g, 1000 * t) for g, t in args.loops)))
        for v, kind, rhos in rows:
            print("  %.4f m/s %-7s %s   worst %.4f" % (v, kind, "  ".join("%.4f" % r for r in rhos), max(rhos)))
        return 0
    if args.out is not None and not (args.tune and args.free == "law"):
        ap.error("--out needs --tune --free law")
    if 0.0 in args.gains or not args.speeds or min(args.speeds) <= 0:
        ap.error("--gains and --speeds must be > 0")
    try:
        p = load_params("lego")
        for dd in args.design_latency_ms:
            centred(settings_for(args.law, p, args.weights, args.filter), dd / 1000.0)        # every value checked before any work
        return tune(args, p) if args.tune else report(args, p)
    except UserError as exc:
        print("design_box.py: error: %s" % exc, file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
