"""The steer command from the estimate: LQR state feedback (thesis 3.1.1).

    u[k] = clip(-K x[k|k-1] + e[k], -1, 1),   steer_pct = round(100 u[k])

or, for the gains file's ``controller.kind: lqr_delay`` (:mod:`.laws`), with the
previous tick's applied duty in the state (``ev3bike.design.delay``):

    u[k] = clip(-K x[k|k-1] - K_u u[k-1] + e[k], -1, 1),   u[k-1] = steer_pct[k-1] / 100

``K`` is the discrete (``lqrd``) gain of the gains file, interpolated in the
measured speed like the estimator's matrices; ``e`` is the optional excitation.
The steer motor is cut (duty 0) while the fork angle exceeds
``steer_cutoff_deg`` (thesis 3.2.2: "stops the steer motor if the steer angle
exceeds 200 deg"); the comparison is made on the integer encoder reading so
that it costs no float operation.

Python 3.5, standard library only.
"""
from ev3bike.onboard.schedule import at_speed


def gain_at(schedule, speed_mps):
    """The 4-element gain ``K`` interpolated at ``speed_mps`` (clamped at the ends)."""
    return list(at_speed(schedule, speed_mps, ("K",))[0])


class SteerController(object):
    """``u = -K x`` plus excitation, clipped; the motor duty and the cut."""

    def __init__(self, schedule, steer_cutoff_deg, steer_gear, speed_mps=0.0, compensation=None):
        self.schedule = schedule
        # |fork angle| > cutoff  <=>  |motor degrees| > cutoff * gear (motor_deg = gear * fork_deg).
        self.cutoff_motor_deg = steer_cutoff_deg * steer_gear
        self.speed_mps = None
        self.u_prev = 0.0
        self._nku = 0.0
        self.delayed = getattr(schedule[0], "K_u", None) is not None
        self.history = isinstance(getattr(schedule[0], "K_u", None), list)
        self.past = [0.0] * (len(schedule[0].K_u) if self.history else 1)
        if self.history:
            self.command = self._command_history   # a delay of a tick or more: several past duties
        elif self.delayed:
            self.command = self._command_delayed  # the thesis's tick keeps its own, shorter path
        self.set_speed(speed_mps)
        comp = compensation or {}
        self.deadzone = comp.get("deadzone", 0.0)
        self.friction_duty = comp.get("friction_duty", 0.0)
        self.compensated = bool(self.deadzone or self.friction_duty)
        self.u_model = 0.0
        if self.compensated:
            self._law = self.command
            self.command = self._command_compensated

    def feeding(self, update):
        """``update`` fed the law's own duty instead of the compensated one written to the motor.

        The predictor's model is linear: the compensation exists to cancel the dead zone or the
        friction, so the duty that moves the model's steer is the law's (``u_model``).
        """
        def fed(u, y_steer_rad, y_gyro_radps):
            return update(self.u_model, y_steer_rad, y_gyro_radps)
        return fed

    def _command_compensated(self, x, excitation, steer_deg):
        """The law's command, then the compensations added to its rounded duty (``controller`` section).

        Dead zone: ``+ deadzone`` in the direction of the law's duty (none at 0), so the motor
        leaves its band of no torque (the inverse of ``u_eff = sign(u) max(|u| - width, 0)``).
        Friction: ``+ friction_duty * clip(delta_dot / 0.05 rad/s, -1, 1)``, the dry friction's
        own direction and smoothing (``ev3bike.physics.effects.Coulomb``), from the estimate.
        """
        u, pct, cut = self._law(x, excitation, steer_deg)
        if cut:
            self.u_model = 0.0
            return u, 0, True
        m = pct * 0.01
        self.u_model = m
        v = m
        if pct > 0:
            v += self.deadzone
        elif pct < 0:
            v -= self.deadzone
        if self.friction_duty:
            r = x[3] * 20.0
            v += self.friction_duty * (1.0 if r > 1.0 else (-1.0 if r < -1.0 else r))
        v *= 100.0
        if v > 100.0:
            v = 100.0
        elif v < -100.0:
            v = -100.0
        return u, (int(v + 0.5) if v >= 0.0 else -int(0.5 - v)), False

    def reset(self, u_prev=0.0):
        """Forget the previous duties (``u_prev``: the duty the motor holds now)."""
        self.u_prev = u_prev
        self.past = [u_prev] + [0.0] * (len(self.past) - 1)

    def set_speed(self, speed_mps):
        if speed_mps == self.speed_mps:
            return
        self.speed_mps = speed_mps
        if self.history:
            k, ku = at_speed(self.schedule, speed_mps, ("K", "K_u"))
            self._nkus = [-v for v in ku]
        elif self.delayed:
            k, ku = at_speed(self.schedule, speed_mps, ("K", "K_u"))
            self._nku = -ku
        else:
            k = at_speed(self.schedule, speed_mps, ("K",))[0]
        self.K = list(k)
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

    def _command_delayed(self, x, excitation, steer_deg):
        """:meth:`command` with the previous applied duty in the law (``lqr_delay``)."""
        k0, k1, k2, k3 = self._nk
        u = k0 * x[0] + k1 * x[1] + k2 * x[2] + k3 * x[3] + self._nku * self.u_prev + excitation
        if u > 1.0:
            u = 1.0
        elif u < -1.0:
            u = -1.0
        if steer_deg > self.cutoff_motor_deg or -steer_deg > self.cutoff_motor_deg:
            self.u_prev = 0.0
            return u, 0, True
        v = 100.0 * u
        pct = int(v + 0.5) if v >= 0.0 else -int(0.5 - v)
        self.u_prev = pct * 0.01
        return u, pct, False

    def _command_history(self, x, excitation, steer_deg):
        """:meth:`command` with the last h applied duties in the law (``lqr_delay``, h > 1)."""
        k0, k1, k2, k3 = self._nk
        past = self.past
        u = k0 * x[0] + k1 * x[1] + k2 * x[2] + k3 * x[3] + excitation
        for g, p in zip(self._nkus, past):
            u += g * p
        if u > 1.0:
            u = 1.0
        elif u < -1.0:
            u = -1.0
        if steer_deg > self.cutoff_motor_deg or -steer_deg > self.cutoff_motor_deg:
            past.pop()
            past.insert(0, 0.0)
            return u, 0, True
        v = 100.0 * u
        pct = int(v + 0.5) if v >= 0.0 else -int(0.5 - v)
        past.pop()
        past.insert(0, pct * 0.01)
        return u, pct, False
