"""``ev3bike design``: the LQR + Kalman gain schedule of a bike, written as a gains file."""
import json
import os
import shlex
import sys

from ev3bike.errors import ConfigError, UserError

# numpy, scipy and the design modules are imported when the command runs, so
# that `ev3bike --help` and the other commands do not pay for them.


def register(subparsers):
    parser = subparsers.add_parser(
        "design", help="design the LQR + Kalman gain schedule and write the gains file",
        description="Design the controller (lqrd with the brick's latency and a duty-change cost) and the Kalman "
                    "estimator at each speed of a schedule and write the gains file the brick reads; the law is "
                    "the current estimate's (lqr_current) unless --prediction (lqr_delay) or --thesis (lqr). Refuses to write a design that does not "
                    "stabilise the model (at the scheduled speeds and half-way between them) unless --force.")
    parser.add_argument("params", metavar="NAME_OR_FILE",
                        help="built-in parameter set (lego), a parameters YAML file, or a lab model file "
                             "(ev3bike lab add --out): its gain and delay go into the design, its dead zone "
                             "and Coulomb friction become onboard compensations")
    parser.add_argument("--speed", metavar="V", default=None,
                       help="design at this one speed (m/s) only")
    parser.add_argument("--speeds", metavar="LIST", default=None,
                       help="comma-separated speeds in m/s (default: the parameters' design.speeds)")
    parser.add_argument("--prediction", action="store_true",
                        help="the law on the prediction (controller.kind lqr_delay, the default design before "
                             "2026-12-21), with the parameters' design.new_design weights (docs/design.md)")
    parser.add_argument("--current-estimate", action="store_true",
                        help="the law without a law flag, on the current estimate (controller.kind lqr_current: "
                             "this tick's readings in the duty, the parameters' design.current_design weights); the "
                             "flag is kept so that commands written before it became the tool's default still run")
    parser.add_argument("--thesis", action="store_true",
                        help="the thesis's design only: no latency, no duty-change cost, Rn as given "
                             "(controller kind lqr)")
    parser.add_argument("--latency-ms", metavar="MS", default=None,
                        help="sensor read -> duty write on the brick, ms, in [0, Ts) "
                             "(default: the parameters' design.latency_s)")
    parser.add_argument("--latency-log", metavar="LOG", default=None,
                        help="design for the latency a ride measured: the median of the log's steer_latency_us")
    parser.add_argument("--out", metavar="FILE", default=None,
                        help="gains file to write (default: gains/<name>.yaml under the current directory); "
                             "an existing gains file is regenerated, any other existing file needs --force")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object on stdout (the summary then goes to stderr); writes a gains file "
                             "only with --out")
    parser.add_argument("--force", action="store_true",
                        help="write even if the design does not stabilise the model (recorded in the file), "
                             "and replace an existing --out or --plot that is not a gains file")
    parser.add_argument("--tune", action="store_true",
                        help="tune the current estimate's own numbers for the goals' loops (a long hidden delay, a "
                             "weak and a strong motor, 0-9 ms) from the Riccati design of the parameters' "
                             "design.tuned_design weights, by SLSQP at every scheduled speed from the riding speed "
                             "outward (docs/design.md, \"Tuning\"); with design.tuned_design.sheets, a law scheduled on "
                             "the brick's measured latency (lqr_current_by_latency: that sheet and Riccati ones), "
                             "checked on the whole loop at every measured latency 0-9.5 ms. "
                             "Takes minutes: about 3 min of CPU for lego")
    parser.add_argument("--plot", metavar="PNG", default=None,
                        help="also draw the eigenvalues' real parts against speed into this PNG")
    parser.set_defaults(func=run)


def speeds_from_args(args):
    """The speeds asked for on the command line, or None for the parameters' own."""
    from ev3bike.design.schedule import parse_speeds
    if args.speed is not None and args.speeds is not None:
        raise UserError("--speed and --speeds: give one or the other")
    if args.speed is not None:
        return parse_speeds([args.speed], "--speed")
    if args.speeds is not None:
        items = [s.strip() for s in args.speeds.split(",")]
        if "" in items:
            raise UserError("--speeds: empty entry in %r (comma-separated speeds in m/s)" % args.speeds)
        return parse_speeds(items, "--speeds")
    return None


def latency_from_args(args, params):
    """``--latency-ms`` (or ``--latency-log``'s median) as seconds, or None for the parameters' own."""
    log = getattr(args, "latency_log", None)
    if log is not None:
        if args.latency_ms is not None or args.thesis:
            raise UserError("--latency-log: give it alone (not with --latency-ms or --thesis)")
        from ev3bike.sim.backend import latencies_from_log
        values = sorted(latencies_from_log(log))
        return values[len(values) // 2]
    if args.latency_ms is None:
        return None
    if args.thesis:
        raise UserError("--latency-ms and --thesis: the thesis's design has no latency; give one or the other")
    try:
        ms = float(args.latency_ms)
    except ValueError:
        raise UserError("--latency-ms: %r is not a number of milliseconds" % args.latency_ms)
    ts_ms = 1000.0 * params.design.sample_time_s
    if not (0.0 <= ms < ts_ms):
        raise UserError("--latency-ms: %r ms must be in [0, %g) (the duty is written within the tick)"
                        % (args.latency_ms, ts_ms))
    return ms / 1000.0


def design_json(schedule, out_path, forced):
    """The object ``ev3bike design --json`` prints (plain lists, per speed in schedule order)."""
    import numpy as np
    ds = schedule.designs
    return {
        "params": schedule.params.source,
        "params_sha256": schedule.params.sha256,
        "sample_time_s": schedule.settings.sample_time_s,
        "speeds": [d.speed_mps for d in ds],
        "entry_latencies_s": schedule.latencies,
        "K_lqr": [d.K_lqr.tolist() for d in ds],
        "K": [d.K.tolist() for d in ds],
        "controller_kind": schedule.settings.kind,
        "latency_s": schedule.settings.latency_s,
        "duty_change_weight": schedule.settings.duty_change_weight,
        "K_u": [d.K_u.tolist() for d in ds],
        "Bd_prev": [d.Bd_prev.tolist() for d in ds],
        "L": [d.L.tolist() for d in ds],
        "P": [d.P.tolist() for d in ds],
        "Ad": [d.Ad.tolist() for d in ds],
        "Bd": [d.Bd.tolist() for d in ds],
        "C": ds[0].C.tolist(),
        "closed_loop_abs_eig": [sorted(np.abs(d.closed_loop_eig).tolist(), reverse=True) for d in ds],
        "estimator_abs_eig": [sorted(np.abs(d.estimator_eig).tolist(), reverse=True) for d in ds],
        "open_loop_eig": [[[float(z.real), float(z.imag)] for z in _sorted_eig(d.open_loop_eig)] for d in ds],
        "checks": [{"speed_mps": c.speed_mps, "kind": c.kind, "max_abs_eig": c.max_abs_eig, "stable": c.stable,
                    "latency_s": c.latency_s}
                   for c in schedule.checks],
        "margins": [{"speed_mps": m.speed_mps, "latency_s": t, "gain_low": m.gain_low, "gain_high": m.gain_high,
                     "phase_margin_deg": m.phase_margin_deg, "crossover_hz": m.crossover_hz,
                     "delay_margin_s": m.delay_margin_s, "closed_loop_max_abs_eig": m.max_abs_eig}
                    for m, t in zip(schedule.margins, schedule.latencies or [None] * len(schedule.margins))],
        "stable": schedule.stable,
        "forced": forced,
        "out": out_path,
    }


def _sorted_eig(z):
    return sorted(z, key=lambda v: (-v.real, v.imag))


def _fmt_eig(z):
    return ", ".join("%.3g%+.3gj" % (v.real, v.imag) if abs(v.imag) > 1e-12 else "%.3g" % v.real
                     for v in _sorted_eig(z))


def summary(schedule, out_path, forced):
    import numpy as np
    p = schedule.params
    s = schedule.settings
    lines = []
    if getattr(schedule, "lab_model", None):
        lines.append("from the lab model %s:" % schedule.lab_model[0])
        lines += ["  " + n for n in schedule.lab_model[1]]
    by_latency = schedule.latencies is not None
    weights = "Q diag %s, R = %g" % ("[" + ", ".join("%g" % q for q in np.diag(s.Q)) + "]", float(s.R[0, 0]))
    own = "" if s.kind == "lqr" else "latency %g ms, duty-change weight %g, Rn diag [%.3g, %.3g]" % (
        1000.0 * s.latency_s, s.duty_change_weight, s.Rn[0, 0], s.Rn[1, 1])
    if by_latency:      # the file's provenance is one sheet's settings; each sheet's own: "the sheet at ..." below
        head = "controller %s; its provenance, the tuned sheet's start (else the first sheet's): %s, %s" % (
            s.kind, weights, own)
    else:
        head = "%s; controller %s%s" % (weights, s.kind, " (%s)" % own if own else "")
    lines += ["%s (%s, sha256 %s...): Ts = %g s, %s" % (p.name, p.source, p.sha256[:12], s.sample_time_s, head),
             "%s%-9s %-44s  %-31s %-15s %s" % ("%-9s" % "latency" if by_latency else "", "speed m/s", "K (lqrd, u = -K x)",
                                               "|eig(Ad - Bd K)|", "max|eig(Ad-LC)|", "open-loop eig of A (1/s)")]
    for i, d in enumerate(schedule.designs):
        mags = sorted(np.abs(d.closed_loop_eig), reverse=True)
        lines.append("%s%-9g [%s]  %-31s %-15.6f %s"
                     % ("%-5s ms " % ("%g" % (1000.0 * schedule.latencies[i])) if by_latency else "", d.speed_mps,
                        ", ".join("%9.4f" % k for k in d.K.ravel()),
                        " ".join("%.5f" % m for m in mags), d.estimator_max_abs_eig, _fmt_eig(d.open_loop_eig)))
    whole = [c for c in schedule.checks if c.kind == "whole"]
    if whole and schedule.latencies is not None:
        worst = max((c for c in schedule.checks if c.latency_s is not None), key=lambda c: c.max_abs_eig)
        grid = sorted(set(c.latency_s for c in whole))
        lines.append("latency-scheduled (design.tuned_design.sheets), the brick blends the sheets on its measured "
                     "latency:")
        lines += ["  the sheet " + text for _, text in schedule.sheets]
        lines.append("  the whole loop on the bike at %d measured latencies %g-%g ms, the law blended there, at every "
                     "entry and half-way: worst max |eig| %.6f at %g ms, %g m/s"
                     % (len(grid), 1000.0 * grid[0], 1000.0 * grid[-1], worst.max_abs_eig,
                        1000.0 * worst.latency_s, worst.speed_mps))
    elif whole:
        worst = max(whole, key=lambda c: c.max_abs_eig)
        lines.append("tuned (design.tuned_design): the whole loop on the bike at the brick's latency %g ms, worst "
                     "max |eig| %.6f at %g m/s" % (1000.0 * params_latency(p), worst.max_abs_eig, worst.speed_mps))
    if whole and getattr(schedule, "sweeps", None):
        results, change = schedule.sweeps[-1]
        for r in results:
            lines.append("  " + r.describe())
        if change is not None:
            lines.append("  the last of %d sweeps moved the law's numbers by at most %.3g (relative)"
                         % (len(schedule.sweeps), change))
    between = [c for c in schedule.checks if c.kind == "between"]
    if between:
        worst = max(between, key=lambda c: c.max_abs_eig)
        lines.append("half-way between entries, with the interpolated gains: worst max |eig| %.6f at %g m/s%s"
                     % (worst.max_abs_eig, worst.speed_mps,
                        "" if worst.latency_s is None else ", a measured %g ms" % (1000.0 * worst.latency_s)))
    if schedule.latencies is None:
        lines.append("robustness, the loop broken at the duty (latency %g ms included):" % (1000.0 * s.latency_s))
        lines += ["  " + m.describe() for m in schedule.margins]
    else:
        lines.append("robustness, the loop broken at the duty, each entry on the bike at its sheet's measured latency:")
        lines += ["  %g ms  %s" % (1000.0 * t, m.describe()) for t, m in zip(schedule.latencies, schedule.margins)]
    for c in schedule.failures:
        lines.append("UNSTABLE: " + c.describe())
    if out_path:
        if schedule.latencies is None:
            size = "%d speed%s" % (len(schedule.designs), "" if len(schedule.designs) == 1 else "s")
        else:
            size = "%d entries: %d sheets of %d speeds" % (len(schedule.designs), len(schedule.sheets),
                                                           len(schedule.designs) // len(schedule.sheets))
        lines.append("wrote %s (%s%s)" % (out_path, size, ", FORCED" if forced else ""))
    return "\n".join(lines)


def params_latency(params):
    return float(getattr(params.design, "latency_s", 0.0))


def regenerate_command(args, out_path):
    parts = ["ev3bike", "design", args.params]
    if args.thesis:
        parts.append("--thesis")
    if getattr(args, "tune", False):
        parts.append("--tune")
    if getattr(args, "prediction", False):
        parts.append("--prediction")
    if args.latency_ms is not None:
        parts += ["--latency-ms", str(args.latency_ms)]
    if getattr(args, "latency_log", None) is not None:
        parts += ["--latency-log", args.latency_log]
    if args.speed is not None:
        parts += ["--speed", str(args.speed)]
    if args.speeds is not None:
        parts += ["--speeds", args.speeds]
    parts += ["--out", out_path]
    if args.force:
        parts.append("--force")
    return " ".join(shlex.quote(x) for x in parts)


def run(args):
    from ev3bike.design.frommodel import ModelDesign, is_model_file
    from ev3bike.design.schedule import DesignSettings, design_schedule
    from ev3bike.physics import load_params
    from ev3bike.outputs import check_output, is_gains_file, is_png
    inputs = [args.params]
    if args.out:
        check_output(args.out, "--out", inputs, force=args.force, replaces=is_gains_file)
    if args.plot:
        check_output(args.plot, "--plot", inputs + [args.out], force=args.force, replaces=is_png)
    md = None
    if is_model_file(args.params):
        from ev3bike.physics.model import load_model
        if args.thesis:
            raise UserError("--thesis and a lab model: the thesis's design is of the bike file alone")
        md = ModelDesign(load_model(args.params))
        params = md.model.params
    else:
        params = load_params(args.params)
    if params.motor is None:
        raise ConfigError("steer_motor", "%s has no steer motor: the gains file's input u is the steer motor's "
                          "duty fraction, so the design needs a steer_motor section" % params.source)
    speeds = speeds_from_args(args)
    laws = [flag for flag, on in (("--prediction", args.prediction), ("--current-estimate", args.current_estimate),
                                  ("--thesis", args.thesis)) if on]
    if len(laws) > 1:
        raise UserError("%s: give one law (the default is the current estimate)" % " and ".join(laws))
    if args.tune:
        others = [flag for flag, on in (("--prediction", args.prediction), ("--thesis", args.thesis),
                                        ("--latency-ms", args.latency_ms is not None),
                                        ("--latency-log", getattr(args, "latency_log", None) is not None),
                                        ("--speed", args.speed is not None), ("--speeds", args.speeds is not None),
                                        ("a lab model", md is not None)) if on]
        if others:
            raise UserError("--tune and %s: the tuning is of the parameters' own design.tuned_design, at their "
                            "design.speeds and design.latency_s" % " and ".join(others))
        from ev3bike.design.tune import TuneSettings, tuned_schedule
        tuning = TuneSettings.from_params(params)
        if out_path_of(args, params) is not None:
            check_output(out_path_of(args, params), "--out", inputs, force=args.force, replaces=is_gains_file)
        schedule = tuned_schedule(params, tuning, log=lambda line: print(line, file=sys.stderr, flush=True))
        return finish(args, params, schedule, inputs)
    latency_s = latency_from_args(args, params)
    # without a law flag the current estimate (lqr_current); --prediction and --thesis are the laws on the prediction
    current = not (args.thesis or args.prediction)
    settings = DesignSettings.from_params(params, thesis=args.thesis, latency_s=latency_s, current=current)
    if md is not None:
        settings.latency_s += md.extra_delay_s
        if current and settings.latency_s >= settings.sample_time_s:
            if args.current_estimate:
                raise UserError("--current-estimate and %s: the model's latency %g s is a tick or more, and the "
                                "current estimate takes one past duty; leave the flag out (the prediction law "
                                "holds longer delays)" % (args.params, settings.latency_s))
            # lqr_current carries one past duty; a delay of a tick or more needs lqr_delay's past duties
            settings = DesignSettings.from_params(params, latency_s=latency_s)
            settings.latency_s += md.extra_delay_s
            md.notes.append("the design's latency %g s is a tick or more: the law on the prediction (lqr_delay, "
                            "past duties in the state); the current estimate takes one past duty"
                            % settings.latency_s)
        settings.check()
    schedule = design_schedule(params, speeds, settings=settings, state_space=md.state_space if md else None)
    if md is not None:
        schedule.compensation = dict(md.compensation)
        schedule.lab_model = (args.params, md.notes)
    return finish(args, params, schedule, inputs)


def out_path_of(args, params):
    """The gains file to write: ``--out``, else ``gains/<name>.yaml``; none with ``--json`` alone."""
    # --json prints the design; it writes a gains file only when --out asks for one
    return args.out or (None if args.json else os.path.join("gains", "%s.yaml" % params.name))


def finish(args, params, schedule, inputs):
    """Write the schedule (after the stability check), plot it, print the summary."""
    from ev3bike.design.gainsfile import write_gains
    from ev3bike.outputs import check_output, is_gains_file, is_png
    out_path = out_path_of(args, params)
    forced = bool(args.force and not schedule.stable)
    if out_path is not None:
        target = check_output(out_path, "--out", inputs, force=args.force, replaces=is_gains_file)
        if args.plot:
            check_output(args.plot, "--plot", inputs + [out_path], force=args.force, replaces=is_png)
        write_gains(target, schedule, command=regenerate_command(args, out_path), force=args.force)
    if args.plot:
        from ev3bike.design.plot import plot_eigenvalues
        plot_eigenvalues(schedule, args.plot)
    text = summary(schedule, out_path, forced)
    if args.plot:
        text += "\nplotted %s" % args.plot
    if args.json:
        print(text, file=sys.stderr)
        print(json.dumps(design_json(schedule, out_path, forced)))
    else:
        print(text)
    return 0
