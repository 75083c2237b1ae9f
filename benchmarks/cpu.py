"""CPU time and Python calls per tick: the onboard runtime on the ev3 backend vs a plain baseline.

    python benchmarks/cpu.py [--repeat 7] [--json PATH] [--telemetry [--netns]] [--run-s S]

Both ride the same simulated bike over a fake sysfs tree in this one process,
interleaved (onboard, baseline, onboard, ...), so the machine's load hits both
alike; the figure is the ratio of medians (and of the envelopes, below). The CPU time of a tick is the
process time of the ride minus the time spent inside the world's
``sleep_until`` (the simulated bike and the fake kernel: the bike, not the
brick's work). See ``benchmarks/_rig.py`` for what the baseline does.

Python calls per tick are deterministic: ``sys.setprofile`` counts ``call``
(Python functions) and ``c_call`` (built-ins called from Python) events,
paused inside the world. Float formatting per log row counts the float values
each log row formats (``csv.writer`` calls ``repr`` on each float); the onboard
row is ``%d`` fields only: a counting ride formats its rows with a ``str``
subclass (:class:`_CountingFormat`) whose ``%`` counts the floats, and the call
counter leaves that method out. Counting runs (calls, floats) are separate from the
timed runs, which carry nothing of the benchmark's in the tick: the phase of each
tick is read from the ride's log afterwards. The row cost itself is timed with ``timeit``.
Every ride is the same deterministic ride (one seed, one simulated bike), so besides the median
of the rides' means the script gives an **envelope**: each tick's smallest CPU over the repeats,
then the mean over a phase's ticks. Tick i does the same work in every ride, its datagram or the
log's flush included, so the smallest of its figures drops what the machine's load adds (another
process's turn on the core, its evictions of the caches) and keeps every periodic cost (a median
over ticks would drop the tick that sends).

``--telemetry`` adds rides streaming every row (``ev3bike.onboard.telemetry``), interleaved with
the others in an order shuffled each repeat (seeded), and pairs each with the off ride of its repeat
(mean difference +- two standard errors):

* ``loopback``: to a UDP socket on 127.0.0.1 that this process reads between ticks (in the
  untimed world step: nobody is woken per datagram, no second process shares the cores). On
  loopback the kernel runs the receiving side (IP, UDP, the receiver's queue) inside the
  sender's ``sendto``: work that on the brick is the PC's.
* ``python``: the same with the ``sendto`` replaced by a C built-in that does nothing (the
  Python side alone).
* ``watcher``: to a watcher in its own process (``_rig.TelemetrySink``: it drains its socket every
  50 ms), as before 2026-12-20: that process shares the two cores with the ride.
* ``tun`` (with ``--netns``, root): the script runs itself again under ``unshare -n`` (a private
  network namespace, no link to anything) and streams to a TUN device there, read between
  ticks: the kernel's send path (UDP, IP, routing, the queueing discipline, the device's
  transmit) without loopback's receiving side, the part of a datagram's cost that is the
  brick's whatever its link (its own link driver adds its transmit on top: not measured).

The receivers see which ticks sent a datagram (the same ticks in every ride), so the run phase's
envelope difference against off is split into the sending ticks' and the others'.
It also times one ``sendto`` of a datagram's size to each receiver on its own
(:func:`sendto_cost_us`). ``--run-s S`` takes the obstacle away and rides S seconds: more
run-phase ticks per ride. The system calls themselves are counted by ``syscalls.py``, the
instructions of the brick's CPU by ``emulated.py --telemetry``.
Prints a table and a JSON line.
"""
import argparse
import csv
import functools
import io
import json
import os
import random
import shutil
import statistics
import sys
import tempfile
import time
import timeit

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _rig  # noqa: E402
from ev3bike.errors import UserError  # noqa: E402
from ev3bike.testing.sweep import Sweep  # noqa: E402


class _CountingFormat(str):
    """The log row's format for counting runs: ``%`` counts the float values of each row (and keeps
    a sample run-phase row), then formats as the plain string does. The ride formats its row
    inline (``ROW_FORMAT % values`` in ``Ride._tick``); this stands in for that module global.
    :class:`CallCounter` skips this method's frame, so the counts are the plain format's."""

    def __new__(cls, text, rows):
        self = str.__new__(cls, text)
        self.rows = rows
        return self

    def __mod__(self, values):
        rows = self.rows
        rows["rows"] += 1
        n = 0
        for v in values:        # no call inside: attribute loads and compares only
            if v.__class__ is float:
                n += 1
        rows["floats"] += n
        if rows["sample"] is None and values[2] == "run":
            rows["sample"] = values
        return str.__mod__(self, values)


#: The code the call counter leaves out (the benchmark's own, inside a counted ride).
_NOT_COUNTED = (_CountingFormat.__mod__.__code__,)


def log_phases(path):
    """The ``phase`` of each row of the ride's log, in order (the log's own record, read after the ride),
    and the rows' mean length in bytes."""
    from ev3bike.onboard.log import INDEX
    column = INDEX["phase"]
    phases = []
    size = 0
    with open(path) as f:
        for line in f:
            if not line.startswith("#") and not line.startswith("tick,"):
                phases.append(line.split(",", column + 1)[column])
                size += len(line)
    return phases, size / float(max(len(phases), 1))


class _NoSocket(object):
    """A socket whose ``sendto`` is a C built-in that does nothing (no system call, no Python frame)."""
    sendto = staticmethod(slice)

    def close(self):
        pass


def run_onboard(gains, profile=None, telemetry=None, no_send=False, between=None, ride=None, read_every_tick=False,
                scratch=None):
    """One ride of the product; ``telemetry``: a ``HOST:PORT`` the ride streams its rows to;
    ``no_send``: everything of the telemetry but the ``sendto`` system call itself; ``between``:
    run between ticks, untimed (a receiver's drain), after a tick that sent, or after every tick
    with ``read_every_tick`` (as before 2026-12-20, session 6); ``ride``: :func:`ride_settings`;
    ``scratch``: the directory the ride's tree and log go in (None: the system's temporary directory)."""
    config, time_limit_s = ride or (None, "gains")
    work = tempfile.mkdtemp(prefix="ev3bike-cpu-", dir=scratch)
    root = os.path.join(work, "sys")
    _tree, world = _rig.make_world(root, gains.hardware, config=config)
    hooks = _profile_hooks(profile)
    sending_ticks = []
    clock = None
    sender = None
    seen = [0]

    def drain():
        # Between ticks, untimed, in every onboard ride alike (off too): the receiver reads what the
        # tick that just ended sent (its index is the last of tick_cpu_s), and only after a tick that
        # sent. A read on every tick (an EAGAIN system call and its exception) cost the next tick
        # ~0.5 us of its caches (2026-12-20: off rides given the same idle read per tick, +0.56 us
        # per tick): the benchmark's work, which the brick, with no reader, never does. After a
        # sending tick it stays, in the place of the link's own transmit work on the brick.
        sent = sender.sent if sender is not None else 0
        if sent != seen[0] or read_every_tick:
            seen[0] = sent
            if between is not None and between() and clock.tick_cpu_s:
                sending_ticks.append(len(clock.tick_cpu_s) - 1)
    clock = _rig.TimedClock(world, *hooks, between=drain)
    rows = {"floats": 0, "rows": 0, "sample": None}

    def before(ride):
        original_run = ride.run

        def run():
            from ev3bike.onboard import statemachine
            plain = statemachine.ROW_FORMAT
            if profile is not None:
                statemachine.ROW_FORMAT = _CountingFormat(plain, rows)
            try:
                if profile is not None:
                    sys.setprofile(profile.event)
                start = time.process_time()
                result = original_run()
                cpu = time.process_time() - start
            finally:
                sys.setprofile(None)
                statemachine.ROW_FORMAT = plain
            rows["cpu"] = cpu
            return result
        ride.run = run

    sender = _rig.telemetry_sender(telemetry)
    if no_send:
        sender.sock.close()
        sender.sock = _NoSocket()
    result, _hw = _rig.onboard_ride(root, gains, clock, os.path.join(work, "logs"), before_ride=before,
                                    telemetry=sender, time_limit_s=time_limit_s)
    world.close()
    if sender is not None:
        sender.close()
    ticks = result.loop["ticks"]
    # Step i ends tick i - 1 (the first step starts the grid): tick_cpu_s[i] is tick i's work.
    per_tick = clock.tick_cpu_s
    by_phase = {}
    phases, row_bytes = log_phases(result.log_path)
    for phase, cpu in zip(phases, per_tick):
        by_phase.setdefault(phase, []).append(cpu)
    if between is not None:
        between()
    shutil.rmtree(work, ignore_errors=True)     # the tree and the log (~0.5 MB a ride): read above
    return {"ticks": ticks, "cpu_s": sum(per_tick), "n": len(per_tick), "reason": result.reason,
            "per_tick": per_tick, "phases": phases[:len(per_tick)], "sending_ticks": sending_ticks,
            "sent": getattr(sender, "sent", 0),
            "ride_cpu_s": rows["cpu"] - clock.world_cpu_s,
            "by_phase": {k: (sum(v) / len(v), len(v)) for k, v in by_phase.items()},
            "floats_per_row": rows["floats"] / float(rows["rows"]) if rows["rows"] else None,
            "sample_row": rows["sample"], "row_bytes_mean": row_bytes}


def run_baseline(gains, ticks, profile=None, ride=None, scratch=None):
    config = (ride or (None, None))[0]
    work = tempfile.mkdtemp(prefix="ev3bike-cpu-", dir=scratch)
    root = os.path.join(work, "sys")
    _tree, world = _rig.make_world(root, gains.hardware, config=config)
    clock = _rig.TimedClock(world, *_profile_hooks(profile))
    base = _rig.Baseline(root, gains, clock, os.path.join(work, "baseline.csv"))
    try:
        if profile is not None:
            sys.setprofile(profile.event)
        start = time.process_time()
        base.run(ticks)
        cpu = time.process_time() - start
    finally:
        sys.setprofile(None)
    world.close()
    shutil.rmtree(work, ignore_errors=True)
    return {"ticks": ticks, "cpu_s": sum(clock.tick_cpu_s), "n": len(clock.tick_cpu_s),
            "per_tick": clock.tick_cpu_s,
            "ride_cpu_s": cpu - clock.world_cpu_s, "floats_per_row": base.floats_per_row}


class CallCounter(object):
    def __init__(self):
        self.calls = 0
        self.c_calls = 0
        self.paused = False

    def event(self, frame, event, arg):
        if self.paused or frame.f_code in _NOT_COUNTED:
            return
        if event == "call":
            self.calls += 1
        elif event == "c_call":
            self.c_calls += 1


def _profile_hooks(profile):
    """Pause/resume the counter around world steps, as C calls (no Python frame to count)."""
    if profile is None:
        return None, None
    return (functools.partial(setattr, profile, "paused", True),
            functools.partial(setattr, profile, "paused", False))


def counting_overhead(n=1000):
    """Calls per tick that the measuring clock itself adds (counted around a world that does nothing)."""
    class Still(object):
        _t = 0.0

        def sleep_until(self, t):
            pass
    counter = CallCounter()
    clock = _rig.TimedClock(Still(), *_profile_hooks(counter))
    sys.setprofile(counter.event)
    for i in range(n):
        clock.sleep_until(i)
    sys.setprofile(None)
    # One Python call per tick (sleep_until) is the real clock's too: not overhead.
    return max(0.0, counter.calls / float(n) - 1.0), counter.c_calls / float(n)


START_PYTHON = _rig.START_PYTHON
start_cpu_s = _rig.start_cpu_s


def clock_overhead_us(n=20000):
    """CPU per tick that TimedClock adds around a world that does nothing (in both figures)."""
    class Still(object):
        def now(self):
            return 0.0

        def sleep_until(self, t):
            pass
    clock = _rig.TimedClock(Still())
    for i in range(n):
        clock.sleep_until(i)
    return statistics.median(clock.tick_cpu_s) * 1e6 if clock.tick_cpu_s else 0.0


def sendto_cost_us(payload_bytes, receiver, n=2000, every=100):
    """CPU (process time) of one non-blocking ``sendto`` of ``payload_bytes`` to ``receiver``
    (:mod:`_netsink`), as the stream sends them: the kernel's send path and, on loopback, the
    delivery into the receiver's buffer. The receiver is drained between timed stretches of
    ``every`` sends (its reading is the PC's work, untimed). Returns (mean, smallest stretch's mean)."""
    import socket
    send = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    host, port = receiver.address.rsplit(":", 1)
    dest = (host, int(port))
    try:
        send.setblocking(False)
        data = b"x" * payload_bytes
        spent, sent, best = 0.0, 0, None
        for _ in range(n // every):
            start = time.process_time()
            ok = 0
            for _ in range(every):
                try:
                    send.sendto(data, dest)
                    ok += 1
                except OSError:
                    pass
            stretch = time.process_time() - start
            spent += stretch
            sent += ok
            if ok:
                best = stretch / ok if best is None else min(best, stretch / ok)
            receiver.drain()
        return spent / max(sent, 1) * 1e6, (best or 0.0) * 1e6
    finally:
        send.close()


def row_cost(sample_row, n=20000):
    """µs to format one onboard log row vs one baseline csv row of floats."""
    from ev3bike.onboard.log import ROW_FORMAT
    float_row = [1.2345678901, 12.0, -37.0, 431.0, 255.0, -0.0123456789, 0.00123456789,
                 -0.0345678901, 0.0567890123, -0.98765432101]
    buf = io.StringIO()
    writer = csv.writer(buf)
    t_int = min(timeit.repeat(lambda: ROW_FORMAT % sample_row, number=n, repeat=5)) / n
    t_csv = min(timeit.repeat(lambda: writer.writerow(float_row), number=n, repeat=5)) / n
    return {"onboard_row_us": t_int * 1e6, "baseline_row_us": t_csv * 1e6}


def phase_mean(per_tick, phases, phase=None):
    """Mean CPU of the ticks of ``phase`` (None: every tick): a mean, so that a periodic cost
    (the datagram every ROWS_PER_PACKET ticks, the file's flush every 100) counts in full."""
    xs = [c for c, p in zip(per_tick, phases) if phase is None or p == phase] if phases else list(per_tick)
    return sum(xs) / len(xs) if xs else float("nan")


def envelope(rides):
    """Each tick's smallest CPU over ``rides`` of one kind, and whether every ride had the same phases.

    The rides are deterministic (one seed, one simulated bike): tick i does the same work in each,
    its datagram or its flush included, so the smallest of its figures drops what the machine's
    load adds (another process's turn, its caches) and keeps what the tick costs. The mean of the
    envelope over a phase is then the figure; unlike a median over ticks it hides no periodic cost."""
    n = min(len(r["per_tick"]) for r in rides)
    same = all(r.get("phases", [])[:n] == rides[0].get("phases", [])[:n] for r in rides)
    per_tick = [min(r["per_tick"][i] for r in rides) for i in range(n)]
    return per_tick, rides[0].get("phases", [])[:n], same


def paired(a, b, phase):
    """``b - a`` per repeat (rides of the same repeat, back to back): mean and twice its standard error,
    in seconds per tick."""
    d = [phase_mean(y["per_tick"], y["phases"], phase) - phase_mean(x["per_tick"], x["phases"], phase)
         for x, y in zip(a, b)]
    if len(d) < 2:
        return (d[0] if d else float("nan")), float("nan"), d
    return statistics.mean(d), 2 * statistics.stdev(d) / len(d) ** 0.5, d


def ride_settings(run_s):
    """(world config, time limit) of a ride: the default (an obstacle at 3 m ends the run after ~5.3 s),
    or with ``run_s`` nothing ahead and the gains' time limit replaced, for more run-phase ticks."""
    if not run_s:
        return None, "gains"
    from ev3bike.sim import WorldConfig
    return WorldConfig(obstacle_m=None), float(run_s)


#: The rides of a ``--telemetry`` run (each repeat rides them in its own seeded order).
TELEMETRY_KINDS = ("off", "loopback", "python", "watcher", "tun", "baseline")
LABELS = {"off": "telemetry off",
          "loopback": "streaming, loopback receiver read between ticks",
          "python": "streaming, sendto a C no-op (the Python side)",
          "watcher": "streaming, a watcher process (loopback)",
          "tun": "streaming, TUN device, private netns",
          "baseline": "plain baseline"}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--gains", metavar="FILE", help="ride this gains file (default: gains/default.yaml), "
                        "e.g. another law's tick")
    parser.add_argument("--json", metavar="PATH", help="also write the figures to this file")
    parser.add_argument("--telemetry", action="store_true",
                        help="also ride with telemetry streaming every row, interleaved with the others: to a "
                             "loopback socket this process reads between ticks, to a watcher process, and with "
                             "the sendto a no-op")
    parser.add_argument("--netns", action="store_true",
                        help="with --telemetry: run in a private network namespace (root, unshare -n) and also "
                             "stream to a TUN device there: the send path without loopback's receive path")
    parser.add_argument("--run-s", type=float, default=None, metavar="S",
                        help="nothing ahead and a time limit of S seconds (default: the gains' limit and the "
                             "obstacle at 3 m, 532 run-phase ticks): more run-phase ticks per ride")
    args = parser.parse_args(argv)
    if args.netns and not args.telemetry:
        parser.error("--netns goes with --telemetry")
    try:                    # a bad --gains is one line, before any ride or scratch directory
        gains = _rig.load_gains(args.gains)
    except UserError as e:
        # the file is at fault, not the command line: no usage block before the line
        print("cpu.py: error: --gains: %s" % e, file=sys.stderr)
        return 2
    if args.netns:
        import _netsink
        status = _netsink.reexec_in_netns([os.path.abspath(__file__)] + list(sys.argv[1:] if argv is None else argv))
        if status is not None:
            return status
    # the rides' trees and logs go whatever ends the benchmark, the watcher process too; a signal ends it
    # (one line)
    with Sweep("ev3bike-cpu-", 1, "cpu.py") as sweep:
        sink = _rig.TelemetrySink() if args.telemetry else None
        try:
            return measure(args, gains, sweep.directory, sink)
        finally:
            if sink is not None:
                sink.close()


def measure(args, gains, scratch, sink):
    """The rides of ``gains`` (their trees and logs in ``scratch``; ``sink``, the watcher of ``--telemetry``) and
    the figures, printed."""
    ride = ride_settings(args.run_s)
    receivers = {}
    if args.telemetry:
        import _netsink
        receivers["loopback"] = _netsink.LoopbackReceiver()
        if args.netns:
            receivers["tun"] = _netsink.TunReceiver()
    kinds = [k for k in TELEMETRY_KINDS if k in ("off", "baseline") or k in receivers
             or (args.telemetry and k in ("python", "watcher"))]

    ticks = [None]

    def one(kind, profile=None):
        if kind == "baseline":
            return run_baseline(gains, ticks[0], profile, ride=ride, scratch=scratch)
        if kind == "off":
            r = run_onboard(gains, profile, ride=ride, scratch=scratch)
            ticks[0] = r["ticks"]
            return r
        if kind == "watcher":
            return run_onboard(gains, profile, telemetry=sink.address, ride=ride, scratch=scratch)
        if kind == "python":
            return run_onboard(gains, profile, telemetry=receivers["loopback"].address, no_send=True, ride=ride,
                               scratch=scratch)
        rx = receivers[kind]
        return run_onboard(gains, profile, telemetry=rx.address, between=rx.drain, ride=ride, scratch=scratch)

    for kind in kinds:              # warm-up: imports, caches
        one(kind)
    rides = dict((k, []) for k in kinds)
    starts = []
    for rep in range(args.repeat):
        # shuffled (seeded by the repeat), so that no kind always follows the same one: a rotation of one order
        # would keep each kind's predecessor (the off rides after the baseline's, every time); the
        # baseline rides as many ticks as the off rides
        order = random.Random(rep).sample(kinds, len(kinds))
        for kind in order:
            rides[kind].append(one(kind))
        starts.append(start_cpu_s())
    on = [r["cpu_s"] / r["n"] for r in rides["off"]]
    on_run = [r["by_phase"]["run"][0] for r in rides["off"]]
    base = [r["cpu_s"] / r["n"] for r in rides["baseline"]]
    r = rides["off"][-1]
    on_us = statistics.median(on) * 1e6
    on_run_us = statistics.median(on_run) * 1e6
    base_us = statistics.median(base) * 1e6
    overhead_us = clock_overhead_us()
    prof_on = CallCounter()
    r_on = run_onboard(gains, prof_on, ride=ride, scratch=scratch)
    prof_base = CallCounter()
    r_base = run_baseline(gains, r_on["ticks"], prof_base, ride=ride, scratch=scratch)
    rows = row_cost(r_on["sample_row"])
    extra_py, extra_c = counting_overhead()
    figures = {
        "gains": os.path.relpath(gains.path, _rig.REPO), "ticks": ticks[0], "repeat": args.repeat, "python": sys.version.split()[0], "run_s": args.run_s,
        "onboard_cpu_us_per_tick": on_us, "baseline_cpu_us_per_tick": base_us,
        "onboard_over_baseline": on_us / base_us,
        "onboard_run_phase_cpu_us_per_tick": on_run_us, "onboard_run_phase_over_baseline": on_run_us / base_us,
        "onboard_by_phase_last": {k: [v[0] * 1e6, v[1]] for k, v in r["by_phase"].items()},
        "clock_measuring_overhead_us": overhead_us,
        "python_start_cpu_s": statistics.median(starts), "python_start": START_PYTHON,
        "onboard_cpu_us_all": [x * 1e6 for x in on], "baseline_cpu_us_all": [x * 1e6 for x in base],
        "onboard_py_calls_per_tick": prof_on.calls / float(r_on["ticks"]),
        "onboard_c_calls_per_tick": prof_on.c_calls / float(r_on["ticks"]),
        "baseline_py_calls_per_tick": prof_base.calls / float(r_base["ticks"]),
        "baseline_c_calls_per_tick": prof_base.c_calls / float(r_base["ticks"]),
        "counting_overhead_py_c_per_tick": [extra_py, extra_c],
        "onboard_floats_per_log_row": r_on["floats_per_row"],
        "baseline_floats_per_log_row": r_base["floats_per_row"],
    }
    figures.update(rows)
    # The envelope (each tick's smallest CPU over the repeats), per kind: whole ride and run phase.
    env = {}
    for kind in kinds:
        per_tick, phases, same = envelope(rides[kind])
        env[kind] = {"whole_us": phase_mean(per_tick, phases) * 1e6,
                     "run_us": phase_mean(per_tick, phases, "run") * 1e6 if kind != "baseline" else None,
                     "same_phases": same}
    base_env = env["baseline"]["whole_us"]
    for kind in kinds:
        e = env[kind]
        e["whole_over_baseline"] = e["whole_us"] / base_env
        if e["run_us"] is not None:
            e["run_over_baseline"] = e["run_us"] / base_env
    figures["envelope"] = env
    # Where a stream's cost falls: the ticks that send a datagram (the same in every ride; the
    # receivers see which) against the others, each kind's envelope against the off rides'.
    sending = None
    for kind in ("tun", "loopback"):
        if kind in rides:
            sets = [tuple(x["sending_ticks"]) for x in rides[kind]]
            sending = set(sets[0]) if len(set(sets)) == 1 else None
            figures["sending_ticks_same_in_every_ride"] = sending is not None
            break
    if sending:
        off_env, phases, _same = envelope(rides["off"])
        run = [i for i in range(len(off_env)) if phases[i] == "run"]
        split = {"ticks_sending": len([i for i in run if i in sending]), "ticks_other": len([i for i in run if i not in sending])}
        for kind in kinds:
            if kind in ("off", "baseline"):
                continue
            e = envelope(rides[kind])[0]
            n = min(len(e), len(off_env))
            s_ix = [i for i in run if i in sending and i < n]
            o_ix = [i for i in run if i not in sending and i < n]
            split[kind] = {"sending_us": (sum(e[i] for i in s_ix) - sum(off_env[i] for i in s_ix)) / len(s_ix) * 1e6,
                           "other_us": (sum(e[i] for i in o_ix) - sum(off_env[i] for i in o_ix)) / len(o_ix) * 1e6}
        figures["run_phase_split_against_off_us"] = split
    if args.telemetry:
        tm = rides["loopback"]
        figures.update({
            "telemetry_cpu_us_per_tick": statistics.median(x["cpu_s"] / x["n"] for x in tm) * 1e6,
            "telemetry_run_phase_cpu_us_per_tick": statistics.median(x["by_phase"]["run"][0] for x in tm) * 1e6,
            "telemetry_cpu_us_all": [x["cpu_s"] / x["n"] * 1e6 for x in tm],
            "telemetry_receiver": "loopback socket read between ticks (in the untimed world step)",
            "telemetry_no_send_cpu_us_per_tick": statistics.median(x["cpu_s"] / x["n"] for x in rides["python"]) * 1e6,
            "telemetry_no_send_cpu_us_all": [x["cpu_s"] / x["n"] * 1e6 for x in rides["python"]],
        })
        figures["telemetry_over_baseline"] = figures["telemetry_cpu_us_per_tick"] / base_us
        figures["telemetry_run_phase_over_baseline"] = figures["telemetry_run_phase_cpu_us_per_tick"] / base_us
        figures["by_kind_median_us"] = dict(
            (k, {"whole": statistics.median(x["cpu_s"] / x["n"] for x in rides[k]) * 1e6,
                 "run": statistics.median(x["by_phase"]["run"][0] for x in rides[k]) * 1e6 if k != "baseline" else None})
            for k in kinds)
        figures["paired_against_off_us"] = {}
        for k in kinds:
            if k in ("off", "baseline"):
                continue
            whole = paired(rides["off"], rides[k], None)
            run = paired(rides["off"], rides[k], "run")
            figures["paired_against_off_us"][k] = {
                "whole": [whole[0] * 1e6, whole[1] * 1e6], "run": [run[0] * 1e6, run[1] * 1e6],
                "run_each": [x * 1e6 for x in run[2]]}
        figures["datagrams_sent_per_ride"] = dict((k, rides[k][-1]["sent"]) for k in kinds if k not in ("off", "baseline"))
        prof_tm = CallCounter()
        r_tm = run_onboard(gains, prof_tm, telemetry=receivers["loopback"].address,
                           between=receivers["loopback"].drain, ride=ride, scratch=scratch)
        figures["telemetry_py_calls_per_tick"] = prof_tm.calls / float(r_tm["ticks"])
        figures["telemetry_c_calls_per_tick"] = prof_tm.c_calls / float(r_tm["ticks"])
        figures["telemetry_datagrams_received"] = dict((k, rx.received) for k, rx in receivers.items())
        figures["telemetry_datagrams_received"]["watcher"] = sink.close()
        # one datagram: its first line (~45 bytes) and ROWS_PER_PACKET rows of the ride's mean length
        from ev3bike.onboard.telemetry import ROWS_PER_PACKET
        size = int(round(45 + ROWS_PER_PACKET * r_on["row_bytes_mean"]))
        figures["telemetry_sendto_bytes"] = size
        figures["telemetry_sendto_us"] = {}
        for k, rx in sorted(receivers.items()):
            mean_us, best_us = sendto_cost_us(size, rx)
            figures["telemetry_sendto_us"][k] = {"mean": mean_us, "smallest_stretch": best_us,
                                                 "mean_per_tick": mean_us / ROWS_PER_PACKET}
        for rx in receivers.values():
            rx.close()
    phases_last = ", ".join("%s %.1f us x %d" % (k, v[0] * 1e6, v[1]) for k, v in sorted(r["by_phase"].items()))
    print("gains: %s (%s)" % (figures["gains"], gains.controller.get("kind")))
    print("ticks per ride: %d (onboard: calibrate -> run -> stop, %s; %s); %d interleaved rides each"
          % (ticks[0], r_on["reason"], phases_last.replace(" us x", " us x"), args.repeat))
    print("CPU per tick, median   onboard %7.1f us   baseline %7.1f us   ratio %.3f (1/%.1f)"
          % (on_us, base_us, on_us / base_us, base_us / on_us))
    print("  run-phase ticks only onboard %7.1f us                        ratio %.3f (1/%.1f)"
          % (on_run_us, on_run_us / base_us, base_us / on_run_us))
    print("  the measuring clock itself costs %.1f us per tick (in both figures)" % overhead_us)
    print("CPU per tick, envelope (each tick's smallest over the %d rides, then the mean over the ticks):"
          % args.repeat)
    print("  %-50s %9s %9s  %s" % ("", "whole", "run", "(ratio to the baseline's envelope)"))
    for kind in kinds:
        e = env[kind]
        run = ("%6.1f us" % e["run_us"]) if e["run_us"] is not None else ""
        ratio = "1/%.2f" % (1 / e["whole_over_baseline"])
        if e.get("run_over_baseline"):
            ratio += ", run 1/%.2f" % (1 / e["run_over_baseline"])
        print("  %-50s %6.1f us %9s  %s%s" % (LABELS[kind], e["whole_us"], run, ratio,
                                              "" if e["same_phases"] else "  (rides' phases differ!)"))
    if args.telemetry:
        print("against telemetry off, paired (the rides of a repeat back to back; mean +- 2 standard errors "
              "over %d pairs):" % args.repeat)
        for k, v in figures["paired_against_off_us"].items():
            print("  %-50s whole %+5.2f +- %.2f us, run %+5.2f +- %.2f us; envelope run %+5.2f us"
                  % (LABELS[k], v["whole"][0], v["whole"][1], v["run"][0], v["run"][1],
                     env[k]["run_us"] - env["off"]["run_us"]))
        split = figures.get("run_phase_split_against_off_us")
        if split:
            print("  where it falls, run phase (envelope against off's): the %d ticks that send a datagram, "
                  "the %d others" % (split["ticks_sending"], split["ticks_other"]))
            for k in kinds:
                if k in split:
                    print("    %-48s %+6.1f us per sending tick, %+5.2f us per other tick"
                          % (LABELS[k], split[k]["sending_us"], split[k]["other_us"]))
        print("  median of ride means: " + ", ".join(
            "%s %.1f / run %.1f us" % (k, v["whole"], v["run"]) for k, v in figures["by_kind_median_us"].items()
            if v["run"] is not None))
        for k, v in sorted(figures["telemetry_sendto_us"].items()):
            print("  one sendto of a %d-byte datagram, %s: %.1f us mean (%.1f in the quickest stretch of 100); "
                  "/%d rows = %.2f us per tick" % (size, k, v["mean"], v["smallest_stretch"], ROWS_PER_PACKET,
                                                  v["mean_per_tick"]))
        print("  telemetry: Python calls per tick %.2f, C calls %.2f (off: %.2f, %.2f); datagrams per ride %s, "
              "received in all %s"
              % (figures["telemetry_py_calls_per_tick"], figures["telemetry_c_calls_per_tick"],
                 figures["onboard_py_calls_per_tick"], figures["onboard_c_calls_per_tick"],
                 figures["datagrams_sent_per_ride"], figures["telemetry_datagrams_received"]))
    print("Python calls per tick  onboard %7.1f       baseline %7.1f"
          % (figures["onboard_py_calls_per_tick"], figures["baseline_py_calls_per_tick"]))
    print("C calls per tick       onboard %7.1f       baseline %7.1f"
          % (figures["onboard_c_calls_per_tick"], figures["baseline_c_calls_per_tick"]))
    print("  (the counts include the measuring clock's %.1f Python and %.1f C calls per tick;"
          " sleep_until and now() are the brick's too)" % (extra_py, extra_c))
    print("floats per log row     onboard %7.1f       baseline %7.1f"
          % (figures["onboard_floats_per_log_row"], figures["baseline_floats_per_log_row"]))
    print("python3 -c pass CPU (the estimate's anchor, same runs): %.1f ms" % (figures["python_start_cpu_s"] * 1e3))
    print("log row formatting     onboard %7.2f us    baseline %7.2f us"
          % (rows["onboard_row_us"], rows["baseline_row_us"]))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(figures, f, sort_keys=True, indent=1, default=str)
    print(json.dumps(figures, sort_keys=True, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
