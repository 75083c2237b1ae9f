"""How fast the simulated bike runs: simulated seconds per second, and rides per second.

    python benchmarks/sim_speed.py [--rides 5] [--seed 0] [--effect SPEC] [--parts ride,cold] [--calls] [--json FILE]

Six figures, each the best of ``--rides`` repetitions (the one least disturbed
by other work on the machine), as simulated time over wall-clock time and over
this process's CPU time (``time.process_time``; on a loaded machine the wall
figure drops, the CPU one much less):

* ``plant``  the physics alone: ``Plant.step`` (numpy, the path the lab and a
  simulated bike with steer play take) over 2-ms substeps;
* ``floats`` the same substeps through ``Plant.step_floats`` (plain floats, the
  path the simulated bike takes for a rigid steer): ``plant`` below ``world`` is
  numpy's per-call cost on 4-vectors, not the world being faster than its plant;
* ``world``  the simulated bike alone (kickstand down 3 s, then drive at 90 %
  for 10 s, no controller): plant plus drive, kickstand, battery, sensors;
* ``ride``   a whole ``python3 -m ev3bike --once --backend fake`` ride, in
  process (``ev3bike.onboard.main.main``): gains and parameters files read,
  calibrate 3 s, run to the obstacle, stop, the log written; the onboard
  runtime's own loop, estimator, controller and log writer included. As the
  later rides of a process (a sweep, a resident runtime): the simulated bike's
  process keeps both files as checked by the first (``load_gains(keep=True)``,
  ``load_params``: keyed on their bytes) and copies the results;
* ``cold``   the first ride of a fresh process (``python benchmarks/sim_speed.py
  --first-ride``, once per repetition): the ride's modules imported before the
  clock starts, as a sweep's worker or a resident runtime has them, and nothing
  else warm: both files parsed, the substep maps computed, the modules a ride
  imports on first use imported;
* ``command`` the whole ``python -m ev3bike --once`` in a new process, the
  interpreter's start-up and every import included (wall clock only): what a
  user waits for.

``--ride-only K`` times nothing: it imports what a ride needs, rides ``K`` rides (the first cold,
the rest warm) and exits, for an instruction counter that is steady under any load, e.g.
``valgrind --tool=cachegrind --cache-sim=no python benchmarks/sim_speed.py --ride-only K``:
(count at K=3 - count at K=1) / 2 is a later ride's, K=1 - K=0 a first ride's (docs/sim.md).

``--parts ride,cold`` times only those figures (a sweep ride's figures, without the plant's and the
world's alone, in a third of the time). ``--effect`` gives the world and the ride a hidden effect (repeatable; e.g.
``delay:delay_s=0.02``). ``--obstacle-m none --time-limit 60`` rides as ``benchmarks/control.py``'s
sweeps do (no obstacle, 60 s; the default: the default ride, obstacle 3 m ahead, ~8.6 s). ``--calls`` adds a deterministic figure: Python and C
function calls per 10-ms tick over one ride, in the simulated bike (code of ``ev3bike.sim``
and ``ev3bike.physics``, the fake backend's methods included, and all it calls) and in
everything else (the runtime, reading the files, writing the log).
"""
import argparse
import io
import json
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
if REPO not in sys.path:
    sys.path.insert(0, REPO)

from ev3bike.testing.sweep import Sweep  # noqa: E402

TICK_S = 0.01
#: options every ride of the run gets (``--obstacle-m``, ``--time-limit``), after ``--effect``'s
RIDE_OPTIONS = []


def _clocks():
    return time.perf_counter(), time.process_time()


def bench_plant(seed, effects):
    import numpy as np
    from ev3bike.physics import load_params
    from ev3bike.physics.effects import parse_effect
    from ev3bike.physics.plant import Plant

    plant = Plant(load_params("lego"), [parse_effect(e) for e in effects])
    s = plant.initial_state(np.zeros(4))
    dt, n = 0.002, 6500
    wall, cpu = _clocks()
    for i in range(n):
        s = plant.step(s, 0.0, 0.525, dt, t=i * dt, battery_v=7.8, torque=(0.0, 0.0))
        s[..., :4] = 0.0                      # keep it upright: we time the arithmetic only
    wall1, cpu1 = _clocks()
    return n * dt, wall1 - wall, cpu1 - cpu


def bench_floats(seed, effects):
    """The ``plant`` figure's substeps through ``Plant.step_floats`` (no effect: it takes a rigid steer)."""
    from ev3bike.physics import load_params
    from ev3bike.physics.effects import parse_effect
    from ev3bike.physics.plant import Plant

    plant = Plant(load_params("lego"), [parse_effect(e) for e in effects])
    if plant.play is not None:
        return None
    s = plant.initial_state()
    upright = [0.0] * 4
    dt, n = 0.002, 6500
    wall, cpu = _clocks()
    for i in range(n):
        plant.step_floats(upright, 0.0, 0.525, dt, 0.0, 0.0, i * dt, 7.8, s)   # upright again: as ``plant``
    wall1, cpu1 = _clocks()
    return n * dt, wall1 - wall, cpu1 - cpu


def bench_world(seed, effects):
    from ev3bike.sim import World

    world = World("lego", effects=effects, seed=seed)
    wall, cpu = _clocks()
    world.set_duties(kick_pct=-20)
    for k in range(1, 1301):
        if k == 300:
            world.set_duties(drive_pct=90, kick_pct=0)
        world.advance_to(k * TICK_S)
        world.read()
    wall1, cpu1 = _clocks()
    return world.t, wall1 - wall, cpu1 - cpu


def ride(seed, effects, log_dir):
    """One whole ride through the runtime on the fake backend; returns its simulated seconds."""
    from ev3bike.onboard.main import main
    from ev3bike.sim import backend as fake

    made = []

    def factory(args, backend):
        made.append(fake.from_args(args))
        return made[-1]

    argv = ["--once", "--backend", "fake", "--seed", str(seed), "--log-dir", log_dir] + RIDE_OPTIONS
    for spec in effects:
        argv += ["--effect", spec]
    status = main(argv, hardware_factory=factory, out=io.StringIO(), err=io.StringIO())
    if status != 0:
        raise RuntimeError("the ride ended with status %r" % status)
    return made[-1].now()


def bench_ride(seed, effects):
    with tempfile.TemporaryDirectory() as logs:
        wall, cpu = _clocks()
        sim_s = ride(seed, effects, logs)
        wall1, cpu1 = _clocks()
    return sim_s, wall1 - wall, cpu1 - cpu


def _import_ride_modules():
    """What a process has imported before its first ride: the runtime, the fake backend, the effects."""
    import ev3bike.onboard.main  # noqa: F401
    import ev3bike.physics.effects  # noqa: F401
    import ev3bike.sim.backend  # noqa: F401


def first_ride(seed, effects):
    """In this (fresh) process: import the ride's modules, then time one ride (``--first-ride``)."""
    _import_ride_modules()
    result = bench_ride(seed, effects)
    print(json.dumps(result))
    return 0


def _child(args):
    return subprocess.run([sys.executable] + args, check=True, stdout=subprocess.PIPE, universal_newlines=True,
                          env=dict(os.environ, OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1")))


def bench_cold_ride(seed, effects):
    """A process's first ride, in a new process (``first_ride``)."""
    argv = [os.path.abspath(__file__), "--first-ride", "--seed", str(seed)] + RIDE_OPTIONS
    for spec in effects:
        argv += ["--effect", spec]
    return tuple(json.loads(_child(argv).stdout.strip().splitlines()[-1]))


def bench_command(seed, effects):
    """The whole ``python -m ev3bike --once`` command in a new process (wall clock; CPU as the child's)."""
    with tempfile.TemporaryDirectory() as logs:
        argv = ["-m", "ev3bike", "--once", "--backend", "fake", "--seed", str(seed), "--log-dir", logs] + RIDE_OPTIONS
        for spec in effects:
            argv += ["--effect", spec]
        before = os.times()
        wall = time.perf_counter()
        _child(argv)
        wall1 = time.perf_counter()
        after = os.times()
        log = [name for name in os.listdir(logs) if name.endswith(".csv")][0]
        with open(os.path.join(logs, log)) as f:
            ticks = sum(1 for line in f if line[:1].isdigit())
    cpu = (after.children_user + after.children_system) - (before.children_user + before.children_system)
    return ticks * TICK_S, wall1 - wall, cpu


def _best(fn, rides):
    """The repetition with the best simulated-over-wall ratio, and the best CPU ratio."""
    runs = [fn() for _ in range(rides)]
    if runs[0] is None:
        return None
    sim_s, wall_s, _ = max(runs, key=lambda r: r[0] / r[1])
    cpu_ratio = max(r[0] / r[2] for r in runs)
    return {"sim_s": sim_s, "wall_s": wall_s, "x_wall": sim_s / wall_s, "x_cpu": cpu_ratio}


def count_calls(seed, effects):
    """Function calls (Python and C) per tick over one ride: in the simulated bike, elsewhere."""
    sim_dirs = tuple(os.path.join(REPO, "ev3bike", d) + os.sep for d in ("sim", "physics"))
    counts = {"sim": 0, "other": 0}
    stack = []

    def profile(frame, event, arg):
        if event == "call":
            # inside the simulated bike: its own code, and whatever it calls (numpy's Python functions)
            inside = bool(stack and stack[-1]) or frame.f_code.co_filename.startswith(sim_dirs)
            stack.append(inside)
            counts["sim" if inside else "other"] += 1
        elif event == "c_call":
            counts["sim" if stack and stack[-1] else "other"] += 1
        elif event == "return" and stack:
            stack.pop()

    with tempfile.TemporaryDirectory() as logs:
        ride(seed, effects, logs)             # every module imported, every cache warm, before counting
        sys.setprofile(profile)
        try:
            sim_s = ride(seed, effects, logs)
        finally:
            sys.setprofile(None)
    ticks = sim_s / TICK_S
    return {"ticks": round(ticks), "sim_calls_per_tick": counts["sim"] / ticks,
            "other_calls_per_tick": counts["other"] / ticks}


def ride_only(k, seed, effects):
    """Import what a ride needs, then ride ``k`` rides (the first parses the files, the others find
    them kept as checked); with k = 0 only the imports, so counts subtract to a ride's."""
    _import_ride_modules()
    with tempfile.TemporaryDirectory() as logs:
        for _ in range(k):
            ride(seed, effects, logs)
    return 0


#: the timed figures, in the order they are printed (the module docstring)
BENCHES = {"plant": bench_plant, "floats": bench_floats, "world": bench_world, "ride": bench_ride,
           "cold": bench_cold_ride, "command": bench_command}
PARTS = tuple(BENCHES)


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python benchmarks/sim_speed.py", description=__doc__.splitlines()[0])
    parser.add_argument("--rides", type=int, default=5, help="repetitions, the best kept (default 5)")
    parser.add_argument("--seed", type=int, default=0, help="the simulated bike's seed (default 0)")
    parser.add_argument("--effect", action="append", default=[], metavar="SPEC",
                        help="a hidden effect in the world and the ride (repeatable), e.g. delay:delay_s=0.02")
    parser.add_argument("--obstacle-m", metavar="M", help="the obstacle's distance for the rides (none: nothing "
                        "ahead; default: the ride's own, 3 m)")
    parser.add_argument("--time-limit", metavar="S", help="the rides' time limit, s (default: the gains file's)")
    parser.add_argument("--parts", metavar="NAMES", default=",".join(PARTS),
                        help="the figures to time, comma-separated (default: all of %s)" % ",".join(PARTS))
    parser.add_argument("--calls", action="store_true", help="also count function calls per tick over one ride")
    parser.add_argument("--json", metavar="FILE", help="write the figures to FILE as well")
    parser.add_argument("--ride-only", type=int, metavar="K",
                        help="time nothing: ride K rides and exit (for an instruction counter)")
    parser.add_argument("--first-ride", action="store_true",
                        help="import the ride's modules, time one ride, print it as JSON (the cold figure's child)")
    args = parser.parse_args(argv)
    # a signal stops the repetitions (a ride takes it for itself, and the next would start): one line, 128 + signal
    with Sweep(None, 1, "sim_speed.py"):
        return _run(parser, args)


def _run(parser, args):
    """:func:`main` once its arguments are read."""
    RIDE_OPTIONS[:] = (["--obstacle-m", args.obstacle_m] if args.obstacle_m else []) + (
        ["--time-limit", args.time_limit] if args.time_limit else [])
    if args.rides < 1:
        parser.error("--rides must be >= 1")
    if args.ride_only is not None:
        if args.ride_only < 0:
            parser.error("--ride-only must be >= 0")
        return ride_only(args.ride_only, args.seed, args.effect)
    if args.first_ride:
        return first_ride(args.seed, args.effect)
    print("simulated seconds per second (best of %d), python %s, load average %.1f%s%s"
          % (args.rides, sys.version.split()[0], os.getloadavg()[0],
             ", effects: " + " ".join(args.effect) if args.effect else "",
             ", rides: " + " ".join(RIDE_OPTIONS) if RIDE_OPTIONS else ""))
    figures = {"python": sys.version.split()[0], "load_average": os.getloadavg()[0], "effects": args.effect,
               "ride_options": list(RIDE_OPTIONS)}
    parts = args.parts.split(",")
    unknown = [p for p in parts if p not in PARTS]
    if unknown:     # an empty --parts is [""]: unknown too
        parser.error("--parts: %s is not one of %s" % (",".join(unknown) or "nothing", ",".join(PARTS)))
    for name, fn in ((name, BENCHES[name]) for name in PARTS if name in parts):
        best = _best(lambda: fn(args.seed, args.effect), args.rides)
        if best is None:                              # floats with steer play: that takes numpy's Plant.step
            continue
        figures[name] = best
        print("%-7s %7.1f x real time (wall), %7.1f x per CPU second  (%.2f s simulated in %.3f s)"
              % (name, best["x_wall"], best["x_cpu"], best["sim_s"], best["wall_s"]))
    if "ride" in figures:
        figures["rides_per_s"] = 1.0 / figures["ride"]["wall_s"]
        print("rides per second: %.1f (the best ride's wall time)" % figures["rides_per_s"])
    if args.calls:
        figures["calls"] = count_calls(args.seed, args.effect)
        print("calls per tick over one ride (%d ticks): simulated bike %.1f, runtime and the rest %.1f"
              % (figures["calls"]["ticks"], figures["calls"]["sim_calls_per_tick"],
                 figures["calls"]["other_calls_per_tick"]))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(figures, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
