"""The steer command from the estimate, by the gains file's law (``controller.kind``, :mod:`.laws`).

The law's module gives the command (thesis 3.1.1 for ``lqr``: ``u[k] = clip(-K x[k|k-1] + e[k],
-1, 1)``, ``steer_pct = round(100 u[k])``) and its constants at a speed; this class holds what
every law shares: the schedule it follows in the measured speed, the steer cut-off (the motor
cut, duty 0, while the fork angle exceeds ``steer_cutoff_deg``, thesis 3.2.2: "stops the steer
motor if the steer angle exceeds 200 deg"), the duties applied before, and the optional
compensations (dead zone, friction) added after the law.

Python 3.5, standard library only.
"""
from ev3bike.onboard.laws import law_of, paths


def duty_pct(u):
    """``round(100 u)``, half away from zero: the int duty the motor gets for the duty fraction ``u``.

    The laws' ``command`` and the compensation inline this (one call fewer per tick; a test checks
    that they agree with it); code off the tick, the lab's, calls it.
    """
    v = 100.0 * u
    return int(v + 0.5) if v >= 0.0 else -int(0.5 - v)


def compensates(section):
    """Whether the gains file's ``controller`` section switches a compensation on (dead zone, friction)."""
    comp = section or {}
    return bool(comp.get("deadzone") or comp.get("friction_duty"))


class SteerController(object):
    """The law's command plus excitation, clipped; the motor duty and the cut.

    ``command(x, excitation, steer_deg, y_steer_rad, y_gyro_radps)`` is the law's own function bound to this
    object (this tick's readings as the predictor takes them, given by the tick only to a law with
    ``READS_NOW``, ``lqr_current``; the others get the defaults and ignore them)
    (one call per tick, as a method); ``law`` is the law's module.
    """

    #: the measured steer latency (s) a law scheduled on it uses (None: the law's default; the others ignore it)
    latency_s = None

    def __init__(self, schedule, steer_cutoff_deg, steer_gear, speed_mps=0.0, compensation=None, law=None,
                 output_matrix=None, latency_s=None):
        self.schedule = schedule
        #: y = C x (the gains file's output_matrix), for a law that corrects its estimate with this tick's readings
        self.C = output_matrix
        self.law = law if law is not None else law_of(schedule)
        # |fork angle| > cutoff  <=>  |motor degrees| > cutoff * gear (motor_deg = gear * fork_deg).
        self.cutoff_motor_deg = steer_cutoff_deg * steer_gear
        self.speed_mps = None
        #: the duties applied before (``u[k-1]`` first); ``u_prev`` is ``u[k-1]`` for a law with one
        self.u_prev = 0.0
        self.past = [0.0] * max(1, self.law.past_duties(schedule[0]))
        self._command_at, command, _, _ = paths(self.law, schedule[0])
        self.command = command.__get__(self, SteerController)
        self.set_speed(speed_mps, latency_s)
        comp = compensation or {}
        self.deadzone = comp.get("deadzone", 0.0)
        self.friction_duty = comp.get("friction_duty", 0.0)
        self.compensated = compensates(comp)
        self.u_model = 0.0
        if self.compensated:
            self._law_command = self.command
            self.command = self._command_compensated

    def feeding(self, update):
        """``update`` fed the law's own duty instead of the compensated one written to the motor.

        The predictor's model is linear: the compensation exists to cancel the dead zone or the
        friction, so the duty that moves the model's steer is the law's (``u_model``).
        """
        def fed(u, y_steer_rad, y_gyro_radps):
            return update(self.u_model, y_steer_rad, y_gyro_radps)
        return fed

    def _command_compensated(self, x, excitation, steer_deg, y_steer_rad=0.0, y_gyro_radps=0.0):
        """The law's command, then the compensations added to its rounded duty (``controller`` section).

        Dead zone: ``+ deadzone`` in the direction of the law's duty (none at 0), so the motor
        leaves its band of no torque (the inverse of ``u_eff = sign(u) max(|u| - width, 0)``).
        Friction: ``+ friction_duty * clip(delta_dot / 0.05 rad/s, -1, 1)``, the dry friction's
        own direction and smoothing (``ev3bike.physics.effects.Coulomb``), from the estimate.
        """
        u, pct, cut = self._law_command(x, excitation, steer_deg, y_steer_rad, y_gyro_radps)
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

    def reset(self, u_prev=0.0, older=()):
        """Forget the previous duties: ``u_prev`` the duty the motor holds now, ``older`` the ones
        before it (most recent first; the rest 0)."""
        h = len(self.past)
        self.u_prev = u_prev
        self.past = ([u_prev] + list(older[:h - 1]) + [0.0] * h)[:h]

    def set_speed(self, speed_mps, latency_s=None):
        """Take the law's constants at ``speed_mps`` (m/s) and, for a law scheduled on it, the measured
        steer latency ``latency_s`` (s; None: the law's default). Cheap when neither changed."""
        if speed_mps == self.speed_mps and latency_s == self.latency_s:
            return
        self.speed_mps = speed_mps
        if latency_s is not self.latency_s:     # a law not scheduled on it never stores one (the class's None)
            self.latency_s = latency_s
        self._command_at(self, self.schedule, speed_mps)
