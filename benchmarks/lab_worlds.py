"""Benchmark: nominal rides from a simulated bike that differs from ours in ways that are not effects.

    python benchmarks/lab_worlds.py [--seeds 11] [--seconds 40] [--amplitude 0.1] [--only NAME,...]

The lab is judged on rides from simulators it does not know. Each variant below rides the nominal
bike (no effect of the library, no wrong parameter) through the real runtime with one thing of the
world changed where another simulator, or a real bike, would differ: the integrator's step, the
sensors' noise, the brick's write latency, the torque disturbances. (A step above 2 ms is not
reachable: the world refuses a ``substep_s`` above the plant's largest substep, 2 ms.) The lab sees the log only and
diagnoses it with the nominal model. Prints per ride the four calibrated residual tests' p-values
(``lab compare``: a verdict fails at p < 0.001), the verdict, and the best candidates with their
held-out reduction, z and the bar their null set (a finding must beat it).

A gyro noise level is a property of the bike file (``sensors.gyro_noise_power``): those variants ride
a copy of it as the simulated bike (``--params``) while the lab keeps the nominal file.
"""
import argparse
import os

from ev3bike.testing.sweep import Sweep

#: (name, world settings, factor on the bike file's gyro noise power or None)
VARIANTS = [
    ("ours", (), None),
    ("substep 1 ms", ("substep_s=0.001",), None),
    ("gyro noise x2 (sd)", (), 4.0),
    ("gyro noise x0.5 (sd)", (), 0.25),
    ("gyro noise held 30 ms", ("gyro_noise_hold_s=0.03",), None),
    ("ultrasonic noise 10 mm", ("ultrasonic_noise_mm=10",), None),
    # on the world's 2-ms substeps: a latency off their grid acts at its time exactly (the substep that
    # straddles it is cut in two, b498774); before, 1, 3, 5 and 9 ms needed 1-ms substeps here (on 2-ms
    # ones a 5-ms latency acted at 6 ms while the log said 5, and was "unexplained", p = 3.7e-71)
    ("steer latency 1 ms", ("steer_latency_s=0.001",), None),
    ("steer latency 2 ms", ("steer_latency_s=0.002",), None),
    ("steer latency 3 ms", ("steer_latency_s=0.003",), None),
    ("steer latency 5 ms", ("steer_latency_s=0.005",), None),
    ("steer latency 9 ms", ("steer_latency_s=0.009",), None),
    ("steer latency 3 ms on 1-ms substeps", ("substep_s=0.001", "steer_latency_s=0.003"), None),
    ("torque noise power x3", ("torque_noise_power=[3e-7, 3e-7]",), None),
]


def noisy_bike(path, factor):
    """The lego bike file with its gyro's noise power times ``factor``, written to ``path``."""
    import yaml
    from ev3bike.physics.params import load_params
    raw = load_params("lego").raw
    raw = dict(raw, sensors=dict(raw["sensors"], gyro_noise_power=raw["sensors"]["gyro_noise_power"] * factor))
    with open(path, "w") as f:
        yaml.safe_dump(raw, f, sort_keys=False)
    return path


def ride(work, world, gyro_factor, seed, seconds, amplitude):
    """The log's path of one nominal ride in a changed world."""
    from ev3bike.testing import rides as ridegen
    params = None
    if gyro_factor is not None:
        params = noisy_bike(os.path.join(work, "lego-gyro%g.yaml" % gyro_factor), gyro_factor)
    return ridegen.runtime_ride(work, (), seed=seed, duration_s=seconds, amplitude=amplitude, world=world,
                                params=params)


def judge(path):
    """``(p-values of the four calibrated tests, diagnosis)`` of a log under the nominal model."""
    from ev3bike.lab.compare import CHANNELS, compare
    from ev3bike.lab.diagnose import diagnose
    from ev3bike.logs import read_log
    from ev3bike.physics.model import nominal_model
    log = read_log(path)
    c = compare(log, nominal_model())
    ps = [(ch, t, c.calibrated[ch][t + "_p"]) for ch in CHANNELS for t in ("acf", "xcorr")]
    return ps, diagnose(log, nominal_model())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", default="11", help="comma-separated ride seeds (default 11)")
    ap.add_argument("--seconds", type=float, default=40.0)
    ap.add_argument("--amplitude", type=float, default=0.1)
    ap.add_argument("--only", default="", help="comma-separated variant names (default: all)")
    args = ap.parse_args(argv)
    only = [s.strip() for s in args.only.split(",") if s.strip()]
    # the scratch directory (the rides' gains copies and logs) goes whatever ends the sweep; a signal ends it
    with Sweep("ev3bike-worlds-", 1, "lab_worlds.py") as sweep:
        for seed in [int(s) for s in args.seeds.split(",")]:
            for name, world, gyro in VARIANTS:
                if only and name not in only:
                    continue
                log = ride(sweep.directory, world, gyro, seed, args.seconds, args.amplitude)
                sweep.check()           # a ride a signal cut short is not judged
                ps, d = judge(log)
                print("seed %d, %s: %s" % (seed, name, "; ".join("%s %s p=%.2g" % p for p in ps)))
                print("    verdict: %s" % d.verdict[:200])
                for f in d.ranking[:3]:
                    print("    %-12s %-10s %.4g +- %.2g, held-out %+.1f %%, z %.1f%s" % (
                        f.name, f.kind, f.value, f.stderr, -100 * f.reduction, f.z,
                        ", null bar %.3f" % f.null_bar if hasattr(f, "null_bar") else ""), flush=True)


if __name__ == "__main__":
    main()
