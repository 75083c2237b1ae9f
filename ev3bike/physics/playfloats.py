"""Steer play in plain floats: the simulated bike's steps of the two-body steer.

:class:`ev3bike.physics.plant.Plant` holds the physics (its module docstring's equations: fork and
motor shaft coupled through the play, a stiff damped contact where the teeth touch) and numpy's
steps of it (the lab's, batched); its ``step_floats`` steps one bike in Python floats, and where
the bike has steer play it hands the mechanics to :class:`PlayFloats` (made by ``Plant.play_floats``
when first asked for, so a bike without play never imports this module):

* the classical Runge-Kutta substep of the piecewise derivative itself (:meth:`PlayFloats.rk4_substep`),
  each stage's operations in numpy's order;
* in one contact mode, where RK4's four stages stay in it, the same RK4 as one map
  (:func:`play_mode_map`, :meth:`PlayFloats.mode_substep`): half the operations;
* in a run of substeps with the inputs held, two in the gap at once (:func:`play_gap_map`,
  :meth:`PlayFloats.run`): there fork and shaft are two smooth linear systems.
"""
import numpy as np


def play_derivative_floats(play, matrices, beta, J):
    """``Plant._split_derivative`` for one bike in plain floats, as a function of the six
    mechanical states, the speed ``v`` and ``vv = v * v``, the motor's drive torque and the two
    disturbance torques, returning the six derivatives: fork and motor shaft coupled through the
    play (:mod:`ev3bike.physics.plant`'s equations). ``play``: ``(half_width, stiffness, damping)``;
    ``matrices``: C1, g K0, K2 and the fork's M^-1, row by row (16 floats); the constants bound
    once, where the method read them on each of a substep's four calls."""
    half_width, stiffness, damping = play
    c00, c01, c10, c11, g00, g01, g10, g11, k00, k01, k10, k11, i00, i01, i10, i11 = matrices
    low = -half_width

    def derivative(q0, q1, qd0, qd1, m, md, v, vv, drive, t0, t1):
        gap = m - q1
        # the dead zone dz(gap, b): gap - b above b, gap + b below -b, else 0.0 (the array form's clip)
        excess = gap - (half_width if gap > half_width else low if gap < low else gap)
        coupling = stiffness * excess + (damping * (md - qd1) if excess != 0.0 else 0.0)
        f0 = t0 + 0.0 - v * (qd0 * c00 + qd1 * c01) - (q0 * g00 + q1 * g01) - vv * (q0 * k00 + q1 * k01)
        f1 = t1 + coupling - v * (qd0 * c10 + qd1 * c11) - (q0 * g10 + q1 * g11) - vv * (q0 * k10 + q1 * k11)
        return qd0, qd1, f0 * i00 + f1 * i01, f0 * i10 + f1 * i11, md, (drive - beta * md - coupling) / J
    return derivative


#: a stage's gap closer than this (rad) to the play's edge takes the piecewise RK4 (the check below
#: computes the stages' gaps otherwise than the derivative does: rounding must not decide a mode)
MODE_EDGE_MARGIN_RAD = 1e-9
#: speeds and substeps whose contact-mode maps a plant keeps (the drive's steady speed, the kickstand's
#: standstill: a ramp's speeds, each met once, take the piecewise RK4 and are not kept)
MODE_MAPS_KEPT = 64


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


def play_gap_map(A, inputs, h):
    """:func:`play_mode_map` for the gap alone, in the plant's own coordinates ``y = [theta, delta,
    theta_dot, delta_dot, m, m']``, where fork and shaft are two systems (no coupling): the fork's
    four rows on ``[theta, delta, theta_dot, delta_dot, T_theta, T_delta]`` (24 floats), the
    shaft's ``m+ = m + a m' + b drive``, ``m'+ = c m' + d drive`` (a, b, c, d), then the gap's
    ``e'' = m'' - delta''`` at RK4's first and second stage points on ``[theta, delta, theta_dot,
    delta_dot, m', drive, T_theta, T_delta]`` (2 x 8): 60 floats. ``A``, ``inputs``: the gap's
    ``y' = A y + inputs [drive, T_theta, T_delta]``; the entries left out are zero, to the bit."""
    P, Q = _rk4_linear(A, h)
    QB = Q @ inputs
    assert not (P[:4, 4:].any() or P[4:, :4].any() or QB[:4, 0].any() or QB[4:, 1:].any() or P[5, 4]) and P[4, 4] == 1.0
    fork = np.hstack([P[:4, :4], QB[:4, 1:]])
    R = np.concatenate([A[5] - A[3], inputs[5] - inputs[3]])              # e'' on [y, w]
    R2 = R + 0.5 * h * np.concatenate([R[:6] @ A, R[:6] @ inputs])       # at y + h/2 (A y + inputs w)
    assert R[4] == 0.0 and R2[4] == 0.0                                   # nothing depends on m in the gap
    rows = [np.concatenate([r[:4], r[5:]]) for r in (R, R2)]
    return tuple(np.concatenate([fork.ravel(), [P[4, 5], QB[4, 0], P[5, 5], QB[5, 0]]] + rows).tolist())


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


def play_contact_pair(A, inputs, h):
    """Two of :func:`play_mode_map`'s substeps of ``h`` in one contact mode at once: the same two RK4
    substeps composed (``z2 = P (P z + Q w) + Q w``, rounding aside), with the rows that check all
    eight stages stay in the mode. On ``[z, w]`` (:func:`play_mode_map`'s coordinates), 108 floats:
    ``z2``'s six rows; ``e''`` at the first substep's first and second stage points (as
    :func:`play_mode_map`'s); the first substep's ``e`` and ``e_dot`` (``z1``'s rows 4 and 5); ``e''``
    at the second substep's first and second stage points (the same rows after ``z1``)."""
    step, R, R2 = _mode_rows(A, inputs, h)
    # [z; w] -> [z1; w]: the substep with the inputs carried along
    carried = np.vstack([step, np.hstack([np.zeros((3, 6)), np.eye(3)])])
    return tuple(np.concatenate([(step @ carried).ravel(), R, R2, step[4], step[5], R @ carried, R2 @ carried]).tolist())


class PlayFloats(object):
    """The plain-float steps of a plant's steer play (the module docstring), with the contact modes'
    maps it has met, per speed and substep."""

    def __init__(self, plant):
        self.plant = plant
        self.play = plant.play.steer_play()             # (half-width rad, stiffness N m/rad, damping N m s/rad)
        self.half_width = float(self.play[0])
        self.beta, self.J = plant.beta, plant.J
        W = plant.whipple
        # C1, g K0, K2 and the fork's M^-1 row by row, as floats, for the derivative
        matrices = tuple(float(a) for m in (W.C1, plant.gravity * W.K0, W.K2, plant.fork_Minv) for a in np.ravel(m))
        self.derivative = play_derivative_floats(self.play, matrices, self.beta, self.J)
        # (speed, h) -> [gap, pushed +, pushed -] maps of play_mode_map (None until met), and the
        # (speed, h) met once (a second meeting computes them: a ramp's speeds come once each)
        self.mode_maps, self.mode_met = {}, set()
        self.gap_pairs = {}             # (speed, h) -> play_gap_map of 2 h (two substeps in the gap at once)
        # (speed, h) -> play_contact_pair (two substeps with the teeth touching, either side: the
        # coupling's matrix is the same on both, the edge's offset is e's)
        self.contact_pairs = {}

    def run(self, y, v, h, n, drive, t0, t1, limits):
        """``Plant.step_floats``' ``n`` substeps of ``h`` of the two-body steer, inputs held and no
        effect's hooks: two at once in the gap (one RK4 substep of ``2 h``, :func:`play_gap_map`,
        where its four stages stay in the gap by more than :data:`MODE_EDGE_MARGIN_RAD`: fork and
        shaft are then two smooth linear systems, whose RK4 error at 2 ms is a few 1e-9 of a step up to the
        drive's top speed, against 3e-5 for the contact's fast mode at 1 ms), else one by one (:meth:`mode_substep`).
        ``limits`` as ``Plant.step_floats``' (a pair that ends beyond one is stepped one by one);
        returns the new states and the substeps stepped."""
        pair = self.gap_pairs.get((v, h))
        contact = self.contact_pairs.get((v, h))
        if pair is None and (v, h) in self.mode_maps:   # a speed met again: its pairs too
            if len(self.gap_pairs) >= MODE_MAPS_KEPT:
                self.gap_pairs.clear()
                self.contact_pairs.clear()
            pair = self.gap_pairs[(v, h)] = play_gap_map(*self.gap_system(v), 2 * h)
            contact = self.contact_pairs[(v, h)] = play_contact_pair(*self.mode_system(v, 1), h)
        b = self.half_width
        edge = MODE_EDGE_MARGIN_RAD
        inner = b - edge
        H, a = 2 * h, h                                  # the pair's substep, and its half
        i = 0
        while i < n:
            if pair is not None and i + 1 < n:
                y0, y1, y2, y3, y4, y5 = y
                g = y4 - y1
                if g > b or g < -b:
                    new = self.step_contact_pair(contact, y, g, h, drive, t0, t1, limits)
                    if new is not None:
                        y = new
                        i += 2
                        continue
                if -inner < g < inner:
                    (f00, f01, f02, f03, f04, f05, f10, f11, f12, f13, f14, f15,
                     f20, f21, f22, f23, f24, f25, f30, f31, f32, f33, f34, f35, ma, mb, mc, md,
                     p0, p1, p2, p3, p5, p6, p7, p8, s0, s1, s2, s3, s5, s6, s7, s8) = pair
                    r = y5 - y3
                    g2 = g + a * r
                    g3 = g + a * (r + a * (p0 * y0 + p1 * y1 + p2 * y2 + p3 * y3 + p5 * y5 + p6 * drive + p7 * t0 + p8 * t1))
                    g4 = g + H * (r + a * (s0 * y0 + s1 * y1 + s2 * y2 + s3 * y3 + s5 * y5 + s6 * drive + s7 * t0 + s8 * t1))
                    if -inner < g2 < inner and -inner < g3 < inner and -inner < g4 < inner:
                        new = (f00 * y0 + f01 * y1 + f02 * y2 + f03 * y3 + f04 * t0 + f05 * t1,
                               f10 * y0 + f11 * y1 + f12 * y2 + f13 * y3 + f14 * t0 + f15 * t1,
                               f20 * y0 + f21 * y1 + f22 * y2 + f23 * y3 + f24 * t0 + f25 * t1,
                               f30 * y0 + f31 * y1 + f32 * y2 + f33 * y3 + f34 * t0 + f35 * t1,
                               y4 + ma * y5 + mb * drive, mc * y5 + md * drive)
                        if limits is None or not (abs(new[0]) >= limits[1]
                                                  or (limits[0] is not None and abs(new[1]) > limits[0])):
                            y = new
                            i += 2
                            continue
            y = self.mode_substep(y, v, h, drive, t0, t1)
            i += 1
            if limits is not None and (abs(y[0]) >= limits[1] or (limits[0] is not None and abs(y[1]) > limits[0])):
                break
        return y, i

    def step_contact_pair(self, c, y, g, h, drive, t0, t1, limits):
        """:meth:`run`'s two substeps with the teeth touching (``g``: the gap, past the edge), by
        :func:`play_contact_pair` ``c``, where all eight RK4 stages stay in the state's contact
        mode by more than :data:`MODE_EDGE_MARGIN_RAD` (and the first substep ends in it): the two
        substeps of :meth:`mode_substep`, rounding aside: the new states, or None (a stage across
        the edge, or beyond the run's limits: those substeps go one by one)."""
        y0, y1, y2, y3, y4, y5 = y
        b = self.half_width
        edge, offset = (MODE_EDGE_MARGIN_RAD, b) if g > b else (-MODE_EDGE_MARGIN_RAD, -b)
        e = g - offset
        r = y5 - y3
        (a0, a1, a2, a3, a4, a5, a6, a7, a8, b0, b1, b2, b3, b4, b5, b6, b7, b8,
         c0, c1, c2, c3, c4, c5, c6, c7, c8, d0, d1, d2, d3, d4, d5, d6, d7, d8,
         e0, e1, e2, e3, e4, e5, e6, e7, e8, f0, f1, f2, f3, f4, f5, f6, f7, f8,
         p0, p1, p2, p3, p4, p5, p6, p7, p8, s0, s1, s2, s3, s4, s5, s6, s7, s8,
         k0, k1, k2, k3, k4, k5, k6, k7, k8, l0, l1, l2, l3, l4, l5, l6, l7, l8,
         u0, u1, u2, u3, u4, u5, u6, u7, u8, w0, w1, w2, w3, w4, w5, w6, w7, w8) = c
        a = 0.5 * h
        # the stages' e, first substep then second (ez, rz: the first's end): all beyond the edge, on its side
        stages = (e + a * r,
                  e + a * (r + a * (p0 * y0 + p1 * y1 + p2 * y2 + p3 * y3 + p4 * e + p5 * r + p6 * drive + p7 * t0 + p8 * t1)),
                  e + h * (r + a * (s0 * y0 + s1 * y1 + s2 * y2 + s3 * y3 + s4 * e + s5 * r + s6 * drive + s7 * t0 + s8 * t1)))
        ez = k0 * y0 + k1 * y1 + k2 * y2 + k3 * y3 + k4 * e + k5 * r + k6 * drive + k7 * t0 + k8 * t1
        rz = l0 * y0 + l1 * y1 + l2 * y2 + l3 * y3 + l4 * e + l5 * r + l6 * drive + l7 * t0 + l8 * t1
        stages += (ez, ez + a * rz,
                   ez + a * (rz + a * (u0 * y0 + u1 * y1 + u2 * y2 + u3 * y3 + u4 * e + u5 * r + u6 * drive + u7 * t0 + u8 * t1)),
                   ez + h * (rz + a * (w0 * y0 + w1 * y1 + w2 * y2 + w3 * y3 + w4 * e + w5 * r + w6 * drive + w7 * t0 + w8 * t1)))
        if not (min(stages) > edge if edge > 0.0 else max(stages) < edge):
            return None
        q1 = b0 * y0 + b1 * y1 + b2 * y2 + b3 * y3 + b4 * e + b5 * r + b6 * drive + b7 * t0 + b8 * t1
        qd1 = d0 * y0 + d1 * y1 + d2 * y2 + d3 * y3 + d4 * e + d5 * r + d6 * drive + d7 * t0 + d8 * t1
        new = (a0 * y0 + a1 * y1 + a2 * y2 + a3 * y3 + a4 * e + a5 * r + a6 * drive + a7 * t0 + a8 * t1, q1,
               c0 * y0 + c1 * y1 + c2 * y2 + c3 * y3 + c4 * e + c5 * r + c6 * drive + c7 * t0 + c8 * t1, qd1,
               (e0 * y0 + e1 * y1 + e2 * y2 + e3 * y3 + e4 * e + e5 * r + e6 * drive + e7 * t0 + e8 * t1) + offset + q1,
               (f0 * y0 + f1 * y1 + f2 * y2 + f3 * y3 + f4 * e + f5 * r + f6 * drive + f7 * t0 + f8 * t1) + qd1)
        if limits is not None and (abs(new[0]) >= limits[1] or (limits[0] is not None and abs(new[1]) > limits[0])):
            return None
        return new

    def gap_system(self, v):
        """``(A, inputs)`` of the two-body steer in the gap at speed ``v`` in the plant's coordinates
        (:func:`play_gap_map`): the fork alone under its torques, the shaft alone under the drive."""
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
        broken within the substep), and at a speed met for the first time, the piecewise RK4 itself."""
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
                return self.rk4_substep(y, v, h, drive, t0, t1)
            if len(self.mode_maps) >= MODE_MAPS_KEPT:
                self.mode_maps.clear()
            maps = self.mode_maps[key] = [None, None, None]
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
        (``Plant._split_derivative``, the plant module's equations) for one bike in plain floats,
        inputs held: each stage's operations in numpy's order, but numpy's 2x2 products
        (``qd @ C1.T`` ...) round otherwise than ``a * b + c * d`` (OpenBLAS fuses a multiply-add)
        on some outputs: the same RK4 to the last bits (``tests/physics/test_plant.py`` bounds the
        difference by the integrator's own error)."""
        f = self.derivative
        vv = v * v
        a = 0.5 * h
        y0, y1, y2, y3, y4, y5 = y
        d10, d11, d12, d13, d14, d15 = f(y0, y1, y2, y3, y4, y5, v, vv, drive, t0, t1)
        d20, d21, d22, d23, d24, d25 = f(y0 + a * d10, y1 + a * d11, y2 + a * d12, y3 + a * d13, y4 + a * d14,
                                         y5 + a * d15, v, vv, drive, t0, t1)
        d30, d31, d32, d33, d34, d35 = f(y0 + a * d20, y1 + a * d21, y2 + a * d22, y3 + a * d23, y4 + a * d24,
                                         y5 + a * d25, v, vv, drive, t0, t1)
        d40, d41, d42, d43, d44, d45 = f(y0 + h * d30, y1 + h * d31, y2 + h * d32, y3 + h * d33, y4 + h * d34,
                                         y5 + h * d35, v, vv, drive, t0, t1)
        b = h / 6.0
        return (y0 + b * (d10 + 2 * d20 + 2 * d30 + d40), y1 + b * (d11 + 2 * d21 + 2 * d31 + d41),
                y2 + b * (d12 + 2 * d22 + 2 * d32 + d42), y3 + b * (d13 + 2 * d23 + 2 * d33 + d43),
                y4 + b * (d14 + 2 * d24 + 2 * d34 + d44), y5 + b * (d15 + 2 * d25 + 2 * d35 + d45))
