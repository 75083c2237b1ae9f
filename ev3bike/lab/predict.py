"""k-step-ahead prediction from a Kalman-estimated state, for a lab model on a log.

Why not a free-run simulation: the bike is open-loop unstable (poles near +9
and +3 1/s at 0.53 m/s), so a simulation started from the logged initial state
diverges within a second whatever the model; its fit measures the divergence,
not the model (Raol et al. 9.10; MATLAB ``compare`` with a finite horizon).

Method (MATLAB ``compare(data, sys, k)``, ``pe``):

1. The model's plant at its frozen speed, discretised under zero-order hold at
   the log's sample time ``Ts`` (thesis eq. 2.5; :mod:`ev3bike.physics.statespace`)::

       x[k+1] = Ad x[k] + Bd u_eff[k] + Bd_prev u_eff[k-1] + Gd T_fric[k],   y[k] = C x[k]

   ``u_eff`` is the logged duty through the model's duty-path effects (their
   tick-level forms), ``Gd T_fric[k]`` the friction of torque effects over the tick
   (:func:`friction_step`: integrated over substeps short against the friction's own
   time constant, and averaged over the state's uncertainty).
   The log's steer latency ``tau`` (:func:`logged_latency_s`: the duty of tick k
   reaches the motor ``tau`` after the tick's readings, ``u_eff[k-1]`` drives
   until then) is a known delay of every model, in the exact delayed zero-order
   hold (Astrom & Wittenmark, *Computer-Controlled Systems*, sec. 2.3, eq. 2.12;
   :func:`ev3bike.design.delay.delayed_zoh`, the design's own): ``Bd = Gamma0``,
   ``Bd_prev = Gamma1``; without a latency ``Bd_prev`` is None and ``Bd`` the
   plain hold's.
2. A steady-state Kalman filter on that plant (process noise ``Qn`` on the two
   torques through ``Gd``, measurement noise ``Rn`` or the sensors' quantisation
   noise, whichever is larger) gives ``x[k|k]`` and the one-step innovations
   ``y[k] - C x[k|k-1]``. Gyro readings are first corrected by the inverse of
   the model's gyro effects (bias, scale) and the calibration offset removed
   (the plant applies them to the reading ``gyro_gain * theta_dot``).
3. From every ``x[t|t]`` the model is run ``k`` steps with the measured
   inputs and no measurements, all starts at once (a batch), giving
   ``yhat(t + k | t)`` for each horizon; sensor effects map the predicted state
   to what the sensors would read.
4. An effect with no exact tick-level form (a :class:`PlayEffect`: the steer
   play) makes the k-step runs step the simulator's own
   :class:`ev3bike.physics.plant.Plant` in batch over all start ticks, so the
   candidate is the same physics as the simulated bike. Its six states (lean,
   fork, motor shaft) come from an extended Kalman filter over that two-body
   plant (:mod:`ev3bike.lab.playfilter`): the encoder alone cannot say where
   the fork is inside the play.

The filter is linear and time-invariant, so it runs as four first-order complex
recursions in the modal coordinates of ``Ad - Kp C`` (``scipy.signal.lfilter``),
which keeps a fit of one parameter on a 10-minute log to a few seconds.
"""
import math
import warnings

import numpy as np
from scipy.signal import lfilter

from ev3bike.design.delay import delayed_zoh
from ev3bike.design.kalman import c2d_zoh, kalman_predictor
from ev3bike.design.schedule import quantisation_covariance
from ev3bike.logs import gyro_offset_rps
from ev3bike.lab.playfilter import PlayFilter, run_together
from ev3bike.physics.effects import late_duty
from ev3bike.physics.effectbase import DutyEffect, GyroEffect, PlayEffect, SpeedEffect, TorqueEffect, of_stage
from ev3bike.physics.params import params_key
from ev3bike.physics.plant import Plant as PhysicsPlant
from ev3bike.physics.statespace import speed_polynomial

HORIZONS = (1, 5, 10, 25)
CHANNELS = ("steer", "gyro")


class LinearPredictor(object):
    """The discrete plant and the Kalman filter of a model at a sample time.

    The discretisation and the filter are the design's own (thesis Appendix A,
    :func:`ev3bike.design.kalman.kalman_delayed`): ``c2d(ss(A, [B G], C, 0), Ts, 'zoh')``
    and the steady-state predictor; here with ``Rn`` raised to the sensors'
    quantisation noise where that is larger, and a tiny process noise on every
    state (1e-12) so that the Riccati equation stays well posed for any model.

    ``latency_s`` (0 <= latency < dt): the duty acts that long into the tick (the log's,
    :func:`logged_latency_s`); the duty's input is then split in two, ``Bd`` on ``u[k]`` and
    ``Bd_prev`` on ``u[k-1]`` (:func:`ev3bike.design.delay.delayed_zoh`; module docstring). The
    filter's gains do not depend on the input, so they are the same at any latency.
    """

    def __init__(self, model, dt, latency_s=0.0):
        p = model.params
        poly = speed_polynomial(p)
        speed = model_speed_mps(model)
        self.speed = speed
        A = poly.A(speed)
        self.C = poly.C
        self.gyro_gain = float(p.sensors.gyro_gain)
        s = p.sensors
        # the sensors' rounding, the design's (one copy: replay.sensor_share uses it too)
        enc_q, gyro_q = np.diag(quantisation_covariance(s))
        Rn = np.array(p.design.Rn, dtype=float)
        R = np.diag([max(Rn[0, 0], enc_q), max(Rn[1, 1], gyro_q + s.gyro_variance)])
        Qn = np.array(p.design.Qn, dtype=float)
        self.R, self.Qn = R, Qn
        # the noise input augmented with the identity (1e-12 on each state):
        # [Gd I] blkdiag(Qn, 1e-12 I) [Gd I]' = Gd Qn Gd' + 1e-12 I
        n, m = A.shape[0], Qn.shape[0]
        self.Ad, BG = c2d_zoh(A, np.hstack([poly.B, poly.G]), dt)
        self.Bd = BG[:, 0]
        self.Gd = BG[:, 1:]
        self.latency_s = float(latency_s)
        self.Bd_prev = None
        if self.latency_s > 0:
            _, gamma0, gamma1 = delayed_zoh(A, poly.B, dt, self.latency_s)
            self.Bd, self.Bd_prev = gamma0[:, 0], gamma1[:, 0]
        Gd_aug = np.hstack([self.Gd, np.eye(n)])
        Qn_aug = np.zeros((m + n, m + n))
        Qn_aug[:m, :m] = Qn
        Qn_aug[m:, m:] = 1e-12 * np.eye(n)
        self.Kp, P, self.Lf, Z = kalman_predictor(self.Ad, Gd_aug, self.C, Qn_aug, R)
        self.S = self.C @ P @ self.C.T + R     # innovation covariance
        # for the friction of torque effects (friction_step): the continuous plant, and the state's
        # uncertainty x[k|k] (Z) then j ticks run ahead without measurements (Ad^j Z Ad^j' + the noise)
        self.A, self.B_steer, self.G_steer = A, poly.B[:, 0], poly.G[:, 1]
        self._covariances = [Z]
        self._noise_cov = Gd_aug @ Qn_aug @ Gd_aug.T
        self._substep_maps = {}
        # x[k|k] = x[k|k-1] + Lf nu[k];  x[k+1|k] = Ad x[k|k] + Bd u[k] (+ Kp = Ad Lf)

    def rate_sd(self, j):
        """The standard deviation (rad/s) of the steer rate of ``x[k+j|k]`` by the filter's own covariance:
        ``j = 0`` the estimate ``x[k|k]``, ``j`` ticks run ahead from it without measurements."""
        covs = self._covariances
        while len(covs) <= j:
            covs.append(self.Ad @ covs[-1] @ self.Ad.T + self._noise_cov)
        return math.sqrt(max(covs[j][3, 3], 0.0))

    def substep_map(self, h):
        """``(Ah, Bh, Gh)``: the plant under zero-order hold over ``h`` seconds, duty and steer-torque columns."""
        key = round(h, 12)
        if key not in self._substep_maps:
            Ah, BG = c2d_zoh(self.A, np.column_stack([self.B_steer, self.G_steer]), h)
            self._substep_maps[key] = (Ah, BG[:, 0], BG[:, 1])
        return self._substep_maps[key]


def rows_times(X, M):
    """``X @ M.T`` for a tall ``X`` (n, k) and a small ``M``, each row times ``M.T``.

    One BLAS call: for (6 000, 6) x (6, 6) it takes 0.11 ms against einsum's own loop's 0.52 ms
    (0.49 against 4.3 ms for 60 000 rows; numpy 2.4, one BLAS thread, 2026-12-20), and the 10-minute
    diagnosis makes ~54 000 such products. On a machine far busier than its cores a multi-threaded
    BLAS can be slower than that: ``OPENBLAS_NUM_THREADS=1`` (as the tests and benchmarks set it).
    The two differ in rounding (1e-15), and the lab's verdicts must not hang on it
    (tests/lab/test_hidden_effects.py::test_two_effect_verdicts_do_not_hang_on_rounding)."""
    return X @ M.T


def _lti_run(F, Bw, w, x0):
    """``x[k+1] = F x[k] + Bw w[k]``, ``x[0] = x0``: all k, by modal lfilter.

    ``F`` is real, so its complex modes come in conjugate pairs whose responses are conjugate: each pair
    is filtered once and its two columns of ``x`` are twice the real part of one (``2 Re(z v)``), and a
    real mode is filtered in real arithmetic; then ``x`` is one real product of the modes' columns
    ``[z of the real modes, Re z, Im z of each pair]`` (half the complex recursions of filtering every
    mode, the same sum to rounding)."""
    lam, V = np.linalg.eig(F)
    Vi = np.linalg.inv(V)
    s = rows_times(w, Vi @ Bw)                # (N, n) complex drive of each mode
    z0 = Vi @ x0
    cols, rows = [], []
    for i, l in enumerate(lam):
        if l.imag < 0.0:
            continue                          # the conjugate of the mode before it (LAPACK geev: a pair is
                                              # consecutive, the positive imaginary part first)
        if l.imag == 0.0:
            zi, _ = lfilter([0.0, 1.0], [1.0, -l.real], s[:, i].real, zi=[z0[i].real])
            cols.append(zi)
            rows.append(V[:, i].real)
        else:
            zi, _ = lfilter([0.0, 1.0], [1.0, -l], s[:, i], zi=[z0[i]])
            cols += [zi.real, zi.imag]
            rows += [2.0 * V[:, i].real, -2.0 * V[:, i].imag]
    return rows_times(np.column_stack(cols), np.column_stack(rows))


def logged_latency_s(log):
    """The steer latency the log records (``steer_latency_us``: when each tick's duty was written, from
    the tick's start; -1 where none was), the median over the free-riding ticks, s; 0 without the column.

    A known delay of every model on that log, not an effect to find: the brick's write takes 1.3-3.5 ms
    and the simulated bike's default is 2 ms. Without it the nominal model of a nominal ride at 2 ms was
    "unexplained" (p 1e-50: the lab fitted the latency as a delay of 0.00218 +- 0.00006 s, but a delay that
    small takes only 10 % off the held-out error, under the 15 % bar). The ``delay`` effect then stands
    for a delay beyond the logged one. Kept under a tick (the brick writes within its tick)."""
    if "steer_latency_us" not in log.columns:
        return 0.0
    v = np.asarray(log["steer_latency_us"], dtype=float)
    ok = log.free_mask() & (v >= 0)
    if not np.any(ok):
        return 0.0
    return float(min(max(np.median(v[ok]) * 1e-6, 0.0), 0.999 * log.dt_s))


class Prepared(object):
    """A log's signals as a model sees them (after its duty and gyro effects).

    ``u_eff`` the duty through the model's duty-path effects; ``u_prev`` the same a tick earlier
    (``u_eff[k-1]``, 0 before the log), which drives the plant for the log's latency into each tick
    (``plant.Bd_prev``, :class:`LinearPredictor`); None without a latency."""

    def __init__(self, log, model, plant):
        self.dt = log.dt_s
        self.t = log.t_s
        self.n = len(log)
        battery = log.battery_v
        u = log.u
        for e in of_stage(model.effects, DutyEffect):
            u = e.duty_sequence(u, self.dt, battery)
        self.mechanics = None
        for e in of_stage(model.effects, PlayEffect):
            if e.steer_play is not None:
                self.mechanics = e
        self.u_eff = u
        self.latency_s = plant.latency_s
        self.u_prev = None if plant.Bd_prev is None else np.r_[0.0, u[:-1]]
        self.steer_measured = log.steer_rad
        self.speed = plant.speed
        r = log.gyro_raw_rps
        gyro_effects = of_stage(model.effects, GyroEffect)
        corr = r
        for e in reversed(gyro_effects):
            corr = e.gyro_correct(corr, self.t)
        self.gyro_offset = gyro_offset_rps(log, corr)
        self.gyro_effects = gyro_effects
        self.y = np.column_stack([log.steer_rad, corr - self.gyro_offset])
        self.segments = log.segments()
        self.torque_effects = of_stage(model.effects, TorqueEffect)
        self.physics = None
        if self.mechanics is not None:
            # no exact tick-level form: the k-step runs step the simulator's own plant
            self.physics = physics_plant(model.params, [self.mechanics] + self.torque_effects)
        self.state6 = None      # the play filter's s[k|k] (N, 6), for a model with steer play


class Prediction(object):
    """Predictions of one model on one log.

    ``yhat[k]`` (N, 2) is the k-step-ahead prediction of the raw readings
    ``[steer rad, gyro rad/s]`` made at tick ``t - k``; NaN where there is none.
    ``yhat[1]`` is the one-step prediction, so ``y - yhat[1]`` are the innovations.
    ``lean[k]`` (N,) the model's k-step prediction of its lean angle (rad; no sensor reads it).
    ``y`` (N, 2) the measured readings (gyro: calibration offset removed).
    """

    def __init__(self, model, log, horizons, y, yhat, xfilt, starts, prepared, plant, lean=None):
        self.model = model
        self.lean = lean
        self.log = log
        self.horizons = tuple(horizons)
        self.y = y
        self.yhat = yhat
        self.xfilt = xfilt
        self.starts = starts
        self.prepared = prepared
        self.plant = plant

    def error(self, k):
        """``y - yhat[k]``: the k-step prediction errors (N, 2), NaN where there is no prediction."""
        return self.y - self.yhat[k]

    @property
    def innovations(self):
        return self.error(1)


#: Gauss-Hermite nodes of the friction's mean over the steer rate's uncertainty (:func:`mean_friction`)
FRICTION_NODES = 24
#: the mean friction's table: rates up to this (rad/s, beyond any steer's) plus eight standard deviations
#: either side, in steps of an eighth of the standard deviation or of the friction's own width, whichever
#: is larger (the mean is smooth on the larger of the two scales; a tiny standard deviation alone would
#: make the table huge)
FRICTION_TABLE_RATE = 20.0
#: the tables kept (:func:`mean_friction`) take at most this many bytes: a fit makes one per candidate
#: value and horizon (~33 kB each at 0.08 rad/s), and a table costs ~1 ms to make again
FRICTION_TABLE_BYTES = 16e6
#: a substep of the friction's integration at most this share of its time constant (friction_step)
FRICTION_SUBSTEP_SHARE = 0.5


def friction_stiffness_nms(torque_effects):
    """The steepest slope (N m s/rad) of the torque effects' friction against the steer rate, read off
    their ``friction_nm`` over rates 1e-5..10 rad/s: what sets the friction's own time constant."""
    rates = np.logspace(-5, 1, 61)
    T = sum(np.abs(np.asarray(e.friction_nm(rates), dtype=float)) for e in torque_effects)
    return float(np.max(np.abs(np.diff(np.r_[0.0, T]) / np.diff(np.r_[0.0, rates]))))


class MeanFriction(object):
    """``T(r)`` (N m, an array of rates in rad/s): the torque effects' steer torque averaged over a steer
    rate of mean ``r`` and standard deviation ``rate_sd``, ``E[T(r + rate_sd z)]``, ``z`` standard normal
    (:func:`mean_friction`).

    ``rate_sd <= 0``: the effects' own friction (``friction_nm``). Else by Gauss-Hermite quadrature on an
    even grid, interpolated linearly (np.interp's search is half a fit's time here) from each point's value
    and the slope to the next."""

    def __init__(self, torque_effects, rate_sd):
        self.effects = list(torque_effects)
        self.table = None
        if rate_sd <= 0.0:
            return
        stiffness = friction_stiffness_nms(self.effects)
        # the friction's own width: its largest torque over its steepest slope (Coulomb's eps)
        peak = float(sum(np.abs(np.asarray(e.friction_nm(10.0), dtype=float)) for e in self.effects))
        width = peak / stiffness if stiffness > 0 else rate_sd
        step = max(rate_sd, width) / 8.0
        z, w = np.polynomial.hermite_e.hermegauss(FRICTION_NODES)
        reach = FRICTION_TABLE_RATE + 8.0 * rate_sd
        grid = np.linspace(-reach, reach, 2 * int(math.ceil(reach / step)) + 1)
        T = np.zeros_like(grid)
        for zi, wi in zip(z, w / np.sum(w)):
            for e in self.effects:
                T -= wi * np.asarray(e.friction_nm(grid + zi * rate_sd), dtype=float)
        self.start, self.per_step, self.table = grid[0], 1.0 / (grid[1] - grid[0]), T
        self.slopes = np.diff(T)            # per grid step

    def __call__(self, r):
        if self.table is None:
            return -sum(np.asarray(e.friction_nm(r), dtype=float) for e in self.effects)
        last = len(self.slopes) - 1
        f = (r - self.start) * self.per_step
        np.clip(f, 0.0, last + 1.0, out=f)
        i = f.astype(np.intp)
        np.minimum(i, last, out=i)
        f -= i
        return self.table[i] + self.slopes[i] * f


_MEAN_FRICTION = {}


def mean_friction(torque_effects, rate_sd):
    """The :class:`MeanFriction` of ``torque_effects`` at the steer rate's standard deviation ``rate_sd``
    (rad/s), cached per effects and standard deviation.

    Why the mean: the rate the friction is a function of is the filter's estimate, uncertain by about the
    friction's own width (0.08 rad/s at x[k|k] on the lab's 0.1-duty rides against Coulomb's 0.05).
    The prediction that minimises the squared error is the mean of the friction over the state, not
    the friction at the mean state; the latter flips the whole friction with the sign of an estimate
    that is often of the wrong sign, and the friction fitted with it comes out low (errors in
    variables, regression dilution: Carroll et al., *Measurement Error in Nonlinear Models*, 2006,
    ch. 4, regression calibration)."""
    key = (tuple((e.name, tuple(sorted(e.values.items()))) for e in torque_effects), round(max(rate_sd, 0.0), 12))
    if key not in _MEAN_FRICTION:
        if sum(2 * m.table.nbytes for m in _MEAN_FRICTION.values() if m.table is not None) > FRICTION_TABLE_BYTES:
            _MEAN_FRICTION.clear()
        _MEAN_FRICTION[key] = MeanFriction(torque_effects, rate_sd)
    return _MEAN_FRICTION[key]


def friction_step(prep, plant, X, u, u_prev, rate_sd):
    """The friction's share (N, 4) of one tick's step from the states ``X`` with the duties ``u``
    (``u_prev`` the tick before's, for the log's latency; None without one): the tick integrated with the
    friction over substeps, less the same tick without it (``Ad X + Bd u + Bd_prev u_prev``).

    Why substeps: Coulomb's tanh is a damping of ``T / eps`` below its width, 0.12 N m s/rad at
    0.006 N m, which stops the steer in ``eps / (T Minv_dd)`` = 2.9 ms; held over a 10-ms tick at the
    tick's first rate it overshoots the stop three times over, and the fit lowers the friction to make up
    for it. A substep is at most ``FRICTION_SUBSTEP_SHARE`` of that time, the duty and the friction held
    over it (the plant's zero-order hold at the substep, :meth:`LinearPredictor.substep_map`); the friction
    is averaged over the steer rate's uncertainty ``rate_sd`` (rad/s; :func:`mean_friction`,
    :meth:`LinearPredictor.rate_sd`).
    """
    effects = prep.torque_effects
    lin = rows_times(X, plant.Ad) + u[:, None] * plant.Bd
    if u_prev is not None:
        lin += u_prev[:, None] * plant.Bd_prev
    stiff = friction_stiffness_nms(effects) * abs(plant.G_steer[3])
    h_max = prep.dt if stiff <= 0 else min(prep.dt, FRICTION_SUBSTEP_SHARE / stiff)
    torque = mean_friction(effects, rate_sd)
    late = prep.latency_s if u_prev is not None else 0.0
    # the substeps on [x; duty; friction] stacked by rows, one matrix product each (a product of (N, 4)
    # by (4, 4) and two broadcast sums over rows of four cost ~4 times as much on 60 000 rows)
    z, z_next = np.empty((6, len(X))), np.empty((6, len(X)))
    z[:4] = X.T
    for length, duty in ((late, u_prev), (prep.dt - late, u)):
        if length <= 0.0:
            continue
        n = max(1, int(math.ceil(length / h_max - 1e-9)))
        Ah, Bh, Gh = plant.substep_map(length / n)
        M = np.column_stack([Ah, Bh, Gh])
        z[4] = z_next[4] = duty
        for _ in range(n):
            z[5] = torque(z[3])
            np.matmul(M, z, out=z_next[:4])
            z, z_next = z_next, z
    return z[:4].T - lin


#: passes of the filter's friction (estimate_states) at most, and the RMS change of the estimated steer
#: rate under which they stop, as a share of the estimate's standard deviation. Plain passes converge
#: geometrically but slowly where the friction is strong (by 0.55 a pass at 0.006 N m on the 10-minute
#: benchmark ride, 0.77 at 0.015, 0.80 at 0.03: over 30 passes there), so each pass is mixed with the
#: ``FRICTION_MIX`` before it (:func:`fixed_point`): 5 passes at 0.004-0.006 N m, 7 at 0.01-0.015, 8 at 0.02-0.03
#: on that ride (``python benchmarks/lab_friction_passes.py``, session 11).
FRICTION_PASSES = 30
FRICTION_PASS_TOL = 0.01
FRICTION_MIX = 3


class FrictionNotConverged(RuntimeWarning):
    """The filter's friction passes stopped at ``FRICTION_PASSES`` short of their fixed point."""


def fixed_point(G, x, tol, passes=FRICTION_PASSES, mix=FRICTION_MIX):
    """``(x, residual, passes)``: ``x = G(x)`` by Anderson acceleration (Walker & Ni, "Anderson acceleration
    for fixed-point iterations", SIAM J. Numer. Anal. 49, 2011, type II with ``mix`` differences): each
    next point is ``G(x_k) - dG gamma``, ``gamma`` the least-squares fit of the residual ``f_k = G(x_k) - x_k``
    by the differences ``dF`` of the last residuals. It stops once the steer rate's residual (column 3, RMS)
    is under ``tol`` and returns that ``G(x_k)``; after ``passes`` (at least 1) without it, the last one, its
    residual above ``tol`` (the caller says so)."""
    if passes < 1:
        raise ValueError("fixed_point: passes %r: at least one pass is the first G(x)" % (passes,))
    gs, fs = [], []
    k = 0
    while True:
        k += 1
        g = G(x)
        f = g - x
        r = math.sqrt(np.mean(f[:, 3] ** 2))
        if r < tol or k >= passes:
            return g, r, k
        gs, fs = (gs + [g])[-(mix + 1):], (fs + [f])[-(mix + 1):]
        if len(fs) == 1:
            x = g
            continue
        dF = [b - a for a, b in zip(fs[:-1], fs[1:])]
        # the least squares by its normal equations (``mix`` unknowns; lstsq on the tall matrix costs ~4x)
        H = np.array([[np.vdot(p, q) for q in dF] for p in dF])
        gamma = np.linalg.lstsq(H, np.array([np.vdot(p, f) for p in dF]), rcond=None)[0]
        x = g - sum(c * (b - a) for c, a, b in zip(gamma, gs[:-1], gs[1:]))


def estimate_states(prep, plant, needed=None):
    """``x[k|k]`` for every tick of every segment (NaN outside the segments).

    ``needed``: for a model with steer play, the ticks whose state is wanted (the
    filter then runs over each run of them after ``PLAY_LEAD_TICKS`` of lead-in only).

    The filter is linear, so its state is the sum of the responses to the
    measurements (cached on the plant: the same for every duty-path candidate),
    to the input and to the friction torque.
    """
    N = prep.n
    if prep.physics is not None:
        return _estimate_play_states(prep, plant, needed)
    xf = np.full((N, 4), np.nan)
    F = plant.Ad - plant.Kp @ plant.C
    cache = plant.__dict__.setdefault("_ycache", {})
    for a, b in prep.segments:
        y = prep.y[a:b]
        key = (a, b, hash(y.tobytes()))
        if key not in cache:
            x0 = np.array([0.0, y[0, 0], 0.0, 0.0])
            cache[key] = _lti_run(F, plant.Kp, y, x0)
        xy = cache[key]
        if prep.u_prev is None:
            xu = _lti_run(F, plant.Bd[:, None], prep.u_eff[a:b, None], np.zeros(4))
        else:       # the duty of the tick before drives the plant for the latency into the tick
            xu = _lti_run(F, np.column_stack([plant.Bd, plant.Bd_prev]),
                          np.column_stack([prep.u_eff[a:b], prep.u_prev[a:b]]), np.zeros(4))
        xp = xy + xu                                           # x[k|k-1]
        xs = xp + rows_times(y - rows_times(xp, plant.C), plant.Lf)      # x[k|k]
        if prep.torque_effects:
            # the friction of tick k drives x[k+1|k] from x[k|k], which depends on it: the filter's recursion
            # is the fixed point of these passes (one pass, the friction at the friction-free estimate, fitted
            # a Coulomb friction 0.00527 N m where the fixed point fits 0.00576, both without the mean over
            # the rate's uncertainty, on the lab's 0.006-N m ride: docs/lab.md)
            base = xs
            up = None if prep.u_prev is None else prep.u_prev[a:b]
            sd = plant.rate_sd(0)

            tol = FRICTION_PASS_TOL * sd

            def filtered(x):        # used up by fixed_point within this block: no late binding to guard
                d = _lti_run(F, np.eye(4), friction_step(prep, plant, x, prep.u_eff[a:b], up, sd), np.zeros(4))
                return base + d - rows_times(rows_times(d, plant.C), plant.Lf)
            xs, residual, passes = fixed_point(filtered, xs, tol, FRICTION_PASSES, FRICTION_MIX)
            if residual >= tol:
                warnings.warn(FrictionNotConverged(
                    "the filter's friction (%s) did not converge on ticks %d-%d: after %d passes the steer rate "
                    "still moves by %.3g of its standard deviation (RMS; the passes stop under %g)"
                    % (", ".join("%s %s" % (e.name, e.values) for e in prep.torque_effects), a, b, passes,
                       residual / sd, FRICTION_PASS_TOL)))
        xf[a:b] = xs
    return xf


#: The play filter runs over windows of ``PLAY_CHUNK_TICKS`` reported ticks, each started
#: ``PLAY_LEAD_TICKS`` earlier (where the segment allows) and all stepped at once: 3 s after its
#: start a run near the bike's play has forgotten where it started (tests/lab/test_playfilter.py;
#: at 0.06 rad windows of 250 or 500 ticks move 2-step steer predictions by 0.001 rad at most), one
#: in a much wider gap has not (0.3 rad: up to 0.25 rad, 6 s of lead-in as well; docs/lab.md).
PLAY_CHUNK_TICKS = 500
PLAY_LEAD_TICKS = 300
#: Capped plant starts (``predict(plant_starts=...)``) come in blocks of this length (s).
PLANT_BLOCK_S = 5.0


def _play_windows(segments, needed, chunk=PLAY_CHUNK_TICKS, lead=PLAY_LEAD_TICKS):
    """``(run_start, report_start, report_end)``: the ranges reported (all of every segment, or
    each run of ``needed`` ticks) cut into chunks, each with its lead-in inside the segment."""
    out = []
    needed = None if needed is None else np.unique(needed)
    for a, b in segments:
        if needed is None:
            runs = [(a, b)]
        else:
            ticks = needed[(needed >= a) & (needed < b)]
            if not len(ticks):
                continue
            breaks = np.nonzero(np.diff(ticks) > 1)[0]
            firsts = np.concatenate([[ticks[0]], ticks[breaks + 1]]).tolist()
            lasts = np.concatenate([ticks[breaks], [ticks[-1]]]).tolist()
            runs = [(f, l + 1) for f, l in zip(firsts, lasts)]
        for f, l in runs:
            for r in range(f, l, chunk):
                out.append((max(a, r - lead), r, min(l, r + chunk)))
    return out


def _estimate_play_states(prep, plant, needed=None):
    """``s[k|k]`` of the two-body steer by :class:`ev3bike.lab.playfilter.PlayFilter`; the fork's four returned."""
    job = _play_job(prep, plant, needed)
    if job is None:
        return _play_states_done(prep, None, None)
    (est,) = run_together([job[1]])
    return _play_states_done(prep, job[0], est)


def _play_job(prep, plant, needed):
    """``(windows, (filter, y, tau, s0, P0, friction))``: the play filter's runs over ``prep`` (one per
    window of :func:`_play_windows`), or None when no tick is wanted."""
    P = prep.physics
    cache = P.__dict__.setdefault("_play_filters", {})
    key = (round(prep.speed, 9), prep.dt)
    if key not in cache:
        cache[key] = PlayFilter(P, prep.speed, prep.dt, plant.Qn, plant.R, plant.gyro_gain)
    pf = cache[key]
    # the play path's filter takes the friction at its estimate (not the mean over its uncertainty: docs/lab.md)
    friction = mean_friction(prep.torque_effects, 0.0) if prep.torque_effects else None
    windows = _play_windows(prep.segments, needed)
    if not windows:
        return None
    T = max(e - r for r, _, e in windows)
    # pad every run to the longest (the padding's outputs are dropped)
    idx = np.array([np.minimum(np.arange(r, r + T), e - 1) for r, _, e in windows])
    y = prep.y[idx]
    tau = play_torque_nm(prep)[idx]
    s0, P0 = pf.initial(prep.y[idx[:, 0], 0], plant.R[0, 0])
    return windows, (pf, y, tau, s0, P0, friction)


def play_torque_nm(prep):
    """The motor torque (N m) the play filter holds over each tick of ``prep``: ``k u_eff``, with the log's
    steer latency the late duty's tick average (effects.late_duty), not the switch inside the tick that
    the k-step runs make (:func:`_run_ahead_physics`): the filter's maps are per substep, input held."""
    u = prep.u_eff
    if prep.u_prev is not None:
        u = late_duty(u, prep.u_prev, prep.latency_s / prep.dt)
    return prep.physics.k * u


def _play_states_done(prep, windows, est):
    """Keep the play filter's six states of each window's reported ticks on ``prep``; the four of the fork."""
    s6 = np.full((prep.n, 6), np.nan)
    for w, (r, f, e) in enumerate(windows or ()):
        s6[f:e] = est[w, f - r:e - r]
    prep.state6 = s6
    return s6[:, :4].copy()


_PLANTS = {}


def model_speed_mps(model):
    """The speed the model's lateral dynamics are frozen at (its speed effect's, if it has one)."""
    speed = model.speed_mps
    for e in of_stage(model.effects, SpeedEffect):
        speed = float(e.frozen_speed(speed))
    return speed


def plant_for(model, dt, latency_s=0.0):
    """The discrete plant and filter of ``model`` with the steer latency ``latency_s``, cached by the
    parameters' content, the speed and the latency (a cache keyed by ``id()`` could hand a new
    parameters object the plant of a freed one)."""
    speed = model_speed_mps(model)
    key = (params_key(model.params), round(speed, 9), dt, float(latency_s))
    if key not in _PLANTS:
        if len(_PLANTS) > 64:
            _PLANTS.clear()
        _PLANTS[key] = LinearPredictor(model, dt, latency_s)
    return _PLANTS[key]


def log_plant(log, model):
    """:func:`plant_for` ``model`` at the log's sample time and logged steer latency."""
    return plant_for(model, log.dt_s, logged_latency_s(log))


def physics_plant(params, effects):
    """The simulator's plant (:class:`ev3bike.physics.plant.Plant`) with ``effects`` (cached)."""
    key = (params_key(params), tuple((e.name, tuple(sorted(e.values.items()))) for e in effects))
    if key not in _PHYSICS:
        if len(_PHYSICS) > 64:
            _PHYSICS.clear()
        _PHYSICS[key] = PhysicsPlant(params, effects)
    return _PHYSICS[key]


_PHYSICS = {}


def _run_ahead_physics(prep, plant, xf, horizons, yhat, at, shifted, lean):
    """As :func:`run_ahead`, stepping the physics plant in batch (mechanics effects)
    from the play filter's six states; the encoder prediction is the motor shaft's angle."""
    P = prep.physics
    S = prep.state6[at]
    s = P.initial_state(S[:, :4], batch=len(S))
    s[:, 4:6] = S[:, 4:6]
    C = plant.C
    late = prep.latency_s
    for j in range(1, max(horizons) + 1):
        if late > 0:        # the tick before's duty for the latency, then this tick's (the world's order)
            s = P.step(s, prep.u_prev[shifted(j - 1)], prep.speed, late)
            s = P.step(s, prep.u_eff[shifted(j - 1)], prep.speed, prep.dt - late, t=late)
        else:
            s = P.step(s, prep.u_eff[shifted(j - 1)], prep.speed, prep.dt)
        if j in yhat:
            idx = shifted(j)
            gyro = rows_times(s[:, :4], C[1:2])[:, 0]
            if prep.gyro_effects:
                raw = gyro + prep.gyro_offset
                for e in prep.gyro_effects:
                    raw = e.gyro_forward(raw, prep.t[idx])
                gyro = raw
            yhat[j][idx, 0] = s[:, 4]
            yhat[j][idx, 1] = gyro
            lean[j][idx] = s[:, 0]


def run_ahead(prep, plant, xf, horizons, yhat, at, shifted, lean):
    """Run the model ahead from ``x[t|t]`` for the starts ``at``; ``shifted(j)`` indexes ``t + j``.
    ``yhat[k]`` gets the predicted readings, ``lean[k]`` the predicted lean angle (rad)."""
    if prep.physics is not None:
        return _run_ahead_physics(prep, plant, xf, horizons, yhat, at, shifted, lean)
    X = xf[at]
    Ad = plant.Ad
    C = plant.C
    # the duties by columns times their input rows, one product (a broadcast over rows of four costs more)
    if prep.u_prev is None:
        U, B_in = prep.u_eff[:, None], plant.Bd[None]
    else:
        U, B_in = np.column_stack([prep.u_eff, prep.u_prev]), np.vstack([plant.Bd, plant.Bd_prev])
    for j in range(1, max(horizons) + 1):
        uj = prep.u_eff[shifted(j - 1)]
        Xn = rows_times(X, Ad) + U[shifted(j - 1)] @ B_in
        if prep.torque_effects:
            Xn += friction_step(prep, plant, X, uj, None if prep.u_prev is None else prep.u_prev[shifted(j - 1)],
                                plant.rate_sd(j - 1))
        X = Xn
        steer = X[:, 1]
        if j in yhat:
            idx = shifted(j)
            gyro = rows_times(X, C[1:2])[:, 0]
            if prep.gyro_effects:
                # back to what the gyro reads, then to the offset-corrected scale the
                # measurements were put on (so every model is scored on the same y)
                raw = gyro + prep.gyro_offset
                for e in prep.gyro_effects:
                    raw = e.gyro_forward(raw, prep.t[idx])
                gyro = raw
            yhat[j][idx, 0] = steer
            yhat[j][idx, 1] = gyro
            lean[j][idx] = X[:, 0]


def predict(log, model, horizons=HORIZONS, plant=None, stride=1, plant_starts=None):
    """k-step-ahead predictions of ``model`` on ``log`` for each horizon (ticks).

    ``stride`` > 1 predicts from every stride-th tick only (faster, for fits).
    ``plant_starts``: when the runs step the physics plant (a model with steer
    play, where a plant integration per start tick costs ~100 times the linear
    recursion), predict from about that many start ticks at most: every m-th
    ``PLANT_BLOCK_S`` block of them (long blocks: the play filter runs ``PLAY_LEAD_TICKS``
    before each), whole blocks so that a tick keeps its predictions of every
    horizon. None: from every tick.
    """
    plan = _Plan(log, model, horizons, plant, stride, plant_starts)
    return plan.finish(estimate_states(plan.prep, plan.plant, plan.needed))


def predict_many(log, models, horizons, plant_starts=None):
    """``[predict(log, m, h, plant_starts=plant_starts)]`` for each model and its horizons (``horizons``:
    one tuple for all, or one a model), the same numbers; the play filters of the models with steer
    play run as one numpy batch (:func:`ev3bike.lab.playfilter.run_together`), whose cost hardly grows
    with the number of models: a fit's grid of play widths costs about what one width does."""
    if horizons and not isinstance(horizons[0], (tuple, list)):
        horizons = [horizons] * len(models)
    plans = [_Plan(log, m, h, None, 1, plant_starts) for m, h in zip(models, horizons)]
    states = [None] * len(plans)
    jobs = []
    for i, plan in enumerate(plans):
        if plan.prep.physics is None:
            states[i] = estimate_states(plan.prep, plan.plant, plan.needed)
            continue
        job = _play_job(plan.prep, plan.plant, plan.needed)
        if job is None:
            states[i] = _play_states_done(plan.prep, None, None)
        else:
            jobs.append((i, job))
    groups = []
    for i, job in jobs:
        for g in groups:
            if g[0][1][1][0].shares_noise_with(job[1][0]) and g[0][1][1][1].shape[1] == job[1][1].shape[1]:
                g.append((i, job))
                break
        else:
            groups.append([(i, job)])
    for g in groups:
        for (i, job), est in zip(g, run_together([job[1] for _, job in g])):
            states[i] = _play_states_done(plans[i].prep, job[0], est)
    return [plan.finish(x) for plan, x in zip(plans, states)]


class _Plan(object):
    """What a prediction of ``model`` on ``log`` starts from (its signals, plant and start ticks) and, from
    the filter's states, the k-step runs (:meth:`finish`)."""

    def __init__(self, log, model, horizons, plant, stride, plant_starts):
        self.log, self.model, self.stride = log, model, stride
        self.horizons = tuple(sorted(set(int(k) for k in horizons)))
        self.plant = plant or log_plant(log, model)
        prep = self.prep = Prepared(log, model, self.plant)
        block = 1
        if prep.physics is not None and plant_starts:
            block = max(1, int(math.ceil(prep.n / float(plant_starts))))
        self.block = block
        kmax = max(self.horizons)
        self.per_segment = []
        for a, b, s in segment_starts(prep, kmax, stride):
            if block > 1:
                s = s[((s - a) // max(1, int(round(PLANT_BLOCK_S / prep.dt)))) % block == 0]
            self.per_segment.append((a, b, s))
        starts = [s for _, _, s in self.per_segment]
        self.needed = np.concatenate(starts) if block > 1 and starts else None

    def finish(self, xf):
        """The :class:`Prediction` from the filter's states ``xf``: the k-step runs from every start."""
        prep, plant, horizons = self.prep, self.plant, self.horizons
        N, kmax = prep.n, max(horizons)
        yhat = {k: np.full((N, 2), np.nan) for k in horizons}
        lean = {k: np.full(N, np.nan) for k in horizons}
        for a, b, s in self.per_segment:
            if self.stride == 1 and self.block == 1:
                # contiguous starts: slices (views) instead of index arrays
                run_ahead(prep, plant, xf, horizons, yhat, slice(a, b - kmax),
                           lambda j: slice(a + j, b - kmax + j), lean)
            else:
                run_ahead(prep, plant, xf, horizons, yhat, s, lambda j, s=s: s + j, lean)
        starts = [s for _, _, s in self.per_segment]
        starts = np.concatenate(starts) if starts else np.zeros(0, dtype=int)
        return finish_prediction(self.log, self.model, horizons, yhat, xf, starts, prep, plant, lean)


def segment_starts(prep, kmax, stride=1):
    """``(a, b, ticks)`` per free-riding segment ``[a, b)``: the start ticks with ``kmax`` ticks ahead."""
    for a, b in prep.segments:
        if b - kmax > a:
            yield a, b, np.arange(a, b - kmax, stride)


def finish_prediction(log, model, horizons, yhat, xf, starts, prep, plant, lean=None):
    """The :class:`Prediction`, every model scored against the same measured readings: raw gyro
    minus the raw calibration offset (for a model without gyro effects this is ``prep.y``)."""
    y = log.derived("y_measured", lambda: np.column_stack([log.steer_rad, log.gyro_raw_rps - gyro_offset_rps(log)]))
    if prep.gyro_effects:
        off = log.derived("gyro_offset", lambda: gyro_offset_rps(log))
        for k in horizons:
            yhat[k][:, 1] -= off
    return Prediction(model, log, horizons, y, yhat, xf, starts, prep, plant, lean)
