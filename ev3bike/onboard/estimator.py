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

With ``controller.kind: lqr_delay`` the duty reaches the motor a latency after
the sensors are read and the previous duty acts over the first part of the
sample: ``x[k+1|k] = Ad x + Bd u[k] + Bd_prev u[k-1] + L (y[k] - C x)``
(``ev3bike.design.delay``); ``u[k-1]`` is the duty given to the previous update.

``C`` carries the gyro's 0.985 gain, so ``y`` is not rescaled here. The tick
computes the same thing in predictor form, ``x+ = F x + Bd u + L y`` with
``F = Ad - L C`` formed once per operating point: 28 multiplications and 24
additions per tick in plain Python floats (the brick has no FPU, numpy's
per-call overhead is larger than this whole product).

With a gain schedule the matrices are interpolated linearly in the measured
speed between the two bracketing entries (clamped at the ends) and formed again
only when the speed changes.

Python 3.5, standard library only.
"""
from ev3bike.onboard.schedule import at_speed


def matrices_at(schedule, speed_mps):
    """``(Ad, Bd, L)`` interpolated at ``speed_mps`` from the schedule entries."""
    return at_speed(schedule, speed_mps, ("Ad", "Bd", "L"))


def predictor_matrix(Ad, L, C):
    """F = Ad - L C (4x4), the predictor's state transition."""
    return [[Ad[r][c] - (L[r][0] * C[0][c] + L[r][1] * C[1][c]) for c in range(4)]
            for r in range(4)]


class KalmanPredictor(object):
    """``x[k+1|k] = Ad x + Bd u + L (y - C x)`` on plain lists.

    >>> est = KalmanPredictor(gains.schedule, gains.output_matrix)
    >>> est.set_speed(0.5)          # only when the measured speed changed
    >>> theta, delta, theta_dot, delta_dot = est.x   # x[k|k-1], for u[k]
    >>> est.update(u, steer_rad, gyro_radps)         # now x = x[k+1|k]
    """

    def __init__(self, schedule, output_matrix, speed_mps=0.0):
        self.schedule = schedule
        self.C = output_matrix
        self.x = [0.0, 0.0, 0.0, 0.0]
        self.u_prev = 0.0
        self.Bd_prev = None
        self.delayed = getattr(schedule[0], "Bd_prev", None) is not None
        self.history = self.delayed and isinstance(schedule[0].Bd_prev[0], list)
        self.past = [0.0] * (len(schedule[0].Bd_prev) if self.history else 1)
        if self.history:
            self.update = self._update_history   # a delay of a tick or more: several past duties
        elif self.delayed:
            self.update = self._update_delayed  # the thesis's tick keeps its own, shorter path
        self.speed_mps = None
        self.set_speed(speed_mps)

    def reset(self, u_prev=0.0):
        """Start again from ``x = 0`` with ``u_prev`` the duty the motor holds now (older ones 0)."""
        self.x = [0.0, 0.0, 0.0, 0.0]
        self.u_prev = u_prev
        self.past = [u_prev] + [0.0] * (len(self.past) - 1)

    def set_speed(self, speed_mps):
        """Use the matrices for this forward speed (m/s). Cheap when it did not change."""
        if speed_mps == self.speed_mps:
            return
        if len(self.schedule) == 1 and self.speed_mps is not None:
            self.speed_mps = speed_mps
            return
        self.speed_mps = speed_mps
        if self.history:
            Ad, Bd, L, bp = at_speed(self.schedule, speed_mps, ("Ad", "Bd", "L", "Bd_prev"))
            self.Bd_prev = bp
            self._bps = [tuple(col) for col in bp]
        elif self.delayed:
            Ad, Bd, L, bp = at_speed(self.schedule, speed_mps, ("Ad", "Bd", "L", "Bd_prev"))
            self.Bd_prev = bp
            self._bp = (bp[0], bp[1], bp[2], bp[3])
        else:
            Ad, Bd, L = matrices_at(self.schedule, speed_mps)
        self.Ad, self.Bd, self.L = Ad, Bd, L
        F = predictor_matrix(Ad, L, self.C)
        # Unpacked once here so that the tick reads locals, not nested lists.
        self._rows = tuple(
            (F[r][0], F[r][1], F[r][2], F[r][3], Bd[r], L[r][0], L[r][1]) for r in range(4))

    def update(self, u, y_steer_rad, y_gyro_radps):
        """Advance ``x`` from x[k|k-1] to x[k+1|k] with the applied ``u`` and the measurement."""
        x0, x1, x2, x3 = self.x
        r0, r1, r2, r3 = self._rows
        self.x = [
            r0[0] * x0 + r0[1] * x1 + r0[2] * x2 + r0[3] * x3 + r0[4] * u + r0[5] * y_steer_rad + r0[6] * y_gyro_radps,
            r1[0] * x0 + r1[1] * x1 + r1[2] * x2 + r1[3] * x3 + r1[4] * u + r1[5] * y_steer_rad + r1[6] * y_gyro_radps,
            r2[0] * x0 + r2[1] * x1 + r2[2] * x2 + r2[3] * x3 + r2[4] * u + r2[5] * y_steer_rad + r2[6] * y_gyro_radps,
            r3[0] * x0 + r3[1] * x1 + r3[2] * x2 + r3[3] * x3 + r3[4] * u + r3[5] * y_steer_rad + r3[6] * y_gyro_radps,
        ]
        return self.x

    def _update_delayed(self, u, y_steer_rad, y_gyro_radps):
        """:meth:`update` with the previous duty's share of the sample (``lqr_delay``)."""
        x0, x1, x2, x3 = self.x
        r0, r1, r2, r3 = self._rows
        b0, b1, b2, b3 = self._bp
        p = self.u_prev
        self.u_prev = u
        self.x = [
            r0[0] * x0 + r0[1] * x1 + r0[2] * x2 + r0[3] * x3 + r0[4] * u + b0 * p + r0[5] * y_steer_rad + r0[6] * y_gyro_radps,
            r1[0] * x0 + r1[1] * x1 + r1[2] * x2 + r1[3] * x3 + r1[4] * u + b1 * p + r1[5] * y_steer_rad + r1[6] * y_gyro_radps,
            r2[0] * x0 + r2[1] * x1 + r2[2] * x2 + r2[3] * x3 + r2[4] * u + b2 * p + r2[5] * y_steer_rad + r2[6] * y_gyro_radps,
            r3[0] * x0 + r3[1] * x1 + r3[2] * x2 + r3[3] * x3 + r3[4] * u + b3 * p + r3[5] * y_steer_rad + r3[6] * y_gyro_radps,
        ]
        return self.x

    def _update_history(self, u, y_steer_rad, y_gyro_radps):
        """:meth:`update` with the last h duties' shares of the sample (``lqr_delay``, h > 1)."""
        x0, x1, x2, x3 = self.x
        r0, r1, r2, r3 = self._rows
        a0 = r0[0] * x0 + r0[1] * x1 + r0[2] * x2 + r0[3] * x3 + r0[4] * u + r0[5] * y_steer_rad + r0[6] * y_gyro_radps
        a1 = r1[0] * x0 + r1[1] * x1 + r1[2] * x2 + r1[3] * x3 + r1[4] * u + r1[5] * y_steer_rad + r1[6] * y_gyro_radps
        a2 = r2[0] * x0 + r2[1] * x1 + r2[2] * x2 + r2[3] * x3 + r2[4] * u + r2[5] * y_steer_rad + r2[6] * y_gyro_radps
        a3 = r3[0] * x0 + r3[1] * x1 + r3[2] * x2 + r3[3] * x3 + r3[4] * u + r3[5] * y_steer_rad + r3[6] * y_gyro_radps
        past = self.past
        for (b0, b1, b2, b3), p in zip(self._bps, past):
            a0 += b0 * p
            a1 += b1 * p
            a2 += b2 * p
            a3 += b3 * p
        past.pop()
        past.insert(0, u)
        self.x = [a0, a1, a2, a3]
        return self.x
