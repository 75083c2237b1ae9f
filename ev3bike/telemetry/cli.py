"""``ev3bike watch`` and ``ev3bike fetch`` (docs/telemetry.md)."""
import webbrowser

from ev3bike.errors import UserError
from ev3bike.onboard.telemetry import REQUEST_PORT, WATCH_PORT

from . import fetch as fetch_module


def register(subparsers):
    p = subparsers.add_parser(
        "watch", help="watch the brick's ride live in a browser page and keep a telemetry copy of its log",
        description="Receive the brick's telemetry (UDP), show lean, steer, duty, speed, phase, stop reason, "
                    "ticks late and overruns live on a local page, and write what arrived to "
                    "LOG_DIR/<ride>.telemetry.csv (the usual log format, gaps marked). The brick streams when "
                    "this asks it (--brick) or when it was started with --telemetry HOST:%d." % WATCH_PORT)
    p.add_argument("--brick", default="ev3dev.local", metavar="HOST[:PORT]",
                   help="the brick to ask for its stream (default ev3dev.local, port %d); 'none': only listen "
                        "for a brick started with --telemetry" % REQUEST_PORT)
    p.add_argument("--listen-port", type=int, default=WATCH_PORT, metavar="PORT",
                   help="UDP port the stream comes to (default %d)" % WATCH_PORT)
    p.add_argument("--http-port", type=int, default=8765, metavar="PORT",
                   help="the page's port on 127.0.0.1 (default 8765; 0: any free one)")
    p.add_argument("--log-dir", default="logs", metavar="DIR", help="where telemetry copies go (default logs/)")
    p.add_argument("--no-browser", action="store_true", help="do not open the page in a browser")
    p.add_argument("--rides", type=int, default=None, metavar="N", help="stop after N rides ended (default: Ctrl-C)")
    p.add_argument("--seconds", type=float, default=None, metavar="S", help="stop after S seconds")
    p.set_defaults(func=cmd_watch)

    p = subparsers.add_parser(
        "fetch", help="copy the brick's new ride logs to logs/ (never overwriting one)",
        description="Copy the ride logs the PC lacks from the brick's <dest>/logs to LOG_DIR over ssh. "
                    "A local file is never replaced: a brick log whose name is taken by a file of another "
                    "size is saved as <name>.fetched-N.csv.")
    p.add_argument("--host", default=fetch_module.DEFAULT_HOST, help="ssh destination (default %(default)s)")
    p.add_argument("--dest", default=fetch_module.DEFAULT_DEST,
                   help="the brick's ev3bike directory, as deploy/deploy.py --dest (default %(default)s)")
    p.add_argument("--ssh", default="ssh", help="ssh command (default %(default)s)")
    p.add_argument("--log-dir", default="logs", metavar="DIR", help="where the logs go (default logs/)")
    p.set_defaults(func=cmd_fetch)


def _say(line):
    print(line, flush=True)


def cmd_watch(args):
    from .watch import Watch, brick_address
    for name in ("listen_port", "http_port"):
        value = getattr(args, name)
        if not 0 <= value < 65536:
            raise UserError("--%s %d: expected a port 0-65535" % (name.replace("_", "-"), value))
    try:
        brick = brick_address(args.brick)
    except UserError as exc:
        if args.brick != "ev3dev.local":
            raise
        _say("note: %s; listening only (a brick started with --telemetry HOST:%d still shows)"
             % (exc, args.listen_port))
        brick = None
    watch = Watch(args.log_dir, brick=brick, listen_port=args.listen_port, http_port=args.http_port)
    _say("watching: %s  (UDP %d%s; copies in %s)" % (
        watch.url, watch.listen_port, ", asking %s:%d" % brick if brick else "", args.log_dir))
    if not args.no_browser:
        webbrowser.open(watch.url)
    watch.run(seconds=args.seconds, rides=args.rides, say=_say)
    return 0


def cmd_fetch(args):
    written = fetch_module.fetch(host=args.host, dest=args.dest, log_dir=args.log_dir, ssh=args.ssh, say=_say)
    if written:
        _say("%d new log%s in %s" % (len(written), "" if len(written) == 1 else "s", args.log_dir))
    return 0

