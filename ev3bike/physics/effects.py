"""The library of physical effects the nominal bike model lacks: one implementation each.

Every effect follows the protocol of :mod:`ev3bike.physics.effectbase`: named
parameters with units and bounds, internal states kept in the plant's state
array, and hooks where it acts on the bike (the duty path, the steer torque,
the mechanics, the gyro, the speed). The simulated bike steps them inside
:class:`ev3bike.physics.plant.Plant`; the model lab uses the same objects as
candidate models.

For the lab each effect also gives the *tick-level* form of its hook over a
whole log (``duty_sequence``, ``gyro_correct``): with the duty held over a
100 Hz tick, the exact average of the continuous hook over the tick, which is
what a zero-order-hold discrete model needs (see each docstring). One fit of a
10-minute log then takes milliseconds instead of a plant integration. The
steer play has no such form: the lab steps the plant itself for it, from the
states of a Kalman filter over the two-body plant (:mod:`ev3bike.lab.playfilter`).

``null`` (class attribute, per parameter) is the value at which an effect
vanishes; ``realistic`` the size a LEGO bike plausibly shows; ``search`` the range
the lab searches when it fits the parameter.

Parse the simulator's ``--effect`` specs with :func:`parse_effect`
(``"deadzone:width=0.08"``); the library is :data:`EFFECTS`. ``docs/effects.md``
tells each effect's story at more length.
"""
import math

import numpy as np

from ev3bike.errors import ConfigError
from ev3bike.physics.effectbase import (DutyEffect, Effect, GyroEffect, LabEffect, ParamSpec, PlayEffect,
                                        SpeedEffect, TorqueEffect)

__all__ = ["EFFECTS", "make_effect", "parse_effect", "DeadZone", "Saturation", "Gain", "Battery",
           "Delay", "Lag", "Coulomb", "Backlash", "GyroBias", "GyroScale", "Speed"]


# ---------------------------------------------------------------- duty path
class StaticDuty(DutyEffect):
    """A memoryless map of the duty: the same at every substep and over a tick.

    ``static`` maps an array of duties (the lab's logs, a batch of bikes); ``static_float`` one duty
    as a Python float (the simulated bike's substeps, ``Plant.step_floats``), the same numbers to
    the bit without numpy's cost per call on one number (``tests/physics/test_effect_stages.py``
    checks the two agree, edges of each map included).
    """

    #: its hook reads the duty and ``ctx.battery_v`` alone, no state: where both are held (a call of
    #: ``Plant.step_floats``) every substep gives the same float, so the plant asks it once
    duty_is_static = True

    def duty(self, u, states, ctx):
        if type(u) is float:
            return self.static_float(u, ctx.battery_v)
        return self.static(np.asarray(u, dtype=float), ctx.battery_v)

    def duty_sequence(self, u, dt, battery_v=None):
        """Tick-level effective duty over a log (1-D ``u``, one entry per tick)."""
        return self.static(np.asarray(u, dtype=float), battery_v)


class DeadZone(StaticDuty):
    name = "deadzone"
    title = "motor dead zone"
    story = ("The EV3 motor's brushes, gearbox and the fork's load need a minimum current before "
             "the steer turns: a band of small duties produces no torque (ev3dev #515: 'below 20% "
             "to 30% power the motor may not even turn when loaded'). Acts on the duty between "
             "the brick and the motor: u_eff = sign(u) max(|u| - width, 0) (the shifted dead zone "
             "of MATLAB's idDeadZone).")
    signature = ("Residuals correlate with u inside |u| < width: the model predicts steer motion for "
                 "small commands that the bike does not make; worst windows are where |u| is small.")
    parameters = (ParamSpec("width", 0.08, 0.0, 0.5, "duty fraction", "half-width of the band of no torque"),)
    null = {"width": 0.0}
    search = {"width": (0.0, 0.3)}

    def static(self, u, battery_v):
        return np.sign(u) * np.maximum(np.abs(u) - self.width, 0.0)

    def static_float(self, u, battery_v):
        # sign(u) (|u| - w) beyond the band: u - w above it, u + w (= -((-u) - w), the same float) below
        w = self.width
        return u - w if u > w else (u + w if u < -w else 0.0)


class Saturation(StaticDuty):
    name = "saturation"
    title = "duty saturation"
    story = ("A tired battery and the H-bridge's current limit cap the torque the steer motor gives: "
             "above `limit` a larger duty adds nothing. Acts on the duty: u_eff = clip(u, -limit, limit).")
    signature = ("Residuals near zero for small |u| that grow when |u| > limit; the model over-predicts "
                 "the response to large commands.")
    parameters = (ParamSpec("limit", 0.25, 0.01, 1.0, "duty fraction", "largest effective duty"),)
    null = {"limit": 1.0}
    search = {"limit": (0.03, 1.0)}

    def static(self, u, battery_v):
        return np.clip(u, -self.limit, self.limit)

    def static_float(self, u, battery_v):
        limit = self.limit
        return -limit if u < -limit else (limit if u > limit else u)


class Gain(StaticDuty):
    name = "gain"
    title = "actuator gain error"
    story = ("The thesis's k = Vmax kt/Ra comes from one motor on one day (2.4); motor constant, "
             "winding resistance and gear efficiency differ between motors. Acts on the duty: "
             "u_eff = gain u, i.e. the steer torque per duty is `gain` times the model's.")
    signature = ("Residual proportional to the input's effect: lag-0 residual-input cross-correlation, "
                 "errors largest where |u| is large.")
    parameters = (ParamSpec("gain", 0.7, 0.2, 3.0, "-", "torque per duty relative to the model"),)
    null = {"gain": 1.0}
    search = {"gain": (0.3, 2.5)}

    def static(self, u, battery_v):
        return self.gain * u

    static_float = static


class Battery(StaticDuty):
    name = "battery"
    title = "battery-voltage dependence of the actuator gain"
    story = ("The duty is a fraction of the battery voltage, so the steer torque is kt/Ra D V_batt; the "
             "model's k holds at one voltage v_ref (thesis 2.4, k = Vmax kt/Ra) and the bike weakens as "
             "the battery sags under load and drains (thesis ch. 4). Acts on the duty: "
             "u_eff = u V_batt / v_ref, with the logged battery voltage.")
    signature = ("Residual correlates with u (V_batt - v_ref): a gain error that drifts with the voltage, "
                 "larger when the motors draw current and late in a ride.")
    parameters = (ParamSpec("v_ref", 9.0, 4.0, 15.0, "V", "battery voltage at which the model's motor constant holds"),)
    null = {"v_ref": None}
    search = {"v_ref": (5.0, 14.0)}
    #: logged signals it reads besides the duty (the lab counts each as a parameter)
    extra_signals = ("battery_v",)

    def static(self, u, battery_v):
        if battery_v is None:
            return u
        return u * np.asarray(battery_v, dtype=float) / self.v_ref

    def static_float(self, u, battery_v):
        return u if battery_v is None else u * float(battery_v) / self.v_ref


class Delay(DutyEffect):
    name = "delay"
    title = "actuator delay"
    story = ("On the brick the duty reaches the motor some milliseconds after the sensors were read: "
             "the tick's computation, the sysfs write and the driver's PWM update. Acts on the duty: "
             "u_eff(t) = u_cmd(t - delay_s).")
    signature = ("Residual-input cross-correlation at small positive lags; the residual leads fast "
                 "manoeuvres; k-step errors grow fastest at short horizons.")
    parameters = (ParamSpec("delay_s", 0.02, 0.0, 0.1, "s", "transport delay of the duty"),)
    null = {"delay_s": 0.0}
    search = {"delay_s": (0.0, 0.08)}
    #: substep resolution of the delay line (the delay is rounded to whole substeps; a substep
    #: finer than this is refused, :meth:`line_substeps`)
    min_substep_s = 0.0005
    #: its float hook takes its states as a Python list too (Plant.float_states)
    list_states = True

    def __init__(self, **values):
        Effect.__init__(self, **values)
        # state 0: write index; states 1..: the delay line, one entry per substep
        self.n_states = 1 + max(1, int(math.ceil(self.delay_s / self.min_substep_s)))
        self.max_substep_s = 0.001 if self.delay_s > 0 else None
        #: the delay its line holds (None: none), which must be a whole number of the substeps it is
        #: stepped with: the line counts substeps (the simulated bike refuses one off its grid)
        self.line_s = self.delay_s if self.delay_s > 0 else None
        self._line_dt = self._line_n = None         # duty: the substep last seen, the line's length for it

    def duty(self, u, states, ctx):
        if self.delay_s <= 0:
            return u
        dt = ctx.dt
        if dt != self._line_dt:                     # the line's length for this substep, kept (one dt a ride)
            self._line_dt, self._line_n = dt, self.line_substeps(dt)
        n = self._line_n
        if type(u) is float and (type(states) is list or states.ndim == 1):
            # one bike in floats (Plant.step_floats; its states a list of their own, or a view of the
            # state array): the line's items, the same numbers as below
            idx = int(states[0]) % n
            out = float(states[1 + idx])
            states[1 + idx] = u
            states[0] = (idx + 1) % n
            return out
        line = states[..., 1:1 + n]
        idx = int(np.ravel(states[..., 0])[0]) % n
        out = np.array(line[..., idx], copy=True)   # written n substeps ago
        line[..., idx] = u
        states[..., 0] = (idx + 1) % n
        return out

    def line_substeps(self, dt):
        """How many substeps of ``dt`` (s) the line holds the duty: the delay in whole substeps. A
        substep finer than the line's resolution (:attr:`min_substep_s`: its states were sized for
        that) is refused (ValueError, one line), where the line cut short would shorten the delay."""
        n = max(1, int(round(self.delay_s / dt)))
        if n > self.n_states - 1:
            raise ValueError("delay: a %g-ms substep is finer than its line holds (%d substeps, for %g ms and "
                             "coarser): step it at %g ms or more" % (dt * 1e3, self.n_states - 1,
                                                                     self.min_substep_s * 1e3, self.min_substep_s * 1e3))
        return n

    def duty_sequence(self, u, dt, battery_v=None):
        """Tick average of the delayed duty: ``(1 - f) u[k-m] + f u[k-m-1]``, ``delay_s = (m + f) Ts``.

        ``u`` is one log's duty (1-D) or a batch of them (time along the last axis).
        """
        u = np.asarray(u, dtype=float)
        m = int(math.floor(self.delay_s / dt + 1e-9))
        f = self.delay_s / dt - m
        # along the last axis, so that a batch of duty histories (one row each) works too
        pad = np.concatenate([np.zeros(u.shape[:-1] + (m + 1,)), u], axis=-1)
        n = u.shape[-1]
        return late_duty(pad[..., 1:n + 1], pad[..., 0:n], f)


def late_duty(u, u_before, f):
    """The duty a tick's plant sees when the tick's duty ``u`` starts ``f`` of a tick late (0 <= f < 1),
    ``u_before`` driving it until then, as the tick's average: ``(1 - f) u + f u_before``
    (:meth:`Delay.duty_sequence`'s form; the lab's replays step the same form tick by tick)."""
    return (1.0 - f) * u + f * u_before


class Lag(DutyEffect):
    name = "lag"
    title = "actuator lag"
    story = ("The torque reaches the fork more slowly than the duty changes: the driver's PWM "
             "filtering and the flexible plastic between motor and fork (the motor's electrical "
             "La/Ra ~ 1 ms is too short to matter; the thesis's tau = 0.043 s is the mechanical "
             "J/beta already in the model). Acts on the duty: tau_s u_eff' = u_cmd - u_eff.")
    signature = ("Residual correlates with du/dt; cross-correlation at lags of one to a few ticks; "
                 "error grows with frequency.")
    parameters = (ParamSpec("tau_s", 0.03, 0.0, 0.5, "s", "time constant of the torque lag"),)
    null = {"tau_s": 0.0}
    search = {"tau_s": (0.0, 0.15)}
    n_states = 1
    list_states = True          # its float hook takes its state as a Python list too (Plant.float_states)

    def duty(self, u, states, ctx):
        if self.tau_s <= 0:
            return u
        a = math.exp(-ctx.dt / self.tau_s)
        if type(u) is float and (type(states) is list or states.ndim == 1):   # one bike in floats: the same numbers
            z = a * float(states[0]) + (1.0 - a) * u
            states[0] = z
            return z
        z = a * states[..., 0] + (1.0 - a) * np.asarray(u, dtype=float)
        states[..., 0] = z
        return z

    def duty_sequence(self, u, dt, battery_v=None):
        """Exact tick average: ``u_k + (z_k - u_k) tau/Ts (1 - a)``, ``z_{k+1} = a z_k + (1 - a) u_k``."""
        from scipy.signal import lfilter
        u = np.asarray(u, dtype=float)
        if self.tau_s <= 1e-6:
            return u
        a = math.exp(-dt / self.tau_s)
        z = lfilter([0.0, 1.0 - a], [1.0, -a], u)
        return u + (z - u) * (self.tau_s / dt) * (1.0 - a)


# ---------------------------------------------------------------- mechanics
class Coulomb(TorqueEffect):
    name = "coulomb"
    title = "steer Coulomb friction"
    story = ("The fork turns in LEGO beams on plastic axles and the steer motor's gears rub: together "
             "they oppose steering with a torque that does not depend on how fast the steer turns "
             "(Armstrong-Helouvry et al. 1994). Acts on the steer motor shaft: "
             "T -= torque_nm tanh(rate / 0.05 rad/s) (the tanh keeps the integrator from chattering).")
    signature = ("A sign-like residual that flips at every steer-rate reversal; residual of opposite "
                 "sign for left and right steering.")
    parameters = (ParamSpec("torque_nm", 0.006, 0.0, 0.1, "N m", "dry friction torque at the steer"),)
    null = {"torque_nm": 0.0}
    search = {"torque_nm": (0.0, 0.03)}
    eps_radps = 0.05

    def friction_nm(self, rate):
        if type(rate) is float:
            # one rate: numpy's tanh of it (the same loop as on an array: libm's tanh rounds otherwise),
            # without converting it to an array first; friction_of_rate's line, where the plant's hooks
            # call this method
            return self.torque_nm * float(np.tanh(rate / self.eps_radps))
        return self.torque_nm * np.tanh(np.asarray(rate, dtype=float) / self.eps_radps)

    def friction_of_rate(self):
        """:meth:`friction_nm` of one float as a closure: its attribute reads (an ``Effect`` with a
        ``__getattr__`` is read through the slow path) and the method's type test cost more than its
        arithmetic. numpy's tanh, not ``math.tanh``: with numpy 2.4's AVX-512 loop a third of random
        rates differ by 1-3 ulps (tests/physics/test_effect_stages.py checks the two agree)."""
        torque_nm, eps_radps, tanh = self.torque_nm, self.eps_radps, np.tanh

        def friction_nm(rate):
            return torque_nm * float(tanh(rate / eps_radps))
        return friction_nm


class Backlash(PlayEffect):
    name = "backlash"
    title = "steer backlash (play)"
    story = ("The steer motor drives the fork through LEGO gears with play, and the plastic flexes "
             "(thesis ch. 4: 'steer play and flexible plastic'). The encoder sits on the motor, so it "
             "shows the fork only up to the play, and at every reversal the motor turns through the "
             "gap without moving the fork. Acts on the mechanics: the plant splits motor shaft and "
             "fork, coupled when |motor - fork| exceeds width_rad/2 (stiff, damped contact).")
    signature = ("Steer residual bursts after each reversal of the duty: the encoder jumps by the play "
                 "while the fork, without motor torque, keeps going; a small limit cycle about upright.")
    parameters = (ParamSpec("width_rad", 0.06, 0.0, 0.3, "rad", "total play between motor and fork"),)
    null = {"width_rad": 0.0}
    search = {"width_rad": (0.0, 0.2)}
    #: the lab's state filter over the play decides a contact mode per substep, which makes the
    #: fit's cost rough on the 1e-4 rad scale: the derivative for the standard error looks wider
    stderr_step = 0.02
    #: contact stiffness (N m/rad) and damping (N m s/rad) of the teeth and the plastic
    contact_stiffness = 5.0
    contact_damping = 0.03
    max_substep_s = 0.001

    def __init__(self, **values):
        PlayEffect.__init__(self, **values)
        if self.width_rad <= 0:
            self.steer_play = None      # no play: the rigid steer (the effect vanishes at its null)

    def steer_play(self):
        return 0.5 * self.width_rad, self.contact_stiffness, self.contact_damping


# ---------------------------------------------------------------- sensors
class GyroBias(GyroEffect):
    name = "gyro_bias"
    title = "gyro bias drift"
    story = ("The EV3 gyro is calibrated once, still on the kickstand (thesis 3.2), then its offset "
             "drifts with temperature ('readings keep changing even when the robot is still'). "
             "Acts on the gyro reading: reading += rate_dps_per_s * t (t since the ride started).")
    signature = ("A residual whose mean ramps slowly; slowly decaying residual ACF; the error grows with "
                 "the time since start.")
    parameters = (ParamSpec("rate_dps_per_s", 0.1, -2.0, 2.0, "deg/s per s", "drift rate of the gyro offset"),)
    null = {"rate_dps_per_s": 0.0}
    search = {"rate_dps_per_s": (-0.5, 0.5)}

    def bias_rps(self, t):
        if type(t) is float:
            return math.radians(self.rate_dps_per_s) * t
        return math.radians(self.rate_dps_per_s) * np.asarray(t, dtype=float)

    def gyro_forward(self, reading, t):
        return reading + self.bias_rps(t)

    def gyro_correct(self, reading, t):
        """The inverse: the reading without the effect (the lab's estimator uses it)."""
        return reading - self.bias_rps(t)


class GyroScale(GyroEffect):
    name = "gyro_scale"
    title = "gyro scale error"
    story = ("The thesis measured a 0.985 gain for its gyro (2.6); another gyro, or one mounted "
             "slightly tilted, has another sensitivity. Acts on the gyro reading: reading *= scale.")
    signature = "The gyro residual is proportional to the gyro signal itself (lag-0 residual-output correlation)."
    parameters = (ParamSpec("scale", 1.1, 0.5, 2.0, "-", "gyro sensitivity relative to the model"),)
    null = {"scale": 1.0}
    search = {"scale": (0.6, 1.6)}

    def gyro_forward(self, reading, t):
        return self.scale * reading

    def gyro_correct(self, reading, t):
        return reading / self.scale


class Speed(SpeedEffect):
    name = "speed"
    title = "speed dependence"
    story = ("The nominal lab model, like a gains file, is frozen at one design speed (0.9 * 0.59 = "
             "0.531 m/s in the thesis), but the bike rides at the speed its drive motor and battery "
             "give it, and the lateral dynamics change a lot with speed (the lqrd gain at 0.3 m/s is "
             "twice that at 0.531). Acts on the speed the dynamics use: v = v_mps. The simulated bike "
             "always rides at its world's speed; this is what the lab adds to a frozen model, and the "
             "fitted v_mps should match the logged speed.")
    signature = ("The unstable modes grow at the wrong rate: k-step errors grow with the horizon in every "
                 "window and correlate with the speed.")
    parameters = (ParamSpec("v_mps", 0.4, 0.05, 3.0, "m/s", "forward speed of the lateral dynamics"),)
    null = {"v_mps": None}
    search = {"v_mps": (0.15, 1.2)}

    def frozen_speed(self, speed_mps):
        return self.v_mps


#: The library, by name, in the order the lab tries them.
EFFECTS = {cls.name: cls for cls in (
    DeadZone, Coulomb, Backlash, Delay, Lag, Gain, Battery, Saturation, GyroBias, GyroScale, Speed)}


def make_effect(name, **values):
    """The effect ``name`` with the given parameter values (others at their realistic defaults)."""
    cls = EFFECTS.get(name)
    if cls is None:
        raise ConfigError("effect", "unknown effect %r (known: %s)" % (name, ", ".join(EFFECTS)))
    try:
        return cls(**values)
    except ValueError as exc:
        raise ConfigError("effect %s" % name, str(exc))


def parse_effect(spec):
    """``"deadzone:width=0.08"`` -> ``DeadZone(width=0.08)``; ``"lag"`` -> its default size.

    Several parameters are separated by commas: ``"name:a=1,b=2"``.
    """
    text = str(spec).strip()
    name, _, rest = text.partition(":")
    values = {}
    for item in filter(None, (s.strip() for s in rest.split(","))):
        key, eq, val = item.partition("=")
        if not eq:
            raise ConfigError("effect %s" % name, "expected key=value, got %r" % item)
        try:
            values[key.strip()] = float(val)
        except ValueError:
            raise ConfigError("effect %s.%s" % (name, key.strip()), "not a number: %r" % val)
    return make_effect(name.strip(), **values)
