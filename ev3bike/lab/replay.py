"""Rides simulated with the model under test: the null distribution of the lab's statistics.

A residual test or a candidate's held-out gain means something only against what the
*right* model gives on a ride like this one: quantised sensors, a Kalman state and a
controller in the loop colour k-step residuals and bias long-horizon scores whatever the
model (docs/lab.md). So the lab rides the model itself, a parametric bootstrap
(Efron & Tibshirani 1993, ch. 6): ``REPLAYS`` short rides of the model's plant (the
simulator's :class:`ev3bike.physics.plant.Plant` with the model's effects, all replays
in one batch), closed loop with the log's own controller and estimator (the gains file of
its ``# gains:`` header, its schedule interpolated at the model's speed: the speed the brick
would measure on a bike that is the model), the log's own
excitation (``exc_ppm``), the bike file's sensor quantisation, the gyro noise the log's calibration
shows (:func:`gyro_noise`: its level and how long it holds), and a torque
noise scaled so that the replays' one-step prediction errors match the log's (the noise
level is a property of the ride, not of the model). Each replay is a
:class:`ev3bike.logs.RideLog` with a calibration phase, so every statistic of the lab
runs on it unchanged.

The controller and estimator are the brick's own (:func:`ev3bike.lab.closedloop.brick_laws`: the
gains file's law, ``lqr`` or ``lqr_delay`` with its past duties, and its compensations), one pair
per replay. Without a ``# gains:`` header the gains are designed from the model itself
(:func:`ev3bike.design.schedule.design_schedule`); a header whose file is gone or changed is refused.
"""
import math

import numpy as np

from ev3bike.design.schedule import quantisation_covariance
from ev3bike.lab.closedloop import brick_gains, brick_laws, latency_rule, past_duties
from ev3bike.logs import RideLog, gyro_offset_rps
from ev3bike.lab.predict import logged_latency_s, model_speed_mps, physics_plant, plant_for
from ev3bike.physics.effectbase import DutyEffect, GyroEffect, SpeedEffect, of_stage
from ev3bike.physics.params import params_key

REPLAYS = 6
REPLAY_S = 25.0
PILOT_S = 12.0
CALIBRATE_TICKS = 100
FALL_RAD = math.radians(45.0)


def replay_gains(log, model, speed):
    """The gains the replays ride: the log's own file (``# gains:`` header), else designed from the model.

    Only a log without the header gets the model's design (one speed, ``speed``, written and read
    back as the brick reads a gains file). A header whose file is gone or has changed since the
    ride is refused (:func:`ev3bike.lab.closedloop.brick_gains`): replays of another controller
    than the brick ran would be the null of a different closed loop.
    """
    if log.meta.get("gains"):
        return brick_gains(log)
    import yaml
    from ev3bike.design.gainsfile import render_gains
    from ev3bike.design.schedule import design_schedule
    from ev3bike.onboard.gains import parse_gains
    text = render_gains(design_schedule(model.params, speeds=[speed]), date="replay")
    return parse_gains(yaml.safe_load(text), "the design from %s at %.3f m/s" % (model.name, speed))


def replay_latency_s(gains, latency_s):
    """The measured latency (s) a law scheduled on it (``lqr_current_by_latency``) uses on a replay whose
    every write takes ``latency_s`` (as the replay logs it, ``steer_latency_us``); None for any other law.

    The brick's own rule (:func:`ev3bike.lab.closedloop.latency_rule`: the median of the writes, moved in
    steps) on a replay's steady writes, taken once it has settled (after its first drive slots; the brick's
    first few balancing ticks, on the file's lowest latency until then, are not replayed)."""
    rule = latency_rule(gains)
    if rule is None:
        return None
    ticks = 4 * gains.machine.slow_read_every
    return rule([int(round(1e6 * latency_s))] * ticks, list(range(ticks)))[-1]


def replay_laws(gains, speed, n, latency_s):
    """``n`` (SteerController, KalmanPredictor) pairs of the brick's own law (the gains file's kind and
    compensations, :func:`ev3bike.lab.closedloop.brick_laws`), at rest, with the schedule interpolated
    at ``speed`` (m/s, as the brick interpolates it), and that speed; a law scheduled on the measured
    steer latency at the one it measures on a replay whose writes take ``latency_s`` (:func:`replay_latency_s`).

    A replay is a ride of the model, whose bike rides at the model's frozen speed: its brick would
    measure that speed and schedule there. (Following the log's own schedule speeds instead put the
    speed-up's gains, 0.21-0.53 m/s, on a plant at 0.531 in the first seconds of every replay, and a
    spurious second finding after a Coulomb friction beat its null: tried and left.)"""
    h = past_duties(gains)
    used = replay_latency_s(gains, latency_s)
    return brick_laws(gains, [speed] * n, np.zeros((n, 4)), np.zeros((n, h)),
                      latencies_s=None if used is None else [used] * n), speed


def _excitation(log, n):
    """The log's excitation over its free ticks (from the first), repeated to ``n`` ticks."""
    free = log.free_mask()
    exc = (log["exc_ppm"][free] * 1e-6) if "exc_ppm" in log.columns else np.zeros(0)
    if not len(exc):
        return np.zeros(n)
    return np.resize(exc, n)


#: the fewest calibration readings the gyro's noise is estimated from (the runtime calibrates 3 s: 300)
MIN_CALIBRATION_TICKS = 50


def quantised_moments(mean, sd, step):
    """``(E, Var)`` of ``step * round(x / step)`` for a normal ``x`` of ``mean`` and ``sd``: what a
    quantised sensor reads of a steady value in noise (each bin's probability from the normal's CDF)."""
    from scipy.stats import norm
    k = np.arange(math.floor((mean - 8 * sd) / step) - 1, math.ceil((mean + 8 * sd) / step) + 2)
    P = np.diff(norm.cdf(((np.r_[k, k[-1] + 1] - 0.5) * step - mean) / sd))
    m = float(np.sum(P * k * step))
    return m, float(np.sum(P * (k * step) ** 2)) - m * m


def quantised_variance(mean, sd, step):
    """The variance of ``step * round(x / step)`` for a normal ``x`` of ``mean`` and ``sd``."""
    return quantised_moments(mean, sd, step)[1]


def _calibration_readings(log):
    cal = log.calibrate_mask() if "gyro_dps" in log.columns else np.zeros(0, dtype=bool)
    return np.asarray(log["gyro_dps"][cal], dtype=float) if np.count_nonzero(cal) else np.zeros(0)


#: the fewest free-riding ticks whose mean gyro reading is taken as the gyro's offset (below)
MIN_RIDE_TICKS = 500


def gyro_offset_dps(log, params):
    """The gyro's offset (deg/s) the replays' gyro reads about: the calibration's mean reading (what the
    brick calibrates to), but where the calibration's readings fall in two steps or fewer, the mean
    reading over the free ride.

    In two steps (a noise well under a step, about an offset of a fraction of one) the calibration's mean
    is not the offset: 0.2 deg/s of noise about 0.31 reads 1 on 17 % of ticks and 0 on the rest, a mean
    of 0.17, and the share of one step cannot tell the offset from the noise (:func:`gyro_noise`). The
    ride can: the bike balances, so its lean rate averages to nothing over the ride (the lean's change
    over it, a fraction of a degree, over tens of seconds), and the readings, swept over many steps by
    the lean rate, average to the offset. That assumes the offset stays put from the kickstand to the
    ride (a drifting gyro, the ``gyro_bias`` effect, moves it: the ride's mean is taken only within
    half a step of the calibration's readings)."""
    g = _calibration_readings(log)
    if not len(g):
        return float(np.degrees(gyro_offset_rps(log)))
    mean = float(np.mean(g))
    free = log.free_mask()
    step = float(params.sensors.gyro_resolution_dps)
    if len(np.unique(g)) > 2 or np.count_nonzero(free) < MIN_RIDE_TICKS:
        return mean
    ride = float(np.mean(np.asarray(log["gyro_dps"][free], dtype=float)))
    if np.min(g) - 0.5 * step <= ride <= np.max(g) + 0.5 * step:
        return ride
    return mean


def quantised_correlation(mean, sd, step, rho, terms=400):
    """The correlation of ``step * round(x / step)`` at two instants whose ``x`` are jointly normal
    (``mean``, ``sd``, correlation ``rho``, ``|rho| <= 0.9``): Mehler's expansion of the bivariate
    normal density in Hermite polynomials, ``Cov = sum_n rho^n c_n^2`` with ``c_n = E[Q(X) h_n(Z)]``
    (``h_n = He_n / sqrt(n!)``; Cramer 1946, sec. 21.12). Rounding is a sum of unit steps at the
    thresholds ``t_j``, and ``E[1(X > t) He_n(Z)] = phi(z_t) He_{n-1}(z_t)``, so
    ``c_n = step sum_j phi(z_j) h_{n-1}(z_j) / sqrt(n)``. Rounding decorrelates: a correlation of 0.71
    reads 0.48 in whole steps about an offset of 0.24 step in a noise of 0.37 step."""
    from scipy.stats import norm
    k = np.arange(math.floor((mean - 9 * sd) / step) - 1, math.ceil((mean + 9 * sd) / step) + 2)
    z = ((k + 0.5) * step - mean) / sd
    phi = norm.pdf(z)
    h_prev, h = np.zeros_like(z), np.ones_like(z)
    cov = 0.0
    for n in range(1, terms + 1):
        c = step * float(np.dot(phi, h)) / math.sqrt(n)
        cov += rho ** n * c * c
        h_prev, h = h, (z * h - math.sqrt(n) * h_prev) / math.sqrt(n + 1.0)
    return cov / quantised_variance(mean, sd, step)


#: the longest hold (ticks) read from a calibration: a lag-1 correlation of 0.9
MAX_HOLD_TICKS = 10.0
#: the lags of the calibration's autocorrelation in the standard error of its lag-1 one
BARTLETT_LAGS = 20


def gyro_noise(log, params):
    """``(sd_rps, (hold_short, hold_long))``: the gyro's noise as the log's calibration shows it (the
    bike still on its kickstand, the steer and drive motors off, the stand's motor holding it down at a
    constant duty: the readings are the offset and the noise), else the bike file's, and the range of
    ticks it holds. It assumes the calibration's noise is the ride's: on a brick, a running drive motor
    may shake the gyro more than the stand's does.

    The noise level is a property of the gyro on the ride, not of the bike file: a gyro twice as noisy
    as the file's, or half, failed the nominal model's gyro autocorrelation against replays with the
    file's noise (p = 1.5e-16, 1.7e-7) and was "unexplained". The readings are whole steps (1 deg/s)
    about an offset of a fraction of a step, so their variance is not the noise's: ``sd`` is the one
    whose quantised variance (:func:`quantised_variance`) about the offset (:func:`gyro_offset_dps`)
    is the readings' there. Where the readings fall in three steps or more that is the noise (0.4 and
    0.8 deg/s within 25 % from 300 readings); in two steps (a noise well under a step) it is the noise
    whose quantised mean about the ride's offset is the readings' mean, and without a ride to take the
    offset from, the noise that reproduces the readings about their own mean (0.2 deg/s about 0.31
    then reads as ~0.3).

    A noise held over several ticks (a filter in the sensor, the thesis's 30-ms noise block) makes
    neighbouring readings alike: a lag-1 autocorrelation ``r`` of the readings beyond white noise's
    three standard errors (``3 / sqrt(n)``). The calibration cannot say what kind of correlation it
    is, and the two kinds read ``r`` differently: a noise *held* (drawn every ``h`` ticks, as the
    replays hold theirs, :func:`held_correlation`) repeats its reading, so its readings' ``r`` is its
    own, a hold of ``1 / (1 - r)`` ticks (``hold_short``); a correlated *normal* process (the bike rocking on its
    stand, 0.2-0.4 deg/s RMS in the simulated world, a sensor's low-pass filter) is decorrelated by the
    rounding, and its own correlation ``rho`` is the one whose readings' correlation is ``r``
    (:func:`quantised_correlation`), a hold of ``1 / (1 - rho)`` (``hold_long``). The calibration's
    readings are both: the world's 30-ms block with the stand's rocking read ``r`` = 0.48, a hold of
    1.9 ticks, where the block alone is 3 (``rho`` 0.71: 3.4). Within that range the ride's own
    one-step errors choose (:func:`ride_hold`). Without a correlation beyond white noise's, ``(1, 1)``."""
    s = params.sensors
    default = (math.sqrt(s.gyro_variance), (1.0, 1.0))
    g = _calibration_readings(log)
    n = len(g)
    if n < MIN_CALIBRATION_TICKS:
        return default
    from scipy.optimize import brentq
    mean, var = float(np.mean(g)), float(np.var(g))
    step = float(s.gyro_resolution_dps)
    lo, hi = 1e-3 * step, 10.0 * step
    offset = gyro_offset_dps(log, params)
    sd = None
    if offset != mean:
        # two steps, the offset from the ride: the noise whose quantised mean about it is the readings'
        f = lambda x: quantised_moments(offset, x, step)[0] - mean
        if f(lo) * f(hi) < 0:
            sd = brentq(f, lo, hi, xtol=1e-4 * step)
    if sd is None:
        if var <= quantised_variance(mean, lo, step):
            sd = lo
        elif var >= quantised_variance(mean, hi, step):
            sd = hi
        else:
            sd = brentq(lambda x: quantised_variance(mean, x, step) - var, lo, hi, xtol=1e-4 * step)
    e = g - mean
    if not np.dot(e, e) > 0:
        return math.radians(sd), (1.0, 1.0)
    from ev3bike.lab.compare import acf as autocorrelation      # compare loads scipy.stats: on first use
    acf = autocorrelation(g, BARTLETT_LAGS + 1)
    r = float(acf[1])
    if not r > 3.0 / math.sqrt(n):
        return math.radians(sd), (1.0, 1.0)
    # Bartlett's variance of the lag-1 autocorrelation (Box & Jenkins 1976, eq. 2.1.13)
    k = np.arange(1, BARTLETT_LAGS + 1)
    se = math.sqrt(float(np.sum((acf[k + 1] + acf[k - 1] - 2.0 * r * acf[k]) ** 2)) / n)
    rho_max = 1.0 - 1.0 / MAX_HOLD_TICKS
    r_lo, r_hi = max(r - 3.0 * se, 0.0), min(r + 3.0 * se, rho_max)
    f = lambda x: quantised_correlation(offset, sd, step, x) - r_hi
    rho = brentq(f, 0.0, rho_max, xtol=1e-4) if f(rho_max) > 0 else rho_max
    return math.radians(sd), (1.0 / (1.0 - r_lo), min(1.0 / (1.0 - max(rho, r_hi)), MAX_HOLD_TICKS))


def innovation_moments(log, model, lags=1):
    """``(var, acf)`` per channel: the variance of the model's one-step prediction errors over the free
    ticks and their autocorrelation at lags ``1..lags`` (rows; over pairs of free ticks), or None on
    20 ticks or fewer."""
    from ev3bike.lab.predict import predict
    nu = predict(log, model, (1,)).innovations
    ok = log.free_mask() & np.isfinite(nu[:, 0])
    if np.count_nonzero(ok) <= 20:
        return None
    var = np.var(nu[ok], axis=0)
    e = nu - np.mean(nu[ok], axis=0)
    acf = np.array([np.mean((e[j:] * e[:-j])[ok[j:] & ok[:-j]], axis=0) for j in range(1, lags + 1)]) / var
    return var, acf


def innovation_var(log, model):
    """Per channel: the variance of the model's one-step prediction errors over the free ticks."""
    m = innovation_moments(log, model)
    return None if m is None else m[0]


def held_correlation(hold, lags):
    """The autocorrelation at ``lags`` (ticks) of a noise sampled every ``hold`` ticks and held in between
    (a sensor that updates slower than the brick reads it; Simulink's band-limited white noise, the
    thesis's 30-ms block), at a random phase: ``max(0, 1 - |lag| / hold)``, white for a hold of 1."""
    h = max(float(hold), 1.0)
    return np.clip(1.0 - np.abs(np.asarray(lags, dtype=float)) / h, 0.0, None)


def innovation_covariances(model, dt, latency_s, torque_cov, gyro_sd_rps, gyro_hold=1.0, lags=1):
    """Per channel (rows: lags ``0..lags``): the autocovariances of the model's one-step prediction
    errors (its filter's innovations, :class:`ev3bike.lab.predict.LinearPredictor`) when the plant is the
    model, driven by a torque noise of covariance ``torque_cov`` and the sensors.

    The innovation of a fixed-gain filter on a linear plant is ``nu = C e + v`` with the error
    ``e[k+1] = F e[k] + Gd w[k] - Kp v[k]``, ``F = Ad - Kp C`` (the inputs cancel: in closed loop too),
    so its autocovariances are linear in the torque noise's and the sensors' (Mehra 1970, IEEE TAC 15(2),
    the innovations of a suboptimal filter; the autocovariance least-squares method of Odelson, Rajamani
    & Rawlings 2006 fits them). The torque part: ``C F^j (F P C' ...)`` from the Lyapunov solution
    ``P = F P F' + Gd Q Gd'``, lag ``j >= 1`` ``C F^j P C'``. The sensors' part, ``v`` the encoder's and
    the gyro's quantisation (a step squared over 12, white) and the gyro's noise ``gyro_sd_rps`` held
    ``gyro_hold`` ticks (:func:`held_correlation`), through the innovations' impulse response to ``v``,
    ``H(0) = I``, ``H(j) = -C F^(j-1) Kp``: lag ``L`` is ``sum_{i,j} H(i) R(L - i + j) H(j)'``. For a model
    with steer play they are the rigid filter's (the play filter's are not linear)."""
    from scipy.linalg import solve_discrete_lyapunov
    lp = plant_for(model, dt, latency_s)
    F = lp.Ad - lp.Kp @ lp.C
    Q = lp.Gd @ np.asarray(torque_cov, dtype=float) @ lp.Gd.T
    P = solve_discrete_lyapunov(F, Q)
    out = np.zeros((lags + 1, 2))
    M = P @ lp.C.T
    for j in range(lags + 1):
        out[j] = np.diag(lp.C @ M)
        M = F @ M
    # the impulse response of the innovations to the sensors' noise, until it has died away
    radius = max(float(np.max(np.abs(np.linalg.eigvals(F)))), 1e-3)
    n_resp = int(min(4000, max(50, math.ceil(math.log(1e-12) / math.log(min(radius, 0.9999))))))
    H = np.zeros((n_resp, 2, 2))
    H[0] = np.eye(2)
    G = lp.Kp
    for j in range(1, n_resp):
        H[j] = -lp.C @ G
        G = F @ G
    Rq = np.diag(quantisation_covariance(model.params.sensors))
    m = np.arange(-int(math.ceil(gyro_hold)), int(math.ceil(gyro_hold)) + 1)
    rho = (gyro_sd_rps ** 2) * held_correlation(gyro_hold, m)
    for c in range(2):
        for L in range(lags + 1):
            # white rounding: sum_j H(j + L) Rq H(j)'
            out[L, c] += float(np.sum(H[L:, c, :] * H[:n_resp - L, c, :] * Rq))
            # the held gyro noise: sum_m R_g(m) sum_j h(j + L - m) h(j), h the gyro column
            h = H[:, c, 1]
            for mm, r in zip(m.tolist(), rho.tolist()):
                d = L - mm
                if r and abs(d) < n_resp:
                    out[L, c] += r * float(np.dot(h[max(d, 0):n_resp + min(d, 0)], h[max(-d, 0):n_resp - max(d, 0)]))
    return out


def sensor_share(model, dt, latency_s, gyro_sd_rps, gyro_hold=1.0):
    """Per channel: the variance the sensors alone give the model's one-step prediction errors
    (:func:`innovation_covariances` without torque noise). It is not the sensors' own variance: their
    noise also enters the filter's state through ``Kp`` and comes back in the next innovations (on the
    nominal bike 1.5 times the gyro's own 5e-5 + quantisation)."""
    return innovation_covariances(model, dt, latency_s, np.zeros((2, 2)), gyro_sd_rps, gyro_hold, lags=0)[0]


#: holds tried between the calibration's two readings of it, and the lags they are matched on (:func:`ride_hold`)
HOLD_GRID = 25
HOLD_LAGS = 3


def ride_hold(log, model, gyro_sd_rps, holds):
    """The gyro noise's hold (ticks) within the calibration's range ``holds = (short, long)``
    (:func:`gyro_noise`) whose gyro one-step errors' autocorrelation at lags 1-3 is nearest the log's
    (least squares): for each hold the torque noise that gives the log's gyro error variance, then
    the autocovariances both give (:func:`innovation_covariances`, linear in the two noises; an
    autocovariance least-squares fit, Odelson, Rajamani & Rawlings 2006, of one parameter). The
    calibration bounds the hold and the ride chooses inside the bounds, so a model error that colours
    the errors moves the hold no further than the calibration allows. ``short`` where the range is a
    point or the ride too short.

    On the world's 30-ms block (3 ticks) with its kickstand's rocking the calibration reads 1.9-3.45
    ticks; the ride's lags 1-3 (0.229, 0.049, -0.101) choose 3.0 (0.227, 0.057, -0.065; 2 ticks give
    0.185, -0.060, -0.023, 4 ticks 0.238, 0.088, 0.011)."""
    short, long_ = float(holds[0]), float(holds[1])
    moments = innovation_moments(log, model, HOLD_LAGS) if long_ > short else None
    if moments is None:
        return short
    var, acf = float(moments[0][1]), moments[1][:, 1]
    dt, latency = log.dt_s, logged_latency_s(log)
    Qn = np.array(model.params.design.Qn, dtype=float)
    none = np.zeros((2, 2))
    # the torque noise's part per unit of the file's (the sensors' part removed)
    torque = (innovation_covariances(model, dt, latency, Qn, 0.0, lags=HOLD_LAGS)
              - innovation_covariances(model, dt, latency, none, 0.0, lags=HOLD_LAGS))[:, 1]
    best, err = short, float("inf")
    for h in np.exp(np.linspace(math.log(short), math.log(long_), HOLD_GRID)):
        sensors = innovation_covariances(model, dt, latency, none, gyro_sd_rps, h, lags=HOLD_LAGS)[:, 1]
        scale = max(var - sensors[0], 0.0) / torque[0] if torque[0] > 0 else 0.0
        miss = float(np.sum(((scale * torque[1:] + sensors[1:]) / var - acf) ** 2))
        if miss < err:
            best, err = float(h), miss
    return best


class _LinearStepper(object):
    """The rigid bike as the lab's discrete plant (thesis eq. 2.5 under zero-order hold, the
    predictor's own ``Ad, Bd, Gd``, and ``Bd_prev`` for the steer latency: the delayed hold,
    :class:`ev3bike.lab.predict.LinearPredictor`) with memoryless duty effects and the gyro effects:
    the same physics as :class:`ev3bike.physics.plant.Plant` with 2-ms Runge-Kutta substeps, per tick
    (one tick of ``dt`` only: its matrices are that tick's)."""

    def __init__(self, model, dt, latency_s=0.0):
        lp = plant_for(model, dt, latency_s)
        self.Ad, self.Bd, self.Gd, self.gyro_gain = lp.Ad, lp.Bd, lp.Gd, lp.gyro_gain
        self.Bd_prev = lp.Bd_prev
        self.duty_effects = of_stage(model.effects, DutyEffect)
        self.gyro_effects = of_stage(model.effects, GyroEffect)

    def initial_state(self, batch):
        return np.zeros((batch, 4))

    def measure(self, s, t, speed, battery):
        gyro = self.gyro_gain * s[:, 2]
        for e in self.gyro_effects:
            gyro = e.gyro_forward(gyro, t)
        return s[:, 1], gyro

    def tick(self, s, u, u_before, speed, dt, t=0.0, battery_v=None, torque=None):
        """One tick of ``dt`` with the duty ``u`` (``u_before``, the tick before's, for the latency)."""
        for e in self.duty_effects:
            u = e.duty_sequence(u, dt, battery_v)       # memoryless: the tick's form is the substep's
        out = s @ self.Ad.T + np.outer(u, self.Bd)
        if self.Bd_prev is not None:
            for e in self.duty_effects:
                u_before = e.duty_sequence(u_before, dt, battery_v)
            out += np.outer(u_before, self.Bd_prev)
        if torque is not None:
            out += torque @ self.Gd.T
        return out


class _PlantTicks(object):
    """The simulator's plant (:class:`ev3bike.physics.plant.Plant`) a tick at a time, as the simulated
    bike steps it: the tick before's duty for the steer latency, then the tick's (two steps)."""

    def __init__(self, plant, latency_s):
        self.plant, self.latency_s = plant, latency_s
        self.initial_state, self.measure = plant.initial_state, plant.measure

    def tick(self, s, u, u_before, speed, dt, t=0.0, battery_v=None, torque=None):
        late = self.latency_s
        if late > 0:
            s = self.plant.step(s, u_before, speed, late, t=t, battery_v=battery_v, torque=torque)
        return self.plant.step(s, u, speed, dt - late, t=t + late, battery_v=battery_v, torque=torque)


def _stepper(model, dt, latency_s):
    """The linear stepper when every effect of ``model`` allows it, else the simulator's plant."""
    if all(isinstance(e, (GyroEffect, SpeedEffect)) or (isinstance(e, DutyEffect) and e.n_states == 0)
           for e in model.effects):
        return _LinearStepper(model, dt, latency_s)
    return _PlantTicks(physics_plant(model.params, model.effects), latency_s)


def simulate(log, model, n=REPLAYS, seconds=REPLAY_S, seed=0, torque_scale=1.0, gyro_hold=None):
    """``n`` replays (:class:`RideLog`) of ``model`` riding as ``log`` did (module docstring); the gyro's
    noise held ``gyro_hold`` ticks (default: the shortest the calibration allows, :func:`gyro_noise`)."""
    dt = log.dt_s
    p = model.params
    speed = model_speed_mps(model)
    # the log's steer latency (predict.logged_latency_s): a tick's duty reaches the plant that late,
    # the tick before's driving it until then (the delayed zero-order hold); a law scheduled on the
    # measured latency rides at the one it measures on the replay
    latency = logged_latency_s(log)
    pairs, _ = replay_laws(replay_gains(log, model, speed), speed, n, latency)
    # the estimator takes the law's own duty (u_model) when the gains file compensates (as on the brick)
    updates = [ctl.feeding(est.update) if ctl.compensated else est.update for ctl, est in pairs]
    plant = _stepper(model, dt, latency)
    rng = np.random.default_rng(seed)
    n_run = int(round(seconds / dt))
    total = CALIBRATE_TICKS + n_run
    exc = _excitation(log, n_run)
    battery = float(np.median(log.battery_v[log.free_mask()])) if np.any(log.free_mask()) else None
    s_enc = p.sensors.encoder_resolution_deg
    s_gyro = p.sensors.gyro_resolution_dps
    gyro_sd, holds = gyro_noise(log, p)
    gyro_hold = holds[0] if gyro_hold is None else float(gyro_hold)
    Qn = np.array(p.design.Qn, dtype=float) * float(torque_scale)
    torque_sd = np.sqrt(np.clip(np.diag(Qn), 0.0, None))
    offset_dps = gyro_offset_dps(log, p)        # the replays' brick calibrates to its own readings' mean

    s = plant.initial_state(batch=n)
    cols = {k: np.zeros((n, total)) for k in ("steer_deg", "gyro_dps", "steer_pct", "u_ppm", "exc_ppm")}
    alive = np.ones(n, dtype=bool)
    offset_est = np.zeros(n)
    noise = np.zeros(n)
    phase = gyro_hold * rng.random(n) if gyro_hold > 1.0 else np.zeros(n)
    last_block = np.full(n, -1.0)
    u_before = np.zeros(n)
    for k in range(total):
        t = k * dt
        angle, gyro = plant.measure(s, t, speed, battery)
        steer_deg = np.round(np.degrees(angle) / s_enc) * s_enc
        draw = gyro_sd * rng.standard_normal(n)
        # a held noise is drawn afresh every gyro_hold ticks (held_correlation), each replay at its own phase
        block = np.floor((k + phase) / gyro_hold)
        noise = draw if gyro_hold <= 1.0 else np.where(block != last_block, draw, noise)
        last_block = block
        gyro_dps = np.round((np.degrees(gyro + noise) + offset_dps) / s_gyro) * s_gyro
        cols["steer_deg"][:, k] = steer_deg
        cols["gyro_dps"][:, k] = gyro_dps
        if k < CALIBRATE_TICKS:
            u = np.zeros(n)
            u_cmd = u
            e = np.zeros(n)
            torque = None       # on the kickstand at rest (the calibration the brick does)
            if k == CALIBRATE_TICKS - 1:
                offset_est = np.mean(cols["gyro_dps"][:, :CALIBRATE_TICKS], axis=1)
                for (_, est), d in zip(pairs, np.radians(steer_deg).tolist()):
                    est.x = [0.0, d, 0.0, 0.0]
        else:
            j = k - CALIBRATE_TICKS
            e = np.full(n, exc[j])
            # the brick's law on its estimate (rounded, compensated); the steer cut is not modelled
            ej = float(exc[j])
            # this tick's readings as the brick takes them (a current-estimate law uses them in the command)
            ys_k, yg_k = np.radians(steer_deg).tolist(), np.radians(gyro_dps - offset_est).tolist()
            said = [ctl.command(est.x, ej, 0, a, b) for (ctl, est), a, b in zip(pairs, ys_k, yg_k)]
            u = np.array([pct for _, pct, _ in said]) / 100.0
            u_cmd = np.array([c for c, _, _ in said])
            for upd, ui, ys, yg in zip(updates, u.tolist(), ys_k, yg_k):
                upd(ui, ys, yg)
            torque = torque_sd * rng.standard_normal((n, 2))
        cols["steer_pct"][:, k] = np.round(100 * u)
        cols["u_ppm"][:, k] = np.trunc(1e6 * u_cmd)      # as the brick logs it: before rounding, in ppm
        cols["exc_ppm"][:, k] = np.round(1e6 * e)
        if k >= CALIBRATE_TICKS:
            s = plant.tick(s, u, u_before, speed, dt, t=t, battery_v=battery, torque=torque)
            u_before = u
            alive &= np.abs(s[:, 0]) < FALL_RAD
            s[~alive] = 0.0      # a replay that fell is dropped; zeros keep its arithmetic finite
    out = []
    for i in range(n):
        if not alive[i]:
            continue
        columns = {
            "tick": np.arange(total), "t_us": np.arange(total) * int(round(dt * 1e6)),
            "phase": np.array(["calibrate"] * CALIBRATE_TICKS + ["run"] * n_run),
            "kick_up": np.r_[np.zeros(CALIBRATE_TICKS), np.ones(n_run)].astype(int),
            "steer_cut": np.zeros(total, dtype=int),
            "speed_mmps": np.full(total, round(1000 * speed)), "battery_mv": np.full(total, round(1000 * (battery or 8.0))),
            "steer_latency_us": np.full(total, round(1e6 * latency)),
        }
        for key, v in cols.items():
            columns[key] = v[i]
        out.append(RideLog(columns, dict(log.meta), [], [], source="replay %d of %s under %s" % (i, log.source, model.name)))
    return out


def replays(log, model, n=REPLAYS, seconds=REPLAY_S, seed=0):
    """:func:`simulate` with the torque noise scaled to the log's: the gyro channel's one-step errors,
    less the part the sensors give them (:func:`sensor_share`, with the gyro's noise as the log's
    calibration shows it, :func:`gyro_noise`), against the same on a pilot run at the bike file's
    torque noise (one correction: the variance is linear in the torque noise's).

    Before, the sensors' part was taken as their own variance only (the noise and the quantisation,
    not what comes back through the filter): on the nominal bike that left a third of it in the
    "torque" part, and a ride with three times the torque noise's power was matched at 1.87 times
    where 2.3 reproduced its errors (its steer autocorrelation failed, p = 6e-11)."""
    cache = log.derived("replays", dict)
    key = (model.name, repr(model.effects), params_key(model.params), n, seconds, seed)
    if key in cache:
        return cache[key]
    target = innovation_var(log, model)
    scale = 1.0
    sd, holds = gyro_noise(log, model.params)
    hold = ride_hold(log, model, sd, holds)     # within the calibration's range, the ride's
    if target is not None:
        # a short pilot: the torque noise scales the process part of the one-step error variance linearly
        pilot = simulate(log, model, 2, PILOT_S, seed + 1, scale, hold)
        # the part of the one-step errors the sensors give (the gyro's noise as the log shows it, the
        # quantisation), through the filter as well as directly: what is left scales with the torque noise
        floor = sensor_share(model, log.dt_s, logged_latency_s(log), sd, hold)[1]
        got = [v[1] for v in (innovation_var(r, model) for r in pilot) if v is not None]
        if got and np.mean(got) > floor and target[1] > floor:
            scale = float(np.clip((target[1] - floor) / (np.mean(got) - floor), 0.05, 50.0))
    runs = simulate(log, model, n, seconds, seed, scale, hold)
    for r in runs:
        # the noises matched to the log (more rides of the same null: simulate with them)
        r.torque_scale, r.gyro_hold = scale, hold
    cache[key] = runs
    return runs
