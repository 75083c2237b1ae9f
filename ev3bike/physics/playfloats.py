"""Steer play in plain floats: the simulated bike's steps of the two-body steer.

:class:`ev3bike.physics.plant.Plant` holds the physics (its module docstring's equations: fork and
motor shaft coupled through the play, a stiff damped contact where the teeth touch) and numpy's
steps of it (the lab's, batched); its ``step_floats`` steps one bike in Python floats, and where
the bike has steer play it hands the mechanics to :class:`PlayFloats` (made by ``Plant.play_floats``
when first asked for, so a bike without play never imports this module):

* the classical Runge-Kutta substep of the piecewise derivative itself (:meth:`PlayFloats.rk4_substep`),
  each stage's operations in numpy's order;
* in one contact mode, where RK4's four stages stay in it, the same RK4 as one map
  (:func:`play_mode_map`, :meth:`PlayFloats.mode_substep`): half the operations; a drive ramp's speeds,
  each met once, take the maps of a block of them computed at once as polynomials in the speed
  (:func:`play_map_coefficients`, :func:`ramp_maps`, :meth:`PlayFloats.prefetch_maps`);
* in a run of substeps with the inputs held, the run's substeps in one mode at once, composed
  (:func:`play_segment_map`, :meth:`PlayFloats.run`): one numpy product where each substep took
  ~60 float operations in Python; in the gap two 1-ms substeps are one of 2 ms (there fork and
  shaft are two smooth linear systems). On a drive's ramp, each substep at its own speed, a run the
  blocks hold is composed from its speeds' maps (:func:`ramp_segment_maps`, 1-ms substeps in both
  modes), planned with the runs after it and kept for the process's later rides.
"""
import math
import struct
from itertools import takewhile

import numpy as np

from .plant import MAP_DEGREE, most_recent, rk4_polynomials


#: a stage's gap closer than this (rad) to the play's edge takes the piecewise RK4 (the check below
#: computes the stages' gaps otherwise than the derivative does: rounding must not decide a mode)
MODE_EDGE_MARGIN_RAD = 1e-9
#: speeds and substeps whose contact-mode maps a plant keeps (the drive's steady speed, the kickstand's
#: standstill: a ramp's speeds, each met once, take their block's maps or the piecewise RK4 and are not kept)
MODE_MAPS_KEPT = 64
#: a drive ramp's speeds whose contact-mode maps a plant holds from its latest blocks (:meth:`PlayFloats.prefetch_maps`:
#: the world's blocks of 256 speeds ahead, each speed met once)
RAMP_MAPS_KEPT = 1024
#: ramp maps kept per bike and substep over all its plants in a process (a sweep's later rides drive the same
#: ramps: the same speeds, whose maps a block gives the same floats whichever block it is, :func:`ramp_maps`):
#: a 64-s ride's ramp meets ~10 000 speeds, ~1.2 kB each and ~2.4 kB for each mode's map a substep unpacked
SHARED_RAMP_MAPS_KEPT = 12288
#: and for this many bikes (and substeps) at most, the most recently built last
SHARED_RAMP_BIKES_KEPT = 2
#: (the bike's play constants as bytes, h) -> {speed: [the gap's map, the contact's map (tuples, None until a
#: substep unpacks them), both as bytes (ramp_maps' 144 numbers)]}
shared_ramp_maps = {}
#: a drive ramp's runs of substeps composed (:func:`ramp_segment_maps`, both contact modes) kept per bike and
#: substep over a process's plants (a sweep's later rides drive the same ramps, each tick the same speeds): a 64-s
#: ride's ramp plans ~900 runs, two segments each, ~9 kB a segment
SHARED_RAMP_SEGMENTS_KEPT = 4096
#: the runs of a ramp planned at once (:meth:`PlayFloats.run`): the first one and those after it on the plant's
#: held speeds, of its length (the world's ticks), composed together (one product a substep for all of them)
RAMP_RUNS_PLANNED = 32
#: (the bike's play constants as bytes, h) -> {(the run's speeds, the write's substep, teeth touching): the
#: segment (PlayFloats.step_segment's)}, for as many bikes as :data:`shared_ramp_maps`
shared_ramp_segments = {}
#: packs step_segment's input ``[z, w, d]`` into its array
_PACK_SEGMENT_INPUT = struct.Struct("10d").pack_into
#: a step's state from a segment's product (:meth:`PlayFloats.step_segment`)
_UNPACK_STATE = struct.Struct("6d").unpack_from
#: step_segment's bound on a step's lean and steer, raised for the product's rounding (ten products and sums,
#: each within 1.2e-16 of its size: the bound over the computed states is within 3e-15 of it)
LIMIT_BOUND_ROOM = 1.0 + 1e-12
#: one mode's map (:func:`play_mode_map`'s 72 numbers) from a ramp map's bytes: the gap's at 0, the contact's at 576
_MODE_MAP = struct.Struct("72d")


def _rk4_linear(A, h):
    """``(P, Q)`` of one RK4 substep of ``x' = A x + c``, ``c`` held: ``x+ = P x + Q c`` (the Taylor
    polynomials of :func:`ev3bike.physics.plant.rk4_map_coefficients`, for one matrix)."""
    n = A.shape[0]
    hA = h * A
    P, term, Q = np.eye(n), np.eye(n), h * np.eye(n)
    for j in range(1, 5):
        term = term @ hA / j                             # (h A)^j / j!
        P = P + term
        if j < 4:
            Q = Q + h * term / (j + 1)                   # h (h A)^j / (j + 1)!
    return P, Q


def play_mode_map(A, inputs, h):
    """The classical Runge-Kutta substep of the two-body steer within one contact mode, as numbers.

    In a mode (the gap, or the teeth touching on one side) :mod:`ev3bike.physics.plant`'s equations are
    linear in the coordinates ``z = [theta, delta, theta_dot, delta_dot, e, e_dot]``, ``e`` the
    gap ``m - delta`` past the edge the mode has (``- b`` with the motor ahead, ``+ b`` behind, the
    gap itself in the gap: the coupling is ``k_c e + c_c e_dot`` where the teeth touch), and
    ``e_dot = m' - delta'``: ``z' = A z + inputs w`` with ``w = [drive, T_theta, T_delta]`` held over
    the substep (:meth:`PlayFloats.mode_system`). RK4's four stages then reduce exactly to
    ``z+ = P z + Q inputs w`` (:func:`ev3bike.physics.plant.rk4_map_coefficients`' Taylor polynomials, for one speed).
    Returned as 72 floats: the 6x9 map ``[P | Q inputs]`` row by row, then two rows that give
    ``e''`` at RK4's first and second stage points (``z`` and ``z + h/2 f(z)``), from which the
    stages' ``e`` follow (``e' = e_dot`` is a state):

        e2 = e + h/2 e_dot,   e3 = e + h/2 (e_dot + h/2 rho1),   e4 = e + h (e_dot + h/2 rho2).

    Where all four stages' ``e`` are in the mode the substep is RK4 of the piecewise system, the same
    integrator, rounding aside (the coordinates keep the gap from cancelling in the products)."""
    step, R, R2 = _mode_rows(A, inputs, h)
    return tuple(np.concatenate([step.ravel(), R, R2]).tolist())


def _mode_rows(A, inputs, h):
    """:func:`play_mode_map`'s numbers as arrays: the 6x9 map ``[P | Q inputs]`` on ``[z, w]``, and
    the rows of ``e''`` at RK4's first and second stage points."""
    P, Q = _rk4_linear(A, h)
    R = np.concatenate([A[5], inputs[5]])                                # e'' on [z, w]
    R2 = R + 0.5 * h * np.concatenate([A[5] @ A, A[5] @ inputs])         # at z + h/2 (A z + inputs w)
    return np.hstack([P, Q @ inputs]), R, R2


def play_map_coefficients(A, inputs, h):
    """:func:`play_mode_map`'s 72 numbers by powers of the speed, shape ``(MAP_DEGREE + 1, 72)``, lowest
    first, for a mode's system ``A(V) = A[0] + V A[1] + V^2 A[2]`` (:meth:`PlayFloats.mode_system_terms`):
    ``[P | Q inputs]`` of :func:`ev3bike.physics.plant.rk4_polynomials` (degree 8 in ``V``), the row of
    ``e''`` (``A[5]``, degree 2) and that row at RK4's second stage point (``A[5] + h/2 A[5] A``, degree 4),
    as the rigid substep's map is (:func:`ev3bike.physics.plant.rk4_map_coefficients`)."""
    P, Q = rk4_polynomials(A, h)
    out = np.zeros((MAP_DEGREE + 1, 72))
    for j, (Pj, Qj) in enumerate(zip(P, Q)):
        out[j, :54] = np.hstack([Pj, Qj @ inputs]).ravel()
    for i, Ai in enumerate(A):
        out[i, 54:60] += Ai[5]
        out[i, 63:69] += Ai[5]
        out[i, 69:72] += 0.5 * h * (Ai[5] @ inputs)
        for k, Ak in enumerate(A):
            out[i + k, 63:69] += 0.5 * h * (Ai[5] @ Ak)
    out[0, 60:63] = inputs[5]
    out[0, 69:72] += inputs[5]
    return out


def ramp_maps(coefficients, speeds):
    """The maps of ``coefficients`` (:func:`play_map_coefficients`' columns side by side) at each of
    ``speeds``, as an array ``(len(speeds), columns)``: Horner's rule elementwise (a multiply and an add
    of whole arrays a power), so each speed's numbers are its own, whichever block it is computed in."""
    V = np.array(speeds, dtype=float)[:, None]
    out = coefficients[MAP_DEGREE] * V + coefficients[MAP_DEGREE - 1]
    for j in range(MAP_DEGREE - 2, -1, -1):
        out = out * V + coefficients[j]
    return out


def segment_steps(h, n, contact):
    """The substeps a run of ``n`` substeps of ``h`` takes in one mode: with the teeth touching
    ``n`` of ``h`` (the contact's fast mode, ~320 1/s: RK4's error 3e-5 at 1 ms, 1e-3 at 2 ms);
    in the gap two at once, one RK4 substep of ``2 h`` (fork and shaft are then two uncoupled smooth
    systems, eigenvalues up to ~27 1/s: RK4's error ~4e-9 of a step at 2 ms), and an odd one last."""
    return [h] * n if contact else [2 * h] * (n // 2) + [h] * (n % 2)


def play_segment_map(A, inputs, steps, switch=0):
    """RK4 substeps of the lengths ``steps`` in one contact mode, composed, with the rows that say
    whether every stage of every one stays in the mode: on ``[z, w, d]`` (10 columns: :func:`play_mode_map`'s
    ``[z, w]`` and ``d``, the drive from the substep ``switch`` on, the substeps before it taking
    ``w``'s: the steer write within a run), the state ``z`` after each substep (6 rows each, in
    order), then every stage's ``e`` but the first substep's first (3 rows for the first substep, 4
    for each other: the stages' ``e`` of :func:`play_mode_map`'s docstring, the first of a later
    substep the ``e`` it starts from). Where all those stages are in the mode, the state rows are
    those substeps of :func:`play_mode_map` one after the other, rounding aside (the products composed)."""
    columns = np.eye(10)
    before, after = columns[6:9], columns[[9, 7, 8]]     # each substep's [drive, T_theta, T_delta]
    T = columns[:6]                                      # z_j on [z, w, d]
    states, stages = [], []
    for j, H in enumerate(steps):
        step, R, R2 = _mode_rows(A, inputs, H)
        C = np.vstack([T, before if j < switch else after])   # [z_j; w_j]
        a = 0.5 * H
        e, r = T[4], T[5]
        if j:
            stages.append(e)
        stages += [e + a * r, e + a * (r + a * (R @ C)), e + H * (r + a * (R2 @ C))]
        T = step @ C
        states.append(T)
    return np.vstack(states + stages)


def ramp_segment_maps(maps, h, switch=0):
    """:func:`play_segment_map` for runs of substeps of ``h``, each substep at its own speed (a drive's ramp),
    from the substeps' maps of the mode (``maps``, shape ``(runs, substeps, 72)``: :func:`play_mode_map`'s
    numbers, the rows ``[P | Q inputs]``, ``e''`` and ``e''`` at the second stage point, 8 rows of 9 on
    ``[z, w]``): for each run the same rows (the states after each substep, then every stage's ``e`` but the
    first substep's first), its maps composed in turn (one batched product a substep for all the runs: each
    run's matrices are multiplied by themselves, so its numbers are its own whichever runs it is composed
    with), the stages elementwise."""
    runs, n = maps.shape[:2]
    columns = np.eye(10)
    C = np.empty((runs, n, 9, 10))                        # [z_j; w_j] on [z, w, d]
    C[:, 0, :6] = columns[:6]
    C[:, :switch, 6:] = columns[6:9]
    C[:, switch:, 6:] = columns[[9, 7, 8]]
    M = np.reshape(maps, (runs, n, 8, 9))
    out = np.empty((runs, n, 8, 10))                      # [z_j+1; e'' at stages 1 and 2] on [z, w, d]
    for j in range(n):
        np.matmul(M[:, j], C[:, j], out=out[:, j])
        if j + 1 < n:
            C[:, j + 1, :6] = out[:, j, :6]
    a = 0.5 * h
    e, r = C[:, :, 4], C[:, :, 5]
    stages = np.stack([e, e + a * r, e + a * (r + a * out[:, :, 6]), e + h * (r + a * out[:, :, 7])], axis=2)
    return np.concatenate([out[:, :, :6].reshape(runs, 6 * n, 10), stages.reshape(runs, 4 * n, 10)[:, 1:]], axis=1)


def _segment(matrix, ends):
    """:meth:`PlayFloats.step_segment`'s segment of a composed ``matrix`` (:func:`play_segment_map`'s rows)
    whose steps end at the substeps ``ends``: its product, its state rows, ``ends``, the unpackers of its
    stages and of its states, the most each input can move a step's lean and steer (the limits' bound), the
    product's array (filled in place: one array less made a segment), and ``[limits, _limits_reach's]`` for the
    latest limits met."""
    rows = 6 * len(ends)
    reach = tuple(np.max(np.abs(matrix[i:rows:6]), axis=0).tolist() for i in (0, 1))
    return (matrix.dot, rows, ends, struct.Struct("%dd" % (len(matrix) - rows)).unpack_from,
            struct.Struct("%dd" % rows).unpack_from, reach, np.empty(len(matrix)), [None, None])


def first_out_of_mode(stages, offset, b, edge):
    """The index of the first of the stages' gaps ``stages`` out of its mode's open range: ``(edge, inf)`` pushed
    ahead (``offset`` > 0), ``(-inf, -edge)`` behind (< 0), ``(-b + edge, b - edge)`` in the gap (a NaN is out of
    each), ``len(stages)`` for none: ``next(k for k, e in enumerate(stages) if not low < e < high)``, the stages in
    before it counted in C (that generator's test of each stage cost more than the segment's product). The gap's
    range is ``|e| < b - edge`` (``-b + edge`` is ``-(b - edge)``, the same float); an infinite stage, in by the
    contact ranges' one comparison, is out by their other."""
    if offset > 0.0:
        first, far = len(list(takewhile(edge.__lt__, stages))), math.inf
    elif offset < 0.0:
        first, far = len(list(takewhile((-edge).__gt__, stages))), -math.inf
    else:
        return len(list(takewhile((b - edge).__gt__, map(abs, stages))))
    return stages.index(far) if far in stages[:first] else first


def _limits_reach(reach, limits):
    """:meth:`PlayFloats.step_segment`'s limits' bound in one sum: the coefficients ``c`` on the inputs' sizes
    ``|x|`` with ``c |x| < 1`` where both ``lean reach |x| < lean limit`` and ``steer reach |x| < steer limit``
    (each input's larger share of a limit, times :data:`LIMIT_BOUND_ROOM`), so that ``c |x| < 1`` keeps every step
    inside both; None (the states looked at) where a limit is not above zero. ``limits``: ``(steer, lean)``, the
    steer's None for none."""
    steer_limit, lean_limit = limits
    lean, steer = reach
    if not lean_limit > 0.0 or (steer_limit is not None and not steer_limit > 0.0):
        return None
    if steer_limit is None:
        return tuple(a / lean_limit * LIMIT_BOUND_ROOM for a in lean)
    return tuple(max(a / lean_limit, b / steer_limit) * LIMIT_BOUND_ROOM for a, b in zip(lean, steer))


class PlayFloats(object):
    """The plain-float steps of a plant's steer play (the module docstring), with the contact modes'
    maps it has met, per speed and substep."""

    def __init__(self, plant):
        self.plant = plant
        self.play = plant.play.steer_play()             # (half-width rad, stiffness N m/rad, damping N m s/rad)
        self.half_width = float(self.play[0])
        self.beta, self.J = plant.beta, plant.J
        W = plant.whipple
        # rk4_substep's constants: the play, C1, g K0, K2 and the fork's M^-1 row by row, the shaft's beta and J
        matrices = (W.C1, plant.gravity * W.K0, W.K2, plant.fork_Minv)
        self.constants = (tuple(float(a) for a in self.play) + tuple(float(a) for m in matrices for a in np.ravel(m))
                          + (self.beta, self.J))
        # (speed, h) -> [gap, pushed +, pushed -] maps of play_mode_map (None until met), and the
        # (speed, h) met once (a second meeting computes them: a ramp's speeds come once each)
        self.mode_maps, self.mode_met = {}, set()
        # (speed, h) -> {n with the teeth touching, -n in the gap: the segment of n substeps}: a run's
        # substeps in one mode at once (play_segment_map), for the speeds met again (the drive's steady speed)
        self.segments = {}
        self._segment_input = np.empty(10)                # step_segment's [z, w, d], filled in place
        self._segment_input_buffer = memoryview(self._segment_input)
        self.leaves = False               # step_segment's: the substep after those it stepped leaves the mode
        # speed -> [the gap's map, the contact's map, both as bytes] (shared_ramp_maps' entries) of the speeds of
        # the world's latest blocks ahead on a ramp (prefetch_maps, substeps of _ramp_h): a first-met speed
        # among them takes its mode's map
        self.ramp_maps = {}
        self._ramp_coefficients = {}      # h -> the two modes' play_map_coefficients side by side
        self._bike_key = struct.pack("%dd" % len(self.constants), *self.constants)
        self._ramp_h, self._shared_ramp = None, None     # the substep of ramp_maps, and the process's store for it
        self._ramp_segments = None        # the process's store of ramp segments for _ramp_h (shared_ramp_segments')
        # ramp_maps' speeds in the order the blocks gave them, each one's place, and the (run's speeds, the write's
        # substep) this plant planned (run): the ride's own, so that its later rides take the same segments
        self._ramp_order, self._ramp_at, self._ramp_planned = [], {}, set()

    def run(self, y, v, h, n, drive, t0, t1, limits, speeds=None, then=None, torques=None):
        """``Plant.step_floats``' ``n`` substeps of ``h`` of the two-body steer, inputs held and no
        effect's hooks: the substeps that stay in the mode the state is in at once
        (:meth:`step_segment`: in the gap two 1-ms substeps as one RK4 substep of 2 ms), a substep
        that leaves it by itself (the piecewise RK4 across the edge: :meth:`rk4_substep` where a
        segment found it leaving, else :meth:`mode_substep`), then the
        rest at once again. ``limits`` as ``Plant.step_floats``' (a segment stops before the substep
        that ends beyond one, which goes by itself); ``speeds``: a speed each substep (a drive's
        ramp: :meth:`mode_substep` each, as one by one, but for a run below); ``then``: ``(k, drive)``, the drive from
        substep ``k`` on (the steer write within the run: the same substeps as a run of ``k`` and one
        of the rest, the segments across the write); ``torques``: ``(lean_of, steer_of)``, each
        substep's torques ``lean_of(lean, lean_rate) + t0`` and ``steer_of(steer_rate) + t1`` (``steer_of``
        None: ``t1``) from the fork's state it begins with (``Plant.step_floats``': the world's stand and tyre scrub), each
        substep by :meth:`mode_substep` as one by one; returns the new states and the substeps stepped.
        A ramp's run without torques whose speeds the latest blocks hold in their order (:meth:`_planned_ramp`)
        takes its composed maps from its first substep to the first that leaves the mode (the rest one by one)."""
        switch, later = then if then is not None else (0, drive)
        # a ramp's run whose speeds the plant's latest blocks hold: from its first substep at once, composed
        # from their maps (ramp_segment_maps), planned with the runs after it (the rest of a run that a
        # crossing cut short goes one by one); a run with torques of the state goes a substep at a time
        ahead = self._planned_ramp(speeds, h, n, switch) if speeds is not None and torques is None else None
        if (speeds is not None and ahead is None) or torques is not None:
            # a substep at a time: a speed of its own each (a ramp), or torques of the state
            lean_of, steer_of = torques or (None, None)
            w0, w1 = t0, t1
            for i in range(n):
                if lean_of is not None:
                    w0 = lean_of(y[0], y[2]) + t0
                    if steer_of is not None:
                        w1 = steer_of(y[3]) + t1
                y = self.mode_substep(y, v if speeds is None else speeds[i], h, drive if i < switch else later, w0, w1)
                if limits is not None and (abs(y[0]) >= limits[1] or (limits[0] is not None and abs(y[1]) > limits[0])):
                    return y, i + 1
            return y, n
        if ahead is not None:
            segments = self._ramp_segments
        else:
            segments = self.segments.get((v, h))
            if segments is None and (v, h) in self.mode_maps:      # a speed met again: its segments too
                if len(self.segments) >= MODE_MAPS_KEPT:
                    self.segments.clear()
                segments = self.segments[(v, h)] = {}
        i = 0
        while i < n:
            leaves = False
            if segments is not None and i + 1 < n:
                y, done = self.step_segment(segments, y, v, h, n - i, drive, t0, t1, limits,
                                            switch - i if i < switch else 0, later, ahead)
                if ahead is not None:
                    segments = None                     # a ramp's: its first segment only
                i += done
                leaves = self.leaves
                if done and not leaves:
                    continue
            # a substep whose stages the segment found leaving the mode: the piecewise RK4 at once (the
            # next segment and the mode's map would each find that again first)
            y = (self.rk4_substep if leaves else self.mode_substep)(y, v if speeds is None else speeds[i], h,
                                                                     drive if i < switch else later, t0, t1)
            i += 1
            if limits is not None and (abs(y[0]) >= limits[1] or (limits[0] is not None and abs(y[1]) > limits[0])):
                break
        return y, i

    def _planned_ramp(self, speeds, h, n, switch):
        """``speeds[:n]`` as a tuple where :meth:`run` takes that ramp run composed (else None): a run this plant
        planned, or one whose speeds the plant's latest blocks hold in their order, which is planned then with the
        next ones of its length on the blocks' speeds (:data:`RAMP_RUNS_PLANNED`, the world's next ticks), all
        composed at once in both contact modes where the process's store does not hold them
        (:func:`ramp_segment_maps`: the same numbers a run composed alone has)."""
        if n < 2 or h != self._ramp_h:
            return None
        speeds = tuple(speeds[:n])
        if (speeds, switch) in self._ramp_planned:
            return speeds
        order = self._ramp_order
        start = self._ramp_at.get(speeds[0])
        if start is None or tuple(order[start:start + n]) != speeds:
            return None
        runs = [tuple(order[j:j + n]) for j in range(start, min(len(order) - n + 1, start + RAMP_RUNS_PLANNED * n), n)]
        self._ramp_planned.update((run, switch) for run in runs)
        store = self._ramp_segments
        new = [run for run in runs if (run, switch, True) not in store or (run, switch, False) not in store]
        if new:
            if len(store) + 2 * len(new) > SHARED_RAMP_SEGMENTS_KEPT:
                store.clear()
            maps = self._ramp_runs_maps(new, n)
            for contact in (False, True):
                for run, matrix in zip(new, ramp_segment_maps(maps[:, :, 1 if contact else 0], h, switch)):
                    store[(run, switch, contact)] = _segment(matrix, list(range(1, n + 1)))
        return speeds

    def _ramp_runs_maps(self, runs, n):
        """The contact modes' maps of ``runs`` (each a tuple of ``n`` speeds :attr:`ramp_maps` holds), as an array
        ``(len(runs), n, 2, 72)``: the gap's at ``[..., 0, :]``, the contact's at ``[..., 1, :]`` (prefetch_maps'
        bytes), for :func:`ramp_segment_maps`."""
        kept = self.ramp_maps
        return np.frombuffer(b"".join([kept[w][2] for run in runs for w in run])).reshape(len(runs), n, 2, 72)

    def step_segment(self, segments, y, v, h, n, drive, t0, t1, limits, switch=0, later=None, speeds=None):
        """:meth:`run`'s ``n`` substeps from ``y`` in the mode ``y`` is in, at once: the segment of
        :func:`play_segment_map` (one numpy product for the run's states and its stages' gaps)
        where every stage of its substeps stays in that mode by more than :data:`MODE_EDGE_MARGIN_RAD`
        (in the gap the state too): the same substeps as :meth:`mode_substep`'s maps one after the
        other (in the gap as pairs of 2 ms, each side of the write), rounding aside. ``switch``, ``later``:
        the drive ``later`` from substep ``switch`` on (0: ``drive`` all along). Where a stage leaves
        the mode, the substeps before the one it is in; where a step's state is beyond ``limits``
        (the end stop, the ground), those before the first that is. Returns ``(the new states,
        the substeps stepped)``, ``(y, 0)`` for none; :attr:`leaves` says whether a stage of the step
        after those leaves the mode (not where a limit ended the segment). ``speeds``: a ramp's run (a tuple,
        each substep's speed, all held by the blocks), its segment of 1-ms substeps from those speeds' maps
        (:func:`ramp_segment_maps`) in ``segments``, the process's store of them, keyed by the speeds."""
        self.leaves = False
        y0, y1, y2, y3, y4, y5 = y
        g = y4 - y1
        b = self.half_width
        edge = MODE_EDGE_MARGIN_RAD
        if g > b:
            offset = b
        elif g < -b:
            offset = -b
        elif -b + edge < g < b - edge:
            offset = 0.0
        else:
            return y, 0
        contact = offset != 0.0
        key = (n if contact else -n, switch) if speeds is None else (speeds, switch, contact)
        segment = segments.get(key)
        if segment is None:
            # the two contact sides have one matrix (mode_system reads its side only as in contact or not;
            # the edge's offset is in e), and one map of each speed (prefetch_maps' bytes: the gap's, the contact's)
            if speeds is None:
                first = segment_steps(h, switch, contact)    # the write's substep starts a piece: none straddles it
                steps = first + segment_steps(h, n - switch, contact)
                matrix = play_segment_map(*self.mode_system(v, 1 if contact else 0), steps, len(first))
                ends = np.cumsum(np.rint(np.divide(steps, h)).astype(int)).tolist()
            else:                                    # a planned ramp run the process's store let go
                if len(segments) >= SHARED_RAMP_SEGMENTS_KEPT:
                    segments.clear()
                maps = self._ramp_runs_maps([speeds], n)
                matrix = ramp_segment_maps(maps[:, :, 1 if contact else 0], h, switch)[0]
                ends = list(range(1, n + 1))
            segment = segments[key] = _segment(matrix, ends)
        product, rows, ends, unpack_stages, unpack_states, reach, result, bound = segment
        # the input packed into its array and only the floats needed unpacked from the product's (one C call
        # each, where an array made from a tuple and a list made from the product cost a third of the
        # segment): the same numbers
        x4, x5, x9 = g - offset, y5 - y3, drive if later is None else later
        _PACK_SEGMENT_INPUT(self._segment_input_buffer, 0, y0, y1, y2, y3, x4, x5, drive, t0, t1, x9)
        product(self._segment_input, result)
        stages = unpack_stages(result, 8 * rows)
        if offset > 0.0:
            inside = min(stages) > edge
        elif offset < 0.0:
            inside = max(stages) < -edge
        else:
            inside = max(map(abs, stages)) < b - edge       # -b + edge is -(b - edge), the same float
        if inside:
            done = len(ends)
        else:
            # the first stage out of the mode: the substeps before the one it belongs to (3 stages in
            # the first, 4 in each other)
            first = first_out_of_mode(stages, offset, b, edge)
            done = 0 if first < 3 else (first - 3) // 4 + 1
            self.leaves = True
        if not done:
            return y, 0
        if limits is not None:
            steer_limit, lean_limit = limits
            # every step's state, not only the segment's end: a steer that passes the end stop and
            # comes back inside within the segment must end the run there, as one by one would. Where
            # the most the inputs can move a step's lean and steer (sum |coefficient| |input|, with room
            # for the product's rounding) keeps every step inside, none is beyond: the states need not
            # be looked at (the same answer, at a third of the cost; a state that is not finite, which
            # stops the world after the run, may end it a few substeps otherwise). Both limits in one sum,
            # the segment's (_limits_reach, kept for the limits it was made for: a world's are the same each call)
            if bound[0] != limits:
                bound[:] = limits, _limits_reach(reach, limits)
            c = bound[1]
            if c is None or (c[0] * (y0 if y0 >= 0.0 else -y0) + c[1] * (y1 if y1 >= 0.0 else -y1)
                             + c[2] * (y2 if y2 >= 0.0 else -y2) + c[3] * (y3 if y3 >= 0.0 else -y3)
                             + c[4] * (x4 if x4 >= 0.0 else -x4) + c[5] * (x5 if x5 >= 0.0 else -x5)
                             + c[6] * (drive if drive >= 0.0 else -drive) + c[7] * (t0 if t0 >= 0.0 else -t0)
                             + c[8] * (t1 if t1 >= 0.0 else -t1) + c[9] * (x9 if x9 >= 0.0 else -x9)) >= 1.0:
                out = unpack_states(result)
                leans, steers = out[0:6 * done:6], out[1:6 * done:6]
                if max(map(abs, leans)) >= lean_limit or (steer_limit is not None and max(map(abs, steers)) > steer_limit):
                    done = next(k for k in range(done) if abs(leans[k]) >= lean_limit
                                or (steer_limit is not None and abs(steers[k]) > steer_limit))
                    self.leaves = False                      # the step after is beyond a limit, in the mode or not
                    if not done:
                        return y, 0
        q0, q1, q2, q3, e, e_dot = _UNPACK_STATE(result, 48 * (done - 1))
        # m = e + the edge + delta, m' = e_dot + delta'
        return (q0, q1, q2, q3, e + offset + q1, e_dot + q3), ends[done - 1]

    def has_ramp_map(self, speed, h):
        """Whether the latest ramp blocks (:meth:`prefetch_maps`, substeps of ``h``) hold ``speed``."""
        return self._ramp_h == h and speed in self.ramp_maps

    def prefetch_maps(self, speeds, h):
        """The gap's and the contact's maps (:func:`play_mode_map`'s numbers, from :func:`ramp_maps`) of
        the ``speeds`` a drive's ramp is about to step through (``Plant.prefetch_maps``, asked by the world
        under a held drive duty), in one block: :meth:`mode_substep` takes them at a speed met for the
        first time, where the piecewise RK4 cost twice a map's substep and more. This plant holds the
        latest blocks only (:data:`RAMP_MAPS_KEPT`); the numbers come from the process's store where a
        ride before computed them (the same numbers: :func:`ramp_maps`)."""
        if h != self._ramp_h:
            # a new substep: the old one's blocks, their order and the runs planned on them go with it
            self.ramp_maps, self._ramp_h = {}, h
            self._ramp_order, self._ramp_at, self._ramp_planned = [], {}, set()
            self._shared_ramp = most_recent(shared_ramp_maps, (self._bike_key, h), SHARED_RAMP_BIKES_KEPT)
            self._ramp_segments = most_recent(shared_ramp_segments, (self._bike_key, h), SHARED_RAMP_BIKES_KEPT)
        shared, kept = self._shared_ramp, self.ramp_maps
        new = [v for v in dict.fromkeys(speeds) if v not in shared]
        if new:
            coefficients = self._ramp_coefficients.get(h)
            if coefficients is None:
                coefficients = self._ramp_coefficients[h] = np.hstack(
                    [play_map_coefficients(*self.mode_system_terms(side), h) for side in (0, 1)])
            if len(shared) + len(new) > SHARED_RAMP_MAPS_KEPT:
                shared.clear()                  # full: the block's speeds the store held go with the rest
                new = list(dict.fromkeys(speeds))
            block = ramp_maps(coefficients, new).tobytes()
            size = 8 * coefficients.shape[1]
            for i, v in enumerate(new):
                shared[v] = [None, None, block[i * size:(i + 1) * size]]
        order, at = self._ramp_order, self._ramp_at
        if len(kept) + len(speeds) > RAMP_MAPS_KEPT:
            kept.clear()
            at.clear()
            del order[:]
            self._ramp_planned.clear()
        for v in speeds:
            if v not in kept:
                at[v] = len(order)
                order.append(v)
            kept[v] = shared[v]

    def mode_system_terms(self, side):
        """``([A0, A1, A2], inputs)``: :meth:`mode_system`'s ``A(V) = A0 + V A1 + V^2 A2`` by powers of
        the speed (the fork's damping ``V C1`` and stiffness ``g K0 + V^2 K2``, thesis eq. 2.5)."""
        A0, inputs = self.mode_system(0.0, side)
        W, Minv = self.plant.whipple, self.plant.fork_Minv
        A1, A2 = np.zeros((6, 6)), np.zeros((6, 6))
        A1[2:4, 2:4] = -Minv @ W.C1
        A2[2:4, :2] = -Minv @ W.K2
        for A in (A1, A2):
            A[5] -= A[3]                                 # e'' = m'' - delta'' (mode_system's last row)
        return [A0, A1, A2], inputs

    def gap_system(self, v):
        """``(A, inputs)`` of the two-body steer in the gap at speed ``v`` in the plant's coordinates
        ``y``: the fork alone under its torques, the shaft alone under the drive (:meth:`mode_system`
        builds each mode's system from it)."""
        plant = self.plant
        W = plant.whipple
        Minv = plant.fork_Minv
        A, inputs = np.zeros((6, 6)), np.zeros((6, 3))
        A[0, 2] = A[1, 3] = A[4, 5] = 1.0
        A[2:4, :2] = -Minv @ (plant.gravity * W.K0 + v * v * W.K2)
        A[2:4, 2:4] = -Minv @ (v * W.C1)
        A[5, 5] = -self.beta / self.J
        inputs[2:4, 1:3] = Minv
        inputs[5, 0] = 1.0 / self.J
        return A, inputs

    def mode_substep(self, y, v, h, drive, t0, t1):
        """:meth:`rk4_substep` by the map of the contact mode the substep stays in
        (:func:`play_mode_map`: 54 multiply-adds and two rows to check the stages, where the four
        derivative evaluations cost twice that): the same RK4 where all four stages are in the mode
        the state starts in, by more than :data:`MODE_EDGE_MARGIN_RAD`; else (a contact made or
        broken within the substep), and at a speed met for the first time that no ramp block holds
        (:meth:`prefetch_maps`), the piecewise RK4 itself. A first-met speed a block holds takes the
        block's map of its mode."""
        y0, y1, y2, y3, y4, y5 = y
        g = y4 - y1
        b = self.half_width
        # the mode as the derivative decides it (gap, motor ahead, behind); e: the gap past its edge
        mode, e = (1, g - b) if g > b else (2, g + b) if g < -b else (0, g)
        maps = self.mode_maps.get((v, h))
        if maps is None:
            key = (v, h)
            if key not in self.mode_met:
                if len(self.mode_met) >= 16 * MODE_MAPS_KEPT:
                    self.mode_met.clear()
                self.mode_met.add(key)
                ramp = self.ramp_maps.get(v) if h == self._ramp_h else None
                if ramp is None:
                    return self.rk4_substep(y, v, h, drive, t0, t1)
                # a ramp's speed, met once: its block's map of the mode (the contact's after the gap's), as
                # floats once in the process (from bytes each substep cost as much as the map's products)
                side = 1 if mode else 0
                m = ramp[side]
                if m is None:
                    m = ramp[side] = _MODE_MAP.unpack_from(ramp[2], 576 * side)
            else:
                if len(self.mode_maps) >= MODE_MAPS_KEPT:
                    self.mode_maps.clear()
                maps = self.mode_maps[key] = [None, None, None]
        if maps is not None:
            m = maps[mode]
            if m is None:
                # the two contact sides have one matrix (mode_system reads its side only as in contact or not; the
                # edge's offset is in e): one map serves both
                m = play_mode_map(*self.mode_system(v, 1 if mode else 0), h)
                if mode:
                    maps[1] = maps[2] = m
                else:
                    maps[0] = m
        (a0, a1, a2, a3, a4, a5, a6, a7, a8, b0, b1, b2, b3, b4, b5, b6, b7, b8,
         c0, c1, c2, c3, c4, c5, c6, c7, c8, d0, d1, d2, d3, d4, d5, d6, d7, d8,
         e0, e1, e2, e3, e4, e5, e6, e7, e8, f0, f1, f2, f3, f4, f5, f6, f7, f8,
         p0, p1, p2, p3, p4, p5, p6, p7, p8, s0, s1, s2, s3, s4, s5, s6, s7, s8) = m
        r = y5 - y3
        a = 0.5 * h
        g2 = e + a * r
        g3 = e + a * (r + a * (p0 * y0 + p1 * y1 + p2 * y2 + p3 * y3 + p4 * e + p5 * r + p6 * drive + p7 * t0 + p8 * t1))
        g4 = e + h * (r + a * (s0 * y0 + s1 * y1 + s2 * y2 + s3 * y3 + s4 * e + s5 * r + s6 * drive + s7 * t0 + s8 * t1))
        edge = MODE_EDGE_MARGIN_RAD
        if mode == 0:
            inside = -b + edge < g2 < b - edge and -b + edge < g3 < b - edge and -b + edge < g4 < b - edge
        elif mode == 1:
            inside = g2 > edge and g3 > edge and g4 > edge
        else:
            inside = g2 < -edge and g3 < -edge and g4 < -edge
        if not inside:
            return self.rk4_substep(y, v, h, drive, t0, t1)
        q1 = b0 * y0 + b1 * y1 + b2 * y2 + b3 * y3 + b4 * e + b5 * r + b6 * drive + b7 * t0 + b8 * t1
        qd1 = d0 * y0 + d1 * y1 + d2 * y2 + d3 * y3 + d4 * e + d5 * r + d6 * drive + d7 * t0 + d8 * t1
        return (a0 * y0 + a1 * y1 + a2 * y2 + a3 * y3 + a4 * e + a5 * r + a6 * drive + a7 * t0 + a8 * t1, q1,
                c0 * y0 + c1 * y1 + c2 * y2 + c3 * y3 + c4 * e + c5 * r + c6 * drive + c7 * t0 + c8 * t1, qd1,
                # m = e + q1 + the edge, m' = e_dot + q1'
                (e0 * y0 + e1 * y1 + e2 * y2 + e3 * y3 + e4 * e + e5 * r + e6 * drive + e7 * t0 + e8 * t1)
                + (b if mode == 1 else -b if mode == 2 else 0.0) + q1,
                (f0 * y0 + f1 * y1 + f2 * y2 + f3 * y3 + f4 * e + f5 * r + f6 * drive + f7 * t0 + f8 * t1) + qd1)

    def mode_system(self, v, side):
        """``(A, inputs)`` of the two-body steer at speed ``v`` in one contact mode (``side`` 0: in
        the gap, no coupling; +1 / -1: the teeth touching with the motor ahead of / behind the fork),
        the module docstring's equations in :func:`play_mode_map`'s coordinates
        ``z = [theta, delta, theta_dot, delta_dot, e, e_dot]``, ``z' = A z + inputs [drive, T_theta, T_delta]``."""
        _, stiffness, damping = self.play
        Minv = self.plant.fork_Minv
        A, inputs = self.gap_system(v)                  # the fork's rows are the gap's, uncoupled
        # the shaft: m'' = (drive - beta m' - T_c) / J with m' = e_dot + delta_dot; e'' = m'' - delta''
        A[5, 3] = A[5, 5]
        if side:
            # T_c = k_c e + c_c e_dot: on the fork's steer (+), on the shaft (-)
            A[2:4, 4] += Minv[:, 1] * stiffness
            A[2:4, 5] += Minv[:, 1] * damping
            A[5, 4] -= stiffness / self.J
            A[5, 5] -= damping / self.J
        A[5] -= A[3]                                     # e'' = m'' - delta''
        inputs[5] -= inputs[3]
        return A, inputs

    def rk4_substep(self, y, v, h, drive, t0, t1):
        """One classical Runge-Kutta substep (``Plant._rk4``) of the two-body steer
        (``Plant._split_derivative``, the plant module's equations: fork and motor shaft coupled
        through the play) for one bike in plain floats, inputs held: each stage's operations in
        numpy's order, but numpy's 2x2 products (``qd @ C1.T`` ...) round otherwise than
        ``a * b + c * d`` (OpenBLAS fuses a multiply-add) on some outputs: the same RK4 to the last
        bits (``tests/physics/test_plant.py`` bounds the difference by the integrator's own error).
        The derivative is evaluated in the stages' loop (a function of it called four times cost a
        fifth of the substep), the weighted sum of the four kept as it goes (the same additions in
        the same order as ``k1 + 2 k2 + 2 k3 + k4``)."""
        (half_width, stiffness, damping, c00, c01, c10, c11, g00, g01, g10, g11, k00, k01, k10, k11,
         i00, i01, i10, i11, beta, J) = self.constants
        low = -half_width
        vv = v * v
        lean = t0 + 0.0                                  # the lean torque plus the coupling's 0.0 on the lean
        y0, y1, y2, y3, y4, y5 = y
        q0, q1, p0, p1, m, md = y                        # the first stage's point
        for stage, ahead in ((1, 0.5 * h), (2, 0.5 * h), (3, h), (4, None)):
            # the derivative at the stage's point: its rates p0, p1, md are the point's own; the dead
            # zone dz(gap, b) (gap - b above b, gap + b below -b, else 0.0: the array form's clip),
            # the coupling through it, the fork's forces and accelerations, the shaft's
            gap = m - q1
            excess = gap - (half_width if gap > half_width else low if gap < low else gap)
            coupling = stiffness * excess + (damping * (md - p1) if excess != 0.0 else 0.0)
            f0 = lean - v * (p0 * c00 + p1 * c01) - (q0 * g00 + q1 * g01) - vv * (q0 * k00 + q1 * k01)
            f1 = t1 + coupling - v * (p0 * c10 + p1 * c11) - (q0 * g10 + q1 * g11) - vv * (q0 * k10 + q1 * k11)
            r0, r1, u = f0 * i00 + f1 * i01, f0 * i10 + f1 * i11, (drive - beta * md - coupling) / J
            if ahead is None:                            # the fourth: weight 1, added at the end
                break
            if stage == 1:
                s0, s1, s2, s3, s4, s5 = p0, p1, r0, r1, md, u
            else:                                        # one statement each: no tuple built
                s0 = s0 + 2.0 * p0
                s1 = s1 + 2.0 * p1
                s2 = s2 + 2.0 * r0
                s3 = s3 + 2.0 * r1
                s4 = s4 + 2.0 * md
                s5 = s5 + 2.0 * u
            # the next stage's point: y + ahead k (each rate read before it is replaced)
            q0 = y0 + ahead * p0
            q1 = y1 + ahead * p1
            p0 = y2 + ahead * r0
            p1 = y3 + ahead * r1
            m = y4 + ahead * md
            md = y5 + ahead * u
        b = h / 6.0
        return (y0 + b * (s0 + p0), y1 + b * (s1 + p1), y2 + b * (s2 + r0), y3 + b * (s3 + r1),
                y4 + b * (s4 + md), y5 + b * (s5 + u))
