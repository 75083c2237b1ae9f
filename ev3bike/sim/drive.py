"""The drive motor: duty -> forward speed, and the drive encoder.

The thesis measured the bike's forward speed at five drive duties (a comment in
the thesis's Appendix A script):

    duty %      60     70     80     90     100
    speed m/s   0.355  0.42   0.46   0.525  0.59

Between the entries the speed is interpolated linearly; below the first entry
it falls linearly to zero at zero duty (the thesis has no figure there);
negative duties mirror positive ones.  The bike does not reach that speed at
once: the speed follows the table through a first-order lag

    tau_drive dv/dt = v_table(duty) - v                          (assumed model)

whose time constant the thesis does not give (``drive_lag_s`` in
:class:`ev3bike.sim.config.WorldConfig`).  The drive encoder counts the rear
wheel's rotation, in degrees, from the speed and the wheel radius:
``d(angle)/dt = v / R`` (rolling without slip).
"""
import math

import numpy as np


def table_speed_mps(duty_pct, table_pct, table_mps):
    """Steady forward speed for a drive duty, from the thesis's table (m/s).

    ``table_pct`` ascending positive duties, ``table_mps`` their speeds.  Linear
    interpolation, zero at zero duty, clamped at the last entry, odd in duty.
    """
    pct = np.concatenate(([0.0], np.asarray(table_pct, float)))
    mps = np.concatenate(([0.0], np.asarray(table_mps, float)))
    magnitude = float(np.interp(min(abs(float(duty_pct)), 100.0), pct, mps))
    return math.copysign(magnitude, duty_pct) if duty_pct else 0.0


class DriveMotor:
    """Forward speed (m/s) and rear-wheel angle (rad) of the simulated bike."""

    def __init__(self, table_pct, table_mps, wheel_radius_m, lag_s):
        if wheel_radius_m <= 0:
            raise ValueError("wheel_radius_m must be positive, got %r" % (wheel_radius_m,))
        if lag_s <= 0:
            raise ValueError("drive lag must be positive, got %r" % (lag_s,))
        self.table_pct = tuple(float(d) for d in table_pct)
        self.table_mps = tuple(float(v) for v in table_mps)
        self.wheel_radius_m = float(wheel_radius_m)
        self.lag_s = float(lag_s)
        self.speed_mps = 0.0
        self.wheel_rad = 0.0
        self._duty = None
        self._target = 0.0
        self._dt = self._decay = None   # exp(-dt / lag_s) for the step last used

    def target_mps(self, duty_pct):
        if duty_pct != self._duty:
            self._duty = duty_pct
            self._target = table_speed_mps(duty_pct, self.table_pct, self.table_mps)
        return self._target

    def speeds_ahead(self, duty_pct, dt, n):
        """The speeds the next ``n`` steps of ``dt`` at this duty reach, in order: :meth:`step`'s
        ``v1``, the same arithmetic (the motor is not moved). The world asks the plant for the
        substep maps of a speed ramp ahead, in one product, instead of one at each new speed."""
        target = self.target_mps(duty_pct)
        decay = self._decay if dt == self._dt else math.exp(-dt / self.lag_s)
        v, out = self.speed_mps, []
        for _ in range(n):
            v = target + (v - target) * decay
            out.append(v)
        return out

    def step(self, duty_pct, dt, rolling=True):
        """Advance by ``dt``; return the distance travelled over the ground (m).

        The lag is integrated exactly over the step (duty constant within it).
        ``rolling=False`` (the bike lies on its side): the wheel still turns and
        its encoder counts, but the bike does not move forward.
        """
        return self.roll(duty_pct, dt, 1, -0.0, rolling)     # -0.0 + d is d, to the bit (0.0 + -0.0 is not)

    def roll(self, duty_pct, dt, n, travelled_m, rolling=True):
        """:meth:`step` ``n`` times with the duty held: ``travelled_m`` plus each step's distance in
        turn, the same floats as ``n`` calls adding their distances (the world's runs of substeps,
        where a call a substep cost twice its arithmetic)."""
        if duty_pct != self._duty:      # target_mps's test here: the duty changes a few times a ride
            self.target_mps(duty_pct)
        target = self._target
        if dt != self._dt:
            self._dt, self._decay = dt, math.exp(-dt / self.lag_s)
        decay, lag, radius = self._decay, self.lag_s, self.wheel_radius_m
        v0, wheel = self.speed_mps, self.wheel_rad
        v1 = target + (v0 - target) * decay
        if v1 == v0 and n > 1:
            # a fixed point of the lag (the drive's steady speed, or at rest): every step's speed is v1
            # and its distance the first's (a zero's sign changes neither: v - target and the sums
            # round +-0 alike), added in turn as below
            distance = target * dt + (v0 - target) * lag * (1.0 - decay)
            turn, ahead = distance / radius, distance if rolling else 0.0
            for _ in range(n):
                wheel += turn
                travelled_m += ahead
            self.speed_mps, self.wheel_rad = v1, wheel
            return travelled_m
        for _ in range(n):
            v1 = target + (v0 - target) * decay
            # Exact integral of the exponential approach over the step.
            distance = target * dt + (v0 - target) * lag * (1.0 - decay)
            v0 = v1
            wheel += distance / radius
            travelled_m += distance if rolling else 0.0
        self.speed_mps, self.wheel_rad = v0, wheel
        return travelled_m
