"""``ev3bike view``: write a ride's 3D replay as one HTML file."""
import os
import time

from ev3bike.errors import UserError
from .page import OVERLAY_MODES, render_html
from .ridelog import read_ride


def register(subparsers):
    parser = subparsers.add_parser(
        "view", help="write a 3D replay of a ride log (one HTML file that works offline)",
        description="Write LOG's replay: the bike drawn from its parameters file, moving as logged "
                    "(lean, steer, wheels, kickstand, path on the ground), with lean, steer, duty and "
                    "phase against time. Open the file in any browser; it needs no network. "
                    "Add #t=SECONDS to its address to open it at that moment.")
    parser.add_argument("log", metavar="LOG", help="a ride log (logs/ride-*.csv)")
    parser.add_argument("--params", metavar="NAME_OR_FILE", default=None,
                        help="bike parameters: lego, benchmark or a YAML file (default: the log's "
                             "'params' header, else lego)")
    parser.add_argument("--out", metavar="HTML", default=None, help="output file (default: LOG with .html)")
    parser.add_argument("--overlay", metavar="LOG2", default=None,
                        help="a second log (e.g. a simulated run of the same ride) drawn in orange")
    parser.add_argument("--overlay-mode", choices=OVERLAY_MODES, default="ghost",
                        help="ghost: on top of the first bike; side: beside it (default ghost)")
    parser.set_defaults(func=run)


def _params_for(ride, given):
    if given is not None:
        return given
    named = ride.meta.get("params", "").split()
    if named:
        from ev3bike.physics.params import builtin_names
        if named[0] in builtin_names() or os.path.isfile(named[0]):
            return named[0]
    return "lego"


def run(args):
    start = time.perf_counter()
    ride = read_ride(args.log)
    params = _params_for(ride, args.params)
    out = args.out or os.path.splitext(args.log)[0] + ".html"
    if os.path.abspath(out) == os.path.abspath(args.log):
        raise UserError("--out: %s is the log itself; give another file name" % out)
    render_html(ride, params, out, overlay=args.overlay, overlay_mode=args.overlay_mode)
    size = os.path.getsize(out)
    print("%s: %d ticks, %.1f s, bike %s -> %s (%.0f kB, %.2f s)"
          % (args.log, len(ride), float(ride.t_s[-1] - ride.t_s[0]), params, out, size / 1024.0,
             time.perf_counter() - start))
    return 0
