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

from ev3bike.design.kalman import c2d_zoh, kalman_delayed, lqe
from ev3bike.design.lqr import lqr, lqrd
from ev3bike.errors import ConfigError, UserError
from ev3bike.physics.statespace import MAX_SPEED_MPS


@dataclass
class DesignSettings:
    """The design's weights: Ts in s, Q (4x4), R (1x1), Qn (2x2 torque noise), Rn (2x2 sensor noise)."""
    sample_time_s: float
    Q: np.ndarray
    R: np.ndarray
    Qn: np.ndarray
    Rn: np.ndarray

    @classmethod
    def from_params(cls, params):
        """Read ``params.design`` (``ev3bike.physics`` DesignParams) and check shapes and signs."""
        d = params.design
        ts = getattr(d, "sample_time_s", None)
        if ts is None:
            ts = getattr(d, "Ts")
        settings = cls(float(ts), _matrix(d.Q, (4, 4), "design.Q"), _matrix(d.R, (1, 1), "design.R"),
                       _matrix(d.Qn, (2, 2), "design.Qn"), _matrix(d.Rn, (2, 2), "design.Rn"))
        settings.check()
        return settings

    def check(self):
        if not (np.isfinite(self.sample_time_s) and self.sample_time_s > 0):
            raise ConfigError("design.sample_time_s", "must be a positive number of seconds, got %r"
                              % self.sample_time_s)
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
    """The thesis's design for one state space ``ss`` (``.A .B .G .C``) at ``speed_mps``."""
    A = np.asarray(ss.A, dtype=float)
    B = np.asarray(ss.B, dtype=float).reshape(-1, 1)
    G = np.asarray(ss.G, dtype=float)
    C = np.asarray(ss.C, dtype=float)
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B)) and np.all(np.isfinite(G))):
        raise UserError("speed %g m/s: the model has non-finite matrices" % speed_mps)
    Ts = settings.sample_time_s
    try:
        K_lqr, _, E_lqr = lqr(A, B, settings.Q, settings.R)
        K, S, _ = lqrd(A, B, settings.Q, settings.R, Ts)
        Ad, Bd, Gd, L, P = kalman_delayed(A, B, G, C, settings.Qn, settings.Rn, Ts)
        L_ct, P_ct, _ = lqe(A, G, C, settings.Qn, settings.Rn)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise UserError("speed %g m/s: no stabilising Riccati solution (%s); is the steer "
                        "motor in the model and are Q, R, Qn, Rn sensible?" % (speed_mps, exc))
    return SpeedDesign(
        speed_mps=float(speed_mps), sample_time_s=Ts, A=A, B=B, G=G, C=C,
        K_lqr=K_lqr, K=K, S=S, Ad=Ad, Bd=Bd, Gd=Gd, L=L, P=P, L_ct=L_ct, P_ct=P_ct,
        open_loop_eig=np.linalg.eigvals(A),
        closed_loop_eig=np.linalg.eigvals(Ad - Bd @ K),
        estimator_eig=np.linalg.eigvals(Ad - L @ C),
        closed_loop_eig_lqr=E_lqr,
    )


@dataclass
class StabilityCheck:
    """One place where the check looked: ``kind`` is 'scheduled' or 'between'."""
    speed_mps: float
    kind: str
    controller_max_abs_eig: float   # scheduled: |eig(Ad - Bd K)|; between: the 8x8 loop
    estimator_max_abs_eig: float    # scheduled: |eig(Ad - L C)|; between: same as above
    note: str = ""

    @property
    def max_abs_eig(self):
        return max(self.controller_max_abs_eig, self.estimator_max_abs_eig)

    @property
    def stable(self):
        return self.max_abs_eig < 1.0

    def describe(self):
        if self.kind == "scheduled":
            return ("speed %g m/s: max |eig(Ad - Bd K)| = %.6f, max |eig(Ad - L C)| = %.6f"
                    % (self.speed_mps, self.controller_max_abs_eig, self.estimator_max_abs_eig))
        return ("speed %g m/s (%s, interpolated gains): max |eig| of the observer-based loop = %.6f"
                % (self.speed_mps, self.note, self.max_abs_eig))


@dataclass
class Schedule:
    """A gain schedule: the designs sorted by speed, the settings, and the stability check."""
    params: object
    settings: DesignSettings
    designs: list
    checks: list = field(default_factory=list)

    @property
    def speeds(self):
        return [d.speed_mps for d in self.designs]

    @property
    def failures(self):
        return [c for c in self.checks if not c.stable]

    @property
    def stable(self):
        return not self.failures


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


def _interpolate(a, b, w):
    return (1.0 - w) * a + w * b


def check_stability(designs, plant_at):
    """Stability checks of a sorted list of designs; ``plant_at(v)`` gives ``(Ad, Bd)`` at ``v``."""
    checks = [StabilityCheck(d.speed_mps, "scheduled", d.closed_loop_max_abs_eig, d.estimator_max_abs_eig)
              for d in designs]
    for lo, hi in zip(designs, designs[1:]):
        v = 0.5 * (lo.speed_mps + hi.speed_mps)
        Ad, Bd = plant_at(v)
        w = 0.5
        K = _interpolate(lo.K, hi.K, w)
        Adi = _interpolate(lo.Ad, hi.Ad, w)
        Bdi = _interpolate(lo.Bd, hi.Bd, w)
        Li = _interpolate(lo.L, hi.L, w)
        C = lo.C
        loop = np.block([[Ad, -Bd @ K], [Li @ C, Adi - Bdi @ K - Li @ C]])
        m = float(np.max(np.abs(np.linalg.eigvals(loop))))
        checks.append(StabilityCheck(v, "between", m, m,
                                     "between %g and %g" % (lo.speed_mps, hi.speed_mps)))
    checks.sort(key=lambda c: c.speed_mps)
    return checks


def design_schedule(params, speeds=None, state_space=None):
    """The design at every speed (default :func:`default_speeds`) and its stability check.

    ``state_space(params, v)`` defaults to :func:`ev3bike.physics.state_space`.
    Raises :class:`UserError` when a design cannot be computed; an unstable
    result is *returned* (see ``Schedule.failures``): refusing is the writer's job.
    """
    if state_space is None:
        from ev3bike.physics import state_space
    settings = DesignSettings.from_params(params)
    speeds = default_speeds(params) if speeds is None else parse_speeds(speeds)
    designs = [design_at(state_space(params, v), settings, v) for v in speeds]

    def plant_at(v):
        ss = state_space(params, v)
        return c2d_zoh(ss.A, np.asarray(ss.B, dtype=float).reshape(-1, 1), settings.sample_time_s)

    return Schedule(params, settings, designs, check_stability(designs, plant_at))


def require_stable(schedule):
    """Raise :class:`UserError` naming the first failing speed and its max |eig|."""
    bad = schedule.failures
    if bad:
        more = "" if len(bad) == 1 else " (and %d more place(s))" % (len(bad) - 1)
        raise UserError("the design does not stabilise the model at %s%s; "
                        "change Q/R or the speeds, or pass --force to write it anyway"
                        % (bad[0].describe(), more))
