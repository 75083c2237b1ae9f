"""The gain schedule's interpolation in speed: one copy for the brick, the design check and the lab.

A gains file holds one entry per design speed; between two neighbouring
entries every matrix is interpolated linearly in the measured speed, outside
the range the end entry is used as it is (clamped):

    M(v) = (1 - w) M_i + w M_j,   w = (v - v_i) / (v_j - v_i),   v_i <= v <= v_j.

:func:`mix` works on nested lists (the brick) and on numpy arrays or floats
(the design's stability check, the lab's closed-loop predictor) alike.

Python 3.5, standard library only.
"""


class GainSchedule(list):
    """A gains file's entries, sorted by speed, and ``kind``: the law they are for (:mod:`.laws`)."""

    def __init__(self, entries, kind):
        list.__init__(self, entries)
        self.kind = kind


def bracket(speeds, speed):
    """Where ``speed`` falls in the sorted design ``speeds``: ``(i, j, w)``.

    The value at ``speed`` is ``(1 - w) * value[i] + w * value[j]``; outside the
    range it is clamped to the end entry (``w = 0``, ``i = j``).
    """
    n = len(speeds)
    if speed <= speeds[0]:
        return 0, 0, 0.0
    if speed >= speeds[n - 1]:
        return n - 1, n - 1, 0.0
    j = 1
    while speeds[j] < speed:
        j += 1
    i = j - 1
    return i, j, (speed - speeds[i]) / (speeds[j] - speeds[i])


def mix(a, b, w):
    """``(1 - w) a + w b`` for nested lists of equal shape, numbers or arrays."""
    if isinstance(a, list):
        if a and isinstance(a[0], list):
            if a[0] and isinstance(a[0][0], list):
                return [mix(x, y, w) for x, y in zip(a, b)]
            # a matrix: one comprehension per row, not a call of mix per row as well
            return [[x + w * (y - x) for x, y in zip(ra, rb)] for ra, rb in zip(a, b)]
        return [x + w * (y - x) for x, y in zip(a, b)]   # a row: one call, not one per number
    return a + w * (b - a)


def at_speed(schedule, speed_mps, names):
    """The attributes ``names`` of the schedule's entries interpolated at ``speed_mps``, as a tuple.

    Clamped or exactly on an entry, the entry's own objects are returned (no copy).
    """
    i, j, w = bracket([e.speed_mps for e in schedule], speed_mps)
    a, b = schedule[i], schedule[j]
    # lists, not generators, into tuple(): a generator costs a call per item (the schedule moves
    # during the ride, after the tick's steer write, and this is most of what that costs)
    if i == j or w == 0.0:
        return tuple([getattr(a, n) for n in names])
    return tuple([mix(getattr(a, n), getattr(b, n), w) for n in names])
