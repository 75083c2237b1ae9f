"""Instructions per tick on the emulated brick: the onboard runtime vs the plain baseline, ARM926, armel CPython.

    bash benchmarks/emulated_brick/setup.sh         # once, as root (Debian 12)
    python benchmarks/emulated.py [--json PATH] [--interpreters PY,PY]

Each ride runs on Debian's armel CPython 3.11 under ``qemu-arm -cpu arm926`` with
the icount plugin, over a fresh fake sysfs tree whose simulated bike (seed 0,
``gains/default.yaml``) this process advances in lock step with the guest's
clock (``ev3bike.testing.emulated``):

1. the onboard program, ``python3 -m ev3bike --backend ev3 --once``, unchanged, from
   the bundle ``deploy/deploy.py`` copies to the brick;
2. the same with the parts of a tick (reads, estimator, controller, log row,
   writes) wrapped in markers, whose cost the guest's calibration block
   measures and this script takes out;
3. and 4. the plain baseline of ``benchmarks/cpu.py`` (``_rig.Baseline``:
   ev3dev2 properties, filterpy, numpy, csv), as many ticks, plain and marked.

A tick's instructions are those between the clock's return from one sleep and
its next sleep (less one marker's cost); the first and last tick of a ride
(merged with start-up and shut-down) are left out. Milliseconds at 300 MHz are
``instructions x CPI / 300e6`` for the CPI range in ``CPI`` (see
docs/benchmarks.md, "The emulated brick", for why that range).

``--interpreters``: host (x86-64) CPythons, e.g. 3.6 and 3.11, each rides the
onboard program under ``qemu-x86_64`` with the same plugin; the ratio of their
run-phase instructions per tick is the adjustment from 3.11 to an older
interpreter (the brick runs 3.5.3; Debian no longer serves an armel 3.5).
"""
import argparse
import collections
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from _rig import GAINS, REPO, SEED  # noqa: E402  (benchmarks/: the shared rig puts the repository on the path)

from ev3bike.testing import emulated  # noqa: E402
from ev3bike.testing.sweep import Sweep  # noqa: E402
CLOCK_HZ = 300e6
#: The ARM926EJ-S cycles per instruction range used for milliseconds (docs/benchmarks.md).
CPI = (1.5, 2.0, 3.0)
#: The goal: the run-phase tick under 5 ms at 300 MHz with CPI 1.5; onboard / baseline <= 1/5.
GOAL_MS, GOAL_CPI, GOAL_RATIO = 5.0, 1.5, 0.2
#: The previous estimate's inputs (benchmarks/estimate.py): seconds of sysfs per access (docs/benchmarks.md, "What the brick costs":
#: ~0.9 ms for three accesses on stretch; ~0.9 ms per pread on Python 3.4), both including the user side.
C_SYSFS_MS = (0.3, 0.9)
ESTIMATE_JSON = os.path.join(HERE, "results", "estimate.json")
DEFAULT_INTERPRETERS = ["/root/.pyenv/versions/3.6.15/bin/python3.6", "/root/.pyenv/versions/3.11.7/bin/python3.11"]


def _world(root, gains):
    from ev3bike.sim import World
    from ev3bike.testing.sysfs_kernel import SysfsWorld, build_tree
    tree = build_tree(root, gains.hardware)
    return tree, SysfsWorld(tree, World(seed=SEED, n_gyros=len(gains.hardware["gyros"])), gains.hardware)


def _log_phases(path):
    with open(path) as f:
        lines = [line.rstrip("\n").split(",") for line in f if not line.startswith("#")]
    col = lines[0].index("phase")
    return [row[col] for row in lines[1:]]


def ride(kind, gains, work, parts=False, python=None, ticks=None, extra=()):
    """One ride on the emulated brick; returns the analysed figures (see :func:`analyse`).

    ``extra``: more options of ``python3 -m ev3bike`` (onboard only), e.g. ``--telemetry``."""
    d = tempfile.mkdtemp(dir=work)
    tree, world = _world(os.path.join(d, "sys"), gains)
    if kind == "onboard":
        logs = os.path.join(d, "logs")
        args = ["onboard", "--backend", "ev3", "--sysfs-root", tree.root, "--once",
                "--log-dir", logs, "--gains", gains.path] + list(extra)
    else:
        log = os.path.join(d, "baseline.csv")
        args = ["baseline", tree.root, gains.path, str(ticks), log]
    start = time.time()
    # The onboard program as deploy/deploy.py ships it to the brick.
    bundle = emulated.brick_bundle(os.path.join(d, "ev3bike")) if kind == "onboard" else None
    trace = os.path.join(d, "trace.icount")     # in the sweep's directory: gone with it, whatever ends the sweep
    run = emulated.run_guest(args, world, parts=parts, python=python, code_dir=bundle, trace_path=trace)
    os.unlink(trace)                            # read (run.trace): a ride's trace need not wait for the end
    wall = time.time() - start
    if run.returncode != 0:
        raise SystemExit("the %s ride failed on the emulated brick (exit %s):\n%s"
                         % (kind, run.returncode, run.stderr[-3000:]))
    if kind == "onboard":
        names = os.listdir(logs)
        phases = _log_phases(os.path.join(logs, names[0]))
    else:
        phases = ["run"] * ticks
    # The onboard loop does not sleep before tick 0 (its deadline is now); the baseline's asks anyway.
    out = analyse(run, phases, tree.root, first_tick=1 if kind == "onboard" else 0,
                  latency_paths=(tree["gyro0"].attr("value0"), tree["steer"].attr("duty_cycle_sp")))
    out["wall_s"] = wall
    return out


def analyse(run, phases, sysfs_root, first_tick=1, latency_paths=None):
    """Instructions per tick by phase (and by part when the guest marked them), sysfs calls per tick.

    ``latency_paths`` (the gyro's ``value0``, the steer motor's ``duty_cycle_sp``):
    also the instructions from the gyro's read to the steer duty's write in the
    ticks that write one, and the sysfs calls in between (the latency the
    simulated bike applies a duty at, ``WorldConfig.steer_latency_s``).
    """
    info = emulated.announced(run)
    marker = int(info["marker"])
    abi = run.abi
    cal = emulated.calibration(run.trace, marker, abi)
    segs = emulated.tick_segments(run.trace, marker, abi)
    # Segment i runs tick i + first_tick; the last tick runs into the shut-down and is left out.
    if len(segs) != len(phases) - 1 - first_tick:
        raise RuntimeError("%d tick segments for %d logged ticks" % (len(segs), len(phases)))
    sysfs_fds = {fd for fd, path in run.fds.items() if path.startswith(sysfs_root + os.sep)}
    names = info["parts"].split("|") if "parts" in info else None
    by_phase = collections.defaultdict(list)
    mix = collections.defaultdict(collections.Counter)      # phase -> instructions, blocks, mem
    parts = collections.defaultdict(collections.Counter)
    sysfs = collections.Counter()
    for i, (a, b) in enumerate(segs):
        phase = phases[i + first_tick]
        n = run.trace.syscalls[b].count - run.trace.syscalls[a].count - cal["marker"]
        by_phase[phase].append(n)
        sa, sb = run.trace.syscalls[a], run.trace.syscalls[b]
        mix[phase].update({"instructions": sb.count - sa.count, "blocks": sb.blocks - sa.blocks,
                           "mem": sb.mem - sa.mem})
        for s in run.trace.syscalls[a:b]:
            if s.a1 in sysfs_fds and s.num in (abi.pread64, abi.pwrite64, abi.read, abi.write, abi.lseek):
                sysfs[phase] += 1
        if names:
            got, calls = emulated.split_parts(run.trace, a, b, marker, names, abi)
            for part, count in got.items():
                parts[phase][part] += count
            for part, k in calls.items():
                parts[phase][part] -= k * (cal["inside"] - cal["call"])
                parts[phase]["other"] -= k * (cal["wrapped"] - cal["inside"])
            parts[phase]["other"] -= cal["marker"]
    latency = collections.defaultdict(list)
    if latency_paths:
        gyro_fds = {fd for fd, path in run.fds.items() if path == latency_paths[0]}
        duty_fds = {fd for fd, path in run.fds.items() if path == latency_paths[1]}
        for i, (a, b) in enumerate(segs):
            read_at, between = None, 0
            for s in run.trace.syscalls[a:b]:
                if read_at is None:
                    if s.a1 in gyro_fds and s.num in (abi.pread64, abi.read):
                        read_at = s.count
                elif s.a1 in duty_fds and s.num in (abi.pwrite64, abi.write):
                    latency[phases[i + first_tick]].append((s.count - read_at, between))
                    break
                elif s.a1 in sysfs_fds:
                    between += 1
    everything = [n for ns in by_phase.values() for n in ns]
    start_up = run.trace.syscalls[segs[0][0]].count if segs else None
    result = {
        "abi": abi.name, "total_instructions": run.trace.total, "instructions_before_tick_1": start_up,
        "calibration": cal, "ticks_measured": len(everything),
        "whole": _stats(everything),
        "phases": {p: _stats(ns) for p, ns in sorted(by_phase.items())},
        "sysfs_calls_per_tick": sum(sysfs.values()) / float(len(everything)),
        "read_to_write": {p: {"ticks": len(v), "instructions": _stats([n for n, _ in v]),
                              "sysfs_between": sum(k for _, k in v) / float(len(v))}
                          for p, v in sorted(latency.items())},
        "mix": {p: {"instructions_per_block": m["instructions"] / float(m["blocks"]),
                    "mem_per_instruction": m["mem"] / float(m["instructions"]),
                    "in_cache_cpi": in_cache_cpi(m["instructions"], m["blocks"], m["mem"])}
                for p, m in sorted(mix.items())},
    }
    if names:
        result["parts_per_tick"] = {
            p: {part: c / float(len(by_phase[p])) for part, c in sorted(counter.items())}
            for p, counter in sorted(parts.items())}
        total = collections.Counter()
        for counter in parts.values():
            total.update(counter)
        result["parts_per_tick"]["whole"] = {part: c / float(len(everything)) for part, c in sorted(total.items())}
    return result


def _stats(ns):
    ns = sorted(ns)
    return {"ticks": len(ns), "mean": sum(ns) / float(len(ns)), "median": statistics.median(ns),
            "p99": ns[min(len(ns) - 1, int(0.99 * len(ns)))], "max": ns[-1]}


def in_cache_cpi(instructions, blocks, mem):
    """Bounds on the ARM926EJ-S's cycles per instruction with every access in cache, from the measured mix.

    ARM9E-S TRM (ARM DDI 0165B) ch. 8: most instructions issue in one cycle; a
    taken branch (B, BL, BX, a load to the PC) takes three, i.e. two more; a load
    whose result the next instruction uses interlocks for one cycle (two for a
    byte or halfword). A block ends at each branch, taken or not. Low: half the
    branches taken, no interlock; high: every branch taken, every memory access
    interlocked. Cache misses (16 KB + 16 KB on the AM1808, no L2) come on top.
    """
    b = blocks / float(instructions)
    m = mem / float(instructions)
    return (1.0 + 2.0 * 0.5 * b, 1.0 + 2.0 * b + m)


def adjustment(versions):
    """Run-phase instructions of the oldest host CPython over those of the 3.11 one (None without both)."""
    by = {}
    for r in versions.values():
        by[tuple(int(x) for x in r["version"].split("."))] = r["phases"]["run"]["mean"]
    new = [v for v in by if v[:2] == (3, 11)]
    if not new or len(by) < 2:
        return None
    old = min(by)
    return {"from": "%d.%d.%d" % new[0], "to": "%d.%d.%d" % old, "factor": by[old] / by[new[0]]}


def brick_estimate(fig):
    """The run-phase tick on the brick: instructions x CPI / 300 MHz (x the version factor) + sysfs x c_sysfs.

    The sysfs term is the previous estimate's (its c_sysfs include the user side,
    which the instruction count also holds: it leans high).
    """
    on = fig["onboard"]
    n = on["phases"]["run"]["mean"]
    factor = (fig.get("adjustment") or {}).get("factor", 1.0)
    out = {"version_factor": factor, "cpu_ms": {}, "tick_ms": {}}
    for cpi in (CPI[0], CPI[-1]):
        cpu = ms(n, cpi) * factor
        out["cpu_ms"]["CPI %.1f" % cpi] = cpu
        for c in C_SYSFS_MS:
            out["tick_ms"]["CPI %.1f c=%.1f" % (cpi, c)] = cpu + on["sysfs_calls_per_tick"] * c
    if os.path.exists(ESTIMATE_JSON):
        with open(ESTIMATE_JSON) as f:
            est = json.load(f)
        row = [r for r in est["rows"] if r["runtime"] == "onboard run phase"][0]
        out["previous"] = {"F": est["F"], "pc_cpu_us": row["pc_cpu_us"],
                           "cpu_ms": row["pc_cpu_us"] * 1e-3 * est["F"], "tick_ms": row["brick_ms"]}
    return out


def ms(instructions, cpi):
    return instructions * cpi / CLOCK_HZ * 1e3


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", metavar="PATH", help="also write the figures to this file")
    parser.add_argument("--interpreters", default=",".join(p for p in DEFAULT_INTERPRETERS if os.path.exists(p)),
                        help="comma-separated host CPythons for the version adjustment ('' for none; "
                             "default: pyenv's 3.6.15 and 3.11.7 where present)")
    parser.add_argument("--no-parts", action="store_true", help="skip the marked rides (parts of a tick)")
    parser.add_argument("--gains", metavar="FILE", default=GAINS,
                        help="ride this gains file (default: gains/default.yaml), e.g. another law's tick")
    parser.add_argument("--telemetry", action="store_true",
                        help="also ride with --telemetry to a loopback watcher (docs/telemetry.md): the "
                             "instructions the stream adds to a tick (its sendto's kernel work is the host's)")
    args = parser.parse_args(argv)
    from ev3bike.errors import UserError
    from ev3bike.onboard.gains import load_gains
    try:                    # a bad --gains is one line, before any ride or scratch directory
        gains = load_gains(os.path.abspath(args.gains))
    except UserError as e:
        # the file is at fault, not the command line: no usage block before the line
        print("emulated.py: error: --gains: %s" % e, file=sys.stderr)
        return 2
    why = emulated.missing()
    if why:
        print("emulated brick: %s" % why, file=sys.stderr)
        return 2
    figures = {"clock_hz": CLOCK_HZ, "cpi": CPI, "seed": SEED, "gains": os.path.relpath(gains.path, REPO)}
    # the rides' trees, bundles, logs and traces go whatever ends the benchmark; a signal ends it (one line)
    with Sweep("ev3bike-emulated-", 1, "emulated.py") as sweep:
        work = sweep.directory
        onboard = ride("onboard", gains, work)
        n_ticks = onboard["ticks_measured"] + 2
        baseline = ride("baseline", gains, work, ticks=n_ticks)
        figures["onboard"], figures["baseline"] = onboard, baseline
        if args.telemetry:
            sys.path.insert(0, HERE)
            import _rig
            sink = _rig.TelemetrySink()
            try:
                figures["onboard_telemetry"] = ride("onboard", gains, work,
                                                    extra=["--telemetry", sink.address])
            finally:
                received = sink.close()
            figures["onboard_telemetry"]["datagrams_received"] = received
        if not args.no_parts:
            figures["onboard_parts"] = ride("onboard", gains, work, parts=True)
            figures["baseline_parts"] = ride("baseline", gains, work, parts=True, ticks=n_ticks)
        versions = {}
        for py in [p for p in args.interpreters.split(",") if p]:
            r = ride("onboard", gains, work, python=py)
            r["version"] = subprocess.run([py, "-c", "import sys; print('%d.%d.%d' % sys.version_info[:3])"],
                                          check=True, capture_output=True, text=True).stdout.strip()
            versions[py] = r
        figures["interpreters"] = versions
        figures["adjustment"] = adjustment(versions)
    figures["brick_estimate"] = brick_estimate(figures)
    report(figures)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(figures, f, sort_keys=True, indent=1)
    return 0


def report(fig):
    on, base = fig["onboard"], fig["baseline"]
    run = on["phases"]["run"]
    print("emulated brick: Debian armel CPython 3.11 under qemu-arm -cpu arm926, icount plugin; "
          "%d ticks measured per ride" % on["ticks_measured"])
    print("start-up (imports, gains, hardware open) to tick 1: %.0f M instructions onboard, %.0f M baseline"
          % (on["instructions_before_tick_1"] / 1e6, base["instructions_before_tick_1"] / 1e6))
    print("%-26s %9s %9s %9s   %s" % ("instructions per tick", "mean", "median", "max", "ms at 300 MHz, CPI "
                                        + " / ".join("%.1f" % c for c in CPI) + " (mean; max at CPI 3)"))
    rows = [("onboard, whole ride", on["whole"])]
    rows += [("onboard, %s phase" % p, s) for p, s in sorted(on["phases"].items())]
    rows.append(("baseline", base["whole"]))
    for name, s in rows:
        print("%-26s %9.0f %9.0f %9.0f   %s; %.2f" % (name, s["mean"], s["median"], s["max"],
                                                    " / ".join("%.2f" % ms(s["mean"], c) for c in CPI),
                                                    ms(s["max"], CPI[-1])))
    ratio_whole = on["whole"]["mean"] / base["whole"]["mean"]
    ratio_run = run["mean"] / base["whole"]["mean"]
    print("onboard / baseline: whole ride %.3f (1/%.1f), run phase %.3f (1/%.1f)"
          % (ratio_whole, 1 / ratio_whole, ratio_run, 1 / ratio_run))
    for name, r in (("onboard, run phase", on["mix"]["run"]), ("baseline", base["mix"]["run"])):
        print("%s: %.1f instructions per branch, %.2f memory accesses per instruction -> in-cache CPI %.2f-%.2f"
              % ((name, r["instructions_per_block"], r["mem_per_instruction"]) + tuple(r["in_cache_cpi"])))
    print("sysfs calls per tick (the guest's own): onboard %.2f, baseline %.2f"
          % (on["sysfs_calls_per_tick"], base["sysfs_calls_per_tick"]))
    lat = on.get("read_to_write", {}).get("run")
    factor = (fig.get("adjustment") or {}).get("factor", 1.0)
    if lat:
        print("gyro read -> steer duty write (run phase, %d ticks that write): %.0f instructions (median; max %.0f), "
              "%.2f sysfs calls between: %.2f-%.2f ms at CPI %.1f-%.1f x%.2f, + %.2f x %.1f-%.1f ms of sysfs"
              % (lat["ticks"], lat["instructions"]["median"], lat["instructions"]["max"], lat["sysfs_between"],
                 ms(lat["instructions"]["median"], CPI[0]) * factor, ms(lat["instructions"]["median"], CPI[-1]) * factor,
                 CPI[0], CPI[-1], factor, 1 + lat["sysfs_between"], C_SYSFS_MS[0], C_SYSFS_MS[1]))
    run_ms = ms(run["mean"], GOAL_CPI)
    print("goal: run-phase tick %.2f ms at CPI %.1f (goal < %.0f ms): %s; ratio %.3f (goal <= %.2f): %s"
          % (run_ms, GOAL_CPI, GOAL_MS, "met" if run_ms < GOAL_MS else "NOT met",
             ratio_run, GOAL_RATIO, "met" if ratio_run <= GOAL_RATIO else "NOT met"))
    tm = fig.get("onboard_telemetry")
    if tm:
        print("with telemetry streaming (%d datagrams received): instructions per tick, whole ride %.0f (%+.0f), "
              "run phase %.0f (%+.0f); onboard / baseline: whole ride 1/%.1f, run phase 1/%.1f (goal <= 0.20: %s)"
              % (tm["datagrams_received"], tm["whole"]["mean"], tm["whole"]["mean"] - on["whole"]["mean"],
                 tm["phases"]["run"]["mean"], tm["phases"]["run"]["mean"] - run["mean"],
                 base["whole"]["mean"] / tm["whole"]["mean"], base["whole"]["mean"] / tm["phases"]["run"]["mean"],
                 "met" if tm["phases"]["run"]["mean"] / base["whole"]["mean"] <= GOAL_RATIO else "NOT met"))
    for key in ("onboard_parts", "baseline_parts"):
        if key not in fig:
            continue
        p = fig[key]
        clean = fig[key.split("_")[0]]
        print("%s by part (instructions per tick, markers' cost taken out; the marked ride's total %.0f vs %.0f "
              "unmarked, whole ride):" % (key.split("_")[0], sum(p["parts_per_tick"]["whole"].values()),
                                          clean["whole"]["mean"]))
        for phase, partd in sorted(p["parts_per_tick"].items()):
            print("  %-10s %s" % (phase, ", ".join("%s %.0f" % kv for kv in sorted(partd.items(), key=lambda kv: -kv[1]))))
    vers = fig.get("interpreters") or {}
    if vers:
        print("host CPythons under qemu-x86_64, onboard ride, run-phase instructions per tick (mean):")
        for py, r in sorted(vers.items()):
            print("  %-8s %10.0f   (%s)" % (r["version"], r["phases"]["run"]["mean"], py))
    adj = fig.get("adjustment")
    if adj:
        print("version adjustment: CPython %s executes %.2fx the instructions of %s for the run-phase tick"
              % (adj["to"], adj["factor"], adj["from"]))
    est = fig["brick_estimate"]
    print("brick, run-phase tick: CPU %s ms (x%.2f for the older CPython); with sysfs %.2f x %s ms: %s ms"
          % (" / ".join("%.2f" % v for k, v in sorted(est["cpu_ms"].items())), est["version_factor"],
             on["sysfs_calls_per_tick"], "/".join("%.1f" % c for c in C_SYSFS_MS),
             ", ".join("%s: %.2f" % kv for kv in sorted(est["tick_ms"].items()))))
    prev = est.get("previous")
    if prev:
        print("previous estimate (PC CPU %.1f us x F %.0f): CPU %.2f ms, tick %s ms"
              % (prev["pc_cpu_us"], prev["F"], prev["cpu_ms"],
                 ", ".join("%s: %.2f" % kv for kv in sorted(prev["tick_ms"].items()))))


if __name__ == "__main__":
    sys.exit(main())
