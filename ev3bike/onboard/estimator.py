"""The discrete Kalman predictor that gives the controller its state (thesis 3.1.2).

The gains file holds, for each design speed, the zero-order-hold plant
``Ad`` (4x4), ``Bd`` (4) and the steady-state predictor gain ``L`` (4x2) that
MATLAB's ``kalman(sysd, Qn, Rn, 'delayed')`` returns. With the output matrix
``C`` (2x4) the predictor is

    x[k+1|k] = Ad x[k|k-1] + Bd u[k] + L (y[k] - C x[k|k-1])

with ``x = [theta, delta, theta_dot, delta_dot]`` (rad, rad, rad/s, rad/s),
``u`` the steer duty fraction actually applied at tick k, and the measurement

    y[k] = [steer angle at the fork (rad),
            gyro rate with the calibrated offset removed (rad/s)].

The law's module (``controller.kind``, :mod:`.laws`) holds the update itself and the
matrices it forms at a speed: :mod:`.laws.lqr` the predictor above, computed as
``x+ = F x + Bd u + L y`` with ``F = Ad - L C`` formed once per operating point;
:mod:`.laws.lqr_delay` adds the previous duties' share of the sample. ``C`` carries the
gyro's 0.985 gain, so ``y`` is not rescaled here.

With a gain schedule the matrices are interpolated linearly in the measured
speed between the two bracketing entries (clamped at the ends) and formed again
only when the speed changes.

Python 3.5, standard library only.
"""
from ev3bike.onboard.laws import law_of, paths


def predictor_matrix(Ad, L, C):
    """F = Ad - L C (4x4), the predictor's state transition."""
    return [[Ad[r][c] - (L[r][0] * C[0][c] + L[r][1] * C[1][c]) for c in range(4)]
            for r in range(4)]


def predictor_rows(est, Ad, Bd, L):
    """Keep ``Ad, Bd, L`` on ``est`` and its per-row constants ``(F[r][0..3], Bd[r], L[r][0..1])``.

    Unpacked once here so that the tick reads locals, not nested lists.
    """
    est.Ad, est.Bd, est.L = Ad, Bd, L
    F = predictor_matrix(Ad, L, est.C)
    est.rows = tuple([(F[r][0], F[r][1], F[r][2], F[r][3], Bd[r], L[r][0], L[r][1]) for r in range(4)])


class KalmanPredictor(object):
    """``x[k+1|k] = Ad x + Bd u + L (y - C x)`` (and the law's own terms) on plain lists.

    >>> est = KalmanPredictor(gains.schedule, gains.output_matrix)
    >>> est.set_speed(0.5)          # only when the measured speed changed
    >>> theta, delta, theta_dot, delta_dot = est.x   # x[k|k-1], for u[k]
    >>> est.update(u, steer_rad, gyro_radps)         # now x = x[k+1|k]

    ``update`` is the law's own function bound to this object (:mod:`.laws`); ``law`` the law's module.
    """

    #: the measured steer latency (s) a law scheduled on it uses (None: the law's default; the others ignore it)
    latency_s = None

    def __init__(self, schedule, output_matrix, speed_mps=0.0, law=None, latency_s=None):
        self.schedule = schedule
        self.law = law if law is not None else law_of(schedule)
        self.C = output_matrix
        self.x = [0.0, 0.0, 0.0, 0.0]
        #: the duties given to the previous updates (``u[k-1]`` first); ``u_prev`` is ``u[k-1]``
        self.u_prev = 0.0
        self.past = [0.0] * max(1, self.law.past_duties(schedule[0]))
        self.Bd_prev = None
        _, _, self._predictor_at, update = paths(self.law, schedule[0])
        self.update = update.__get__(self, KalmanPredictor)
        self.speed_mps = None
        self.set_speed(speed_mps, latency_s)

    def reset(self, u_prev=0.0, older=()):
        """Start again from ``x = 0`` with ``u_prev`` the duty the motor holds now, ``older`` the ones
        before it (most recent first; the rest 0)."""
        h = len(self.past)
        self.x = [0.0, 0.0, 0.0, 0.0]
        self.u_prev = u_prev
        self.past = ([u_prev] + list(older[:h - 1]) + [0.0] * h)[:h]

    def set_speed(self, speed_mps, latency_s=None):
        """Use the matrices for this forward speed (m/s) and, for a law scheduled on it, the measured steer
        latency ``latency_s`` (s; None: the law's default). Cheap when neither changed."""
        if speed_mps == self.speed_mps and latency_s == self.latency_s:
            return
        if latency_s is not self.latency_s:     # a law not scheduled on it never stores one (the class's None)
            self.latency_s = latency_s
        if len(self.schedule) == 1 and self.speed_mps is not None:
            self.speed_mps = speed_mps
            return
        self.speed_mps = speed_mps
        self._predictor_at(self, self.schedule, speed_mps)
