"""Benchmark: are the lab's calibrated residual tests at their level on the true model?

    python benchmarks/lab_calibration.py [--seeds 1-40] [--amplitude 0.1] [--fakes 12]

For every seed it rides 40 s through the real runtime (no hidden effect, a PRBS dither of
``--amplitude``), takes the lab's own null (``replays``: six rides of the true model) and computes
the four calibrated tests (:func:`ev3bike.lab.compare.calibrated_test`: each channel's innovation
autocorrelation and innovation-input correlation) of

* the log itself against the six (what ``lab compare`` and ``diagnose`` judge), and
* ``--fakes`` further replays of the model (the same torque noise, other draws), each taken as a
  log against the same six: rides that are the null exactly, so the share of their p-values below
  a level is the test's real level.

Prints, per test, the share of p below 1 % and 0.1 % (the verdicts fail at 0.1 %) and the
smallest p. Deterministic (seeded rides and replays); a few seconds a seed.
"""
import argparse

import numpy as np

from ev3bike.testing.sweep import Sweep

TESTS = (("steer", 0, "autocorrelation"), ("steer", 1, "correlation with u"),
         ("gyro", 0, "autocorrelation"), ("gyro", 1, "correlation with u"))


def seed_range(text):
    a, _, b = text.partition("-")
    return list(range(int(a), int(b or a) + 1))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=seed_range, default=seed_range("1-40"))
    ap.add_argument("--amplitude", type=float, default=0.1)
    ap.add_argument("--fakes", type=int, default=12)
    args = ap.parse_args(argv)
    from ev3bike.lab.compare import calibrated_test, free_mask, residual_statistics
    from ev3bike.logs import read_log
    from ev3bike.lab.predict import predict
    from ev3bike.lab.replay import replays, simulate
    from ev3bike.physics.model import nominal_model
    from ev3bike.testing import rides as ridegen

    model = nominal_model()
    stats = lambda r: residual_statistics(predict(r, model, (1,)), free_mask(r), r.u)
    logs_p = {t: [] for t in TESTS}
    fakes_p = {t: [] for t in TESTS}
    # the scratch directory (the rides' gains copies and logs) goes whatever ends the sweep; a signal ends it
    with Sweep("ev3bike-calibration-", 1, "lab_calibration.py") as sweep:
        for seed in args.seeds:
            path = ridegen.runtime_ride(sweep.directory, (), seed=seed, duration_s=40.0, amplitude=args.amplitude)
            sweep.check()           # a ride a signal cut short is not judged
            log = read_log(path)
            runs = replays(log, model)
            null = [stats(r) for r in runs]
            null_n = float(np.mean([s["n"] for s in null]))
            # the same null: the reference's torque noise, other draws
            fakes = [stats(r) for r in simulate(log, model, n=args.fakes, seed=1, torque_scale=runs[0].torque_scale,
                                                    gyro_hold=runs[0].gyro_hold)]
            mine = stats(log)
            for t in TESTS:
                ch, i, _ = t
                X = [s[ch][i] for s in null]
                logs_p[t].append(calibrated_test(mine[ch][i], X, mine["n"], null_n)[1])
                fakes_p[t] += [calibrated_test(s[ch][i], X, s["n"], null_n)[1] for s in fakes]
            worst = min(min(v[-1] for v in logs_p.values()), 1.0)
            print("seed %d: the log's smallest p %.3g" % (seed, worst), flush=True)
    print("\n%d seeds, dither %g; p-values of the calibrated tests (a verdict fails at p < 0.001)"
          % (len(args.seeds), args.amplitude))
    print("%-26s | %-30s | %-30s" % ("test", "logs: <1 %, <0.1 %, min p", "replays as logs: <1 %, <0.1 %, min"))
    for t in TESTS:
        lp, fp = np.array(logs_p[t]), np.array(fakes_p[t])
        print("%-26s | %5.1f %% %5.1f %% %8.2g (%3d) | %5.1f %% %5.2f %% %8.2g (%3d)"
              % ("%s %s" % (t[0], t[2]), 100 * np.mean(lp < 0.01), 100 * np.mean(lp < 0.001), lp.min(), len(lp),
                 100 * np.mean(fp < 0.01), 100 * np.mean(fp < 0.001), fp.min(), len(fp)))


if __name__ == "__main__":
    main()
