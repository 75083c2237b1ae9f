"""How fast the simulated bike runs: simulated seconds per wall-clock second.

    python -m ev3bike.sim.bench [--rides 3] [--seed 0]

Three figures, each the best of ``--rides`` repetitions (the least disturbed
by other work on the machine):

* ``plant``  the physics alone: ``Plant.step`` over the same substeps;
* ``world``  the simulated bike alone (kickstand down 3 s, then drive at 90 %
  for 10 s, no controller): plant plus drive, kickstand, battery, sensors;
* ``ride``   a whole ``python3 -m ev3bike --once`` ride on the fake backend
  (calibrate 3 s, run to the 10 s limit or the obstacle, stop): the onboard
  runtime's own loop, estimator, controller and log writer included.
"""
import argparse
import io
import os
import sys
import tempfile
import time


def _best(fn, rides):
    best = None
    for _ in range(rides):
        sim_s, wall_s = fn()
        ratio = sim_s / wall_s
        if best is None or ratio > best[0]:
            best = (ratio, sim_s, wall_s)
    return best


def bench_plant(seed):
    import numpy as np
    from ev3bike.physics import load_params
    from ev3bike.physics.plant import Plant

    plant = Plant(load_params("lego"))
    s = plant.initial_state(np.zeros(4))
    dt, n = 0.002, 6500
    start = time.perf_counter()
    for i in range(n):
        s = plant.step(s, 0.0, 0.525, dt, t=i * dt, battery_v=7.8, torque=(0.0, 0.0))
        s[..., :4] = 0.0                      # keep it upright: we time the arithmetic only
    return n * dt, time.perf_counter() - start


def bench_world(seed):
    from ev3bike.sim import World

    world = World("lego", seed=seed)
    start = time.perf_counter()
    world.set_duties(kick_pct=-20)
    for k in range(1, 1301):
        if k == 300:
            world.set_duties(drive_pct=90, kick_pct=0)
        world.advance_to(k * 0.01)
        world.read()
    return world.t, time.perf_counter() - start


def bench_ride(seed):
    from ev3bike.sim import backend as fake
    from ev3bike.onboard.main import main

    made = []

    def factory(args, backend):
        made.append(fake.from_args(args))
        return made[-1]

    with tempfile.TemporaryDirectory() as logs:
        start = time.perf_counter()
        main(["--once", "--backend", "fake", "--seed", str(seed), "--log-dir", logs],
             hardware_factory=factory, out=io.StringIO(), err=io.StringIO())
        wall = time.perf_counter() - start
    return made[-1].now(), wall


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m ev3bike.sim.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--rides", type=int, default=3, help="repetitions, best kept (default 3)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    print("simulated seconds per wall second (best of %d), python %s, load average %.1f"
          % (args.rides, sys.version.split()[0], os.getloadavg()[0]))
    for name, fn in (("plant", bench_plant), ("world", bench_world), ("ride", bench_ride)):
        ratio, sim_s, wall_s = _best(lambda: fn(args.seed), args.rides)
        print("%-6s %6.1f x real time  (%.2f s simulated in %.3f s)" % (name, ratio, sim_s, wall_s))
    return 0


if __name__ == "__main__":
    sys.exit(main())
