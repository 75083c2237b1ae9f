"""The steer command from the estimate: LQR state feedback (thesis 3.1.1).

    u[k] = clip(-K x[k|k-1] + e[k], -1, 1),   steer_pct = round(100 u[k])

``K`` is the discrete (``lqrd``) gain of the gains file, interpolated in the
measured speed like the estimator's matrices; ``e`` is the optional excitation.
The steer motor is cut (duty 0) while the fork angle exceeds
``steer_cutoff_deg`` (thesis 3.2.2: "stops the steer motor if the steer angle
exceeds 200 deg"); the comparison is made on the integer encoder reading so
that it costs no float operation.

Python 3.5, standard library only.
"""
from ev3bike.onboard.gains import bracket


def gain_at(schedule, speed_mps):
    """The 4-element gain ``K`` interpolated at ``speed_mps`` (clamped at the ends)."""
    i, j, w = bracket([e.speed_mps for e in schedule], speed_mps)
    a, b = schedule[i].K, schedule[j].K
    if i == j or w == 0.0:
        return list(a)
    return [a[n] + w * (b[n] - a[n]) for n in range(4)]


class SteerController(object):
    """``u = -K x`` plus excitation, clipped; the motor duty and the cut."""

    def __init__(self, schedule, steer_cutoff_deg, steer_gear, speed_mps=0.0):
        self.schedule = schedule
        # |fork angle| > cutoff  <=>  |motor degrees| > cutoff * gear (motor_deg = gear * fork_deg).
        self.cutoff_motor_deg = steer_cutoff_deg * steer_gear
        self.speed_mps = None
        self.set_speed(speed_mps)

    def set_speed(self, speed_mps):
        if speed_mps == self.speed_mps:
            return
        self.speed_mps = speed_mps
        k = gain_at(self.schedule, speed_mps)
        self.K = k
        self._nk = (-k[0], -k[1], -k[2], -k[3])

    def command(self, x, excitation, steer_deg):
        """``(u, steer_pct, cut)`` for the estimate ``x``, the excitation and the raw steer reading.

        ``u`` is the duty fraction before rounding (excitation included, clipped);
        ``steer_pct`` the int duty to write (0 while cut).
        """
        k0, k1, k2, k3 = self._nk
        u = k0 * x[0] + k1 * x[1] + k2 * x[2] + k3 * x[3] + excitation
        if u > 1.0:
            u = 1.0
        elif u < -1.0:
            u = -1.0
        if steer_deg > self.cutoff_motor_deg or -steer_deg > self.cutoff_motor_deg:
            return u, 0, True
        # round half away from zero with int(): one builtin call fewer than round()
        v = 100.0 * u
        return u, (int(v + 0.5) if v >= 0.0 else -int(0.5 - v)), False
