"""``ev3bike view``: write a ride's 3D replay as one HTML file."""
import os
import sys
import time

from ev3bike.errors import UserError
from ev3bike.view import OVERLAY_MODES


def register(subparsers):
    parser = subparsers.add_parser(
        "view", help="write a 3D replay of a ride log (one HTML file that works offline)",
        description="Write LOG's replay: the bike drawn from its parameters file, moving as logged "
                    "(lean, steer, wheels, kickstand, path on the ground), with lean, steer, duty and "
                    "phase against time. Open the file in any browser; it needs no network. "
                    "Add #t=SECONDS to its address to open it at that moment.")
    parser.add_argument("log", metavar="LOG", nargs="+",
                        help="ride logs, one page each: files (logs/ride-*.csv), folders (their newest ride) "
                             "or 'latest' (the newest in logs/)")
    parser.add_argument("--params", metavar="NAME_OR_FILE", default=None,
                        help="bike parameters: lego, benchmark or a YAML file (default: the params= "
                             "of the log's '# gains_provenance:' line, else lego)")
    parser.add_argument("--out", metavar="HTML", default=None,
                        help="output file (default: LOG with .html); never one of the inputs or a log, "
                             "an existing file only with --force")
    parser.add_argument("--force", action="store_true", help="replace an existing --out (docs/outputs.md)")
    parser.add_argument("--overlay", metavar="LOG2", default=None,
                        help="a second log (e.g. a simulated run of the same ride) drawn in orange")
    parser.add_argument("--prediction", metavar="MODEL", default=None,
                        help="overlay the lab's k-step-ahead prediction of this log by MODEL (a lab model "
                             "file, or lego/benchmark/a parameters file for the nominal model)")
    parser.add_argument("--horizon", metavar="K", type=int, default=10,
                        help="ticks ahead for --prediction (default 10, 0.1 s at 100 Hz)")
    parser.add_argument("--overlay-mode", choices=OVERLAY_MODES, default="ghost",
                        help="ghost: on top of the first bike; side: beside it (default ghost)")
    parser.set_defaults(func=run)


def params_for(ride, given=None):
    """The bike to draw and a note for stderr (or None).

    ``--params`` when given; else the parameters the ride's gains were designed
    for, named in the header ``# gains_provenance: ... params=NAME params_sha256=HEX``
    (a built-in name or a file). A file whose bytes changed since (another
    sha256) is drawn as it is now, with a warning; a named file that is not
    here, or a log that names none, gives the ``lego`` bike, with a note.
    """
    from ev3bike.physics import load_params
    from ev3bike.physics.params import builtin_names
    from .ridelog import key_values
    if given is not None:
        return load_params(given), None
    provenance = key_values(ride.meta.get("gains_provenance", ""))
    named = provenance.get("params")
    if not named:
        return load_params("lego"), ("note: %s names no parameters (no params= in # gains_provenance:); "
                                     "drawing the lego bike (give --params)" % ride.source)
    if named not in builtin_names() and not os.path.isfile(named):
        return load_params("lego"), ("note: %s was ridden with parameters %s, which is not here; "
                                     "drawing the lego bike (give --params)" % (ride.source, named))
    params = load_params(named)
    logged = provenance.get("params_sha256")
    if logged and logged != params.sha256:
        return params, ("warning: parameters %s have changed since the ride (sha256 %s, the log says %s); "
                        "drawing them as they are now" % (named, params.sha256[:12], logged[:12]))
    return params, None


def run(args):
    from ev3bike.logpaths import resolve_logs
    logs = resolve_logs(args.log)
    if len(logs) > 1 and args.out:
        raise UserError("--out %s: one page per log, and %d logs were given; leave --out out (each page "
                        "goes beside its log)" % (args.out, len(logs)))
    for path in logs:
        args.log = path
        run_one(args)
    return 0


def run_one(args):
    from ev3bike.outputs import check_output, is_replay
    from .page import render_html
    from .ridelog import read_ride
    start = time.perf_counter()
    out = args.out or os.path.splitext(args.log)[0] + ".html"
    inputs = [args.log, args.overlay, args.params, args.prediction]
    check_output(out, "--out", inputs, force=args.force, replaces=is_replay)
    ride = read_ride(args.log)
    params, note = params_for(ride, args.params)
    inputs.append(params.source)
    out = check_output(out, "--out", inputs, force=args.force, replaces=is_replay)
    if note:
        print(note, file=sys.stderr)
    overlay = args.overlay
    if args.prediction is not None:
        if overlay is not None:
            raise UserError("--prediction and --overlay: give one of them (the page shows one second bike)")
        from .predicted import lab_prediction
        overlay = lab_prediction(ride.log, args.prediction, args.horizon)
    render_html(ride, params, out, overlay=overlay, overlay_mode=args.overlay_mode)
    size = os.path.getsize(out)
    print("%s: %d ticks, %.1f s, bike %s -> %s (%.0f kB, %.2f s)"
          % (args.log, len(ride), float(ride.t_s[-1] - ride.t_s[0]), params.source, out, size / 1024.0,
             time.perf_counter() - start))
    return 0
