"""How well the lab's play filter finds the fork inside the steer play (docs/lab.md).

    python benchmarks/lab_playfilter.py [--seed 3] [--width 0.06] [--duration 40] [--sweep]

Rides the simulated bike through the real runtime with a hidden backlash of
``width`` rad (PRBS dither 0.1, as tests/lab/test_hidden_effects.py) and keeps
the plant's true state at every tick. Prints: where the fork spent the ride
(loose in the play, pushed + or -); the error of the fork's place in the play
(the gap motor - fork) for the "play operator" guess on the encoder alone (the
fork stays put until a tooth drags it) and for the play filter
(:mod:`ev3bike.lab.playfilter`); the held-out k-step MSE of the model with the
true width, relative to the rigid model's (horizons 5, 10, 25 ticks, both
channels), started from the filter's states and from the true states; and the
filter's time on the log. ``--sweep``: the fit's cost (1-2-step errors on the
fit blocks, relative to the rigid model's) over candidate widths, started from
the filter's states and from the true ones (where the fit's bias comes from).
"""
import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def play_operator_gap(steer_rad, half_width):
    """The gap from the encoder alone: the fork stays while the motor moves inside the play."""
    gap = np.empty(len(steer_rad))
    fork = steer_rad[0] - half_width
    for i, m in enumerate(steer_rad.tolist()):
        fork = min(max(fork, m - half_width), m + half_width)
        gap[i] = m - fork
    return gap


def from_true_states(model, log, true, horizons):
    """``predict(log, model, horizons)`` with its k-step plant runs started from the plant's true
    states ``true`` (N, 6) instead of the play filter's (the first free segment)."""
    from ev3bike.lab import predict as lab_predict
    pred = lab_predict.predict(log, model, horizons)
    pred.prepared.state6[:] = true
    a, b = log.segments()[0]
    kmax = max(horizons)
    yhat = {k: np.full((len(log), 2), np.nan) for k in horizons}
    lean = {k: np.full(len(log), np.nan) for k in horizons}
    lab_predict.run_ahead(pred.prepared, pred.plant, None, horizons, yhat,
                           slice(a, b - kmax), lambda j: slice(a + j, b - kmax + j), lean)
    pred.yhat, pred.lean = yhat, lean
    return pred


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--width", type=float, default=0.06)
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--sweep", action="store_true", help="the fit's cost over widths 0.8-1.1 x width")
    args = ap.parse_args(argv)

    from ev3bike.testing import rides as ridegen
    from ev3bike.testing.sweep import Sweep

    # the ride's directory goes when the script ends, whatever ends it; a signal ends it (one line)
    with Sweep("ev3bike-play-", 1, "lab_playfilter.py") as sweep:
        truth = []
        path = ridegen.runtime_ride(sweep.directory, ("backlash:width_rad=%g" % args.width,),
                                    seed=args.seed, duration_s=args.duration, amplitude=0.1, truth=truth)
        sweep.check()               # a ride a signal cut short is not judged
        report(args, path, truth)


def report(args, path, truth):
    """The figures of the module docstring for the ride's log at ``path`` and its plant's states ``truth``."""
    from ev3bike.lab.diagnose import SCORE_HORIZONS, stack_errors, split_masks
    from ev3bike.logs import read_log
    from ev3bike.physics.model import nominal_model
    from ev3bike.lab.predict import predict
    from ev3bike.physics.effects import make_effect

    log = read_log(path)
    at = {int(round(t * 100)): s for t, s in truth}
    true = np.array([at[int(round(t * 100))] for t in log.t_s])
    a, b = log.segments()[0]
    h = 0.5 * args.width
    g_true = true[a:b, 4] - true[a:b, 1]
    print("ride: %s (removed at the end), %d free ticks" % (path, b - a))
    print("fork: loose in the play %.0f %%, pushed + %.0f %%, pushed - %.0f %%"
          % (100 * np.mean(np.abs(g_true) <= h), 100 * np.mean(g_true > h), 100 * np.mean(g_true < -h)))

    model = nominal_model().with_effect(make_effect("backlash", width_rad=args.width))
    t0 = time.time()
    pred = predict(log, model, SCORE_HORIZONS)
    t_pred = time.time() - t0
    s6 = pred.prepared.state6
    rms = lambda x: float(np.sqrt(np.mean(x ** 2)))
    skip = slice(100, None)          # a second of filtering first
    g_op = play_operator_gap(log.steer_rad[a:b], h)
    g_f = s6[a:b, 4] - s6[a:b, 1]
    print("gap RMS %.4f rad; its error: play operator %.4f rad, play filter %.4f rad"
          % (rms(g_true[skip]), rms((g_op - g_true)[skip]), rms((g_f - g_true)[skip])))

    pred_true = from_true_states(model, log, true, SCORE_HORIZONS)
    _, test, _ = split_masks(log)
    rigid = predict(log, nominal_model(), SCORE_HORIZONS)
    _, e0 = stack_errors(rigid, test, SCORE_HORIZONS)
    for name, p in (("play filter", pred), ("true states", pred_true)):
        _, e = stack_errors(p, test, SCORE_HORIZONS)
        print("held-out k-step MSE / rigid model's, from the %s: %.3f" % (name, float(np.mean(np.mean(e ** 2, 0) / np.mean(e0 ** 2, 0)))))
    print("predict (filter + plant runs, horizons 5, 10, 25) on the %.0f-s log: %.2f s" % (len(log) * log.dt_s, t_pred))
    if args.sweep:
        from ev3bike.lab.diagnose import FIT_HORIZONS, ErrorScale
        fit, _, _ = split_masks(log)
        scale = ErrorScale(predict(log, nominal_model(), FIT_HORIZONS), fit, FIT_HORIZONS)
        print("fit cost (1-2-step, fit blocks) by width: from the filter | from the true states")
        for w in args.width * np.array([0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.1]):
            m = nominal_model().with_effect(make_effect("backlash", width_rad=float(w)))
            p_f = predict(log, m, FIT_HORIZONS)
            p_t = from_true_states(m, log, true, FIT_HORIZONS)
            print("  %.4f rad: %.4f | %.4f" % (w, scale.relative(p_f), scale.relative(p_t)))


if __name__ == "__main__":
    main()
