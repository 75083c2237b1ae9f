"""Robustness of a design: gain, phase and delay margins of the loop broken at the duty.

The brick's controller is the Kalman predictor plus the law, a discrete system
from the measurement ``y`` to the commanded duty ``u_c``; its estimator and its
previous-duty term are fed the *commanded* duty (that is what the brick knows).
The loop is broken where the commanded duty becomes the motor's input ``u_p``,
which is where an actuator gain error (battery, motor constants) or an extra
delay acts. With the plant's latency included (``ev3bike.design.delay``):

    plant       x+  = Ad x + Bd u_p + Bd_prev q,   q = past applied duties,  y = C x
    controller  xh+ = (Ad - L C - Bd K) xh + (Bd_prev - Bd K_u) c + L y,
                c = past commanded duties,   u_c = -K xh - K_u . c

and the loop transfer function is ``Lz(z) = -u_c(z) / u_p(z)`` (closed by
``u_p = u_c``; return difference ``1 + Lz``). On the unit circle ``z = e^{j w Ts}``:

- gain margins: at each phase crossover (``Lz`` real and negative) the factor
  ``1 / |Lz|`` that brings the loop to the critical point. The bike is open-loop
  unstable, so the loop is stable for actuator gains in an interval
  ``(gain_low, gain_high)`` around 1; both ends are reported;
- phase margins: at each gain crossover ``w_i`` (``|Lz| = 1``) the phase lag
  ``phi_i = (180 deg + arg Lz) mod 360`` that puts that point on -1; the loop's
  phase margin is the smallest ``min(phi_i, 360 - phi_i)`` (a lag or a lead);
  with an open-loop unstable plant there are several crossovers and any of them
  can be the critical one;
- delay margin: an extra delay ``d`` multiplies ``Lz`` by ``e^{-j w d}`` (a pure
  lag), so the loop first goes unstable at ``d = min_i phi_i / w_i`` (seconds).

(K. J. Astrom & R. M. Murray, *Feedback Systems*, 2nd ed., sec. 10.3 "stability
margins"; for the discrete loop, Astrom & Wittenmark, *Computer-Controlled
Systems*, sec. 3.3.)
"""
from dataclasses import dataclass

import numpy as np


def loop_state_space(design, plant=None):
    """``(A, B, Cl, D)`` of ``Lz`` for one :class:`~ev3bike.design.schedule.SpeedDesign` (module docstring).

    State ``[x (4), q (h), xh (4), c (h)]``: ``q`` the past applied duties (the plant's),
    ``c`` the past commanded ones (the controller's); input ``u_p``; output ``-u_c``.
    ``plant = (Ad, Bd, Bd_prev)``: the bike's (another latency than the design's model, with the same number of
    past duties); default the design's own model.
    """
    Ad, Bd, L, C = design.Ad, design.Bd.reshape(4, 1), design.L, design.C
    Bp = np.asarray(design.Bd_prev, dtype=float).reshape(4, -1)
    h = Bp.shape[1]
    Pa, Pb, Pp = (Ad, Bd, Bp) if plant is None else (np.asarray(plant[0], dtype=float),
                                                     np.asarray(plant[1], dtype=float).reshape(4, 1),
                                                     np.asarray(plant[2], dtype=float).reshape(4, h))
    K = design.K.reshape(1, 4)
    Ku = np.asarray(design.K_u, dtype=float).reshape(1, h)
    # lqr_current: u_c = -K (xh + M (y - C xh)) - K_u . c, so this tick's y = C x enters the duty directly
    KMC = K @ design.M @ C if getattr(design, "M", None) is not None else np.zeros((1, 4))
    N = 8 + 2 * h
    x, q, xh, c = slice(0, 4), slice(4, 4 + h), slice(4 + h, 8 + h), slice(8 + h, N)
    A = np.zeros((N, N))
    B = np.zeros((N, 1))
    A[x, x] = Pa
    A[x, q] = Pp
    B[x] = Pb
    B[4, 0] = 1.0
    for i in range(1, h):
        A[4 + i, 4 + i - 1] = 1.0
        A[8 + h + i, 8 + h + i - 1] = 1.0
    A[xh, x] = L @ C - Bd @ KMC
    A[xh, xh] = Ad - L @ C - Bd @ (K - KMC)
    A[xh, c] = Bp - Bd @ Ku
    A[8 + h, x] = -KMC[0]
    A[8 + h, xh] = -(K - KMC)[0]
    A[8 + h, c] = -Ku[0]
    Cl = np.zeros((1, N))
    Cl[0, x] = KMC[0]         # -u_c = (K - K M C) xh + K M C x + K_u . c
    Cl[0, xh] = (K - KMC)[0]
    Cl[0, c] = Ku[0]
    return A, B, Cl, np.zeros((1, 1))


def frequency_response(ss, omega, Ts):
    """``Lz(e^{j w Ts})`` at the angular frequencies ``omega`` (rad/s)."""
    A, B, Cl, D = ss
    n = A.shape[0]
    out = np.empty(len(omega), dtype=complex)
    for i, w in enumerate(omega):
        z = np.exp(1j * w * Ts)
        out[i] = (Cl @ np.linalg.solve(z * np.eye(n) - A, B) + D)[0, 0]
    return out


@dataclass
class Margins:
    """The margins at one speed. Gains are factors on the actuator; ``None`` = no crossing."""
    speed_mps: float
    gain_low: float            # largest crossing factor below 1 (the loop needs at least this gain)
    gain_high: float           # smallest crossing factor above 1
    phase_margin_deg: float    # smallest min(phi_i, 360 - phi_i) over the gain crossovers
    crossover_hz: float        # where that phase margin is read
    delay_margin_s: float      # smallest phi_i / w_i
    crossovers: list           # [(w_i rad/s, 180 + arg Lz in (-180, 180] deg)], as python-control reports them
    closed_loop_eig: np.ndarray  # of the observer-based loop with the latency

    @property
    def max_abs_eig(self):
        return float(np.max(np.abs(self.closed_loop_eig)))

    def describe(self):
        def g(v):
            return "none" if v is None else "%.3g" % v
        return ("%-5g m/s  actuator gain %s..%s  phase margin %5.1f deg at %5.2f Hz  delay margin %6.1f ms  "
                "max |eig| %.5f" % (self.speed_mps, g(self.gain_low), g(self.gain_high), self.phase_margin_deg,
                                    self.crossover_hz, 1000.0 * self.delay_margin_s, self.max_abs_eig))


def _refine(f, a, b, iterations=60):
    """Bisection of a sign change of ``f`` on ``[a, b]``."""
    fa = f(a)
    for _ in range(iterations):
        m = 0.5 * (a + b)
        fm = f(m)
        if (fm > 0) == (fa > 0):
            a, fa = m, fm
        else:
            b = m
    return 0.5 * (a + b)


def crossings(ss, Ts, points=4000):
    """Phase crossovers ``[(w, Lz)]`` (``Im Lz = 0``, ``Re Lz < 0``) and gain crossovers (``|Lz| = 1``)."""
    nyquist = np.pi / Ts
    omega = np.geomspace(1e-3, nyquist * (1 - 1e-9), points)
    H = frequency_response(ss, omega, Ts)

    def at(w):
        return frequency_response(ss, [w], Ts)[0]

    phase, gain = [], []
    for i in range(len(omega) - 1):
        if np.sign(H[i].imag) != np.sign(H[i + 1].imag):
            w = _refine(lambda v: at(v).imag, omega[i], omega[i + 1])
            h = at(w)
            if h.real < 0:
                phase.append((w, h))
        if (abs(H[i]) - 1) * (abs(H[i + 1]) - 1) < 0:
            w = _refine(lambda v: abs(at(v)) - 1.0, omega[i], omega[i + 1])
            gain.append((w, at(w)))
    # the ends, where Lz is real: w = 0 (z = 1; a slow real mode leaving through z = 1) and Nyquist
    for w in (0.0, nyquist):
        h = at(w)
        if h.real < 0 and abs(h.imag) < 1e-9 * max(1.0, abs(h)):
            phase.append((w, h))
    return phase, gain


def margins(design, ss=None, plant=None):
    """:class:`Margins` of one design (its latency is in its ``Ad, Bd, Bd_prev``); with ``plant = (Ad, Bd, Bd_prev)``
    of the loop closed on that bike (a tuned or latency-scheduled law at a latency not its model's)."""
    from ev3bike.design.schedule import observer_loop
    Ts = design.sample_time_s
    ss = ss or loop_state_space(design, plant)
    phase, gain = crossings(ss, Ts)
    factors = [1.0 / abs(h) for _, h in phase]
    low = [f for f in factors if f < 1.0]
    high = [f for f in factors if f > 1.0]
    crossovers, lags = [], []
    for w, h in gain:
        pm = (np.degrees(np.angle(h)) + 180.0 + 180.0) % 360.0 - 180.0    # in [-180, 180)
        crossovers.append((float(w), float(pm)))
        lags.append((pm % 360.0, w))                                     # lag to -1, in [0, 360)
    if lags:
        pm, wc = min(((min(lag, 360.0 - lag), w) for lag, w in lags), key=lambda t: t[0])
        dm = min(np.radians(lag) / w for lag, w in lags)
    else:
        pm, wc, dm = float("inf"), float("nan"), float("inf")
    law = (design.K, design.K_u, design.Ad, design.Bd, design.Bd_prev, design.L)
    plant = (design.Ad, design.Bd, design.Bd_prev) if plant is None else plant
    eig = np.linalg.eigvals(observer_loop(plant, law, design.C, getattr(design, "M", None)))
    return Margins(design.speed_mps, max(low) if low else None, min(high) if high else None,
                   float(pm), float(wc / (2 * np.pi)), float(dm), crossovers, eig)
