"""Forward speed from the drive encoder, and the speed the gain schedule follows.

The speed is the encoder's change over the slow-read window, through the
wheel's radius: ``v = (deg - deg0) * pi/180 * r / (t - t0)`` (integer mm/s in
the log). The drive motor's own ``speed`` attribute is a >= 20 ms window
estimate that reads 0 when no count changed; the encoder difference over the
whole window is exact to one degree (~7 mm/s at ``slow_read_every`` = 10).

The gains follow the measured speed in steps of ``SCHEDULE_STEP_MMPS``: the raw
estimate flickers by one encoder degree a window, and re-interpolating the
schedule (4x4 + 4x2 + 4 numbers) on every flicker would cost more than the
rest of the tick, for gains that differ by < 1 %.

Python 3.5, standard library only.
"""
import math

SCHEDULE_STEP_MMPS = 10


class SpeedMeter(object):
    """``update(deg, t)`` at every slow read; ``mmps`` the speed; a new schedule speed is returned."""

    def __init__(self, wheel_radius_m):
        self.m_per_deg = math.pi / 180.0 * wheel_radius_m
        self.reset()

    def reset(self):
        self.mmps = 0
        self.deg = 0
        self.prev = None            # (deg, t) at the last read
        self.schedule_mmps = None   # the speed the gains were last interpolated at

    def update(self, deg, t):
        """Read ``deg`` (drive encoder) at ``t`` (s); the new schedule speed in m/s, or None if unchanged."""
        new_speed = None
        if self.prev is not None:
            d0, t0 = self.prev
            if t > t0:
                mmps = int((deg - d0) * self.m_per_deg * 1000.0 / (t - t0))
                self.mmps = mmps
                new_speed = self.follow(mmps)
        self.prev = (deg, t)
        self.deg = deg
        return new_speed

    def follow(self, mmps):
        """The schedule's step rule: the new schedule speed (m/s) for a measured ``mmps``, or None.

        The schedule moves only when the speed moved by ``SCHEDULE_STEP_MMPS`` from the one in
        use. The lab's closed-loop replay (``ev3bike.lab.closedloop``) runs this same rule on a
        log's ``speed_mmps``.
        """
        used = self.schedule_mmps
        if used is None or mmps - used >= SCHEDULE_STEP_MMPS or used - mmps >= SCHEDULE_STEP_MMPS:
            self.schedule_mmps = mmps
            return mmps * 0.001
        return None


class EveryReadSpeedMeter(SpeedMeter):
    """A :class:`SpeedMeter` whose reads give the schedule speed every time, moved or not: a law scheduled on the
    measured latency too looks at its operating point at every speed read (the latency may have moved)."""

    def follow(self, mmps):
        """:meth:`SpeedMeter.follow`'s step rule; unchanged, the speed in use (m/s) rather than None."""
        new_speed = SpeedMeter.follow(self, mmps)
        return self.schedule_mmps * 0.001 if new_speed is None else new_speed
