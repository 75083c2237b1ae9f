"""Control quality on the simulated bike: the thesis's gains against the new design, same rides.

Each ride goes through the real runtime (``python3 -m ev3bike --once`` in-process,
the fake backend), no obstacle, ``--time-limit`` seconds, per seed, per latency
(``--world steer_latency_s=D``: each tick's steer duty acts D after the tick's
sensor reads; the simulated bike's default is the brick's expected 2 ms; in [0, 10) ms, within the tick.
Since b498774 the simulated bike applies the duty at that instant exactly, 3 ms as 3 and 9 as 9; before, at
the nearest of its 2-ms substeps, so session 7's 3- and 9-ms rows rode 4 and 10 ms, its review #1)
and per hidden effect. Figures over the free-riding ticks (kickstand up, run
phase) of each log:

- lean RMS: the simulated bike's true lean (``World.lean_rad``, as ``World.truth()`` has it; deg), not the estimate;
- duty RMS: RMS of ``steer_pct`` (%);
- sign changes (reversals): share of consecutive free-riding ticks whose duty's sign differs from the
  sign of the last non-zero duty before it, so +3 -> 0 -> -3 counts once: a reversal through a zero tick
  is still a reversal for the motor and the gears (:func:`reversal_share`); ``strict`` (the figure printed
  before 2026-12-20's session 6) counts only adjacent ticks of opposite sign and misses those;
- saturated: share of ticks with ``|steer_pct| = 100``;
- up: the ride reached its time limit without a fall or an emergency stop.

Each row is the seeds' mean; ``+-se`` is the standard error of the mean reversal share (the seeds' sample
standard deviation over sqrt(seeds)), and ``--json`` keeps each seed's share (``sign_changes_per_seed``):
how near a mean may sit to the 10 % goal before more seeds are needed. After the table, one line per design
but ``thesis`` judges issue 10's goals over the latency rows (:func:`latency_goals`: reversals <= 10 % and duty
RMS <= 8 % at every latency, lean RMS <= 1.2x the thesis gains' at 0 ms, up in every ride), naming the worst
row; ``--envelope`` says ``met`` or ``MISSED`` against each effect's goal size, and how the design rides at its
largest size (lean RMS, duty RMS, share saturated: a bounded bang-bang oscillation also stays "up"); ``--lab-model`` whether the lab
model's design beats the thesis's on lean RMS, duty RMS and reversals, and stays up as often (:func:`lab_model_goal`).

    python benchmarks/control.py                       # the issue's table: 3 seeds, 60 s, 0-9 ms
    python benchmarks/control.py --seeds 1 --duration 20 --latencies-ms 0,6
    python benchmarks/control.py --envelope            # largest size each design survives, per effect
    python benchmarks/control.py --envelope --envelope-latency-ms 9   # the same with the steer 9 ms late
    python benchmarks/control.py --lab-model           # the lab's model of a ride, designed for, ridden

``--envelope-latency-ms MS``: the envelope's rides with the steer ``MS`` late (``--world steer_latency_s``), the
runtime measuring it as on a brick that slow; a law scheduled on the measured latency (``lqr_current_by_latency``)
then rides its sheet for ``MS``, and the hidden effect comes on top of it (a hidden delay is not measured).

``--lab-model``: for each of ``--lab-effects`` hidden in the simulated bike, a 40-s identification
ride on the thesis's gains with a PRBS dither (``ev3bike.testing.rides.runtime_ride``), then
``ev3bike lab add LOG --effect NAME`` (the lab fits the effect's size), then ``ev3bike design
MODEL.yaml``; the three designs (thesis, default, lab model) then ride that bike.

``--gains NAME=FILE`` (repeatable) replaces the two designs compared
(default: thesis=gains/thesis.yaml, new=gains/default.yaml, the current-estimate law; the law on
the prediction, the default until 2026-12-21, is gains/delay.yaml).

``--jobs N`` rides in N processes (default: one per CPU; each ride is the same as in one
process, so the figures are too). The last line says how fast the sweep went: simulated
seconds ridden per second of wall clock and per CPU second (every process's), with the
load average before and after.
"""
import argparse
import io
import json
import math
import os
import resource
import sys
import tempfile
import time

# before numpy: the rides fork into worker processes (--jobs), and one BLAS thread each is all they use
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import yaml  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)

from ev3bike.onboard.log import COLUMNS  # noqa: E402
from ev3bike.testing.sweep import Sweep  # noqa: E402

DEFAULT_GAINS = (("thesis", os.path.join(REPO, "gains", "thesis.yaml")),
                 ("new", os.path.join(REPO, "gains", "default.yaml")))
HIDDEN = ("none", "gain:gain=0.6", "deadzone:width=0.08", "delay:delay_s=0.02", "backlash:width_rad=0.05",
          "coulomb:torque_nm=0.005")
# effect -> (parameter, sizes tried, in increasing severity) for the envelope
ENVELOPE = {
    "delay": ("delay_s", [0.01, 0.02, 0.03, 0.04, 0.05, 0.06]),
    "gain_low": ("gain", [0.8, 0.6, 0.5, 0.4, 0.3, 0.2]),
    "gain_high": ("gain", [1.5, 2.0, 2.5, 3.0]),   # the effect allows up to 3
    "backlash": ("width_rad", [0.02, 0.05, 0.1, 0.15, 0.2]),
    "deadzone": ("width", [0.05, 0.1, 0.15, 0.2, 0.3]),
    "coulomb": ("torque_nm", [0.0025, 0.005, 0.01, 0.015, 0.02]),
}
TICK_S = 0.01
ENVELOPE_GOAL = {"delay": 0.04, "gain_low": 0.4, "gain_high": 2.5, "backlash": 0.1, "deadzone": 0.15,
                 "coulomb": 0.01}


def _effect_name(key):
    return "gain" if key.startswith("gain") else key


def ride_gains(src, duration_s, directory):
    """A copy of the gains file ``src`` that rides ``duration_s`` with no excitation."""
    with open(src) as f:
        data = yaml.safe_load(f)
    data["machine"]["time_limit_s"] = float(duration_s)
    data["excitation"] = {"kind": "none"}
    fd, path = tempfile.mkstemp(suffix=".yaml", dir=directory)
    with os.fdopen(fd, "w") as f:
        yaml.safe_dump(data, f)
    return path


def ride(gains_path, seed, effects, directory, world=()):
    """One ride through the runtime; ``(log rows as a dict of arrays, true lean per tick in rad, status, summary)``."""
    import glob
    from ev3bike.onboard.main import main

    truth = []

    def factory(args, backend):
        from ev3bike.sim import backend as fake
        hw = fake.from_args(args)
        read = hw.gyro_dps

        def gyro_dps():
            # hw.world each tick: opening the hardware makes a new world for a file with two gyros
            truth.append(hw.world.lean_rad)
            return read()
        hw.gyro_dps = gyro_dps
        return hw

    log_dir = tempfile.mkdtemp(dir=directory)
    argv = ["--once", "--backend", "fake", "--gains", gains_path, "--seed", str(seed), "--obstacle-m", "none",
            "--log-dir", log_dir]
    for e in effects:
        argv += ["--effect", e]
    for w in world:
        argv += ["--world", w]
    out, err = io.StringIO(), io.StringIO()
    status = main(argv, hardware_factory=factory, stdin=io.StringIO(), out=out, err=err)
    logs = sorted(glob.glob(os.path.join(log_dir, "*.csv")))
    if not logs:
        raise RuntimeError("no log: %s %s" % (out.getvalue(), err.getvalue()))
    rows, end = [], ""
    with open(logs[-1]) as f:
        for line in f:
            if line.startswith("#"):
                if line.startswith("# end:"):
                    end = line[6:].strip()
                continue
            if line.startswith("tick"):
                continue
            rows.append(line.rstrip("\n").split(","))
    cols = {name: [r[i] for r in rows] for i, name in enumerate(COLUMNS)}
    return cols, np.array(truth[:len(rows)], dtype=float), status, end


def reversal_share(duty):
    """Share of the ticks ``1..n-1`` on which the duty reverses: its sign is opposite to that of the last
    non-zero duty before it. Zero duties carry the previous sign on (the motor is still turning, the gears
    still loaded that way), so ``+3, 0, -3`` is one reversal over two tick pairs, where adjacent signs alone
    (``s[1:] * s[:-1] < 0``) see none."""
    s = np.sign(np.asarray(duty, dtype=float))
    if len(s) < 2:
        return float("nan")
    last = np.maximum.accumulate(np.where(s != 0, np.arange(len(s)), -1))   # index of the last non-zero so far
    held = np.where(last >= 0, s[np.maximum(last, 0)], 0.0)
    return float(np.mean(held[1:] * held[:-1] < 0))


def metrics(cols, lean_true, end):
    phase = np.array(cols["phase"])
    up = np.array(cols["kick_up"], dtype=int) == 1
    free = up & (phase == "run")
    pct = np.array(cols["steer_pct"], dtype=float)[free]
    lean = lean_true[:len(phase)][free[:len(lean_true)]] if len(lean_true) else np.zeros(0)
    n = len(pct)
    if n < 2:
        return {"ticks": n, "lean_rms_deg": float("nan"), "duty_rms_pct": float("nan"), "sign_changes": float("nan"),
                "sign_changes_strict": float("nan"), "saturated": float("nan"), "up": False, "end": end}
    s = np.sign(pct)
    strict = np.mean(s[1:] * s[:-1] < 0)
    stayed = "reason=time" in end or "time_limit" in end or "time limit" in end
    return {"ticks": n, "lean_rms_deg": float(np.degrees(np.sqrt(np.mean(lean ** 2)))),
            "duty_rms_pct": float(np.sqrt(np.mean(pct ** 2))), "sign_changes": reversal_share(pct),
            "sign_changes_strict": float(strict),
            "saturated": float(np.mean(np.abs(pct) >= 100)), "up": bool(stayed), "end": end}


def ride_metrics(task):
    """:func:`metrics` of one ride, ``task = (gains_path, seed, effects, directory, world)``, with
    ``sim_s``, the simulated seconds it rode (a worker process returns this small dict, not the log)."""
    gains, seed, effects, directory, world = task
    cols, lean, status, end = ride(gains, seed, effects, directory, world)
    m = metrics(cols, lean, end)
    m["sim_s"] = len(cols["tick"]) * TICK_S
    return m


def survives(gains, seeds, duration_s, effects, directory, ridden=None, rides=None, world=()):
    """Whether every seed's ride stays up (stops at the first that does not); ``ridden`` gets their sim_s,
    ``rides`` their :func:`metrics`; ``world``: ``--world`` settings of every ride."""
    for seed in seeds:
        m = ride_metrics((gains, seed, effects, directory, tuple(world)))
        if ridden is not None:
            ridden.append(m["sim_s"])
        if rides is not None:
            rides.append(m)
        if not m["up"]:
            return False
    return True


def envelope_edge(task):
    """The largest size of one effect a design survives (sizes in increasing severity, stopping at the
    first it does not) and how it rides there: ``(size or None, simulated seconds ridden, the seeds' mean
    figures at that size or None)``. "Up for 60 s" does not tell a stable loop from a bounded saturated
    oscillation (results/control-delay.txt: every design at 0.03 s of delay), so the duty RMS and the share
    saturated at the edge say which. ``task = (key, gains, seeds, duration_s, directory[, sizes[, world]])``:
    ``sizes`` (None: :data:`ENVELOPE`'s) replaces that key's; ``world``, ``--world`` settings of every ride (the
    steer latency the runtime measures, which a law scheduled on it follows; the hidden effect comes on top)."""
    key, gains, seeds, duration_s, directory = task[:5]
    param, sizes = ENVELOPE[key]
    if len(task) > 5 and task[5] is not None:
        sizes = task[5]
    world = task[6] if len(task) > 6 else ()
    best, ridden, at = None, [], None
    for size in sizes:
        spec = "%s:%s=%g" % (_effect_name(key), param, size)
        ms = []
        if not survives(gains, seeds, duration_s, [spec], directory, ridden, ms, world):
            break
        best, at = size, {k: float(np.mean([m[k] for m in ms])) for k in ("lean_rms_deg", "duty_rms_pct", "saturated")}
    return best, sum(ridden), at


def envelope_chain(task):
    """:func:`envelope_edge` without the figures: ``(size or None, simulated seconds ridden)``."""
    return envelope_edge(task)[:2]


def warm(gains_files):
    """Read and check the ride files and the bike's parameters here, before the rides fork, as the
    rides keep them (``load_gains(keep=True)``, ``load_params``), and make one simulated bike: every
    worker then inherits the checked files, and the modules a first ride imports (``numpy.random``'s
    generators, the plant's), and its first ride reads as a process's later rides do (one reading
    and one import here instead of one per worker)."""
    from ev3bike.onboard.gains import load_gains
    from ev3bike.physics import load_params
    from ev3bike.sim.backend import FakeHardware
    for path in gains_files:
        load_gains(path, keep=True)
    FakeHardware(load_params("lego"))


def _cpu_s():
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _mean_row(ms):
    """The seeds' mean figures, with each seed's reversal share and their standard error (the sample
    standard deviation over sqrt(seeds); None for one seed, which has no spread, and JSON's null, where a NaN
    would make two identical tables unequal): how far the mean's last digit can be trusted."""
    flips = [m["sign_changes"] for m in ms]
    se = float(np.std(flips, ddof=1) / math.sqrt(len(flips))) if len(flips) > 1 else None
    return {"lean_rms_deg": float(np.mean([m["lean_rms_deg"] for m in ms])),
            "duty_rms_pct": float(np.mean([m["duty_rms_pct"] for m in ms])),
            "sign_changes": float(np.mean(flips)), "sign_changes_se": se,
            "sign_changes_per_seed": [float(f) for f in flips],
            "sign_changes_strict": float(np.mean([m["sign_changes_strict"] for m in ms])),
            "saturated": float(np.mean([m["saturated"] for m in ms])),
            "up": "%d/%d" % (sum(m["up"] for m in ms), len(ms))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=3, help="seeds 1..N (default 3)")
    ap.add_argument("--duration", type=float, default=60.0, help="ride length, s (default 60)")
    ap.add_argument("--latencies-ms", default="0,3,6,9")
    ap.add_argument("--hidden", default=",".join(HIDDEN[1:]),
                    help="hidden effects at zero latency, ';'-separated --effect specs ('' for none)")
    ap.add_argument("--gains", action="append", default=None, metavar="NAME=FILE")
    ap.add_argument("--envelope", action="store_true", help="the robustness envelope instead of the table")
    ap.add_argument("--envelope-latency-ms", type=float, default=None, metavar="MS",
                    help="the envelope's rides at this steer latency (--world steer_latency_s; default the simulated "
                         "bike's, the brick's expected 2 ms): what a law scheduled on the measured latency stands there")
    ap.add_argument("--lab-model", action="store_true", help="design from the lab's model of a ride (above)")
    ap.add_argument("--lab-effects", default="deadzone:width=0.08;gain:gain=0.6;delay:delay_s=0.02")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                    help="rides in this many processes at once (default: one per CPU, %(default)s here)")
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    args = ap.parse_args(argv)
    if args.jobs < 1:
        ap.error("--jobs must be >= 1, got %d" % args.jobs)
    for ms in [m for m in args.latencies_ms.split(",") if m]:      # before any ride: the runtime refuses the same
        try:
            ok = 0.0 <= float(ms) < 1000.0 * TICK_S
        except ValueError:
            ok = False
        if not ok:
            ap.error("--latencies-ms: %r is not a latency in [0, %g) ms (within the tick)" % (ms, 1000.0 * TICK_S))
    if args.envelope_latency_ms is not None and not 0.0 <= args.envelope_latency_ms < 1000.0 * TICK_S:
        ap.error("--envelope-latency-ms: %g is not a latency in [0, %g) ms (within the tick)"
                 % (args.envelope_latency_ms, 1000.0 * TICK_S))
    if args.envelope_latency_ms is not None and not args.envelope:
        # the table's rides take their latencies from --latencies-ms; ignoring this one would ride another latency
        ap.error("--envelope-latency-ms: only with --envelope (the table's latencies are --latencies-ms)")
    envelope_world = (() if args.envelope_latency_ms is None
                      else ("steer_latency_s=%g" % (args.envelope_latency_ms / 1000.0),))
    designs = DEFAULT_GAINS if not args.gains else [tuple(g.split("=", 1)) for g in args.gains]
    seeds = list(range(1, args.seeds + 1))
    load0, wall0, cpu0 = os.getloadavg()[0], time.perf_counter(), _cpu_s()
    results = {"seeds": seeds, "duration_s": args.duration, "table": [], "envelope": {}}
    # the scratch directory (the rides' gains copies and logs) goes whatever ends the sweep; a signal ends it
    with Sweep("ev3bike-control-", args.jobs, "control.py") as rides:
        work = rides.directory
        ride_files = {name: ride_gains(path, args.duration, work) for name, path in designs}
        if args.jobs > 1:
            warm(ride_files.values())
        if args.lab_model:
            results["lab_model"] = lab_model_rows(args, designs, ride_files, seeds, work, rides)
            results["lab_model_goal"] = lab_model_goal(results["lab_model"])
            for effect, (met, worse) in results["lab_model_goal"].items():
                print("goal, %s: the lab model's design better than the thesis's on every figure: %s"
                      % (effect, "met" if met else "MISSED (not better on %s)" % ", ".join(worse)))
        elif not args.envelope:
            table_rows(args, designs, ride_files, seeds, work, rides, results["table"])
            results["goals"] = latency_goals(results["table"])
            for name, g in results["goals"].items():
                print(describe_goals(name, g))
        else:
            results["envelope_latency_ms"] = args.envelope_latency_ms      # None: the simulated bike's default
            if args.envelope_latency_ms is not None:
                print("envelope rides at a steer latency of %g ms (--world steer_latency_s), the effect on top"
                      % args.envelope_latency_ms)
            print("%-10s %-7s %-12s %-5s %-7s %s" % ("effect", "design", "largest ok", "goal", "verdict",
                                                     "there: lean RMS, duty RMS, saturated"))
            chains = [(key, name) for key in ENVELOPE for name, _ in designs]
            tasks = [(key, ride_files[name], seeds, args.duration, work, None, envelope_world) for key, name in chains]
            results["envelope_edge"] = {}
            for (key, name), (best, ridden, at) in zip(chains, rides.imap(envelope_edge, tasks)):
                rides.ridden += ridden
                results["envelope"].setdefault(key, {})[name] = best
                results["envelope_edge"].setdefault(key, {})[name] = at
                print("%-10s %-7s %-12s %-5g %-7s %s" % (
                    key, name, "none" if best is None else "%g" % best, ENVELOPE_GOAL[key],
                    "met" if envelope_met(key, best) else "MISSED", "-" if at is None else
                    "%.3f deg, %.1f %%, %.1f %%" % (at["lean_rms_deg"], at["duty_rms_pct"], 100 * at["saturated"])),
                    flush=True)
    wall, cpu = time.perf_counter() - wall0, _cpu_s() - cpu0
    results["speed"] = {"jobs": rides.jobs, "simulated_s": rides.ridden, "wall_s": wall, "cpu_s": cpu,
                        "x_wall": rides.ridden / wall, "x_cpu": rides.ridden / cpu if cpu else float("nan"),
                        "load_average": [load0, os.getloadavg()[0]]}
    print("sweep: %.0f s simulated in %.1f s wall, %.1f s CPU (%d process%s): %.0fx real time (wall), "
          "%.0fx per CPU second; load average %.1f -> %.1f on %d CPUs"
          % (rides.ridden, wall, cpu, rides.jobs, "" if rides.jobs == 1 else "es", results["speed"]["x_wall"],
             results["speed"]["x_cpu"], load0, os.getloadavg()[0], os.cpu_count() or 1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


#: issue 10's goals at every latency: reversals and duty RMS at most these shares, the lean RMS at most this
#: multiple of the thesis gains' at 0 ms
REVERSALS_MAX, DUTY_RMS_MAX_PCT, LEAN_MAX_X_THESIS = 0.10, 8.0, 1.2


def envelope_met(key, best):
    """Whether the largest size survived reaches the goal's (``gain_low`` counts down: 0.4 is harsher than 0.5)."""
    if best is None:
        return False
    goal = ENVELOPE_GOAL[key]
    return best <= goal if key == "gain_low" else best >= goal


def latency_goals(rows, thesis="thesis"):
    """Issue 10's latency goals for each design but ``thesis`` over the table's ``latency`` rows: per goal
    ``(met, worst figure, its case)``; the lean against ``thesis``'s at 0 ms, so none without that row.
    The reversals are judged on the seeds' mean, as the issue states them; ``+-se`` says how close that is."""
    lat = [r for r in rows if r["case"].startswith("latency ")]
    ref = [r["lean_rms_deg"] for r in lat if r["design"] == thesis and r["case"] == "latency 0 ms"]
    out = {}
    for name in sorted(set(r["design"] for r in lat) - {thesis}, key=[r["design"] for r in lat].index):
        mine = [r for r in lat if r["design"] == name]

        def worst(key, scale=1.0):
            r = max(mine, key=lambda r: r[key] if r[key] == r[key] else math.inf)    # a NaN (a fall) is the worst
            return r[key] * scale, r["case"]
        g = {}
        flips, case = worst("sign_changes")
        g["reversals"] = (flips <= REVERSALS_MAX, flips, case)
        duty, case = worst("duty_rms_pct")
        g["duty_rms_pct"] = (duty <= DUTY_RMS_MAX_PCT, duty, case)
        if ref:
            lean, case = worst("lean_rms_deg", 1.0 / ref[0])
            g["lean_x_thesis"] = (lean <= LEAN_MAX_X_THESIS, lean, case)
        down = [r["case"] for r in mine if r["up"].split("/")[0] != r["up"].split("/")[1]]
        g["up"] = (not down, len(down), ", ".join(down) or "-")
        out[name] = g
    return out


def describe_goals(name, goals):
    """One line of :func:`latency_goals`' verdicts for design ``name``."""
    def verdict(ok):
        return "met" if ok else "MISSED"
    parts = ["reversals <= %g %%: %s (worst %.2f %%, %s)" % ((100 * REVERSALS_MAX, verdict(goals["reversals"][0]),
                                                             100 * goals["reversals"][1], goals["reversals"][2])),
             "duty RMS <= %g %%: %s (worst %.2f %%, %s)" % ((DUTY_RMS_MAX_PCT, verdict(goals["duty_rms_pct"][0]))
                                                          + goals["duty_rms_pct"][1:])]
    if "lean_x_thesis" in goals:
        parts.append("lean <= %gx the thesis's at 0 ms: %s (worst %.3fx, %s)" % (
            (LEAN_MAX_X_THESIS, verdict(goals["lean_x_thesis"][0])) + goals["lean_x_thesis"][1:]))
    parts.append("up: %s (%s)" % (verdict(goals["up"][0]), "every ride" if goals["up"][0] else goals["up"][2]))
    return "goals, %s: %s" % (name, "; ".join(parts))


def table_rows(args, designs, ride_files, seeds, work, rides, out):
    """The issue's table: per latency and hidden effect, per design, the seeds' mean figures (printed, and
    appended to ``out``)."""
    cases = [("latency %s ms" % ms, [], ["steer_latency_s=%g" % (float(ms) / 1000.0)])
             for ms in args.latencies_ms.split(",") if ms]
    cases += [("hidden " + h, [h], []) for h in args.hidden.replace(",", ";").split(";") if h and h != "none"]
    print("%-28s %-7s %9s %9s %8s %7s %8s %8s %6s" % ("case", "design", "lean RMS", "duty RMS", "reversal",
                                                       "+-se", "strict", "sat", "up"))
    groups = [(label, name) for label, _, _ in cases for name, _ in designs]
    tasks = [(ride_files[name], seed, effects, work, world)
             for label, effects, world in cases for name, _ in designs for seed in seeds]
    done = rides.imap(ride_metrics, tasks)
    for label, name in groups:
        ms = [next(done) for _ in seeds]
        rides.ridden += sum(m["sim_s"] for m in ms)
        row = {"case": label, "design": name}
        row.update(_mean_row(ms))
        out.append(row)
        se = "-" if row["sign_changes_se"] is None else "%.2f %%" % (100 * row["sign_changes_se"])
        print("%-28s %-7s %7.3f deg %7.2f %% %7.2f %% %7s %7.1f %% %6.2f %% %6s" % (
            label, name, row["lean_rms_deg"], row["duty_rms_pct"], 100 * row["sign_changes"],
            se, 100 * row["sign_changes_strict"], 100 * row["saturated"], row["up"]), flush=True)


def lab_model_effect(task):
    """For one hidden effect: the lab's model of an identification ride, the design from it and its
    ride file; ``(fit, ride file of that design, simulated seconds of the identification ride)``."""
    from ev3bike.cli import main as ev3bike
    from ev3bike.testing.rides import runtime_ride
    import contextlib
    spec, duration_s, work = task
    name = spec.split(":")[0]
    # a directory of the task's own: two sizes of one effect (gain:gain=0.6;gain:gain=1.5) may run at once
    # in two workers (--jobs), and their model and gains files must not take each other's place
    work = tempfile.mkdtemp(prefix="lab-%s-" % name, dir=work)
    log = runtime_ride(os.path.join(work, "id"), (spec,), seed=7, duration_s=40.0, amplitude=0.1)
    with open(log) as f:
        ridden = sum(1 for line in f if line[:1].isdigit()) * TICK_S
    model = os.path.join(work, "model-%s.yaml" % name)
    quiet = io.StringIO()
    with contextlib.redirect_stdout(quiet), contextlib.redirect_stderr(quiet):
        if ev3bike(["lab", "add", log, "--effect", name, "--out", model]) != 0:
            raise RuntimeError("lab add failed: %s" % quiet.getvalue())
        gains = os.path.join(work, "gains-%s.yaml" % name)
        if ev3bike(["design", model, "--out", gains]) != 0:
            raise RuntimeError("design failed: %s" % quiet.getvalue())
    with open(model) as f:
        fitted = yaml.safe_load(f)["effects"]
    fit = ", ".join("%s=%s" % (k, v) for e in fitted for k, v in e.items() if k != "name")
    return fit, ride_gains(gains, duration_s, work), ridden


#: the figures of a lab-model row on which the lab model's design must beat the thesis's (lower is better)
LAB_MODEL_FIGURES = ("lean_rms_deg", "duty_rms_pct", "sign_changes")


def lab_model_goal(rows, thesis="thesis", lab="lab model"):
    """Issue 10's lab-model goal per hidden effect: ``(met, figures on which it is not better)``: the lab
    model's design rides that bike better than ``thesis`` on lean RMS, duty RMS and reversals (lower, on the
    seeds' means) and stays up in as many rides. An effect without both rows is not judged."""
    by = {(r["effect"], r["design"]): r for r in rows}
    out = {}
    for effect in dict.fromkeys(r["effect"] for r in rows):
        if (effect, thesis) not in by or (effect, lab) not in by:
            continue
        t, m = by[(effect, thesis)], by[(effect, lab)]
        worse = [k for k in LAB_MODEL_FIGURES if not m[k] < t[k]]        # a NaN (a fall) is never better
        if int(m["up"].split("/")[0]) < int(t["up"].split("/")[0]):
            worse.append("up")
        out[effect] = (not worse, worse)
    return out


def lab_model_rows(args, designs, ride_files, seeds, work, rides):
    """Identify each hidden effect with the lab, design from its model, ride the three designs."""
    rows = []
    print("%-28s %-9s %-26s %9s %9s %8s %6s" % ("hidden effect", "design", "lab's fit", "lean RMS", "duty RMS",
                                                 "reversal", "up"))
    specs = [s for s in args.lab_effects.split(";") if s]
    found = list(rides.imap(lab_model_effect, [(spec, args.duration, work) for spec in specs]))
    names = [n for n, _ in designs] + ["lab model"]
    tasks = [(ride_files[design] if design in ride_files else lab_file, seed, [spec], work, ())
             for spec, (fit, lab_file, _) in zip(specs, found) for design in names for seed in seeds]
    done = rides.imap(ride_metrics, tasks)
    for spec, (fit, _, ridden) in zip(specs, found):
        rides.ridden += ridden
        for design in names:
            ms = [next(done) for _ in seeds]
            rides.ridden += sum(m["sim_s"] for m in ms)
            row = {"effect": spec, "design": design, "fit": fit}
            row.update(_mean_row(ms))
            del row["saturated"]
            rows.append(row)
            print("%-28s %-9s %-26s %7.3f deg %7.2f %% %7.1f %% %6s" % (
                spec, design, fit if design == "lab model" else "", row["lean_rms_deg"], row["duty_rms_pct"],
                100 * row["sign_changes"], row["up"]), flush=True)
    return rows


if __name__ == "__main__":
    sys.exit(main())
