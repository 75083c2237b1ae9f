"""A fixed-rate loop on absolute deadlines of the hardware's monotonic clock.

Tick ``k`` is due at ``t0 + k * period`` (deadlines do not drift with the
work's duration, unlike ``sleep(period)``). A tick *overruns* when its work
ends after the next deadline; the next tick then starts at once, late. When a
tick ends more than a whole period late, the missed deadlines are skipped (the
grid is kept, the tick number counts ticks run). ``overrun_limit`` overruns in
a row (``keeper.streak >= keeper.overrun_limit``) mean the brick cannot keep
up, and the ride stops.

The clock is ``hw.now()`` / ``hw.sleep_until()``: real on the brick, simulated
(and faster than real time) with the fake backend, the same code either way.

Slow signals are read on a staggered schedule: tick ``k`` is in slot
``k % slow_read_every``, and each slot reads one signal, so no tick does more
than one slow read.

Python 3.5, standard library only.
"""

#: Slot numbers of the slow reads within each ``slow_read_every`` ticks.
SLOT_DRIVE = 0
SLOT_DIST = 1
SLOT_BATTERY = 2
#: Slots from this one on are free: the kickstand encoder is read there while it moves.
SLOT_FREE = 3


class RateKeeper(object):
    """Deadlines, lateness, durations and overruns of a fixed-rate loop.

    >>> keeper = RateKeeper(hw, 0.01, overrun_limit=10)
    >>> keeper.start()
    >>> while True:
    ...     keeper.wait()                       # sleeps until the tick's deadline
    ...     ...                                  # the tick's work
    ...     duration_us, late_us, t_us = keeper.done()
    ...     if keeper.streak >= keeper.overrun_limit: break
    """

    def __init__(self, hw, period_s, overrun_limit):
        self.hw = hw
        self.period = period_s
        self.period_us = int(round(period_s * 1e6))
        self.overrun_limit = overrun_limit
        self.tick = -1
        self.overruns = 0
        self.streak = 0
        self.skipped = 0
        self.max_duration_us = 0
        self.max_late_us = 0
        self.sum_duration_us = 0
        self.t0 = None
        self.deadline = None
        self.t_start = None
        #: Start of the current tick since :meth:`start`, microseconds (set by :meth:`wait`).
        self.t_us = 0

    def start(self):
        """Start the grid now: tick 0 is due at once."""
        self.t0 = self.hw.now()
        self.deadline = self.t0
        self.tick = -1

    def wait(self):
        """Sleep until the next tick is due; return its number."""
        self.hw.sleep_until(self.deadline)
        self.t_start = t = self.hw.now()
        self.t_us = int((t - self.t0) * 1e6 + 0.5)
        self.tick += 1
        return self.tick

    def done(self):
        """End the current tick's work: ``(duration_us, late_us, t_us)``; set the next deadline.

        ``t_us`` is the tick's start since :meth:`start`. (Rounded with
        ``int(x + 0.5)``: the three are never negative.)
        """
        t_end = self.hw.now()
        t_start = self.t_start
        duration_us = int((t_end - t_start) * 1e6 + 0.5)
        late_us = int((t_start - self.deadline) * 1e6 + 0.5)
        t_us = self.t_us
        nxt = self.deadline + self.period
        if t_end > nxt:
            self.overruns += 1
            self.streak += 1
            behind = t_end - nxt
            if behind > self.period:
                missed = int(behind / self.period)
                self.skipped += missed
                nxt += missed * self.period
        else:
            self.streak = 0
        self.deadline = nxt
        if duration_us > self.max_duration_us:
            self.max_duration_us = duration_us
        if late_us > self.max_late_us:
            self.max_late_us = late_us
        self.sum_duration_us += duration_us
        return duration_us, late_us, t_us

    def stats(self):
        """A dict of the loop's figures for the log's end line and the summary."""
        ticks = self.tick + 1
        return {"ticks": ticks, "overruns": self.overruns, "skipped_deadlines": self.skipped,
                "max_duration_us": self.max_duration_us, "max_late_us": self.max_late_us,
                "mean_duration_us": self.sum_duration_us // ticks if ticks > 0 else 0}
