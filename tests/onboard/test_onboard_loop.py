"""The fixed-rate loop: absolute deadlines, lateness, durations, overruns, staggered slow reads."""
import pytest

from ev3bike.onboard.loop import RateKeeper


class Clock(object):
    """A simulated clock: work advances it, sleep_until jumps to the deadline."""

    def __init__(self):
        self.t = 100.0
        self.sleeps = []

    def now(self):
        return self.t

    def sleep_until(self, t):
        self.sleeps.append(t)
        if t > self.t:
            self.t = t


def test_deadlines_are_absolute_whatever_the_work_takes():
    clock = Clock()
    keeper = RateKeeper(clock, 0.01, overrun_limit=5)
    keeper.start()
    work = [0.001, 0.009, 0.0005, 0.0095, 0.003] * 20
    starts = []
    for w in work:
        keeper.wait()
        starts.append(clock.t)
        clock.t += w
        keeper.done()
    assert [round(s - 100.0, 9) for s in starts] == [round(0.01 * k, 9) for k in range(len(work))]
    assert keeper.overruns == 0 and keeper.max_late_us == 0
    assert keeper.max_duration_us == 9500


def test_overruns_lateness_and_the_streak():
    clock = Clock()
    keeper = RateKeeper(clock, 0.01, overrun_limit=3)
    keeper.start()
    records = []
    for w in (0.002, 0.013, 0.002, 0.002, 0.012, 0.012, 0.012):
        keeper.wait()
        clock.t += w
        records.append(keeper.done())
        if keeper.streak >= keeper.overrun_limit:
            break
    durations = [r[0] for r in records]
    assert [r[2] for r in records] == [0, 10000, 23000, 30000, 40000, 52000, 64000]
    lates = [r[1] for r in records]
    assert durations == [2000, 13000, 2000, 2000, 12000, 12000, 12000]
    # tick 1 ran 3 ms past its successor's deadline: tick 2 starts 3 ms late, catches up.
    assert lates == [0, 0, 3000, 0, 0, 2000, 4000]
    assert keeper.overruns == 4 and keeper.streak == 3 == keeper.overrun_limit


def test_more_than_a_period_behind_skips_missed_deadlines():
    clock = Clock()
    keeper = RateKeeper(clock, 0.01, overrun_limit=10)
    keeper.start()
    keeper.wait()
    clock.t += 0.035        # ends 25 ms past the next deadline
    keeper.done()
    assert keeper.skipped == 2
    keeper.wait()
    assert clock.t == pytest.approx(100.035) and keeper.deadline == pytest.approx(100.03)
    duration, late, t_us = keeper.done()
    assert t_us == 35000
    assert late == 5000
