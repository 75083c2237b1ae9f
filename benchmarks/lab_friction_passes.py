"""Benchmark: how many passes the lab filter's friction takes (``predict.fixed_point``) at each Coulomb friction.

    python benchmarks/lab_friction_passes.py [LOG] [--torques-nm 0.004,0.006,0.01,0.015,0.02,0.03]

On LOG, else on lab_diagnose.py's 10-minute ride (ridden first, into a scratch directory removed at the end):
the nominal model with ``coulomb:torque_nm=T`` at each friction, ``estimate_states`` over the log's segments, and
for each the passes of every segment's fixed point and its largest residual over the tolerance (the passes stop
under 1: ``predict.FRICTION_PASS_TOL`` of the steer rate's standard deviation). The figures docs/lab.md and
predict.py's ``FRICTION_PASSES`` comment quote.
"""
import argparse
import os
import sys

from ev3bike.errors import UserError
from ev3bike.testing.sweep import Sweep

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from lab_diagnose import make_log  # noqa: E402  (the benchmark's 10-minute ride)


def passes_at(log, torques_nm):
    """``[(torque N m, [passes of each segment], largest residual over the tolerance)]``."""
    from ev3bike.lab import predict as P
    from ev3bike.physics.effects import Coulomb
    from ev3bike.physics.model import nominal_model
    out = []
    for t in torques_nm:
        got = []

        def counted(*args, **kwargs):
            x, r, k = fixed_point(*args, **kwargs)
            got.append((k, r / args[2]))     # args: G, x, tol, ...
            return x, r, k
        fixed_point, P.fixed_point = P.fixed_point, counted
        try:
            model = nominal_model().with_effect(Coulomb(torque_nm=t))
            plant = P.log_plant(log, model)
            P.estimate_states(P.Prepared(log, model, plant), plant)
        finally:
            P.fixed_point = fixed_point
        out.append((t, [k for k, _ in got], max(r for _, r in got) if got else None))
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", nargs="?", help="a ride log (default: ride lab_diagnose.py's 10-minute one)")
    parser.add_argument("--torques-nm", default="0.004,0.006,0.01,0.015,0.02,0.03",
                        help="comma-separated Coulomb frictions, N m (default 0.004-0.03: the lab fit's search "
                             "for a Coulomb friction spans 0-0.03, physics.effects.Coulomb.search)")
    args = parser.parse_args(argv)
    try:
        torques = [float(x) for x in args.torques_nm.split(",")]
    except ValueError:
        parser.error("--torques-nm: %r is not a comma-separated list of numbers" % args.torques_nm)
    if not torques or any(not (t > 0.0) for t in torques):
        parser.error("--torques-nm: frictions are positive numbers of N m")
    from ev3bike.lab.predict import FRICTION_PASS_TOL
    from ev3bike.logs import read_log
    with Sweep(None if args.log else "ev3bike-lab-passes-", 1, "lab_friction_passes.py") as sweep:
        try:
            log = read_log(args.log or make_log(sweep, sweep.directory))
            rows = passes_at(log, torques)
        except UserError as e:
            print("lab_friction_passes.py: %s" % e, file=sys.stderr)
            return 2
    print("log: %d ticks (%.0f s); passes stop under %g of the rate's standard deviation"
          % (len(log), len(log) * log.dt_s, FRICTION_PASS_TOL))
    for t, ks, worst in rows:
        print("coulomb %.3g N m: passes %s (per segment), largest residual %s x the tolerance"
              % (t, ", ".join(map(str, ks)) or "none", "-" if worst is None else "%.3g" % worst))
    every = [k for _, ks, _ in rows for k in ks]
    if every:
        print("passes %d-%d over %.3g-%.3g N m" % (min(every), max(every), min(torques), max(torques)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
