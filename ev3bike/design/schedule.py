"""The thesis's design at one speed, a gain schedule over speeds, and its stability check.

At each speed ``v`` (thesis ch. 3.1, Appendix A):

- ``K_lqr, S, E = lqr(A(v), B(v), Q, R)``            continuous LQR (for reference only);
- ``K, S_d, E_d = lqrd(A(v), B(v), Q, R, Ts)``       the gain the brick uses, ``u = -K x``;
- ``Ad, [Bd Gd] = c2d(ss(A, [B G], C, 0), Ts, 'zoh')``;
- ``L, P = kalman(sysd, Qn, Rn, 'delayed')``          the predictor the brick runs.

The bike's dynamics change a lot with speed (the lean-steer coupling grows with
``v`` and ``v^2``; the gain at 0.3 m/s is about twice the one at 0.531 m/s), so
one file holds the design at several speeds and the brick interpolates between
entries for the speed it measures (nearest entry outside the range).

Stability check. A file is refused unless, with the gains the brick would use,

- at every scheduled speed: ``max |eig(Ad - Bd K)| < 1`` (state feedback) and
  ``max |eig(Ad - L C)| < 1`` (predictor error); by the separation principle the
  observer-based loop's eigenvalues are the union of the two;
- half-way between neighbouring entries: the 8x8 loop of the true plant at the
  mid speed with the brick's linearly interpolated ``K, Ad, Bd, L``,

      [x; xh][k+1] = [[Ad, -Bd Ki], [Li C, Adi - Bdi Ki - Li C]] [x; xh][k],

  has ``max |eig| < 1``.
"""
from dataclasses import dataclass, field

import numpy as np

from ev3bike.design.delay import delayed_zoh, lqrd_delayed
from ev3bike.design.kalman import kalman_delayed, lqe
from ev3bike.design.lqr import lqr, lqrd
from ev3bike.design.shaping import filter_coefficients, lqr_shaped
from ev3bike.errors import ConfigError, UserError
from ev3bike.onboard.schedule import at_speed
from ev3bike.physics.statespace import MAX_SPEED_MPS


@dataclass
class DesignSettings:
    """The design's weights: Ts in s, Q (4x4), R (1x1), Qn (2x2 torque noise), Rn (2x2 sensor noise).

    Beyond the thesis: ``latency_s`` (sensor read -> duty write, in [0, Ts)) and
    ``duty_change_weight`` (per tick, on ``(u[k] - u[k-1])^2``) make the
    delay-augmented design (:mod:`ev3bike.design.delay`); both 0 is the thesis's.
    ``Rn`` is the covariance the design uses (quantisation included when asked).
    """
    sample_time_s: float
    Q: np.ndarray
    R: np.ndarray
    Qn: np.ndarray
    Rn: np.ndarray
    latency_s: float = 0.0
    duty_change_weight: float = 0.0
    current_estimate: bool = False     # the duty from x[k|k], this tick's readings in it (lqr_current)
    duty_filter: tuple = None          # (pole, zero, command_weight) of the duty filter (lqr_shaped, shaping.py)
    by_latency: bool = False           # sheets of lqr_current entries scheduled on the measured latency (--tune)

    @property
    def kind(self):
        """The gains file's ``controller.kind``: ``lqr`` (thesis), ``lqr_delay`` (the augmented state),
        ``lqr_current`` (that law on the current estimate), ``lqr_shaped`` (that with a duty filter,
        :mod:`ev3bike.design.shaping`) or ``lqr_current_by_latency`` (sheets of current-estimate entries, one per
        measured latency: ``ev3bike design --tune``, :mod:`ev3bike.design.tune`)."""
        if self.by_latency:
            return "lqr_current_by_latency"
        if self.duty_filter is not None:
            return "lqr_shaped"
        if self.current_estimate:
            return "lqr_current"
        return "lqr" if self.latency_s == 0.0 and self.duty_change_weight == 0.0 else "lqr_delay"

    @classmethod
    def from_params(cls, params, thesis=False, latency_s=None, current=False, tuned=False):
        """Read ``params.design`` (``ev3bike.physics`` DesignParams) and check shapes and signs.

        ``thesis``: the thesis's design only (no latency, no duty-change cost, the
        thesis's Q, R, Qn, Rn; ``design.new_design`` ignored). ``latency_s`` overrides the parameters' ``design.latency_s``.
        ``current``: the current-estimate law (``lqr_current``) with the weights of ``design.current_design``
        where it gives them (its ``duty_change_weight`` too), else the default design's.
        ``tuned``: the start of ``ev3bike design --tune`` (:mod:`ev3bike.design.tune`), the current estimate with
        ``design.tuned_design``'s weights over those, and its ``latency_s`` (the design's, not the brick's).
        """
        d = params.design
        ts = getattr(d, "sample_time_s", None)
        if ts is None:
            ts = getattr(d, "Ts")
        latency = float(getattr(d, "latency_s", 0.0)) if latency_s is None else float(latency_s)
        du = float(getattr(d, "duty_change_weight", 0.0))
        weights = {"Q": d.Q, "R": d.R, "Qn": d.Qn, "Rn": d.Rn}
        where = dict.fromkeys(weights, "design.")
        blocks = [] if thesis else [("new_design", getattr(d, "new_design", None))]
        current = current or tuned
        if current:
            blocks.append(("current_design", getattr(d, "current_design", None)))
            du = float((getattr(d, "current_design", None) or {}).get("duty_change_weight", du))
        if tuned:
            t = getattr(d, "tuned_design", None) or {}
            blocks.append(("tuned_design", t))
            du = float(t.get("duty_change_weight", du))
            latency = float(t.get("latency_s", latency)) if latency_s is None else latency
        for block, values in blocks:
            for key in weights:
                if values and key in values and values[key] is not weights[key]:
                    weights[key] = values[key]
                    where[key] = "design.%s." % block
        Rn = _matrix(weights["Rn"], (2, 2), where["Rn"] + "Rn")
        if thesis:
            latency, du = 0.0, 0.0
        elif getattr(d, "quantisation_noise", False):
            Rn = Rn + quantisation_covariance(params.sensors)
        settings = cls(float(ts), _matrix(weights["Q"], (4, 4), where["Q"] + "Q"),
                       _matrix(weights["R"], (1, 1), where["R"] + "R"),
                       _matrix(weights["Qn"], (2, 2), where["Qn"] + "Qn"), Rn, latency, du, bool(current))
        settings.check()
        return settings

    def check(self):
        if not (np.isfinite(self.sample_time_s) and self.sample_time_s > 0):
            raise ConfigError("design.sample_time_s", "must be a positive number of seconds, got %r"
                              % self.sample_time_s)
        if self.current_estimate and not 0.0 <= self.latency_s < self.sample_time_s:
            raise ConfigError("design.latency_s", "the current estimate (lqr_current) takes a latency within the "
                              "tick, [0, %g s), got %r s" % (self.sample_time_s, self.latency_s))
        if self.duty_filter is not None:
            if not self.current_estimate:
                raise ConfigError("design.duty_filter", "filters the current estimate's duty (lqr_shaped): "
                                  "needs the current estimate")
            try:
                pole, zero, weight = self.duty_filter
                filter_coefficients(pole, zero)
            except (TypeError, ValueError) as exc:
                raise ConfigError("design.duty_filter", "must be [pole, zero, command_weight]: %s" % exc)
            if not (np.isfinite(weight) and weight >= 0):
                raise ConfigError("design.duty_filter", "command_weight must be a number >= 0, got %r" % weight)
        if not (np.isfinite(self.latency_s) and 0.0 <= self.latency_s < 10 * self.sample_time_s):
            raise ConfigError("design.latency_s", "%r s must be in [0, 10 sample_time_s = %g s)"
                              % (self.latency_s, 10 * self.sample_time_s))
        if not (np.isfinite(self.duty_change_weight) and self.duty_change_weight >= 0.0):
            raise ConfigError("design.duty_change_weight", "must be a number >= 0, got %r"
                              % self.duty_change_weight)
        for key, M, strict in (("Q", self.Q, False), ("R", self.R, True),
                               ("Qn", self.Qn, False), ("Rn", self.Rn, True)):
            if not np.all(np.isfinite(M)):
                raise ConfigError("design." + key, "must be finite")
            if not np.allclose(M, M.T, rtol=1e-12, atol=0.0):
                raise ConfigError("design." + key, "must be symmetric")
            lowest = np.linalg.eigvalsh(M).min()
            if lowest < 0 or (strict and lowest <= 0):
                raise ConfigError("design." + key, "must be positive %sdefinite (smallest eigenvalue %r)"
                                  % ("" if strict else "semi-", float(lowest)))


def quantisation_covariance(sensors):
    """``diag(q_enc^2, q_gyro^2) / 12``: the variance of rounding to the sensors' steps (rad^2, (rad/s)^2).

    A reading rounded to a step ``q`` carries an error uniform on ``[-q/2, q/2]``,
    variance ``q^2 / 12`` (Widrow & Kollar, *Quantization Noise*, 2008, ch. 4);
    the encoder reads whole degrees, the gyro whole deg/s (thesis 2.6).
    """
    q_enc = np.radians(float(sensors.encoder_resolution_deg))
    q_gyro = np.radians(float(sensors.gyro_resolution_dps))
    return np.diag([q_enc ** 2 / 12.0, q_gyro ** 2 / 12.0])


def _matrix(value, shape, key):
    try:
        M = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(key, "must be a %dx%d matrix of numbers" % shape)
    if M.shape == () and shape == (1, 1):
        M = M.reshape(1, 1)
    if M.shape == (shape[0],) and shape[0] == shape[1] and shape[0] > 1:
        M = np.diag(M)  # a diagonal written as a list
    if M.shape != shape:
        raise ConfigError(key, "must be %dx%d, got shape %s" % (shape + (M.shape,)))
    return M


@dataclass
class SpeedDesign:
    """Everything designed at one speed. Matrices are numpy arrays; shapes in the comments."""
    speed_mps: float
    sample_time_s: float
    A: np.ndarray          # 4x4 continuous plant
    B: np.ndarray          # 4x1
    G: np.ndarray          # 4x2 torque disturbances [T_theta, T_delta]
    C: np.ndarray          # 2x4, y = [delta, 0.985 theta_dot]
    K_lqr: np.ndarray      # 1x4 continuous LQR gain (reference; not for the brick)
    K: np.ndarray          # 1x4 lqrd gain, u = -K x
    S: np.ndarray          # 4x4 Riccati solution of the lqrd problem
    Ad: np.ndarray         # 4x4 ZOH
    Bd: np.ndarray         # 4x1 ZOH input column
    Gd: np.ndarray         # 4x2 ZOH disturbance columns
    L: np.ndarray          # 4x2 Kalman predictor gain
    P: np.ndarray          # 4x4 predicted error covariance
    L_ct: np.ndarray       # 4x2 continuous Kalman gain (reference)
    P_ct: np.ndarray       # 4x4
    open_loop_eig: np.ndarray        # eig(A), 1/s
    closed_loop_eig: np.ndarray      # eig(Ad - Bd K), discrete
    estimator_eig: np.ndarray        # eig(Ad - L C), discrete
    closed_loop_eig_lqr: np.ndarray  # eig(A - B K_lqr), 1/s
    latency_s: float = 0.0
    M: np.ndarray = None             # 4x2 filter gain of the current estimate, x[k|k] = x + M (y - C x) (lqr_current)
    K_u: np.ndarray = None           # (h,) gains on the past duties u[k-1..k-h], u = -K x - K_u . u_past (lqr_delay)
    Bd_prev: np.ndarray = None       # 4xh their columns in the plant, x+ = Ad x + Bd u + Bd_prev u_past
    K_f: float = None                # gain on the duty filter's state, v = -K x - K_u u[k-1] - K_f f (lqr_shaped)
    duty_filter: tuple = None        # (pole, cf, df): f+ = pole f + v, u = cf f + df v (lqr_shaped)

    @property
    def closed_loop_max_abs_eig(self):
        return float(np.max(np.abs(self.closed_loop_eig)))

    @property
    def estimator_max_abs_eig(self):
        return float(np.max(np.abs(self.estimator_eig)))

    @property
    def closed_loop_eig_ct(self):
        """Discrete closed-loop eigenvalues as continuous ones, ``s = log(z) / Ts`` (1/s)."""
        return np.log(self.closed_loop_eig.astype(complex)) / self.sample_time_s


def design_at(ss, settings, speed_mps):
    """The design for one state space ``ss`` (``.A .B .G .C``) at ``speed_mps``.

    ``settings.kind == "lqr"``: the thesis's lqrd + Kalman predictor. Otherwise
    the delay-augmented lqrd (:func:`ev3bike.design.delay.lqrd_delayed`) on
    ``z = [x; u_prev]``; the predictor's model is ``x[k+1] = Ad x + Bd u + Bd_prev u_prev``
    and its gain ``L`` that of the thesis's ``kalman`` on ``(Ad, Gd, C)``: ``u_prev``
    is known exactly, so the augmented filter's gain is ``[L; 0]`` and the
    torque noise enters as before. ``closed_loop_eig`` is then the augmented
    loop's (five eigenvalues, the latency included).
    """
    A = np.asarray(ss.A, dtype=float)
    B = np.asarray(ss.B, dtype=float).reshape(-1, 1)
    G = np.asarray(ss.G, dtype=float)
    C = np.asarray(ss.C, dtype=float)
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B)) and np.all(np.isfinite(G))):
        raise UserError("speed %g m/s: the model has non-finite matrices" % speed_mps)
    Ts = settings.sample_time_s
    try:
        K_lqr, _, E_lqr = lqr(A, B, settings.Q, settings.R)
        Ad, Bd, Gd, L, P = kalman_delayed(A, B, G, C, settings.Qn, settings.Rn, Ts)
        L_ct, P_ct, _ = lqe(A, G, C, settings.Qn, settings.Rn)
        if settings.kind == "lqr":
            K, S, _ = lqrd(A, B, settings.Q, settings.R, Ts)
            K_u, Bd_prev = np.zeros(1), np.zeros((4, 1))
            closed = np.linalg.eigvals(Ad - Bd @ K)
        elif settings.duty_filter is not None:
            Ks, S, closed = lqr_shaped(A, B, settings.Q, settings.R, Ts, settings.latency_s,
                                       settings.duty_change_weight, *settings.duty_filter)
            K, K_u, K_f = Ks[:, :4], Ks[0, 4:5].copy(), float(Ks[0, 5])
            Ad, Bd, Bd_prev = delayed_zoh(A, B, Ts, settings.latency_s)
        else:
            Kz, S, closed = lqrd_delayed(A, B, settings.Q, settings.R, Ts, settings.latency_s,
                                         settings.duty_change_weight)
            K, K_u = Kz[:, :4], Kz[0, 4:].copy()
            Ad, Bd, Bd_prev = delayed_zoh(A, B, Ts, settings.latency_s)
        # the current estimate's filter gain, P C' (C P C' + Rn)^-1: L = Ad M (the predictor's own form)
        M = P @ C.T @ np.linalg.inv(C @ P @ C.T + settings.Rn) if settings.current_estimate else None
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise UserError("speed %g m/s: no stabilising Riccati solution (%s); is the steer "
                        "motor in the model and are Q, R, Qn, Rn sensible?" % (speed_mps, exc))
    return SpeedDesign(
        speed_mps=float(speed_mps), sample_time_s=Ts, A=A, B=B, G=G, C=C,
        K_lqr=K_lqr, K=K, S=S, Ad=Ad, Bd=Bd, Gd=Gd, L=L, P=P, L_ct=L_ct, P_ct=P_ct,
        open_loop_eig=np.linalg.eigvals(A),
        closed_loop_eig=closed,
        estimator_eig=np.linalg.eigvals(Ad - L @ C),
        closed_loop_eig_lqr=E_lqr,
        latency_s=settings.latency_s, K_u=K_u, Bd_prev=Bd_prev, M=M,
        K_f=K_f if settings.duty_filter is not None else None,
        duty_filter=filter_coefficients(*settings.duty_filter[:2]) if settings.duty_filter is not None else None,
    )


@dataclass
class StabilityCheck:
    """One place where the check looked: ``kind`` is 'scheduled' (an entry's controller and predictor loops),
    'whole' (an entry's whole loop on the bike, a tuned law's check: ``ev3bike.design.tune.whole_loop_checks``)
    or 'between' (half-way, the whole loop with the interpolated numbers)."""
    speed_mps: float
    kind: str
    controller_max_abs_eig: float   # scheduled: the controller loop's |eig| (Ad - Bd K, over [x; u_prev]); else the whole loop
    estimator_max_abs_eig: float    # scheduled: |eig(Ad - L C)|; between: same as above
    note: str = ""
    latency_s: float = None         # whole/between of a latency-scheduled law: the measured latency (s) the bike and
                                    # the law's blend are at (None: the brick's design.latency_s)

    @property
    def max_abs_eig(self):
        return max(self.controller_max_abs_eig, self.estimator_max_abs_eig)

    @property
    def stable(self):
        return self.max_abs_eig < 1.0

    def describe(self):
        if self.kind == "scheduled":
            return ("speed %g m/s%s: max |eig(Ad - Bd K)| = %.6f, max |eig(Ad - L C)| = %.6f"
                    % (self.speed_mps, " (%s)" % self.note if self.note else "", self.controller_max_abs_eig,
                       self.estimator_max_abs_eig))
        at = ("the brick's latency" if self.latency_s is None
              else "a measured latency of %g ms, the law blended there" % (1000.0 * self.latency_s))
        if self.kind == "whole":
            return ("speed %g m/s: max |eig| of the whole loop (the bike at %s, the law, its predictor) = %.6f"
                    % (self.speed_mps, at, self.max_abs_eig))
        return ("speed %g m/s (%s, interpolated gains%s): max |eig| of the observer-based loop = %.6f"
                % (self.speed_mps, self.note, "" if self.latency_s is None else "; the bike at " + at,
                   self.max_abs_eig))


@dataclass
class Schedule:
    """A gain schedule: the designs sorted by speed, the settings, and the stability check.

    A latency-scheduled one (``settings.by_latency``, ``ev3bike design --tune``: :func:`ev3bike.design.tune.sheets_schedule`)
    has its designs sorted by (measured latency, speed), ``latencies`` the measured latency of each and ``sheets``
    ``[(latency s, what it is), ...]`` for the file's comments; its margins are each entry's on the bike at its
    sheet's latency."""
    params: object
    settings: DesignSettings
    designs: list
    checks: list = field(default_factory=list)
    latencies: list = None
    sheets: list = None

    @property
    def speeds(self):
        return [d.speed_mps for d in self.designs]

    @property
    def failures(self):
        return [c for c in self.checks if not c.stable]

    @property
    def stable(self):
        return not self.failures

    @property
    def margins(self):
        """:class:`ev3bike.design.margins.Margins` at every scheduled speed (computed once)."""
        if getattr(self, "_margins", None) is None:
            from ev3bike.design.margins import margins
            from ev3bike.design.envelope import true_plant     # here: envelope imports this module
            if self.latencies is None:
                self._margins = [margins(d) for d in self.designs]
            else:
                self._margins = [margins(d, plant=true_plant(d, latency_s=t))
                                 for d, t in zip(self.designs, self.latencies)]
        return self._margins


def parse_speeds(values, key="speeds"):
    """Check a list of speeds (m/s): finite, > 0, distinct; returns them sorted."""
    if values is None or len(values) == 0:
        raise ConfigError(key, "needs at least one speed")
    speeds = []
    for v in values:
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise ConfigError(key, "%r is not a number (speeds in m/s)" % (v,))
        if not np.isfinite(f) or f > MAX_SPEED_MPS:
            raise ConfigError(key, "%r is not a finite speed a bicycle rides at (0 < V <= %g m/s)" % (v, MAX_SPEED_MPS))
        if f <= 0:
            raise ConfigError(key, "%r m/s is not a positive speed (the schedule is for riding forwards)" % (v,))
        speeds.append(f)
    speeds.sort()
    for a, b in zip(speeds, speeds[1:]):
        if a == b:
            raise ConfigError(key, "%g m/s appears twice" % a)
    return speeds


def default_speeds(params):
    """The parameters file's ``design.speeds``, plus its ``design_speed`` if missing."""
    d = params.design
    speeds = list(getattr(d, "speeds", None) or [])
    design_speed = getattr(d, "design_speed", None)
    if design_speed is not None and float(design_speed) not in [float(s) for s in speeds]:
        speeds.append(design_speed)
    return parse_speeds(speeds, "design.speeds")


LAW_FIELDS = ("K", "K_u", "Ad", "Bd", "Bd_prev", "L")


def observer_loop(plant, law, C, M=None, shaping=None, KM=None):
    """The closed loop of the true plant with the brick's law and predictor (``M``: on the current estimate).

    ``plant = (Ad, Bd, Bd_prev)`` the true sampled plant (latency included, ``Bd_prev`` 4xh);
    ``law = (K, K_u, Ad, Bd, Bd_prev, L)`` what the brick runs. State
    ``[x; p_1..p_h; xh]`` with ``p_i = u[k-i]``:

        u     = -K xh - K_u . p
        x+    = Ad x + Bd u + Bd_prev p
        xh+   = Adh xh + Bdh u + Bph p + L (C x - C xh)
        p_1+  = u,   p_(i+1)+ = p_i

    For the thesis's law (``K_u = 0``, ``Bd_prev = 0``) the ``p`` row adds an
    eigenvalue 0 to the thesis's 8x8 loop. With ``M`` (``lqr_current``) the law is
    ``u = -K (xh + M (C x - C xh)) - K_u . p``: this tick's reading enters the duty.
    With ``shaping = (pole, cf, df, K_f)`` (``lqr_shaped``, :mod:`ev3bike.design.shaping`) that is the
    command ``v``, less ``K_f f``; the duty is ``u = cf f + df v`` and ``f+ = pole f + v``, the filter's
    state ``f`` last: ``[x; p; xh; f]``.
    ``KM`` (1x2) gives the duty's gain on this tick's readings, ``K M``, itself (``M`` then unused): a law whose
    formed constants are blended (``lqr_current_by_latency``), where the blend's ``K M`` is no product of the
    blended ``K`` and ``M``.
    """
    Ad, Bd, Bp = plant
    K, Ku, Adh, Bdh, Bph, L = law
    Ad, Adh, L, C = (np.asarray(m, dtype=float) for m in (Ad, Adh, L, C))
    Bp = np.asarray(Bp, dtype=float).reshape(4, -1)
    h = Bp.shape[1]
    Bph = np.asarray(Bph, dtype=float).reshape(4, h)
    Ku = np.asarray(Ku, dtype=float).reshape(1, h)
    K = np.asarray(K, dtype=float).reshape(1, 4)
    Bd, Bdh = (np.asarray(m, dtype=float).reshape(4, 1) for m in (Bd, Bdh))
    nf = 0 if shaping is None else 1
    N = 8 + h + nf
    if KM is not None:
        KMC = np.asarray(KM, dtype=float).reshape(1, 2) @ C
    else:
        KMC = K @ np.asarray(M, dtype=float) @ C if M is not None else np.zeros((1, 4))
    v_of = np.hstack([-KMC, -Ku, -(K - KMC), np.zeros((1, nf))])     # the law's command as a row over the state
    if shaping is None:
        u_of = v_of
    else:
        pole, cf, df, K_f = shaping
        v_of[0, -1] = -K_f
        u_of = df * v_of
        u_of[0, -1] += cf
    M = np.zeros((N, N))
    M[:4, :4] = Ad
    M[:4, 4:4 + h] = Bp
    M[:4] += Bd @ u_of
    M[4] = u_of[0]
    for i in range(1, h):
        M[4 + i, 4 + i - 1] = 1.0
    xh = slice(4 + h, 8 + h)
    M[xh, :4] = L @ C
    M[xh, 4:4 + h] = Bph
    M[xh, xh] = Adh - L @ C
    M[xh] += Bdh @ u_of
    if shaping is not None:
        M[-1] = v_of[0]
        M[-1, -1] += pole
    return M


def shaping_of(design):
    """``(pole, cf, df, K_f)`` of a design with a duty filter (``lqr_shaped``), else ``None``."""
    f = getattr(design, "duty_filter", None)
    return None if f is None else tuple(f) + (float(design.K_f),)


def check_stability(designs, plant_at):
    """Stability checks of a sorted list of designs; ``plant_at(v)`` gives the true ``(Ad, Bd, Bd_prev)`` at ``v``."""
    checks = [StabilityCheck(d.speed_mps, "scheduled", d.closed_loop_max_abs_eig, d.estimator_max_abs_eig)
              for d in designs]
    for lo, hi in zip(designs, designs[1:]):
        v = 0.5 * (lo.speed_mps + hi.speed_mps)
        law = at_speed([lo, hi], v, LAW_FIELDS)
        M = at_speed([lo, hi], v, ("M",))[0] if lo.M is not None else None
        shaping = None
        if lo.duty_filter is not None:       # the filter is the file's, the same at every speed; K_f interpolated
            shaping = tuple(lo.duty_filter) + (at_speed([lo, hi], v, ("K_f",))[0],)
        loop = observer_loop(plant_at(v), law, lo.C, M, shaping)
        m = float(np.max(np.abs(np.linalg.eigvals(loop))))
        checks.append(StabilityCheck(v, "between", m, m,
                                     "between %g and %g" % (lo.speed_mps, hi.speed_mps)))
    checks.sort(key=lambda c: c.speed_mps)
    return checks


def bike_plant(params, speed_mps, sample_time_s, latency_s, state_space=None):
    """The bike's true plant ``(Ad, Bd, Bd_prev)`` at ``speed_mps``: its state space (``state_space``, default the
    physics' :func:`ev3bike.physics.state_space`) sampled every ``sample_time_s`` with the duty acting ``latency_s``
    into the tick (:func:`ev3bike.design.delay.delayed_zoh`): what a stability check closes a law around."""
    if state_space is None:
        from ev3bike.physics import state_space
    ss = state_space(params, speed_mps)
    return delayed_zoh(ss.A, np.asarray(ss.B, dtype=float).reshape(-1, 1), sample_time_s, latency_s)


def design_schedule(params, speeds=None, state_space=None, settings=None, thesis=False):
    """The design at every speed (default :func:`default_speeds`) and its stability check.

    ``state_space(params, v)`` defaults to :func:`ev3bike.physics.state_space`;
    ``settings`` to :meth:`DesignSettings.from_params` (``thesis``: the thesis's
    design, without latency or duty-change cost).
    Raises :class:`UserError` when a design cannot be computed; an unstable
    result is *returned* (see ``Schedule.failures``): refusing is the writer's job.
    """
    if state_space is None:
        from ev3bike.physics import state_space
    if settings is None:
        settings = DesignSettings.from_params(params, thesis=thesis)
    speeds = default_speeds(params) if speeds is None else parse_speeds(speeds)
    designs = [design_at(state_space(params, v), settings, v) for v in speeds]

    def plant_at(v):
        return bike_plant(params, v, settings.sample_time_s, settings.latency_s, state_space)

    return Schedule(params, settings, designs, check_stability(designs, plant_at))


def require_stable(schedule):
    """Raise :class:`UserError` naming the first failing speed and its max |eig|."""
    bad = schedule.failures
    if bad:
        more = "" if len(bad) == 1 else " (and %d more place(s))" % (len(bad) - 1)
        raise UserError("the design does not stabilise the model at %s%s; "
                        "change Q/R or the speeds, or pass --force to write it anyway"
                        % (bad[0].describe(), more))
