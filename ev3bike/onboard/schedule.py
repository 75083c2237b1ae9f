"""The gain schedule's interpolation in speed (and latency): one copy for the brick, the design check and the lab.

A gains file holds one entry per design speed; between two neighbouring
entries every matrix is interpolated linearly in the measured speed, outside
the range the end entry is used as it is (clamped):

    M(v) = (1 - w) M_i + w M_j,   w = (v - v_i) / (v_j - v_i),   v_i <= v <= v_j.

:func:`mix` works on nested lists (the brick) and on numpy arrays or floats
(the design's stability check, the lab's closed-loop predictor) alike.

A law scheduled on the measured latency too (``controller.kind: lqr_current_by_latency``)
has a grid of entries: one sheet per ``latency_s``, each with the same speeds, the
entries sorted by ``(latency_s, speed_mps)``. :func:`at_latency` interpolates it
bilinearly: in speed within the two sheets that bracket the latency (:func:`at_speed`),
then linearly in the latency between them, clamped at both ends:

    M(v, d) = (1 - c) M_a(v) + c M_b(v),   c = (d - d_a) / (d_b - d_a),   d_a <= d <= d_b.

Python 3.5, standard library only.
"""


class GainSchedule(list):
    """A gains file's entries, sorted by speed, and ``kind``: the law they are for (:mod:`.laws`)."""

    def __init__(self, entries, kind):
        list.__init__(self, entries)
        self.kind = kind
        #: ``(latencies, sheets)`` of a grid scheduled on latency too (:func:`sheets`), worked out on first use
        self.grid = None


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

    Clamped to an end entry, that entry's own objects are returned (no copy); exactly on an inner
    entry the value is ``a + 1.0 (b - a)`` of the pair below it (:func:`bracket`), equal to the
    entry's to rounding.
    """
    i, j, w = bracket([e.speed_mps for e in schedule], speed_mps)
    a, b = schedule[i], schedule[j]
    # lists, not generators, into tuple(): a generator costs a call per item (the schedule moves
    # during the ride, after the tick's steer write, and this is most of what that costs)
    if i == j or w == 0.0:
        return tuple([getattr(a, n) for n in names])
    return tuple([mix(getattr(a, n), getattr(b, n), w) for n in names])


def sheets(schedule):
    """``(latencies, sheets)``: the grid's distinct ``latency_s`` in file order and each one's entries.

    The loader has checked the grid (sorted, the same speeds in every sheet); a loaded
    :class:`GainSchedule` keeps the result, a plain list is grouped again at each call.
    """
    grid = getattr(schedule, "grid", None)
    if grid is not None:
        return grid
    latencies, groups = [], []
    for e in schedule:
        if not latencies or e.latency_s != latencies[-1]:
            latencies.append(e.latency_s)
            groups.append([])
        groups[-1].append(e)
    grid = (latencies, groups)
    if isinstance(schedule, GainSchedule):
        schedule.grid = grid
    return grid


def at_latency(schedule, latency_s, speed_mps, names, at_sheet=at_speed):
    """The values ``names`` of a grid interpolated at ``(latency_s, speed_mps)``, as a tuple.

    In speed within each bracketing sheet (``at_sheet(sheet, speed_mps, names)``: :func:`at_speed`,
    or a law's own that also forms values from the sheet's at that speed), then linearly in the
    latency (module docstring), clamped at both ends. Clamped or exactly on a sheet, that sheet's
    values at the speed, as ``at_sheet`` gives them.
    """
    # the loader's schedule keeps its grid: no call to find it again (this runs at each re-formation on the brick)
    latencies, groups = getattr(schedule, "grid", None) or sheets(schedule)
    if latency_s <= latencies[0]:       # clamped below (bracket's first case, without its call): the brick's own
        return at_sheet(groups[0], speed_mps, names)
    i, j, w = bracket(latencies, latency_s)
    a = at_sheet(groups[i], speed_mps, names)
    if i == j or w == 0.0:
        return a
    b = at_sheet(groups[j], speed_mps, names)
    if w == 1.0:        # exactly on an inner sheet (bracket's j): its own values, not a + (b - a)
        return b
    return tuple([mix(x, y, w) for x, y in zip(a, b)])
