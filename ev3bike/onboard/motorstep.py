"""Steer-motor step responses for the motor identification of thesis 2.4.

``python3 -m ev3bike motor-step --duty 40,50,60,70`` applies each duty as a
step to the steer motor (from rest), samples the encoder as fast as the
brick allows (``--sample-s``, default 2 ms) for ``--step-s`` seconds, then
stops the motor and lets it come to rest for ``--rest-s`` seconds. Run it with
the steer motor free (off the fork), and a second time with the thesis's
inertial bar on the shaft (l = 0.62 m, m = 0.237 kg, I_c = 0.0076 kg m^2; use
``--step-s 6``: its time constant is about 1.1 s). ``ev3bike lab motor-id LOG
--bar-log LOG2`` then finds tau by the areas method, the steady speeds, and
the motor's inertia, damping and kt/Ra.

Log (one CSV per run, never overwritten, ``motorstep-YYYYmmdd-HHMMSS.csv``):
comment header, then ``step,duty_pct,t_us,pos_deg`` rows; ``t_us`` counts from
the step's start, ``pos_deg`` is the steer encoder (sign applied).

Python 3.5, standard library only. The motor is stopped on every exit path.
"""
import argparse
import os
import signal
import sys
import time

import ev3bike
from ev3bike.errors import UserError
from ev3bike.hal.interface import DeviceLost

COLUMNS = ("step", "duty_pct", "t_us", "pos_deg")


def parse_duties(text):
    """``"40,50,60,70"`` -> ``[40, 50, 60, 70]`` (ints in -100..100, not 0)."""
    out = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        try:
            d = int(item)
        except ValueError:
            raise UserError("--duty: %r is not an integer percentage" % item)
        if not -100 <= d <= 100 or d == 0:
            raise UserError("--duty: %d must be in -100..100 and not 0" % d)
        out.append(d)
    if not out:
        raise UserError("--duty: give at least one duty, e.g. 40,50,60,70")
    return out


class StepLog(object):
    """A CSV file of step responses (integers only: no float formatting on the brick)."""

    def __init__(self, path, header=()):
        self.path = path
        self.f = open(path, "x")
        for line in header:
            self.f.write("# %s\n" % line)
        self.f.write(",".join(COLUMNS) + "\n")

    def row(self, step, duty_pct, t_us, pos_deg):
        self.f.write("%d,%d,%d,%d\n" % (step, duty_pct, t_us, pos_deg))

    def close(self, text=""):
        if self.f is not None:
            self.f.write("# end: %s\n" % text)
            self.f.close()
            self.f = None


def run(hw, duties_pct, step_s, log, rest_s=1.0, sample_s=0.002):
    """Step the steer motor through ``duties_pct``; write every sample to ``log``.

    ``hw`` is an opened :class:`ev3bike.hal.interface.Hardware`; ``log`` has
    ``row(step, duty_pct, t_us, pos_deg)``. Returns the number of samples.
    """
    n = 0
    try:
        for i, duty in enumerate(duties_pct):
            hw.set_steer_pct(0)
            hw.sleep_until(hw.now() + rest_s)
            t0 = hw.now()
            pos0 = hw.steer_deg()
            log.row(i, duty, 0, pos0)
            hw.set_steer_pct(int(duty))
            k = 1
            while True:
                due = t0 + k * sample_s
                if due - t0 > step_s + 1e-9:
                    break
                hw.sleep_until(due)
                t = hw.now()
                log.row(i, duty, int(round((t - t0) * 1e6)), hw.steer_deg())
                n += 1
                k += 1
            hw.set_steer_pct(0)
    finally:
        hw.set_steer_pct(0)
        hw.stop_all()
    return n


def _new_path(log_dir):
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    base = os.path.join(log_dir, "motorstep-%s" % stamp)
    path, k = base + ".csv", 1
    while os.path.exists(path):
        k += 1
        path = "%s-%d.csv" % (base, k)
    return path


def build_parser(with_fake=None):
    """The parser of ``python3 -m ev3bike motor-step``; ``with_fake``: the fake backend's module, whose
    options to add."""
    from ev3bike.onboard import main as ride_main
    parser = argparse.ArgumentParser(prog="python3 -m ev3bike motor-step", allow_abbrev=False,
                                     description="Steer-motor step responses (thesis 2.4): free shaft, "
                                                 "then with the inertial bar.")
    parser.add_argument("--duty", required=True, help="duties in %%, comma-separated, e.g. 40,50,60,70")
    parser.add_argument("--step-s", type=float, default=1.0, help="length of each step, s (bar: 6)")
    parser.add_argument("--rest-s", type=float, default=1.0, help="motor off between steps, s")
    parser.add_argument("--sample-s", type=float, default=0.002, help="encoder sampling period, s")
    parser.add_argument("--gains", default=None, metavar="FILE",
                        help="gains file, for the ports and signs (default: as the ride's: ./gains/default.yaml, "
                             "else the one beside the package)")
    parser.add_argument("--backend", choices=("auto", "ev3", "fake"), default="auto",
                        help="ev3: the brick; fake: the simulated bike; auto: ev3 when there are "
                             "ev3dev motors in sysfs (default)")
    parser.add_argument("--sysfs-root", metavar="DIR", default=None,
                        help="directory standing for /sys (a fake ev3dev tree, for tests)")
    parser.add_argument("--log-dir", metavar="DIR", default=ride_main.DEFAULT_LOG_DIR,
                        help="where the step log goes (default: logs/ in the current directory)")
    if with_fake is not None:
        with_fake.add_arguments(parser)
    return parser


def main(argv=None):
    """``python3 -m ev3bike motor-step ...``; returns the exit status."""
    from ev3bike.onboard import main as ride_main
    from ev3bike.onboard.gains import load_gains

    argv = list(sys.argv[1:] if argv is None else argv)
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--backend", default="auto")
    pre.add_argument("--sysfs-root", default=None)
    pre.add_argument("-h", "--help", action="store_true")
    known, _ = pre.parse_known_args(argv)
    note = None
    if known.help:
        # Help needs no hardware (and says nothing about riding): the simulator's options too where installed.
        backend = "fake" if known.backend != "ev3" and ride_main.fake_available() else "ev3"
    else:
        backend, note = ride_main.resolve_backend(known.backend, known.sysfs_root,
                                                  doing="stepping the steer motor of")
    fake = ride_main.simulator_backend() if backend == "fake" else None
    parser = build_parser(fake)
    args = parser.parse_args(argv)
    hw = None
    log = None
    # SIGINT, SIGTERM, SIGHUP (an ssh drop), SIGQUIT end the experiment through the
    # finally below, which stops the motor; without handlers they kill it running.
    signals = ride_main.SignalHandlers()
    try:
        signals.__enter__()
        duties = parse_duties(args.duty)
        for name in ("step_s", "rest_s", "sample_s"):
            if not getattr(args, name) > 0:
                raise UserError("--%s must be > 0" % name.replace("_", "-"))
        gains = load_gains(args.gains if args.gains is not None else ride_main.default_gains_path())
        if note:
            sys.stderr.write(note)      # after the gains, as the ride writes it: a refusal is the only line
        hw = ride_main.make_hardware(args, backend, fake)
        hw.open(gains.hardware, roles=("steer",))     # the steer motor is all it drives or reads
        if not os.path.isdir(args.log_dir):
            os.makedirs(args.log_dir)
        path = _new_path(args.log_dir)
        log = StepLog(path, ["ev3bike-motorstep/1", "version: ev3bike %s" % ev3bike.__version__,
                             "backend: %s" % hw.name, "duties_pct: %s" % ",".join(str(d) for d in duties),
                             "step_s: %s" % args.step_s, "sample_s: %s" % args.sample_s,
                             "steer_gear: %s" % gains.hardware["steer"]["gear"]])
        n = run(hw, duties, args.step_s, log, rest_s=args.rest_s, sample_s=args.sample_s)
        log.close("samples=%d" % n)
        sys.stdout.write("motor-step: %d steps, %d samples\nlog: %s\n" % (len(duties), n, path))
        return 0
    except UserError as exc:
        ride_main.report(sys.stdout, sys.stderr, "error: %s" % exc)
        return 2
    except DeviceLost as exc:
        ride_main.report(sys.stdout, sys.stderr, "device lost: %s" % exc)
        return 1
    except KeyboardInterrupt:
        return 130
    except ride_main.QuitSignal as stop:
        return 128 + int(getattr(signal, stop.name, signal.SIGTERM))
    finally:
        if hw is not None:
            hw.stop_all()       # first: nothing below may keep the motor running
            hw.close()
        if log is not None:
            log.close("interrupted")
        signals.__exit__()
