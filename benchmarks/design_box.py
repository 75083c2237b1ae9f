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

``--out FILE`` (with ``--free law``) tunes every scheduled speed from ``--below`` on with the package's tuning
(:mod:`ev3bike.design.tune`, what ``ev3bike design --tune`` runs from the parameters' ``design.tuned_design``),
here with this command's weights, loops and bounds: from the speed nearest ``--speed`` outward, each entry from
its neighbour's numbers with the loops half-way to it bounded too, ``--rounds`` sweeps (0: the centred Riccati
design everywhere), and writes the schedule as a gains file after the whole-loop check on the bike with the
brick's 2 ms (``--force`` writes a failing one), to ride with ``benchmarks/control.py --gains NAME=FILE``. The
current estimate can be written only for a ``d_design`` within the tick (the brick's ``lqr_current`` takes one
past duty).

    python benchmarks/design_box.py --design-latency-ms 2,9,20,30,40         # the centred current estimate
    python benchmarks/design_box.py --law delay --design-latency-ms 2,20,40  # the default's weights, lqr_delay
    python benchmarks/design_box.py --tune --free riccati --sign-max 0.12 --design-latency-ms 12
    python benchmarks/design_box.py --tune --free law --loops "1@42,0.4@2,2.5@2,1@0,1@9" --sign-max 1

``--method slsqp`` (session 8) solves the epigraph form of the same problem instead of Nelder-Mead on the penalised
sum (:func:`ev3bike.design.tune.epigraph_round`: ``min t`` with ``|eig| <= t`` for the largest moduli of every
loop and the sign share and lean bounds as constraints; for ``--free law`` with the exact gradient of
:mod:`ev3bike.design.sensitivity`, since session 9). ``--chain`` is what ``--out`` always does now (kept so that
session 8's commands parse); ``--check FILE`` prints a gains file's loops at every entry and half-way.
``--filter POLE,ZERO,WEIGHT`` puts a filter state on the current estimate's duty (``lqr_shaped``,
:mod:`ev3bike.design.shaping`; analysis only, no brick law): ``--free riccati`` tunes its three numbers too,
``--free law`` its gain ``K_f``, pole and zero (a ``--theta`` of the law without it starts at the identity filter).

``--transient DELAY_MS:CAP`` and ``--duty-rms-at DELAY_MS:RMS`` bound the long-delay loop's duty itself, its
response to a 1-deg lean and its RMS under the simulated bike's noise: a linearly stable 42-ms loop whose duty
saturates falls (docs/design.md, "Session 8"); ``--thetas FILE`` starts each speed of ``--out`` from its own point.
``gains/default.yaml`` is written by ``ev3bike design lego --tune`` (the command in its header; its 2-ms sheet is the tuned law).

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

from ev3bike.design import envelope  # noqa: E402
from ev3bike.design.tune import (CHATTER_S, LoopsCriterion, chatter, epigraph_round, lean_cap_rad,  # noqa: E402
                                 n_theta, penalised, perturbed)
from ev3bike.design.schedule import LAW_FIELDS, DesignSettings, design_at  # noqa: E402
from ev3bike.errors import UserError  # noqa: E402
from ev3bike.physics import load_params, state_space  # noqa: E402

DELAYS_MS = (0, 2, 9, 20, 30, 40, 45)
GAINS = (0.4, 0.6, 1.0, 2.5)
SPEEDS = (0.3, 0.35, 0.4, 0.45, 0.5, 0.531, 0.6, 0.65)
#: the goals' loops, one effect at a time: (gain, true delay s); 42 ms = the brick's 2 ms + the 0.04 s
GOAL_LOOPS = ((1.0, 0.042), (0.4, 0.002), (2.5, 0.002), (1.0, 0.0), (1.0, 0.009))
BRICK_S = 0.002      # the brick's expected latency (lego.yaml's design.latency_s)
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
        f2, f9 = chatter(design_at(state_space(p, args.speed), s, args.speed), W, V, BRICK_S)

        def fig(f):
            return "unstable" if f is None else "sign %.3f, duty %.1f %%, lean %.4f deg" % (
                f.sign_change_share, 100 * f.duty_rms, math.degrees(f.lean_rms_rad))
        print("d_design %5.1f ms: box max |eig| %.4f at %g m/s, %g ms, gain %g;  at %g m/s 2 ms: %s; 9 ms: %s"
              % ((dd_ms, worst[0]) + worst[1] + (args.speed, fig(f2), fig(f9))))
        print("\n".join(rows), flush=True)
    return 0


def schedule_loops(p, path, loops):
    """``[(speed, where, |eig| per loop)]``: a gains file's law (``lqr_current``, ``lqr_delay`` or
    ``lqr_current_by_latency``: the one it blends at the brick's measured 2 ms, ``lqr_current_by_latency.law_at``, its
    ``K M`` blended as formed; a hidden delay is not measured) on the true plant at every entry and half-way between
    neighbours (the brick's interpolated numbers, ``onboard.schedule.at_speed``), for each ``(gain, delay)`` of
    ``loops``. A hidden delay rides through every speed of the speed-up, not only the one ``--tune`` looked at."""
    from types import SimpleNamespace
    from ev3bike.onboard.gains import load_gains
    from ev3bike.onboard.laws import lqr_current_by_latency
    from ev3bike.onboard.schedule import at_speed
    g = load_gains(path)
    entries = g.schedule
    if g.controller["kind"] == "lqr_current_by_latency":
        names = LAW_FIELDS + ("KM",)

        def law_at(v):
            return lqr_current_by_latency.law_at(entries, BRICK_S, v, names)
    else:
        names = LAW_FIELDS + (("M",) if hasattr(entries[0], "M") else ())

        def law_at(v):
            return at_speed(entries, v, names)
    speeds = sorted(set(e.speed_mps for e in entries))
    where = [(v, "entry") for v in speeds] + [(0.5 * (a + b), "between") for a, b in zip(speeds, speeds[1:])]
    out = []
    for v, kind in sorted(where):
        ss = state_space(p, v)
        law = dict(zip(names, (np.array(a, dtype=float) for a in law_at(v))))
        d = SimpleNamespace(A=ss.A, B=ss.B, C=np.array(g.output_matrix, dtype=float), sample_time_s=g.sample_time_s,
                            latency_s=BRICK_S, M=law.pop("M", None), KM=law.pop("KM", None), **law)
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


def tune_at(args, p, base, speed_mps, start=None, neighbour=None):
    """``(design, x)``: the ``--tune`` search at one speed (module docstring), its rounds printed.

    The simpler search, for analysis at one speed: ``--rounds`` rounds of one method from one start. The
    package's :func:`ev3bike.design.tune.tune_entry` (what ``ev3bike design --tune`` and ``--out`` run) adds
    the staging without the 42-ms bounds, the extra round and the second start."""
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
            return perturbed(d0, x)
        x = np.zeros(n_theta(d0))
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
    # the exact gradient for the current estimate's own numbers (ev3bike.design.sensitivity); else differences
    exact = args.free == "law" and base.duty_filter is None
    if neighbour is not None:
        crit.beside(neighbour)

    def J(x):
        return penalised(crit, make, x)
    print("tune %s, law %s from d_design %g ms at %g m/s; loops %s; sign share <= %g; J at the start %.4f"
          % (args.free, base.kind, 1000 * dd, speed_mps, " ".join("%g@%gms" % (g, 1000 * t) for g, t in args.loops),
             args.sign_max, J(x)), flush=True)
    t0 = time.process_time()
    for r in range(args.rounds):
        if args.method == "slsqp":
            if J(x) >= 10.0:        # unstable at 2 or 9 ms, or the 42-ms bounds infinite: SLSQP has no slope there
                x = scipy.optimize.minimize(J, x, method="Nelder-Mead",
                                            options=dict(maxfev=10 * args.evals, xatol=1e-6, fatol=1e-8,
                                                         adaptive=True)).x
            x = epigraph_round(crit, make, x, args.evals, d0 if exact else None)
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
    """``--tune``: at ``--speed``; with ``--out``, at every scheduled speed from ``--below`` on, by the package's
    tuning (:func:`ev3bike.design.tune.tune_schedule`, what ``ev3bike design --tune`` runs) with this command's
    weights, loops and bounds, each entry from ``--thetas``' point where it has one, written as a gains file
    after the whole-loop check on the bike at the brick's 2 ms (``--force`` writes a failing one)."""
    base = settings_for(args.law, p, args.weights, args.filter)
    if args.out is None:
        tune_at(args, p, base, args.speed)
        return 0
    if args.filter is not None or args.law != "current":
        raise UserError("--out tunes the current estimate's own numbers (lqr_current): no --filter, --law current")
    from ev3bike.design.gainsfile import write_gains
    from ev3bike.design.schedule import Schedule, bike_plant, default_speeds
    from ev3bike.design.tune import TuneSettings, tune_schedule, whole_loop_checks
    s = centred(base, args.design_latency_ms[0] / 1000.0)
    tuning = TuneSettings(loops=tuple(args.loops), sign_share_max=args.sign_max, lean_cap=args.lean_cap,
                          transient=args.transient, duty_rms=args.duty_rms_at, iterations=args.evals,
                          below_mps=args.below, polish=max(0, args.rounds - 1))
    p = replace(p, design=replace(p.design, design_speed=args.speed))     # the chain starts nearest --speed
    if args.rounds == 0:        # no search: the centred Riccati design at every speed
        designs = [design_at(state_space(p, v), s, v) for v in default_speeds(p)]
    else:
        designs, _ = tune_schedule(p, s, tuning, starts=read_thetas(args.thetas) if args.thetas else None,
                                   log=lambda line: print(line, flush=True))

    def plant_at(v):        # the check is on the bike as it is: the brick's own latency
        return bike_plant(p, v, s.sample_time_s, BRICK_S)
    schedule = Schedule(p, s, designs, whole_loop_checks(designs, plant_at))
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
                    help="--out always tunes from --speed outward, each entry from its neighbour's point and with the "
                         "loops half-way to it bounded too (the package's tuning, ev3bike.design.tune); the flag is "
                         "kept so that session 8's commands still parse")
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
    ap.add_argument("--evals", type=int, default=1500,
                    help="--tune: Nelder-Mead evaluations, or SLSQP iterations per round (--method slsqp, --out)")
    ap.add_argument("--rounds", type=int, default=2,
                    help="--tune: rounds at --speed; with --out the sweeps over the schedule (0: the Riccati design)")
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
