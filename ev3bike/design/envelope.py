"""A design's closed loop on a plant that differs from its model, and its response to the sensors' noise.

Analytic counterparts of the simulated rides of ``benchmarks/control.py``, in
milliseconds per design, for searching designs before riding them:

- **the true plant**: the design's continuous ``A, B`` with the motor's torque per
  duty ``gain`` times the model's (``B -> gain B``, the ``gain`` effect) and the duty
  acting ``latency_s`` after the sensors are read (the brick's latency plus a hidden
  ``delay``), sampled by :func:`ev3bike.design.delay.delayed_zoh`;
- **the loop**: that plant closed by the law and predictor the brick runs with the
  design's own numbers, :func:`ev3bike.design.schedule.observer_loop` (the design's
  past-duty history and the plant's are padded to the longer one);
- **the actuator-gain band**: the gains ``g`` for which that loop is stable, by
  bisection on its largest ``|eig|`` (the bike is open-loop unstable, so too weak a
  motor loses the lean; too strong a one rings). It is ``margins.py``'s phase-crossover
  band read from the eigenvalues, and holds for any extra latency, where the
  frequency-domain margins hold only at the design's own;
- **the noise figures**: with white torque noise ``w`` (covariance ``W``, entering through
  the ZOH ``Gd``) and white sensor noise ``v`` (``V``, entering the predictor through
  ``L``), the loop ``z+ = M z + Bw [w; v]`` has the stationary covariance ``X`` of
  ``X = M X M' + Bw blkdiag(W, V) Bw'`` (discrete Lyapunov). From it the RMS of the
  duty ``u = c z`` and of its change per tick, the lean's RMS, and the share of ticks
  whose duty changes sign: for a stationary Gaussian sequence with lag-one
  correlation ``rho = E[u[k] u[k-1]] / E[u^2]``, ``P(u[k] u[k-1] < 0) = arccos(rho) / pi``
  (the orthant probability of a bivariate normal; B. Kedem, *Time Series Analysis by
  Higher Order Crossings*, 1994, eq. 1.7, the discrete form of Rice's formula).

The sign-change share is a proxy of the rides' figure: the brick rounds the duty to
whole percent, so a duty that wanders near zero writes zeros and changes sign less
often than the Gaussian formula says (docs/design.md, "Searching the weights", has
both side by side).
"""
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ev3bike.design.delay import delayed_zoh
from ev3bike.design.schedule import LAW_FIELDS, observer_loop, quantisation_covariance, shaping_of


def _pad(M, h):
    M = np.asarray(M, dtype=float)
    M = M.reshape(M.shape[0], -1) if M.ndim > 1 else M.reshape(1, -1)
    return np.hstack([M, np.zeros((M.shape[0], h - M.shape[1]))])


def true_plant(design, gain=1.0, latency_s=None):
    """``(Ad, Bd, Bd_prev)`` of the design's bike with actuator ``gain`` and ``latency_s`` (default the design's)."""
    latency = design.latency_s if latency_s is None else float(latency_s)
    B = np.asarray(design.B, dtype=float).reshape(-1, 1) * float(gain)
    return delayed_zoh(design.A, B, design.sample_time_s, latency)


def loop(design, gain=1.0, latency_s=None):
    """``(M, h)``: the 8+h square loop over ``[x; u[k-1..k-h]; xh]`` (``observer_loop``'s state order; with a
    duty filter, ``lqr_shaped``, 9+h: its state ``f`` last)."""
    return loop_on(design, true_plant(design, gain, latency_s))


def loop_on(design, plant):
    """:func:`loop` with the true plant ``(Ad, Bd, Bd_prev)`` given (a search that tries many laws on the
    same plants samples them once; the sampled plant is linear in ``B``, so ``gain`` scales ``Bd, Bd_prev``).
    A design with a ``KM`` (the blended formed ``K M`` of ``lqr_current_by_latency``) closes the loop with it."""
    Ad, Bd, Bp = plant
    K, Ku, Adh, Bdh, Bph, L = (getattr(design, f) for f in LAW_FIELDS)
    Ku = np.atleast_1d(np.asarray(Ku, dtype=float)).reshape(1, -1)
    Bph = np.asarray(Bph, dtype=float).reshape(4, -1)
    h = max(Bp.shape[1], Bph.shape[1])
    M = observer_loop((Ad, Bd, _pad(Bp, h)), (K, _pad(Ku, h), Adh, Bdh, _pad(Bph, h), L), design.C,
                      getattr(design, "M", None), shaping_of(design), KM=getattr(design, "KM", None))
    return M, h


def max_abs_eig(design, gain=1.0, latency_s=None):
    """The largest ``|eig|`` of :func:`loop` (< 1: stable)."""
    return float(np.max(np.abs(np.linalg.eigvals(loop(design, gain, latency_s)[0]))))


#: the actuator gains :func:`saturated_window` tries: a saturating duty acts like a weaker motor
#: (the describing function of a saturation is at most 1 and falls with the oscillation's amplitude)
WINDOW_GAINS = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)


def saturated_window(design, latency_s, gains=WINDOW_GAINS):
    """``(rho, gain)``: the smallest largest ``|eig|`` of :func:`loop` at ``latency_s`` over ``gains``, and where.

    With a long delay the loop at the nominal gain is unstable for every design tried
    (docs/design.md); the duty then grows until it saturates, and a saturating duty is a
    weaker actuator: its describing function ``N(a) <= 1`` falls as the oscillation's
    amplitude ``a`` grows (J.-J. E. Slotine and W. Li, *Applied Nonlinear Control*, 1991,
    sec. 5.3). If the loop is stable for some actuator gain below 1 (``rho < 1``), a
    growing oscillation reaches that gain and stops growing there: the saturated ride can
    hold. If it is unstable at every gain, nothing stops it. A necessary condition read
    from a linear model, not a proof that the ride stands.
    """
    rhos = [(max_abs_eig(design, g, latency_s), g) for g in gains]
    return min(rhos)


def _edge(stable, inside, outside, iterations=40):
    """Bisection between a stable ``inside`` and an unstable ``outside`` factor (geometric midpoints)."""
    for _ in range(iterations):
        mid = np.sqrt(inside * outside)
        if stable(mid):
            inside = mid
        else:
            outside = mid
    return inside


def gain_band(design, latency_s=None, low=0.1, high=5.0):
    """``(g_low, g_high)``: the band of actuator gains around 1 the loop is stable for at ``latency_s``.

    ``None`` for the whole band when the loop is unstable at gain 1; an end that is
    still stable at ``low`` or ``high`` is returned as that bound.
    """
    def stable(g):
        return max_abs_eig(design, g, latency_s) < 1.0

    if not stable(1.0):
        return None
    lo = low if stable(low) else _edge(stable, 1.0, low)
    hi = high if stable(high) else _edge(stable, 1.0, high)
    return lo, hi


def simulated_bike_noise(params):
    """``(W, V)``: the torque and sensor noise the simulated bike applies, as per-tick covariances.

    The thesis's Simulink noise (appendix-a.m), which the simulated bike reproduces
    (``ev3bike/sim/config.py``): the parameters' ``design.Qn`` (torque noise power held
    for a tick, ``power / Ts``) and ``design.Rn`` (``encoder_variance``, gyro power over
    its band), plus the rounding to whole degrees and degrees per second.
    """
    d = params.design
    return np.asarray(d.Qn, dtype=float), np.asarray(d.Rn, dtype=float) + quantisation_covariance(params.sensors)


@dataclass
class NoiseFigures:
    """The loop's stationary response to white torque and sensor noise (duty as a fraction)."""
    duty_rms: float
    duty_change_rms: float      # of u[k] - u[k-1]
    sign_change_share: float    # arccos(rho) / pi, rho the duty's lag-one correlation
    lean_rms_rad: float

    def describe(self):
        return ("duty RMS %.2f %%, change RMS %.2f %%, sign changes %.1f %% (Gaussian), lean RMS %.4f deg"
                % (100 * self.duty_rms, 100 * self.duty_change_rms, 100 * self.sign_change_share,
                   np.degrees(self.lean_rms_rad)))


def noise_figures(design, W, V, gain=1.0, latency_s=None, plant=None):
    """:class:`NoiseFigures` of the loop (module docstring); ``None`` when the loop is unstable.
    ``plant``: the true plant already sampled (:func:`loop_on`), instead of ``gain`` and ``latency_s``."""
    M, h = loop(design, gain, latency_s) if plant is None else loop_on(design, plant)
    if np.max(np.abs(np.linalg.eigvals(M))) >= 1.0:
        return None
    N = M.shape[0]
    xh = slice(4 + h, 8 + h)
    Bw = np.zeros((N, 4))
    Bw[:4, :2] = design.Gd
    Bw[xh, 2:] = design.L
    # lqr_current: this tick's sensor noise v is in this tick's duty, u = ... - K M v, and goes on from there;
    # lqr_shaped: in the command v (and the filter's state), the duty has df of it
    u_v = np.zeros(2)
    if getattr(design, "M", None) is not None:
        Ad, Bd, _ = true_plant(design, gain, latency_s) if plant is None else plant
        v_v = -(np.asarray(design.K, dtype=float).reshape(1, 4) @ design.M)[0]
        shaping = shaping_of(design)
        u_v = v_v
        if shaping is not None:
            u_v = shaping[2] * v_v
            Bw[-1, 2:] = v_v
        Bw[:4, 2:] = np.asarray(Bd, dtype=float).reshape(4, 1) @ u_v[None, :]
        Bw[4, 2:] = u_v
        Bw[xh, 2:] += np.asarray(design.Bd, dtype=float).reshape(4, 1) @ u_v[None, :]
    X = scipy.linalg.solve_discrete_lyapunov(M, Bw @ scipy.linalg.block_diag(W, V) @ Bw.T)
    u = M[4]                    # u[k] as a row over z[k]: the row that shifts it into u[k-1]
    e_prev = np.zeros(N)
    e_prev[4] = 1.0             # u[k-1]
    var_u = float(u @ X @ u + u_v @ V @ u_v)
    cov_1 = float(u @ X @ e_prev)
    rho = cov_1 / var_u
    return NoiseFigures(duty_rms=float(np.sqrt(var_u)), duty_change_rms=float(np.sqrt(max(0.0, 2 * (var_u - cov_1)))),
                        sign_change_share=float(np.arccos(np.clip(rho, -1.0, 1.0)) / np.pi),
                        lean_rms_rad=float(np.sqrt(X[0, 0])))
