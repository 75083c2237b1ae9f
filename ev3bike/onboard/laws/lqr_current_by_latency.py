"""``controller.kind: lqr_current_by_latency``: :mod:`.lqr_current` scheduled on the measured latency too.

The brick's steer latency (sensor read -> duty write, the log's ``steer_latency_us``) is not a
constant of the bike: 2 ms on a brick, more on a slower backend. A law tuned to stand a
large hidden delay at the brick's 2 ms (``gains/default.yaml``'s 2-ms sheet) costs margin at 9 ms, and the
Riccati law that is best at 9 ms falls at 0.04 s (issue 10). This law carries one
:mod:`.lqr_current` sheet per latency, ``schedule[].latency_s`` naming the measured latency
each entry is for (a full grid: every latency has the same speeds, entries sorted by
``(latency_s, speed_mps)``), and runs, at the measured speed v and latency d,

    u[k]     = clip(-K x[k|k] - K_u u[k-1] + e[k], -1, 1),   x[k|k] = x[k|k-1] + M (y[k] - C x[k|k-1])
    x[k+1|k] = Ad x[k|k-1] + Bd u[k] + Bd_prev u[k-1] + L (y[k] - C x[k|k-1])

with the law's numbers the grid's at (v, d) (:func:`law_at`, through
:func:`ev3bike.onboard.schedule.at_latency`; the design tool's checks and the lab's predictor
call the same). Within each sheet, in speed, exactly as :mod:`.lqr_current` interpolates: ``K``,
``M``, ``K_u`` and the predictor's ``Ad, Bd, Bd_prev, L`` apart (:func:`ev3bike.onboard.schedule.at_speed`),
and the duty's gain on this tick's readings ``K M`` formed from that sheet's ``K`` and ``M`` at the
speed (:func:`formed_km`, lqr_current's own sums): the tuned sheet was searched with its loops
bounded half-way between its speeds under that interpolation (blending ``K M`` in speed instead
made its gain-0.4 loop unstable half-way between 0.25 and 0.3 m/s, |eig| 1.0034:
``benchmarks/design_box.py``'s ``schedule_loops`` on the tool's file, session 10). Between sheets, in latency, linearly in what the command is formed from, ``K``,
``K M`` and ``K_u`` (and the predictor's matrices): the command
``u = -(K - (K M) C) x[k|k-1] - (K M) y[k] - K_u u[k-1]`` is linear in them, so a blend of two
laws is the blend of their duties' gains (blending ``K`` and ``M`` apart multiplies two blends:
between two good laws it rode worse than either, 10.02-10.69 % reversals:
benchmarks/results/control-sheets.txt, "Blends"). At a sheet's latency (and clamped) the law is that sheet's :mod:`.lqr_current` bit
for bit at every speed. The tick is :mod:`.lqr_current`'s ``command`` and :mod:`.lqr_delay`'s
``update``: the operating point only changes the constants they read, formed here as their own
``command_at`` / ``predictor_at`` form them.

**The measured latency** (:class:`MeasuredLatency`): at each drive slot's tick (every
``machine.slow_read_every`` ticks, when the tick reads the drive encoder), after the steer
write, the state machine gives the law that tick's latency as its row logs it (integer us; -1,
no write, is no sample) with the speed's step, in the block that already re-forms the schedule:
no other tick pays anything, and no law but this one (the sample is a tick's own figure, not a
second clock read). The law keeps the last :data:`SAMPLES` of them (2.5 s at 10 ticks a slot)
and takes their median (the lower of the middle two for an even count): a median, so that a
slow write (a sysfs hiccup, a garbage collection) moves nothing once three samples are in. Its
latency moves to the median only when that differs by :data:`STEP_US` or more from the one in
use (as the speed moves in steps of 10 mm/s), so the constants are re-formed rarely, on a brick
whose latency is steady within a ride; the first move waits for :data:`FIRST_SAMPLES` samples (the
median of three: one slow write at lift-off cannot decide the sheet). Until then the law uses the
grid's lowest ``latency_s`` (:func:`default_latency_s`): the sheet for the brick's own latency,
which in the files the design tool writes is the robust one (it stands the 0.04-s hidden delay);
so on a slower backend the first balancing ticks (up to 3 ``slow_read_every``, 0.3 s) run on it.
The lab's closed-loop predictor replays this rule on a log (:func:`used_latencies_s`).

Python 3.5, standard library only.
"""
from collections import deque

from ev3bike.errors import ConfigError
from ev3bike.onboard.estimator import predictor_rows
from ev3bike.onboard.laws import lqr_current, lqr_delay
from ev3bike.onboard.schedule import at_latency, at_speed, sheets
from ev3bike.onboard.speedmeter import EveryReadSpeedMeter

KEYS = lqr_current.KEYS + (("latency_s", "num"),)
#: The command takes this tick's readings (the tick converts them before the command, not after the write).
READS_NOW = True
#: drive slots whose latency the median is over: the last 2.5 s at 100 Hz and slow_read_every 10
SAMPLES = 25
#: the law's latency moves to the median only when it moved this far from the one in use (us)
STEP_US = 250
#: samples before the first move: the median of three, so that one slow write cannot decide the sheet at lift-off
FIRST_SAMPLES = 3

past_duties = lqr_current.past_duties
controller_loop = lqr_current.controller_loop    # each entry's loop is lqr_current's: the loader checks every entry
check_entry = lqr_current.check_entry
command = lqr_current.command                    # the tick itself is lqr_current's
update = lqr_delay.update


#: what :func:`law_at` gives by default: the command's numbers, then the predictor's
COMMAND = ("K", "KM", "K_u")
PREDICTOR = ("Ad", "Bd", "L", "Bd_prev")
_COMMAND_STORED = ("K", "M", "K_u")      # what COMMAND is formed from


def formed_km(K, M):
    """``K M`` (2 numbers): the gain of the duty on this tick's readings, formed as :mod:`.lqr_current` forms it
    (the same sums in the same order, so that at a sheet's latency the constants are lqr_current's bit for bit)."""
    # written out, not a comprehension (a call on CPython < 3.12): the brick forms it at each re-formation
    return [K[0] * M[0][0] + K[1] * M[1][0] + K[2] * M[2][0] + K[3] * M[3][0],
            K[0] * M[0][1] + K[1] * M[1][1] + K[2] * M[2][1] + K[3] * M[3][1]]


def sheet_at(sheet, speed_mps, names):
    """``names`` of one sheet at ``speed_mps`` as :mod:`.lqr_current` has them: the stored keys by
    :func:`ev3bike.onboard.schedule.at_speed` (K and M apart), ``KM`` formed from that ``K`` and ``M``."""
    if "KM" not in names:
        return at_speed(sheet, speed_mps, names)
    if names == COMMAND:        # the brick's command at each re-formation: no comprehension, no dict
        k, m, ku = at_speed(sheet, speed_mps, _COMMAND_STORED)
        return k, formed_km(k, m), ku
    stored = tuple(["M" if n == "KM" else n for n in names]) + (() if "K" in names else ("K",))
    values = dict(zip(stored, at_speed(sheet, speed_mps, stored)))
    values["KM"] = formed_km(values["K"], values["M"])
    return tuple([values[n] for n in names])


def law_at(schedule, latency_s, speed_mps, names=COMMAND + PREDICTOR):
    """The law's numbers ``names`` at ``(latency_s, speed_mps)``, as the brick has them (module docstring).

    ``schedule``: entries sorted by ``(latency_s, speed_mps)`` with ``K, M, K_u, Ad, Bd, Bd_prev, L``
    (nested lists, or numpy arrays: the design tool's check). In speed within each sheet by
    :func:`sheet_at`, then linearly in latency (:func:`ev3bike.onboard.schedule.at_latency`).
    Returns a tuple in the order of ``names`` (``K``, ``KM``, ``K_u``, ``Ad``, ``Bd``, ``L``,
    ``Bd_prev`` by default).
    """
    # without K M to form, a sheet's values are at_speed's own (a call fewer at each re-formation)
    return at_latency(schedule, latency_s, speed_mps, names, sheet_at if "KM" in names else at_speed)


def default_latency_s(schedule):
    """The latency (s) the law uses until its first move (:data:`FIRST_SAMPLES` samples in): the grid's lowest
    ``latency_s``."""
    return sheets(schedule)[0][0]


def command_at(ctl, schedule, speed_mps):
    """``-(K - (K M) C)``, ``-K M`` and ``-K_u`` from the grid at ``speed_mps`` and ``ctl.latency_s`` (None: the
    default), unpacked for lqr_current's ``command`` (the same sums as lqr_current.command_at's)."""
    if ctl.C is None:
        raise ValueError("lqr_current_by_latency needs the controller's output_matrix "
                         "(SteerController(output_matrix=C))")
    latency_s = ctl.latency_s
    k, km, ku = law_at(schedule, default_latency_s(schedule) if latency_s is None else latency_s, speed_mps, COMMAND)
    c0, c1 = ctl.C
    ctl.K = list(k)
    ky0, ky1 = km
    ctl.neg_k = (ky0 * c0[0] + ky1 * c1[0] - k[0], ky0 * c0[1] + ky1 * c1[1] - k[1],
                 ky0 * c0[2] + ky1 * c1[2] - k[2], ky0 * c0[3] + ky1 * c1[3] - k[3])
    ctl.neg_ky = (-ky0, -ky1)
    ctl.neg_ku = -ku


def predictor_at(est, schedule, speed_mps):
    """lqr_delay's predictor constants (its ``update`` reads them) from the grid at ``speed_mps`` and
    ``est.latency_s`` (None: the default)."""
    latency_s = est.latency_s
    Ad, Bd, L, bp = law_at(schedule, default_latency_s(schedule) if latency_s is None else latency_s, speed_mps,
                           PREDICTOR)
    est.Bd_prev = bp
    est.bp = (bp[0], bp[1], bp[2], bp[3])
    predictor_rows(est, Ad, Bd, L)


def check_schedule(entries, source):
    """The loader's grid checks (in place of its check that speeds increase): one line each.

    Latencies increase from sheet to sheet, speeds within each, and every sheet has the first
    sheet's speeds (the bilinear interpolation needs a full grid).
    """
    first = []          # the first sheet's speeds
    start = 0           # where the current sheet starts
    for i, e in enumerate(entries):
        key = "schedule[%d]" % i
        if i and e.latency_s != entries[i - 1].latency_s:
            prev = entries[i - 1].latency_s
            if e.latency_s < prev:
                raise ConfigError(key + ".latency_s", "entries must be sorted by latency_s, then speed "
                                  "(latency %g after %g)" % (e.latency_s, prev), source)
            _complete(entries, start, i, first, source)
            start = i
        elif i and e.speed_mps <= entries[i - 1].speed_mps:
            raise ConfigError(key + ".speed_mps", "entries must be sorted by increasing speed within each "
                              "latency_s (%g after %g)" % (e.speed_mps, entries[i - 1].speed_mps), source)
        if start == 0:
            first.append(e.speed_mps)
        elif i - start >= len(first) or e.speed_mps != first[i - start]:
            raise ConfigError(key + ".speed_mps", "latency %g has speed %g where the first latency (%g) has %s: "
                              "every latency_s needs the same speeds" % (
                                  e.latency_s, e.speed_mps, entries[0].latency_s,
                                  "%g" % first[i - start] if i - start < len(first) else "no more"), source)
    _complete(entries, start, len(entries), first, source)


def _complete(entries, start, end, first, source):
    """Refuse a sheet (entries ``start..end-1``) with fewer speeds than the first one."""
    if end - start != len(first):
        raise ConfigError("schedule[%d].speed_mps" % (end - 1), "latency %g has %d speeds, the first latency (%g) "
                          "has %d: every latency_s needs the same speeds" % (
                              entries[start].latency_s, end - start, entries[0].latency_s, len(first)), source)


class MeasuredLatency(object):
    """The measured steer latency the law uses (module docstring): :meth:`due` at each drive slot."""

    def __init__(self, schedule):
        self.samples = deque(maxlen=SAMPLES)
        self.used_us = None
        self.latency_s = default_latency_s(schedule)

    @staticmethod
    def speed_meter(wheel_radius_m):
        """The ride's speed meter for this law: one that gives the schedule speed at every read (the latency may
        have moved when the speed did not)."""
        return EveryReadSpeedMeter(wheel_radius_m)

    def due(self, latency_us):
        """The latency (s) the law uses from the next tick, given this drive slot's ``latency_us`` (-1: none).

        A sample equal to the one in use is kept but decides nothing: it can only pull the median towards
        the latency in use, never a step away (so the sort is skipped on a steady brick).
        """
        if latency_us < 0:
            return self.latency_s
        samples = self.samples
        samples.append(latency_us)
        used = self.used_us
        if latency_us == used:
            return self.latency_s
        n = len(samples)
        if n < FIRST_SAMPLES:
            return self.latency_s
        median = sorted(samples)[(n - 1) // 2]
        if used is None or median - used >= STEP_US or used - median >= STEP_US:
            self.used_us = median
            # division, not * 1e-6: 9000 / 1e6 is the float 0.009 a file writes, so a sheet is hit exactly
            self.latency_s = median / 1e6
        return self.latency_s


def used_latencies_s(schedule, latency_us, ticks, slow_read_every, drive_slot):
    """The latency (s) the brick's law used at each row of a log, from its ``steer_latency_us`` column.

    The brick's own rule (:class:`MeasuredLatency`) on the logged latencies, in row order: a drive
    slot's row (``tick % slow_read_every == drive_slot``) gives its latency after its write, and the
    law's latency from the next row on is what :meth:`MeasuredLatency.due` makes of it.

    Every drive-slot row is fed, while the brick feeds ``due`` only when the slot's speed read gave a speed:
    the two agree because the first drive slot after the speed meter's reset (whose read gives none) falls in
    the calibration, which writes no duty (-1: no sample either way).
    """
    meter = MeasuredLatency(schedule)
    out = []
    used = meter.latency_s
    for us, k in zip(latency_us, ticks):
        out.append(used)
        if k % slow_read_every == drive_slot:
            used = meter.due(us)
    return out
