"""A search of the design's weights against the envelope goals, by the analytic figures (``ev3bike.design.envelope``).

Issue 10 asks one design for: stays up with an actuator gain of 0.4 and a hidden delay
of 0.04 s, and a duty that changes sign on at most 10 % of ticks (at 0-9 ms latency)
with a lean RMS at most 1.2 times the thesis's. Each candidate here is the default
design's LQR + Kalman predictor with other weights (``Q`` diagonal, the duty-change
weight, the lean and steer torque noise, the gyro's ``Rn`` scale; ``R = 1``, the
brick's 2 ms latency), drawn log-uniformly with a fixed seed, and judged at the
speed the simulated bike rides (0.531 m/s) by:

- ``gain low``: the weakest motor the loop is stable with (``envelope.gain_band``);
  below 0.4 is what the rides need (docs/design.md: every design ridden with the
  band's low end <= 0.394 survived gain 0.4, every one >= 0.398 fell);
- ``+40 ms @0.7``: the loop's largest ``|eig|`` with 40 ms more latency than the brick's
  and the motor at 0.7 of its gain: < 1 is a linear loop that a saturating duty could hold
  with a 0.04 s hidden delay. It is not what the rides show: a delayed loop that is
  unstable there can still ride (the duty saturates in a 4-5 Hz oscillation the lean
  filters out): the thesis's (1.017) stayed up with 0.04 s, the default (1.016) fell
  (docs/design.md, "Searching the weights"). The search reports it; the rides decide;
- ``+40 ms window``: the smallest largest ``|eig|`` of the loop with 40 ms more latency over the
  actuator gains 0.3-1 (``envelope.saturated_window``): a saturating duty acts like a weaker motor,
  so < 1 is a gain at which a growing oscillation can stop growing. Necessary, not sufficient: every
  design ridden with it > 1 fell at 0.04 s; of those with it < 1, some stood and some fell
  (docs/design.md, "The speed-up, the +40 ms window and a fixed-structure tuning");
- the Gaussian sign-change share and duty RMS at 2 and 9 ms latency and the lean RMS
  under the simulated bike's noise (``envelope.noise_figures``); on the rides the
  brick's rounding to whole percent makes the share lower (0.17 -> 8.5 %, 0.37 -> 30 %).

It prints, per set of goals, the candidate with the fewest predicted sign changes:

    python benchmarks/design_search.py                    # 400 candidates, seed 1
    python benchmarks/design_search.py --candidates 2000 --json search.json
    python benchmarks/design_search.py --design-latency-ms 9.9   # designed for a slower brick than it rides

``--ride WEIGHTS`` (repeatable) rides designs instead of searching: ``WEIGHTS`` is
``Q0,Q1,Q2,Q3;duty_change_weight;torque_noise_lean,torque_noise_steer;gyro_Rn_scale`` as the
search prints them (or ``default``, ``thesis``). Each is written into a temporary copy of the
parameters file (``design.new_design``: ``Q``, ``R = 1``, ``torque_noise_power``, ``Rn``;
``design.duty_change_weight``), designed by ``ev3bike design`` into a gains file, and ridden by
``benchmarks/control.py``'s rides: gain 0.4 and delays 0.02 / 0.03 / 0.04 s (stopping at the
first fall) on ``--seeds`` seeds, the duty's reversals (``control.reversal_share``), duty RMS and lean RMS at 0 and 9 ms
latency on ``--chatter-seeds``; it prints the row of docs/design.md's "Ridden" table:

    python benchmarks/design_search.py --ride "53.8,161.7,0.003,0.995;0.657;7.0e-8,4.6e-9;1" --seeds 2

``--low WEIGHTS --below MPS`` rides schedules made of two designs: the entries below ``MPS`` (the
speed-up after the kickstand comes up at 0.3 m/s) designed with ``WEIGHTS``, the others with the
``--ride`` weights; the stability check runs on the mixed schedule as the brick interpolates it, and
a mixed schedule that fails it is refused. The gains file's provenance then records the ``--ride``
weights only (it is a ride file for this benchmark, not one to keep). The thesis's weights with the
brick's latency are ``10,5,10,1;0;1e-7,1e-7;1``:

    python benchmarks/design_search.py --ride "67.9,10.8,57.4,0.272;0.036;3.3e-8,5.6e-6;1.39" \
        --low "10,5,10,1;0;1e-7,1e-7;1" --below 0.5
"""
import argparse
import contextlib
import io
import json
import math
import os
import random
import sys
import tempfile

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from ev3bike.design import envelope  # noqa: E402
from ev3bike.design.schedule import DesignSettings, design_at, quantisation_covariance  # noqa: E402
from ev3bike.errors import UserError  # noqa: E402
from ev3bike.physics import load_params, state_space  # noqa: E402
from ev3bike.physics.params import resolve  # noqa: E402
# benchmarks/control.py by path: `import control` is python-control
from ev3bike.testing.benchmark_scripts import load  # noqa: E402
from ev3bike.testing.sweep import Sweep  # noqa: E402

GAIN_GOAL = 0.4
DELAY_GOAL_S = 0.04
DELAY_GAIN = 0.7
RIDE_DELAYS_S = (0.02, 0.03, 0.04)     # the "Ridden" table's delay column, in increasing severity
CHATTER_LATENCIES_S = (0.0, 0.009)
#: the fields of a --ride string, ';'-separated: (name, how many comma-separated numbers, lowest allowed, strict)
WEIGHT_FIELDS = (("Q", 4, 0.0, False), ("duty_change_weight", 1, 0.0, False),
                 ("torque_noise_power", 2, 0.0, False), ("gyro_Rn_scale", 1, 0.0, True))


def figures(design, W, V, latency_s=0.002):
    """The figures of one design on the bike with the brick's ``latency_s`` (module docstring); None when
    it is unstable there."""
    band = envelope.gain_band(design, latency_s=latency_s)
    if band is None:
        return None
    f2 = envelope.noise_figures(design, W, V, latency_s=latency_s)
    f9 = envelope.noise_figures(design, W, V, latency_s=0.009)
    if f2 is None or f9 is None:
        return None
    return {"gain_low": band[0], "gain_high": band[1],
            "delay40_eig": envelope.max_abs_eig(design, DELAY_GAIN, latency_s + DELAY_GOAL_S),
            "window40": envelope.saturated_window(design, latency_s + DELAY_GOAL_S)[0],
            "sign_2ms": f2.sign_change_share, "sign_9ms": f9.sign_change_share,
            "duty_rms_2ms": f2.duty_rms, "duty_rms_9ms": f9.duty_rms, "lean_rms_deg": math.degrees(f2.lean_rms_rad)}


def candidate(rng):
    def lu(a, b):
        return float(math.exp(rng.uniform(math.log(a), math.log(b))))
    return {"Q": [lu(1, 100), lu(1, 300), lu(1e-3, 100), lu(0.1, 10)], "duty_change_weight": lu(1e-3, 1.0),
            "torque_noise_power": [lu(1e-10, 1e-5), lu(1e-10, 1e-5)], "gyro_Rn_scale": lu(0.3, 3.0)}


def settings_of(c, base):
    Rn = base.Rn.copy()
    Rn[1, 1] *= c["gyro_Rn_scale"]
    return DesignSettings(base.sample_time_s, np.diag(c["Q"]), np.eye(1),
                          np.diag(c["torque_noise_power"]) / base.sample_time_s, Rn, base.latency_s,
                          c["duty_change_weight"])


def parse_weights(text):
    """A ``--ride`` string (module docstring) as a candidate (the keys :func:`candidate` draws); ``default``
    and ``thesis`` are returned as they are. A malformed string raises UserError naming the field."""
    if text.strip() in ("default", "thesis"):
        return text.strip()
    parts = text.split(";")
    if len(parts) != len(WEIGHT_FIELDS):
        raise UserError("--ride %r: expected %d ';'-separated fields (%s), got %d"
                        % (text, len(WEIGHT_FIELDS), "; ".join(f[0] for f in WEIGHT_FIELDS), len(parts)))
    out = {}
    for part, (name, n, lowest, strict) in zip(parts, WEIGHT_FIELDS):
        items = [x.strip() for x in part.split(",")]
        if len(items) != n:
            raise UserError("--ride %r: %s: expected %d comma-separated number%s, got %r"
                            % (text, name, n, "" if n == 1 else "s", part))
        values = []
        for x in items:
            try:
                v = float(x)
            except ValueError:
                raise UserError("--ride %r: %s: %r is not a number" % (text, name, x))
            if not math.isfinite(v) or v < lowest or (strict and v == lowest):
                raise UserError("--ride %r: %s: %r must be a finite number %s %g"
                                % (text, name, x, ">" if strict else ">=", lowest))
            values.append(v)
        out[name] = values if n > 1 else values[0]
    return out


def params_copy(c, directory, params="lego"):
    """A copy of the parameters file ``params`` in ``directory`` whose default design has the weights of
    candidate ``c`` (:func:`settings_of`'s, read back by ``DesignSettings.from_params``); its path.

    ``gyro_Rn_scale`` scales the design's gyro ``Rn`` with the quantisation included, as the search
    does; the file holds ``Rn`` without it (``from_params`` adds it), so a scale that would leave
    the file's entry at or below 0 is refused."""
    import yaml
    p = load_params(params)
    base = DesignSettings.from_params(p)
    quant = quantisation_covariance(p.sensors) if p.design.quantisation_noise else np.zeros((2, 2))
    Rn = np.diag([base.Rn[0, 0], base.Rn[1, 1] * c["gyro_Rn_scale"]]) - quant
    if Rn[1, 1] <= 0:
        lowest = quant[1, 1] / base.Rn[1, 1]
        raise UserError("gyro_Rn_scale: %g would put the gyro's Rn below its quantisation noise alone "
                        "(the file's entry must stay > 0: scale > %.3g)" % (c["gyro_Rn_scale"], lowest))
    path, _ = resolve(params)
    with open(path) as f:
        doc = yaml.safe_load(f)
    doc["design"]["duty_change_weight"] = float(c["duty_change_weight"])
    doc["design"]["new_design"] = {
        "Q": [float(q) for q in c["Q"]], "R": 1.0,
        "torque_noise_power": [float(t) for t in c["torque_noise_power"]],
        "Rn": [float(Rn[0, 0]), float(Rn[1, 1])]}
    fd, out = tempfile.mkstemp(prefix="params-", suffix=".yaml", dir=directory)
    with os.fdopen(fd, "w") as f:
        yaml.safe_dump(doc, f)
    return out


def design_gains(weights, directory):
    """``(gains file, DesignSettings)`` of a ``--ride`` entry, designed by ``ev3bike design``."""
    from ev3bike.cli import main as ev3bike
    c = parse_weights(weights)
    gains = tempfile.mkstemp(prefix="gains-", suffix=".yaml", dir=directory)[1]
    os.unlink(gains)
    if c == "thesis":
        params, argv = "lego", ["lego", "--thesis"]
    elif c == "default":
        params, argv = "lego", ["lego"]
    else:
        params = params_copy(c, directory)
        argv = [params]
    quiet = io.StringIO()
    with contextlib.redirect_stdout(quiet), contextlib.redirect_stderr(quiet):
        status = ev3bike(["design"] + argv + ["--out", gains])
    if status != 0:
        raise RuntimeError("ev3bike design %s failed: %s" % (" ".join(argv), quiet.getvalue().strip()))
    return gains, DesignSettings.from_params(load_params(params), thesis=(c == "thesis"))


def weights_settings(weights, params):
    """The DesignSettings of a ``--ride`` string (or ``default``, ``thesis``) for the bike ``params``."""
    c = parse_weights(weights)
    if c in ("default", "thesis"):
        return DesignSettings.from_params(params, thesis=(c == "thesis"))
    return settings_of(c, DesignSettings.from_params(params))


def mixed_gains(weights, low, below_mps, directory, params="lego"):
    """``(gains file, DesignSettings of the upper entries)``: the schedule of ``params`` with its entries below
    ``below_mps`` designed with the weights ``low`` and the others with ``weights`` (module docstring).

    The stability check is the design tool's, on the mixed schedule (the brick's interpolation between a
    low and an upper entry included); a failing mix, or two designs of different laws, raise UserError.
    """
    from ev3bike.design.gainsfile import write_gains
    from ev3bike.design.schedule import Schedule, bike_plant, check_stability, default_speeds
    p = load_params(params)
    upper, lower = weights_settings(weights, p), weights_settings(low, p)
    if upper.kind != lower.kind:
        raise UserError("--low %r designs a %s law and --ride %r a %s law: a schedule holds one law"
                        % (low, lower.kind, weights, upper.kind))
    if lower.latency_s != upper.latency_s:
        raise UserError("--low and --ride are designed for different latencies (%g, %g s)"
                        % (lower.latency_s, upper.latency_s))
    designs = [design_at(state_space(p, v), lower if v < below_mps else upper, v) for v in default_speeds(p)]

    def plant_at(v):
        return bike_plant(p, v, upper.sample_time_s, upper.latency_s)

    schedule = Schedule(p, upper, designs, check_stability(designs, plant_at))
    gains = tempfile.mkstemp(prefix="gains-mixed-", suffix=".yaml", dir=directory)[1]
    write_gains(gains, schedule)           # refuses (UserError) a mix the stability check fails
    return gains, upper


def ride_rows(args):
    """Ride each ``--ride`` design (module docstring) and print its row of docs/design.md's "Ridden" table."""
    bench = load("control")
    p = load_params("lego")
    W, V = envelope.simulated_bike_noise(p)
    brick_latency_s = DesignSettings.from_params(p).latency_s
    seeds = list(range(1, args.seeds + 1))
    chatter_seeds = list(range(1, args.chatter_seeds + 1))
    # the scratch directory (the parameters and gains copies, the rides' logs) goes whatever ends the sweep;
    # a signal ends it
    with Sweep("ev3bike-design-ride-", args.jobs, "design_search.py") as rides:
        return _ride_rows_in(args, bench, p, W, V, brick_latency_s, seeds, chatter_seeds, rides)


def _ride_rows_in(args, bench, p, W, V, brick_latency_s, seeds, chatter_seeds, rides):
    """:func:`ride_rows` in the sweep ``rides`` (its scratch directory made and removed by the caller)."""
    work = rides.directory
    if args.low is None:
        designed = [design_gains(w, work) for w in args.ride]  # every string checked before any ride
    else:
        designed = [mixed_gains(w, args.low, args.below, work) for w in args.ride]
        print("below %g m/s: the entries of %s" % (args.below, args.low))
    print("| weights | gain low | +40 ms @0.7 | +40 ms window | Gaussian sign 2 ms | ridden: gain 0.4 (%d seeds) | ridden: delay "
          "| ridden: duty reversals 0 / 9 ms, duty RMS, lean RMS (%d seeds) |" % (len(seeds), len(chatter_seeds)))
    print("|---|---|---|---|---|---|---|---|", flush=True)
    for weights, (gains, st) in zip(args.ride, designed):
        f = figures(design_at(state_space(p, args.speed), st, args.speed), W, V, brick_latency_s)
        rf = bench.ride_gains(gains, args.duration, work)
        chains = rides.imap(bench.envelope_chain, [("gain_low", rf, seeds, args.duration, work, [GAIN_GOAL]),
                                                   ("delay", rf, seeds, args.duration, work, RIDE_DELAYS_S)])
        chatter = rides.imap(bench.ride_metrics, [(rf, sd, [], work, ["steer_latency_s=%g" % lat])
                                                  for lat in CHATTER_LATENCIES_S for sd in chatter_seeds])
        (gain_ok, ridden_g), (delay_ok, ridden_d) = list(chains)
        ms = list(chatter)
        rides.ridden += ridden_g + ridden_d + sum(m["sim_s"] for m in ms)
        if delay_ok is None:
            delay = "%g falls" % RIDE_DELAYS_S[0]
        elif delay_ok == RIDE_DELAYS_S[-1]:
            delay = "%g ok" % delay_ok
        else:
            delay = "%g ok, %g falls" % (delay_ok, RIDE_DELAYS_S[list(RIDE_DELAYS_S).index(delay_ok) + 1])
        by_lat = [bench._mean_row(ms[i * len(chatter_seeds):(i + 1) * len(chatter_seeds)])
                  for i in range(len(CHATTER_LATENCIES_S))]
        up = [r["up"] for r in by_lat]
        print("| %s | %s | %.3f | %.4f | %.3f | %s | %s | %s / %s %%, %s / %s %%, %s / %s deg%s |" % (
            weights, "%.3f" % f["gain_low"] if f else "unstable", f["delay40_eig"] if f else float("nan"),
            f["window40"] if f else float("nan"),
            f["sign_2ms"] if f else float("nan"), "stays up" if gain_ok is not None else "falls", delay,
            "%.1f" % (100 * by_lat[0]["sign_changes"]), "%.1f" % (100 * by_lat[1]["sign_changes"]),
            "%.1f" % by_lat[0]["duty_rms_pct"], "%.1f" % by_lat[1]["duty_rms_pct"],
            "%.3f" % by_lat[0]["lean_rms_deg"], "%.3f" % by_lat[1]["lean_rms_deg"],
            "" if all(u.split("/")[0] == u.split("/")[1] for u in up) else " (up: %s)" % " / ".join(up)),
            flush=True)
    print("rode %.0f s simulated" % rides.ridden)
    return 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--candidates", type=int, default=400)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--speed", type=float, default=0.531)
    ap.add_argument("--design-latency-ms", type=float, default=None,
                    help="the latency the candidates are designed for (default the parameters' 2 ms; the bike "
                         "keeps the brick's 2 ms): a conservative design")
    ap.add_argument("--json", metavar="FILE")
    ap.add_argument("--ride", action="append", metavar="WEIGHTS",
                    help="ride this design instead of searching (module docstring; repeatable)")
    ap.add_argument("--seeds", type=int, default=2, help="--ride: seeds 1..N of the gain and delay rides (default 2)")
    ap.add_argument("--chatter-seeds", type=int, default=3,
                    help="--ride: seeds 1..N of the 0 and 9 ms rides (default 3)")
    ap.add_argument("--duration", type=float, default=60.0, help="--ride: ride length, s (default 60)")
    ap.add_argument("--low", metavar="WEIGHTS", help="--ride: the weights of the entries below --below (module docstring)")
    ap.add_argument("--below", type=float, default=0.5, metavar="MPS",
                    help="--ride --low: the speed below which the entries are --low's (default 0.5 m/s)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="--ride: rides in this many processes")
    args = ap.parse_args(argv)
    if args.ride:
        if min(args.seeds, args.chatter_seeds, args.jobs) < 1:
            ap.error("--seeds, --chatter-seeds and --jobs must be >= 1")
        try:
            for w in args.ride + ([args.low] if args.low is not None else []):
                parse_weights(w)
            return ride_rows(args)
        except UserError as exc:
            print("design_search.py: error: %s" % exc, file=sys.stderr)
            return 2
    p = load_params("lego")
    W, V = envelope.simulated_bike_noise(p)
    ss = state_space(p, args.speed)
    base = DesignSettings.from_params(p)
    brick_latency_s = base.latency_s
    if args.design_latency_ms is not None:
        base.latency_s = args.design_latency_ms / 1000.0
        base.check()
    thesis = figures(design_at(ss, DesignSettings.from_params(p, thesis=True), args.speed), W, V)
    lean_cap = 1.2 * thesis["lean_rms_deg"]
    default = DesignSettings.from_params(p)
    rows = [dict(name="thesis", **thesis), dict(name="default", **figures(design_at(ss, default, args.speed), W, V))]
    rng = random.Random(args.seed)
    found = []
    for i in range(args.candidates):
        c = candidate(rng)
        try:
            f = figures(design_at(ss, settings_of(c, base), args.speed), W, V, brick_latency_s)
        except (UserError, np.linalg.LinAlgError):
            # design_at's refusal of a draw with no stabilising Riccati solution (its UserError), or a
            # Lyapunov solve that fails on a loop at the edge; any other error is a bug and stops the search
            f = None
        if f is not None:
            found.append(dict(c, **f))
    goals = {
        "lean only": lambda r: True,
        "gain 0.4": lambda r: r["gain_low"] < GAIN_GOAL,
        "delay 0.04": lambda r: r["delay40_eig"] < 1.0,
        "gain 0.4 + delay 0.04": lambda r: r["gain_low"] < GAIN_GOAL and r["delay40_eig"] < 1.0,
        "gain 0.4 + window": lambda r: r["gain_low"] < GAIN_GOAL and r["window40"] < 1.0,
    }
    print("%d candidates at %g m/s, %d stable; lean RMS cap %.4f deg (1.2 x the thesis's %.4f)"
          % (args.candidates, args.speed, len(found), lean_cap, thesis["lean_rms_deg"]))
    head = "%-24s %5s %9s %9s %9s %11s %11s %9s" % ("goals", "n", "gain low", "+40ms@0.7", "window", "sign 2/9ms",
                                                  "duty 2/9ms", "lean")
    print(head)

    def line(label, n, r):
        print("%-24s %5s %9.3f %9.4f %9.4f %5.3f/%5.3f %5.2f/%5.2f %7.4f" % (
            label, n, r["gain_low"], r["delay40_eig"], r["window40"], r["sign_2ms"], r["sign_9ms"], 100 * r["duty_rms_2ms"],
            100 * r["duty_rms_9ms"], r["lean_rms_deg"]))
    for r in rows:
        line(r["name"], "", r)
    best = {}
    for label, ok in goals.items():
        pool = [r for r in found if ok(r) and r["lean_rms_deg"] <= lean_cap]
        if not pool:
            print("%-24s %5d  none" % (label, 0))
            continue
        b = min(pool, key=lambda r: r["sign_2ms"] + r["sign_9ms"])
        best[label] = b
        line(label, len(pool), b)
    for label, b in best.items():
        print("  %-22s Q %s, duty_change_weight %.3g, torque_noise_power %s, gyro Rn x %.2f" % (
            label, ", ".join("%.3g" % q for q in b["Q"]), b["duty_change_weight"],
            ", ".join("%.2g" % t for t in b["torque_noise_power"]), b["gyro_Rn_scale"]))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"reference": rows, "best": best, "candidates": found}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
