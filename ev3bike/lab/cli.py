"""``ev3bike lab ...``: compare, diagnose, add, report, motor-id (docs/lab.md)."""
import os

from ev3bike.errors import UserError


MODEL_HELP = "a model file (YAML, lab add writes one) or a parameters name (default: lego, the nominal model)"
CANDIDATE_HELP = ("a candidate effect to try (repeatable, e.g. --effect deadzone --effect lag; "
                  "default: the whole library, docs/effects.md)")


LOG_HELP = ("a ride log: a file (logs/ride-*.csv), a folder (its newest ride) or 'latest' (the newest "
            "in logs/)")
LOGS_HELP = "ride logs (each compared in turn): files, folders (their newest ride) or 'latest'"


def register(subparsers):
    lab = subparsers.add_parser("lab", help="the model lab: compare a model with a ride log, find the missing effect",
                                description="Compare a model with a logged ride by k-step-ahead prediction, "
                                            "locate its errors, find the missing physical effect, add it.")
    sub = lab.add_subparsers(dest="lab_command", metavar="LAB_COMMAND")
    lab.set_defaults(func=lambda args: (lab.print_help(), 2)[1])

    p = sub.add_parser("compare", help="k-step fit %%, innovations, residual tests, plots")
    p.add_argument("log", metavar="LOG", nargs="+", help=LOGS_HELP)
    p.add_argument("--model", metavar="MODEL", help=MODEL_HELP)
    p.add_argument("--plots", metavar="DIR", help="write PNG plots here")
    p.add_argument("--force", action="store_true", help="replace files that exist and are not plots (docs/outputs.md)")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("diagnose", help="where the error concentrates and which effect is missing")
    p.add_argument("log", metavar="LOG", nargs="+", help=LOG_HELP)
    p.add_argument("--model", metavar="MODEL", help=MODEL_HELP)
    p.add_argument("--effect", action="append", default=[], metavar="NAME", help=CANDIDATE_HELP)
    p.set_defaults(func=cmd_diagnose)

    p = sub.add_parser("add", help="fit an effect and write the model with it added")
    p.add_argument("log", metavar="LOG", nargs="+", help=LOG_HELP)
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--effect", metavar="NAME[:PARAM=VALUE]",
                       help="the effect to add: a name (deadzone) is fitted on LOG; with its parameter "
                            "(deadzone:width=0.08) it is added as given")
    which.add_argument("--param", metavar="NAME",
                       help="a parameter of the bike file to correct (beta, J, k, com_height, trail, ...; "
                            "docs/lab.md): fitted on LOG, written into the model and a bike file beside it "
                            "(FILE with -bike.yaml) that ev3bike design reads")
    p.add_argument("--model", metavar="MODEL", help=MODEL_HELP)
    p.add_argument("--out", required=True, metavar="FILE", help="the new model file (YAML); never one of the inputs "
                                                "or a log, an existing file only with --force")
    p.add_argument("--force", action="store_true", help="replace an existing --out (docs/outputs.md)")
    p.set_defaults(func=cmd_add)

    p = sub.add_parser("report", help="models side by side on one HTML page: headline, fit table, overlays, "
                                      "residuals, residual tests, diagnosis",
                       description="Write one self-contained HTML page (no network needed) comparing the models "
                                   "on LOG: how the held-out error moved from each model to the next, the fit "
                                   "table, measured and predicted on the same axes, the residuals on one scale, "
                                   "the residual tests, and the diagnosis of the first and the last model.")
    p.add_argument("log", metavar="LOG", nargs="+", help=LOG_HELP)
    p.add_argument("--model", action="append", required=True, metavar="MODEL",
                   help="a model file or a parameters name (lego); repeat for each model, the reference first")
    p.add_argument("--out", metavar="HTML", default=None,
                   help="the page to write: a .html file, or a folder to write report.html in "
                        "(default: LOG with -report.html)")
    p.add_argument("--effect", action="append", default=[], metavar="NAME", help=CANDIDATE_HELP)
    p.add_argument("--no-diagnose", action="store_true", help="leave the diagnosis out (faster)")
    p.add_argument("--force", action="store_true",
                   help="replace an existing --out that is not a report page (docs/outputs.md)")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("motor-id", help="steer motor identification from step responses (thesis 2.4)")
    p.add_argument("log", nargs="?", metavar="LOG",
                   help="motor-step log without load (a file, a folder: its newest, or 'latest' in logs/)")
    p.add_argument("--bar-log", metavar="LOG2",
                   help="second run with the inertial bar (I_c = 0.0076 kg m^2), named as LOG")
    p.add_argument("--bar-inertia", type=float, default=0.0076, help="kg m^2 (thesis: 0.0076)")
    p.add_argument("--v-max", type=float, default=None, help="V (default: the lego parameters' v_max)")
    p.add_argument("--thesis", action="store_true",
                   help="redo the thesis's own arithmetic from its tables 2.1/2.2 and show its mismatch")
    p.set_defaults(func=cmd_motor_id)


def _log(path):
    from ev3bike.logs import read_log
    return read_log(path)


def _model(arg):
    from ev3bike.physics.model import load_model
    return load_model(arg)


def _one_log(args, command):
    from ev3bike.logpaths import one_log
    args.log = one_log(args.log, command)


def _inputs(args):
    """The command's input files, which no output may replace."""
    models = args.model if isinstance(args.model, list) else [args.model]
    return [args.log] + [m for m in models if m]


def cmd_compare(args):
    from ev3bike.lab.compare import compare
    from ev3bike.logpaths import resolve_logs
    from ev3bike.outputs import check_output, check_outputs, is_png
    logs = resolve_logs(args.log)
    model = _model(args.model)
    for i, path in enumerate(logs):
        args.log = path
        plots = args.plots
        if plots and len(logs) > 1:
            # one folder per log: the plots of one ride never replace another's
            plots = os.path.join(args.plots, os.path.splitext(os.path.basename(path))[0])
        if plots:
            check_output(plots, "--plots", _inputs(args), folder=True)
        c = compare(_log(path), model)
        if plots:
            check_outputs(c.plot_paths(plots), "--plots", _inputs(args), force=args.force, replaces=is_png)
        if i:
            print("")
        print(c.summary())
        if plots:
            for p in c.plot(plots):
                print("wrote %s" % p)
    return 0


def _candidates(specs):
    """The names given with ``--effect`` (None: the whole library); an unknown one or one with a
    parameter value is refused in one line."""
    if not specs:
        return None
    from ev3bike.physics.effects import EFFECTS
    names = []
    for spec in specs:
        name, colon, rest = spec.partition(":")
        name = name.strip()
        if name not in EFFECTS:
            raise UserError("--effect %s: unknown effect (known: %s)" % (name, ", ".join(EFFECTS)))
        if colon and rest.strip():
            raise UserError("--effect %s: the diagnosis fits each candidate's parameter, give the name only "
                            "(--effect %s); to add it as given: ev3bike lab add LOG --effect %s --out FILE"
                            % (spec, name, spec))
        names.append(name)
    return names


def _candidate_count(model, effects):
    from ev3bike.physics.effects import EFFECTS
    return len([n for n in (effects or EFFECTS) if n not in model.effect_names()])


def cmd_diagnose(args):
    from ev3bike.lab.diagnose import diagnose
    from ev3bike.progress import Progress
    _one_log(args, "diagnose")
    log, model, effects = _log(args.log), _model(args.model), _candidates(args.effect)
    bar = Progress(_candidate_count(model, effects), "diagnose")
    try:
        d = diagnose(log, model, effects=effects, progress=bar)
    finally:
        bar.done()
    print(d.summary())
    return 0


def cmd_add(args):
    from ev3bike.lab.add import fit_and_add, write_model
    _one_log(args, "lab add")
    from ev3bike.outputs import check_output
    from ev3bike.physics.effects import EFFECTS, parse_effect
    out = check_output(args.out, "--out", _inputs(args), force=args.force)
    if args.param:
        return _add_param(args)
    name, colon, rest = args.effect.partition(":")
    if name.strip() not in EFFECTS:
        raise UserError("--effect %s: unknown effect (known: %s)" % (name.strip(), ", ".join(EFFECTS)))
    log = _log(args.log)
    model = _model(args.model)
    inputs = _inputs(args) + [model.params.source]
    out = check_output(args.out, "--out", inputs, force=args.force)
    if colon and rest.strip():
        effect = parse_effect(args.effect)
        new = model.with_effect(effect)
        write_model(new, out, [], log.source)
        print("added %s as given (not fitted)" % effect.spec())
    else:
        new, f = fit_and_add(log, model, name.strip())
        # Checked again: the fit takes a while, and the rule holds at the moment of writing.
        out = check_output(args.out, "--out", inputs, force=args.force)
        write_model(new, out, [f], log.source)
        print("fitted %s; held-out k-step error %+.1f %%" % (f.describe(), -100 * f.reduction))
    print("wrote %s (model %s)" % (args.out, new.name))
    return 0


def _add_param(args):
    from ev3bike.lab.add import bike_file_path, fit_and_add, write_model
    from ev3bike.outputs import check_output
    from ev3bike.physics.corrections import PARAMETERS
    if args.param not in PARAMETERS:
        raise UserError("--param %s: not a parameter the lab corrects (known: %s)"
                        % (args.param, ", ".join(PARAMETERS)))
    log = _log(args.log)
    model = _model(args.model)
    inputs = _inputs(args) + [model.params.source]
    check_output(args.out, "--out", inputs, force=args.force)
    check_output(bike_file_path(args.out), "--out (its bike file)", inputs, force=args.force)
    new, f = fit_and_add(log, model, args.param)
    out = check_output(args.out, "--out", inputs, force=args.force)
    check_output(bike_file_path(out), "--out (its bike file)", inputs, force=args.force)
    write_model(new, out, [f], log.source)
    print("fitted %s; held-out k-step error %+.1f %%" % (f.physics(), -100 * f.reduction))
    print("wrote %s (model %s) and its bike file %s" % (args.out, new.name, bike_file_path(args.out)))
    return 0


def report_path(log_path, out):
    """Where ``lab report`` writes: ``--out`` a ``.html`` file, or a folder that gets ``report.html``;
    by default the log's path with ``-report.html``."""
    if out is None:
        return os.path.splitext(log_path)[0] + "-report.html"
    if out.lower().endswith((".html", ".htm")):
        return out
    from ev3bike.outputs import make_folder
    make_folder(out, "--out")
    return os.path.join(out, "report.html")


def cmd_report(args):
    from ev3bike.lab.report import report
    _one_log(args, "lab report")
    from ev3bike.outputs import check_output, is_report
    if args.out and not args.out.lower().endswith((".html", ".htm")):
        check_output(args.out, "--out", _inputs(args), folder=True)
    out = check_output(report_path(args.log, args.out), "--out", _inputs(args), force=args.force,
                       replaces=is_report)
    from ev3bike.progress import Progress
    log = _log(args.log)
    models = [_model(m) for m in args.model]
    effects = _candidates(args.effect)
    picks = [] if args.no_diagnose else ([models[0]] + models[1:][-1:])
    bar = Progress(len(models) + sum(_candidate_count(m, effects) for m in picks), "report")
    try:
        r = report(log, models, out, sources=args.model, diagnose_models=None if args.no_diagnose else "first-last",
                   effects=effects, progress=bar)
    finally:
        bar.done()
    for h in r.headlines:
        print(h)
    print("wrote %s" % r.path)
    return 0


def cmd_motor_id(args):
    from ev3bike.lab.motorid import motor_id, thesis_check
    if args.thesis:
        print(thesis_check().summary())
        if not args.log:
            return 0
    if not args.log:
        raise UserError("motor-id: give a motor-step log (or --thesis)")
    from ev3bike.logpaths import resolve_log
    args.log = resolve_log(args.log, "motorstep")
    if args.bar_log:
        args.bar_log = resolve_log(args.bar_log, "motorstep")
    r = motor_id(args.log, args.bar_log, bar_inertia=args.bar_inertia, v_max=args.v_max)
    print(r.summary())
    return 0
