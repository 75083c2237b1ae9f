"""``python3 -m ev3bike``: ride the bike (on the brick) or the simulated bike (on a PC).

    python3 -m ev3bike [--gains FILE] [--once] [--backend auto|ev3|fake]
                       [--sysfs-root DIR] [--log-dir DIR] [--time-limit S|none]
                       [simulated-bike options, fake backend only]
    python3 -m ev3bike motor-step --duty 40,50,60,70 [...]

``auto`` picks ``ev3`` when ``<sysfs-root>/class/tacho-motor`` (``/sys`` by
default) holds motors, else the simulated bike (``ev3bike.sim.backend``, imported
only then, so the brick never loads numpy or the simulator). The gains file is
loaded and validated before any hardware is touched; a bad one is refused with
a message naming the key (exit status 2).

The program stays resident: after a ride it prints a summary and waits for
Enter (or the brick's centre button), reloads the gains file and rides again,
so an edit to the gains costs no start-up (``import ev3dev2`` alone takes more
than 20 s on the brick). ``--once`` rides once. End of input (or Ctrl-C while
waiting) ends the program.

Exit status: 0 when the last ride ended normally (obstacle, time limit), 1 on
a fault (fall, NaN, overruns, lost device, error, failed calibration), 2 on
bad input, 128 + signal number after SIGINT / SIGTERM / SIGHUP / SIGQUIT.
SIGHUP matters on the brick: a dropped ssh session sends it, and without a
handler the process would die with the drive at ``drive_pct``.

The gains file is ``--gains FILE``, else ``gains/default.yaml`` in the current
directory, else ``gains/default.yaml`` beside the ``ev3bike`` package (a
checkout, or the brick's copy). Logs go to ``--log-dir``, by default ``logs/``
in the current directory.

The hardware is opened once (``Hardware.open``: slow on the brick, and it
resets the encoders); each later ride starts with ``Hardware.new_ride()``. A
reloaded gains file whose ``hardware`` section changed opens it again.

Python 3.5, standard library + yaml (and ev3dev2 through the ev3 backend).
"""
import argparse
import os
import re
import select
import signal
import sys

import ev3bike
from ev3bike.errors import UserError
from ev3bike.hal.interface import DeviceLost
from ev3bike.onboard import telemetry
from ev3bike.onboard.buttons import BUTTONS_EVENT, KEY_BACKSPACE, KEY_ENTER, Buttons, ButtonWatch, drain
from ev3bike.onboard.gains import excitation_from_spec, load_gains
from ev3bike.onboard.statemachine import NORMAL_REASONS, Ride, StopRequest

#: The directory holding the ``ev3bike`` package: a checkout, or the brick's copy (deploy/).
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(ev3bike.__file__)))
#: The default gains file's name, looked up in the current directory, then in ROOT.
GAINS_NAME = os.path.join("gains", "default.yaml")
DEFAULT_GAINS = os.path.join(ROOT, GAINS_NAME)
#: Ride logs go here by default, relative to the current directory.
DEFAULT_LOG_DIR = "logs"

#: The signals that stop a ride (and the program): name -> exit status 128 + signal number.
STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
                     if hasattr(signal, name))
_SIGNAL_EXIT = dict((sig.name, 128 + int(sig)) for sig in STOP_SIGNALS)


def _signal_name(signum):
    for sig in STOP_SIGNALS:
        if int(sig) == signum:
            return sig.name
    return "signal %d" % signum


def default_gains_path(cwd=None):
    """``--gains`` left out: ``./gains/default.yaml``, else the one beside the package; UserError if neither."""
    here = os.path.join(cwd or os.getcwd(), GAINS_NAME)
    for path in (here, DEFAULT_GAINS):
        if os.path.isfile(path):
            return path
    raise UserError("no gains file: neither %s (current directory) nor %s (beside the ev3bike package) "
                    "exists; give one with --gains FILE" % (here, DEFAULT_GAINS))


#: The longest --time-limit (s): a day, as the gains file's machine.time_limit_s allows.
MAX_TIME_LIMIT_S = 86400.0


def _time_limit(text):
    if text.strip().lower() in ("none", "off", "0"):
        return 0.0      # no limit (None is "as the gains file says")
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError("expected seconds or 'none', got %r" % text)
    if not 0 < value <= MAX_TIME_LIMIT_S:
        raise argparse.ArgumentTypeError("must be in (0, %g] seconds (or 'none'), got %r" % (MAX_TIME_LIMIT_S, text))
    return value


def _telemetry_address(text):
    try:
        telemetry.parse_address(text)
    except UserError as exc:
        raise argparse.ArgumentTypeError(str(exc).split(": ", 1)[-1])
    return text


def _telemetry_port(text):
    if text.strip().lower() in ("off", "none", "0"):
        return 0
    try:
        port = int(text)
    except ValueError:
        port = -1
    if not 0 < port < 65536:
        raise argparse.ArgumentTypeError("expected a UDP port 1-65535 or 'off', got %r" % text)
    return port


def open_telemetry(args, backend, err):
    """The telemetry sender for ``args`` (None when neither streaming nor listening).

    ``--telemetry-port`` left out: the brick (the ev3 backend on the real ``/sys``) listens on
    ``telemetry.REQUEST_PORT``, and a port already taken there is a warning, not a reason to
    refuse the ride; elsewhere (the simulated bike, a fake sysfs tree: many may run on one PC)
    nothing listens unless asked. A port or address given and unusable is a UserError.
    """
    port = args.telemetry_port
    if port is None:
        port = telemetry.REQUEST_PORT if backend == "ev3" and not args.sysfs_root else 0
        if port:
            try:
                return telemetry.Sender.open(fixed=args.telemetry, listen_port=port)
            except UserError as exc:
                if args.telemetry:
                    raise
                err.write("ev3bike: warning: telemetry off: %s\n" % exc)
                return None
    if not args.telemetry and not port:
        return None
    return telemetry.Sender.open(fixed=args.telemetry, listen_port=port)


class HelpFormatter(argparse.HelpFormatter):
    """argparse's help, as wide as ``$COLUMNS`` (else 80) less 2, as the brick's Python 3.5 sizes it.

    From Python 3.8 argparse asks ``shutil.get_terminal_size()`` instead, in every formatter it
    makes, and ``add_argument`` makes one per option: on those interpreters the ride's start-up
    imported ``shutil`` and the compression modules it imports (zlib, bz2, lzma: 7 modules) to
    size a help text it never prints.
    """

    def __init__(self, prog, indent_increment=2, max_help_position=24, width=None):
        if width is None:
            try:
                width = int(os.environ["COLUMNS"])
            except (KeyError, ValueError):
                width = 80
            width -= 2
        argparse.HelpFormatter.__init__(self, prog, indent_increment, max_help_position, width)


def build_parser(with_fake=None):
    """The ride's parser; ``with_fake`` is the fake-backend module whose options to add."""
    parser = argparse.ArgumentParser(
        prog="python3 -m ev3bike", allow_abbrev=False, formatter_class=HelpFormatter,
        description="Ride the self-balancing EV3 bike: calibrate -> run -> stop at 100 Hz. "
                    "Also: 'python3 -m ev3bike motor-step --duty 40,50,60,70'.")
    parser.add_argument("--version", action="version", version="ev3bike " + ev3bike.__version__)
    parser.add_argument("--gains", default=None, metavar="FILE",
                        help="gains file (default: gains/default.yaml in the current directory, "
                             "else the one beside the ev3bike package)")
    parser.add_argument("--once", action="store_true", help="ride once, then exit (default: stay resident)")
    parser.add_argument("--backend", choices=("auto", "ev3", "fake"), default="auto",
                        help="ev3: the brick; fake: the simulated bike; auto: ev3 when there are "
                             "ev3dev motors in sysfs (default)")
    parser.add_argument("--sysfs-root", metavar="DIR", default=None,
                        help="directory standing for /sys (a fake ev3dev tree, for tests)")
    parser.add_argument("--log-dir", default=DEFAULT_LOG_DIR, metavar="DIR",
                        help="where ride logs go (default: logs/ in the current directory)")
    parser.add_argument("--time-limit", type=_time_limit, default=None, metavar="S",
                        help="ride length in seconds, or 'none' (default: machine.time_limit_s)")
    parser.add_argument("--excitation", metavar="KIND:KEY=VALUE,...", default=None,
                        help="dither on the steer command for an identification ride, in place of the "
                             "gains file's: prbs:amplitude=0.1 (period_ticks=5, seed=1 unless given), "
                             "chirp:amplitude=0.05,f0_hz=0.5,f1_hz=10,duration_s=8, or none")
    parser.add_argument("--buttons", metavar="DEV", default=None,
                        help="the buttons' input device, taken (EVIOCGRAB) while the program runs: centre "
                             "= ride again, Back = stop the ride / quit (default on the ev3 backend: "
                             "%s; the fake backend: none)" % BUTTONS_EVENT)
    parser.add_argument("--telemetry", type=_telemetry_address, default=None, metavar="HOST:PORT",
                        help="stream every ride's log rows to this UDP address (ev3bike watch listens on "
                             "port %d; docs/telemetry.md)" % telemetry.WATCH_PORT)
    parser.add_argument("--telemetry-port", type=_telemetry_port, default=None, metavar="PORT",
                        help="UDP port where a PC's 'ev3bike watch' asks for the stream, or 'off' "
                             "(default: %d on the brick, off on the simulated bike and a --sysfs-root tree)"
                             % telemetry.REQUEST_PORT)
    if with_fake is not None:
        with_fake.add_arguments(parser)
    return parser


def ev3_present(sysfs_root=None):
    """True when ``<sysfs_root>/class/tacho-motor`` lists at least one motor."""
    path = os.path.join(sysfs_root or "/sys", "class", "tacho-motor")
    try:
        return bool(os.listdir(path))
    except OSError:
        return False


#: The simulated bike's backend, on the PC only. Named, never imported statically: the brick's
#: bundle has no ``ev3bike.sim``, and nothing under ``onboard/`` may import the PC part.
SIMULATOR = "ev3bike.sim.backend"


def fake_available():
    """True where the simulated bike is installed (a PC checkout; the brick's bundle has no fake backend)."""
    # here, not at the top: on the brick importlib.util (with importlib._abc and contextlib) is no part of
    # the interpreter's own start, and a ride on the ev3 backend never asks
    import importlib.util
    try:
        return importlib.util.find_spec(SIMULATOR) is not None
    except ImportError:
        return False


def simulator_backend():
    """The fake backend's module (:data:`SIMULATOR`), imported by name; PC only."""
    import importlib
    return importlib.import_module(SIMULATOR)


def resolve_backend(name, sysfs_root, doing="riding"):
    """``("ev3" or "fake", note)`` for ``--backend name``; a UserError when the fake one is wanted but absent.

    ``note`` is the line for stderr when ``auto`` falls back to the simulated bike (else None), saying
    what the program does on it (``doing``: "riding"). The caller writes it once the gains file is
    loaded: a bad file's refusal is then the only line, not one after "riding the simulated bike".
    """
    if name == "ev3" or name == "auto" and ev3_present(sysfs_root):
        return "ev3", None
    where = os.path.join(sysfs_root or "/sys", "class", "tacho-motor")
    absent = "the simulated bike (fake backend) is PC-only and not installed here"
    if name == "fake":
        if not fake_available():
            raise UserError("--backend fake: " + absent)
        return "fake", None
    if not fake_available():
        raise UserError("no ev3dev motors in %s, and %s: plug the motors in" % (where, absent))
    return "fake", "ev3bike: no ev3dev motors in %s: %s the simulated bike (fake backend)\n" % (where, doing)


#: the parsers :func:`_parse` has built in this process (parsing changes no parser): the brick's program
#: parses once, but a sweep's or a benchmark's rides through :func:`main` each built two (most of
#: building one is argparse's gettext lookups)
_PARSERS = {}


def _pre_parser():
    pre = _PARSERS.get("pre")
    if pre is None:
        pre = _PARSERS["pre"] = argparse.ArgumentParser(add_help=False, formatter_class=HelpFormatter)
        pre.add_argument("--backend", default="auto")
        pre.add_argument("--sysfs-root", default=None)
        pre.add_argument("-h", "--help", action="store_true")
    return pre


def _parse(argv):
    """``(args, backend, fake module or None, note for stderr or None)``; see :func:`resolve_backend`."""
    known, _ = _pre_parser().parse_known_args(argv)
    backend = known.backend
    note = None
    if known.help:
        # Help needs no hardware: describe the simulator's options too wherever it is installed.
        backend = "fake" if backend != "ev3" and fake_available() else "ev3"
    elif backend in ("auto", "ev3", "fake"):
        backend, note = resolve_backend(backend, known.sysfs_root)
    else:
        backend = "ev3"     # the full parser refuses the value with a usage message
    fake = None
    if backend == "fake":
        fake = simulator_backend()  # PC only: numpy and the simulator
    parser = _PARSERS.get(fake)
    if parser is None:
        parser = _PARSERS[fake] = build_parser(fake)
    args = parser.parse_args(argv)
    return args, backend, fake, note


def make_hardware(args, backend, fake=None):
    """A backend instance for ``args`` (not opened)."""
    if backend == "ev3":
        from ev3bike.hal.ev3 import Ev3Hardware
        return Ev3Hardware(sysfs_root=args.sysfs_root)
    return fake.from_args(args)


class QuitSignal(Exception):
    """A stopping signal between rides: leave the program (motors are off already)."""

    def __init__(self, name):
        Exception.__init__(self, name)
        self.name = name


class SignalHandlers(object):
    """SIGINT, SIGTERM, SIGHUP, SIGQUIT for the program's whole life.

    During a ride (``request`` set) they ask the ride to stop at the next tick,
    which stops the motors and lowers the kickstand; a second SIGINT raises
    KeyboardInterrupt (the ride then zeroes steer and drive at once). Between
    rides they end the program (:class:`QuitSignal`, or KeyboardInterrupt for SIGINT).
    """

    def __init__(self):
        self.request = None
        self.saved = {}

    def _handler(self, signum, frame):
        name = _signal_name(signum)
        request = self.request
        if request is None:
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            raise QuitSignal(name)
        if request.reason is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        if request.reason is None:
            request.reason = name

    def __enter__(self):
        for sig in STOP_SIGNALS:
            self.saved[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc):
        for sig, old in self.saved.items():
            signal.signal(sig, old)
        return False


def summary(result, simulated_clock=False):
    """The lines printed after a ride; ``simulated_clock``: the backend's time is not real (no tick timing)."""
    lines = ["ride: %.2f s, stopped: %s%s" % (result.duration_s, result.reason,
                                              " (%s)" % result.detail if result.detail else "")]
    cal = result.calibration
    if cal and cal.get("ok"):
        lines.append("calibration: gyro offset %.2f deg/s, kickstand zero %d deg"
                     % (cal["gyro_offset_dps"], cal["kick_zero_deg"]))
    balancing = getattr(result, "balancing_s", None)
    if balancing:
        lines.append("balancing %.2f s (kickstand up), mean speed %.3f m/s" % (balancing, result.balancing_mps))
    elif balancing is not None:
        lines.append("balancing 0 s: the kickstand never lifted")
    lines.append("peak |lean| %.1f deg, peak |steer| %.1f deg" % (result.peak_lean_deg, result.peak_steer_deg))
    loop = result.loop
    if simulated_clock:
        lines.append("ticks %d, overruns %d, tick timing n/a (simulated clock)" % (loop["ticks"], loop["overruns"]))
    else:
        lines.append("ticks %d, overruns %d, max late %.1f ms, mean tick %.2f ms" % (
            loop["ticks"], loop["overruns"], loop["max_late_us"] / 1000.0, loop["mean_duration_us"] / 1000.0))
    if getattr(result, "gains_path", None):
        lines.append("gains: %s" % result.gains_path)
    lines.append("log: %s" % result.log_path)
    return lines


def telemetry_summary(sender):
    """The summary's telemetry line (none without a sender); the counts are the program's so far."""
    if sender is None:
        return []
    where = sender.where() or "nobody asking"
    return ["telemetry: %d datagrams sent, %d dropped; streaming to %s%s" % (
        sender.sent, sender.dropped, where,
        "; listening on UDP %d" % sender.port if sender.listening else "")]


def wait_for_go(stdin, buttons, out):
    """Block until Enter on ``stdin`` or the centre button; False for ``q``, Back, or when neither can come.

    ``buttons`` is a :class:`~ev3bike.onboard.buttons.Buttons` or None. After a
    go both sources are drained (:func:`~ev3bike.onboard.buttons.drain`): under
    brickrun one press arrives on the device and as a key on the console.
    """
    stdin_fd = None
    if stdin is not None:
        try:
            stdin_fd = stdin.fileno()
        except (AttributeError, ValueError, OSError):
            stdin_fd = None
    button_fd = buttons.fd if buttons is not None else None
    out.write("Press Enter%s to ride again (gains file reloaded), q then Enter%s or Ctrl-C to quit.\n"
              % ((" or the centre button", ", Back") if button_fd is not None else ("", "")))
    out.flush()
    while stdin_fd is not None or button_fd is not None:
        fds = [fd for fd in (stdin_fd, button_fd) if fd is not None]
        ready, _, _ = select.select(fds, [], [])
        if stdin_fd in ready:
            try:
                line = stdin.readline()
            except (OSError, ValueError):
                line = ""           # closed or unreadable (nohup, a hung-up terminal): end of input
            if line == "":
                stdin_fd = None     # end of input: the button may still come
            elif line.strip().lower() in ("q", "quit", "exit"):
                return False
            else:
                drain(stdin, buttons)
                return True
        if button_fd is not None and button_fd in ready:
            codes = buttons.read_presses()
            if KEY_BACKSPACE in codes:
                return False
            if KEY_ENTER in codes:
                drain(stdin, buttons)
                return True
            if buttons.eof:
                button_fd = None
    return False


def _same_file(a, b):
    """True when two streams write to the same file (an ssh terminal's stdout and stderr)."""
    try:
        sa, sb = os.fstat(a.fileno()), os.fstat(b.fileno())
    except (AttributeError, ValueError, OSError):
        return a is b
    return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)


def report(out, err, text):
    """A line the user must see, on stderr and, when that is elsewhere, on stdout too.

    Started from Brickman, stdout is the brick's screen (brickrun attaches the
    console unless ``-r``, ``doc/brickrun.rst``) and stderr goes to
    ``<program>.err.log`` (brickman ``FileBrowserController.vala``): without
    the copy a missing device or a bad gains file would leave the screen
    silent. Over ssh both are the terminal, and the line appears once.
    """
    line = "ev3bike: %s\n" % text
    for stream in (err,) if _same_file(out, err) else (err, out):
        try:
            stream.write(line)
            stream.flush()
        except (OSError, ValueError):
            pass


def _exit_status(result):
    if result.reason in _SIGNAL_EXIT:
        return _SIGNAL_EXIT[result.reason]
    return 0 if result.reason in NORMAL_REASONS and not result.fault else 1


def _motor_step(argv, out, err):
    from ev3bike.onboard import motorstep
    try:
        return motorstep.main(argv)
    except UserError as exc:
        report(out, err, "error: %s" % exc)
        return 2


def _load(args, backend):
    """The gains file, with the command line's ``--excitation`` in place of its own; the simulated
    bike's process keeps the checked file for its next rides (``load_gains``' ``keep``), the brick's does not."""
    gains = load_gains(args.gains, keep=backend == "fake")
    if args.excitation is not None:
        gains.excitation = excitation_from_spec(args.excitation, gains.sample_time_s)
    return gains


#: How long a failed program started from Brickman keeps its last lines on the brick's screen, s.
HOLD_ON_CONSOLE_S = 120


def on_brick_console(stream):
    """True when ``stream`` is a Linux virtual console (``/dev/ttyN``): the brick's screen under brickrun.

    brickrun's console-runner gives the program the brick's console (``doc/brickrun.rst``), and
    brickrun switches the screen back to Brickman as soon as the program exits.
    """
    try:
        return bool(re.match(r"/dev/tty[0-9]+$", os.ttyname(stream.fileno())))
    except (AttributeError, ValueError, OSError):
        return False


def hold_on_console(out, buttons_path, seconds=HOLD_ON_CONSOLE_S):
    """Keep a failed program's last lines on the brick's screen until a button is pressed (or ``seconds``)."""
    _say(out, ["ev3bike: press a button to close"])
    buttons = Buttons.open(buttons_path)
    if buttons is None:
        return
    try:
        ready, _, _ = select.select([buttons.fd], [], [], seconds)
        if ready:
            buttons.read_presses()
    finally:
        buttons.close()


def main(argv=None, hardware_factory=None, stdin=None, out=None, err=None):
    """Run the command; return the exit status.

    ``hardware_factory(args, backend)`` replaces the backend choice (tests use
    a scripted HAL through it); ``stdin``/``out``/``err`` default to the
    process's streams. A failed program whose stdout is the brick's screen
    (started from Brickman) keeps its message there until a button is pressed:
    brickrun would switch the screen back to Brickman at once.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    out = out or sys.stdout
    err = err or sys.stderr
    stdin = sys.stdin if stdin is None else stdin
    status = _main(argv, hardware_factory, stdin, out, err)
    if status in (1, 2) and on_brick_console(out):      # a fault or bad input, not a signal
        hold_on_console(out, _buttons_option(argv) or BUTTONS_EVENT)
    return status


def _buttons_option(argv):
    for i, arg in enumerate(argv):
        if arg.startswith("--buttons="):
            return arg.split("=", 1)[1]
        if arg == "--buttons" and i + 1 < len(argv):
            return argv[i + 1]
    return None


def _main(argv, hardware_factory, stdin, out, err):
    if argv and argv[0] == "motor-step":
        return _motor_step(argv[1:], out, err)
    if "--version" in argv:
        out.write("ev3bike %s\n" % ev3bike.__version__)
        return 0
    try:
        args, backend, fake, note = _parse(argv)
        if args.gains is None:
            args.gains = default_gains_path()
        gains = _load(args, backend)
        if note:
            err.write(note)     # after the gains: a refused file's line is the only one
        sender = open_telemetry(args, backend, err)
    except SystemExit as exc:        # argparse: --help, --version, a usage error
        return exc.code
    except UserError as exc:
        report(out, err, "error: %s" % exc)
        return 2
    _warn(err, gains)

    hw = None
    buttons = None
    status = 1
    signals = SignalHandlers()
    try:
        with signals:
            hw = hardware_factory(args, backend) if hardware_factory else make_hardware(args, backend, fake)
            if args.buttons is not None or backend == "ev3":
                # Taken for the program's whole life (module ev3bike.onboard.buttons): Brickman and
                # brickrun's stop button no longer act on a press; Back is this program's stop.
                buttons = Buttons.open(args.buttons or BUTTONS_EVENT)
                if buttons is None and args.buttons is not None:
                    raise UserError("--buttons %s: cannot open it" % args.buttons)
            simulated = bool(getattr(hw, "simulated_clock", False))
            opened = None
            while True:
                if opened is None or gains.hardware != opened:
                    # Once per program (slow; resets the encoders), again only for new ports or signs.
                    hw.open(gains.hardware)
                    opened = gains.hardware
                else:
                    hw.new_ride()
                request = StopRequest()
                shown = argv
                if fake is not None and hasattr(fake, "redact_argv"):
                    shown = fake.redact_argv(argv)      # a hidden effect stays hidden from the lab
                header = [("command", " ".join(["python3 -m ev3bike"] + list(shown)))]
                signals.request = request
                watch = ButtonWatch(buttons, request) if buttons is not None else None
                try:
                    result = Ride(hw, gains, args.log_dir,
                                  time_limit_s="gains" if args.time_limit is None else args.time_limit,
                                  stop_request=request, header_extra=header, telemetry=sender).run()
                finally:
                    signals.request = None
                    if watch is not None:
                        watch.stop()
                # Presses and keys that came during the ride are not a go for the next one.
                drain(stdin, buttons)
                status = _exit_status(result)
                _say(out, summary(result, simulated) + telemetry_summary(sender))
                if request.reason in _SIGNAL_EXIT and result.reason not in _SIGNAL_EXIT:
                    # The signal came after the last tick (while the ride closed its log): honour it.
                    return _SIGNAL_EXIT[request.reason]
                if args.once or result.reason in _SIGNAL_EXIT:
                    return status
                while True:
                    if not wait_for_go(stdin, buttons, out):
                        return status
                    try:
                        gains = _load(args, backend)
                        _warn(err, gains)
                        break
                    except UserError as exc:
                        report(out, err, "error: %s (fix it and press Enter again)" % exc)
    except UserError as exc:
        report(out, err, "error: %s" % exc)
        return 2
    except DeviceLost as exc:
        report(out, err, "device lost: %s" % exc)
        return 1
    except QuitSignal as exc:
        return _SIGNAL_EXIT[exc.name]
    except KeyboardInterrupt:
        return _SIGNAL_EXIT["SIGINT"]
    finally:
        if hw is not None:
            try:
                hw.close()
            except Exception:
                pass
        if buttons is not None:
            buttons.close()
        if sender is not None:
            sender.close()


def _warn(err, gains):
    for warning in gains.warnings:
        err.write("ev3bike: warning: %s\n" % warning)


def _say(out, lines):
    """Print the summary; a terminal gone with its ssh session (EPIPE, EIO) must not turn a clean stop into a traceback."""
    try:
        for line in lines:
            out.write(line + "\n")
        out.flush()
    except (OSError, ValueError):
        pass
