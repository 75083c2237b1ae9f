"""Physical effects the nominal bike model lacks: one implementation each.

Every effect is a small object with named parameters (units and bounds), its
own internal state, and hooks at the place where it acts on the real bike:

==============  =============================================================
stage           hook (all arrays are batches: one entry per simulated bike)
==============  =============================================================
``duty``        ``duty(u, t, dt, battery_v) -> u_eff``: the duty fraction the
                motor really turns into torque (``k u_eff``), called once per
                integration step with the duty commanded now.
``torque``      ``steer_torque(x, T) -> T``: the steer torque acting on the fork
                given the state ``x`` (n, 4) (friction adds to it).
``steer``       ``steer_rad(delta) -> reading``: what the steer encoder shows
                for the fork angle (called once per tick, has memory).
``gyro``        ``gyro_rps(rate, t) -> reading``: what the gyro shows for the
                lean rate (rad/s, before the 0.985 gain of the bike file).
``speed``       ``speed_mps(v) -> v``: the forward speed the lateral dynamics
                run at.
==============  =============================================================

The same objects serve the model lab as candidate models: there each effect
also offers the tick-level form of its hook over a whole log (``*_sequence``)
so one fit evaluates a 10-minute log in milliseconds. The tick-level forms are
the exact averages of the continuous hooks over a 100 Hz tick of constant duty
(what a zero-order-hold discrete model needs), see each docstring.

Parse the simulator's ``--effect`` specs with :func:`parse_effect`
(``"deadzone:width=0.08"``) and list the library with :data:`EFFECTS`.
The physical story and the residual signature of each effect are in
``docs/effects.md`` as well as in the class docstrings.
"""
import math
from collections import namedtuple

import numpy as np

from ev3bike.errors import ConfigError

Param = namedtuple("Param", "name unit lo hi null default doc")
Param.__doc__ = """One parameter: ``null`` is the value at which the effect vanishes,
``default`` a realistic size for a LEGO bike, ``lo``/``hi`` the physical bounds."""


class Effect(object):
    """Base class: parameters by name, a batch of internal states."""

    name = "effect"
    stage = None
    params = ()
    story = ""
    signature = ""

    def __init__(self, **values):
        known = {p.name: p for p in self.params}
        for key in values:
            if key not in known:
                raise ConfigError("%s.%s" % (self.name, key),
                                  "unknown parameter (known: %s)" % ", ".join(sorted(known)))
        self.values = {}
        for p in self.params:
            v = float(values.get(p.name, p.default))
            if not (p.lo <= v <= p.hi) or math.isnan(v):
                raise ConfigError("%s.%s" % (self.name, p.name),
                                  "%g %s is outside [%g, %g]" % (v, p.unit, p.lo, p.hi))
            self.values[p.name] = v
        self.reset(1)

    def __getattr__(self, key):
        values = self.__dict__.get("values")
        if values is not None and key in values:
            return values[key]
        raise AttributeError(key)

    def with_values(self, **values):
        """A new effect of the same kind with some parameters changed."""
        merged = dict(self.values)
        merged.update(values)
        return type(self)(**merged)

    def reset(self, n):
        """Start a batch of ``n`` bikes (internal states at rest)."""
        self.n = n

    def spec(self):
        """The ``--effect`` form of this effect (inverse of :func:`parse_effect`)."""
        return "%s:%s" % (self.name, ",".join("%s=%.6g" % (p.name, self.values[p.name])
                                              for p in self.params))

    def __repr__(self):
        return "%s(%s)" % (type(self).__name__, ", ".join(
            "%s=%.4g" % (p.name, self.values[p.name]) for p in self.params))


# ---------------------------------------------------------------- duty path
class DutyEffect(Effect):
    stage = "duty"

    def duty(self, u, t, dt, battery_v=None):
        return self.static(np.asarray(u, dtype=float), battery_v)

    def duty_sequence(self, u, dt, battery_v=None):
        """Tick-level effective duty over a whole log (1-D ``u``, one entry per tick)."""
        return self.static(np.asarray(u, dtype=float), battery_v)

    def static(self, u, battery_v):
        raise NotImplementedError


class DeadZone(DutyEffect):
    """Motor dead zone: small duties do not turn the steer motor.

    Story: the EV3 motor's gearbox and brushes need a minimum current before the
    shaft turns; under the fork's load this shows as a band of duty around zero
    that produces no torque (ev3dev #515: "below 20% to 30% power the motor may
    not even turn when loaded"). Acts on the duty: ``u_eff = sign(u) max(|u| - w, 0)``
    (the shifted dead zone of MATLAB's ``idDeadZone``).
    Signature: residuals correlate with u inside |u| < w; the model predicts
    steer motion for small commands that the bike does not make.
    """

    name = "deadzone"
    params = (Param("width", "duty fraction", 0.0, 0.5, 0.0, 0.08,
                    "half-width of the band of no torque"),)

    def static(self, u, battery_v):
        return np.sign(u) * np.maximum(np.abs(u) - self.width, 0.0)


class Saturation(DutyEffect):
    """Duty saturation: the motor delivers no more than ``limit`` of full torque.

    Story: a tired battery and the H-bridge's current limit cap the torque the
    steer motor can give; above the limit a larger duty adds nothing.
    Acts on the duty: ``u_eff = clip(u, -limit, limit)``.
    Signature: residuals near zero for small |u| that grow when |u| > limit;
    the model over-predicts the response to large commands.
    """

    name = "saturation"
    params = (Param("limit", "duty fraction", 0.01, 1.0, 1.0, 0.25,
                    "largest effective duty"),)

    def static(self, u, battery_v):
        return np.clip(u, -self.limit, self.limit)


class Gain(DutyEffect):
    """Actuator gain error: the motor's torque per duty is ``gain`` times the model's.

    Story: the thesis's ``k = Vmax kt/Ra`` comes from one motor on one day; the
    motor constant, the winding resistance and the gear efficiency differ from
    motor to motor. Acts on the duty: ``u_eff = gain u``.
    Signature: residual proportional to the input's effect, lag-0 residual-input
    cross-correlation; errors largest where |u| is large.
    """

    name = "gain"
    params = (Param("gain", "-", 0.2, 3.0, 1.0, 0.7, "torque per duty relative to the model"),)

    def static(self, u, battery_v):
        return self.gain * u


class Battery(DutyEffect):
    """Battery-voltage dependence of the actuator gain.

    Story: the duty cycle is a fraction of the battery voltage, so the torque is
    ``kt/Ra * D * V_batt``; the model's k was found at one voltage ``v_ref``
    (thesis 2.4: ``k = Vmax kt/Ra``), and the bike weakens as the battery drains
    (thesis ch. 4: "battery charge changing the behaviour").
    Acts on the duty: ``u_eff = u * V_batt / v_ref`` (needs the logged battery voltage).
    Signature: residual correlates with ``u (V_batt - v_ref)``: a gain error that
    drifts with the voltage over a ride.
    """

    name = "battery"
    params = (Param("v_ref", "V", 4.0, 12.0, float("nan"), 9.0,
                    "battery voltage at which the model's motor constant holds"),)

    def static(self, u, battery_v):
        if battery_v is None:
            return u
        return u * np.asarray(battery_v, dtype=float) / self.v_ref


class Delay(DutyEffect):
    """Actuator delay: the duty reaches the motor ``delay_s`` after it is commanded.

    Story: on the brick the duty is written late in the tick and the motor
    driver's PWM update and the sysfs write add transport delay; at 100 Hz a few
    milliseconds of computation shift every command.
    Acts on the duty: ``u_eff(t) = u(t - delay_s)``. Tick-level form: the average
    over the tick of the delayed piecewise-constant duty,
    ``(1 - f) u[k - m] + f u[k - m - 1]`` with ``delay_s = (m + f) Ts``.
    Signature: residual-input cross-correlation at small positive lags; the
    residual leads fast manoeuvres.
    """

    name = "delay"
    params = (Param("delay_s", "s", 0.0, 0.2, 0.0, 0.02, "transport delay of the duty"),)

    def reset(self, n):
        self.n = n
        self._hist = []   # (time the command was set, its values)

    def duty(self, u, t, dt, battery_v=None):
        u = np.asarray(u, dtype=float)
        if self.delay_s <= 0:
            return u
        if not self._hist or np.any(self._hist[-1][1] != u):
            self._hist.append((t, np.array(u, copy=True)))
        target = t - self.delay_s + 1e-12
        out = np.zeros_like(u)
        keep = 0
        for i, (ti, ui) in enumerate(self._hist):
            if ti <= target:
                out = ui
                keep = i
            else:
                break
        del self._hist[:keep]
        return out

    def duty_sequence(self, u, dt, battery_v=None):
        u = np.asarray(u, dtype=float)
        m = int(math.floor(self.delay_s / dt + 1e-9))
        f = self.delay_s / dt - m
        pad = np.concatenate([np.zeros(m + 1), u])
        n = len(u)
        now = pad[1:n + 1]    # u[k - m]
        before = pad[0:n]     # u[k - m - 1]
        return (1.0 - f) * now + f * before


class Lag(DutyEffect):
    """Actuator lag: the torque follows the duty through a first-order lag ``tau_s``.

    Story: the motor's electrical time constant (La/Ra ~ 1 ms for the EV3 motor)
    is short, but the driver's PWM filtering and the flexible plastic between
    motor and fork make the torque reach the fork more slowly than the duty
    changes (the thesis's tau = 0.043 s is the mechanical constant already in
    the model through J and beta; this is an extra lag on top).
    Acts on the duty: ``tau_s u_eff' = u - u_eff``. Tick-level form: the exact
    average over a tick of constant duty,
    ``u_k + (z_k - u_k) tau/Ts (1 - a)``, ``z_{k+1} = a z_k + (1 - a) u_k``, ``a = exp(-Ts/tau)``.
    Signature: residual correlates with du/dt; cross-correlation at lags 1..few;
    error grows with frequency.
    """

    name = "lag"
    params = (Param("tau_s", "s", 0.0, 0.5, 0.0, 0.03, "time constant of the torque lag"),)

    def reset(self, n):
        self.n = n
        self._z = np.zeros(n)

    def duty(self, u, t, dt, battery_v=None):
        u = np.asarray(u, dtype=float)
        if self.tau_s <= 0:
            return u
        a = math.exp(-dt / self.tau_s)
        self._z = a * self._z + (1.0 - a) * u
        return self._z

    def duty_sequence(self, u, dt, battery_v=None):
        from scipy.signal import lfilter
        u = np.asarray(u, dtype=float)
        if self.tau_s <= 1e-6:
            return u
        a = math.exp(-dt / self.tau_s)
        # z[k] is the lag's state at the start of tick k (depends on u[<k]).
        z = lfilter([0.0, 1.0 - a], [1.0, -a], u)
        return u + (z - u) * (self.tau_s / dt) * (1.0 - a)


# ---------------------------------------------------------------- mechanics
class Coulomb(Effect):
    """Steer Coulomb friction: a constant torque opposing the fork's rotation.

    Story: the fork turns in LEGO beams on plastic axles, and the steer motor's
    gears rub; together they oppose steering with a torque that does not depend
    on the speed of turning (Armstrong-Helouvry 1994; the EV3 motor model's
    dry-friction term). Acts on the steer torque:
    ``T -= torque_nm tanh(delta_dot / eps)``, ``eps`` = 0.05 rad/s smooths the sign
    so the integrator does not chatter.
    Signature: a sign-like residual that flips at every steer-rate reversal;
    bias of opposite sign for left and right steering.
    """

    name = "coulomb"
    stage = "torque"
    eps_radps = 0.05
    params = (Param("torque_nm", "N m", 0.0, 0.1, 0.0, 0.006, "dry friction torque at the fork"),)

    def friction_nm(self, delta_dot):
        return self.torque_nm * np.tanh(np.asarray(delta_dot) / self.eps_radps)

    def steer_torque(self, x, T):
        x = np.asarray(x, dtype=float)
        return T - self.friction_nm(x[..., 3])


# ---------------------------------------------------------------- sensors
class Backlash(Effect):
    """Steer backlash (play): the encoder angle and the fork angle differ by up to ``width_rad/2``.

    Story: the steer motor drives the fork through LEGO gears with play, and the
    fork's plastic flexes (thesis ch. 4, "steer play and flexible plastic"). The
    encoder sits on the motor, so it shows the fork angle only up to the play:
    when the fork reverses, the reading stays put until the play is taken up.
    Modelled kinematically as a play operator on the steer reading (the fork's
    dynamics are the model's): ``m = clip(m, delta - w/2, delta + w/2)``.
    This ignores the short time the motor spends crossing the gap without load.
    Signature: steer residual bursts of size ~w/2 after each steer-rate reversal,
    a hysteresis loop between encoder and fork.
    """

    name = "backlash"
    stage = "steer"
    params = (Param("width_rad", "rad", 0.0, 0.3, 0.0, 0.06, "total play between motor and fork"),)

    def reset(self, n):
        self.n = n
        self._m = None

    def steer_rad(self, delta):
        delta = np.asarray(delta, dtype=float)
        h = 0.5 * self.width_rad
        if self._m is None:
            self._m = np.array(delta, copy=True)
        self._m = np.clip(self._m, delta - h, delta + h)
        return self._m


class GyroBias(Effect):
    """Gyro bias drift: after the calibration the gyro's offset keeps moving.

    Story: the EV3 gyro is calibrated once (mean reading with the kickstand down,
    thesis 3.2); its offset then drifts with temperature ("readings keep changing
    even when the robot is still"), so a constant offset builds up in the lean
    rate. Acts on the gyro reading: ``reading = rate + rate_dps_per_s * t`` (t from
    the start of the ride, in deg/s converted to rad/s).
    Signature: a residual with a slowly ramping mean; the residual ACF decays
    slowly; the error grows with time since start.
    """

    name = "gyro_bias"
    stage = "gyro"
    params = (Param("rate_dps_per_s", "deg/s/s", -1.0, 1.0, 0.0, 0.1,
                    "drift rate of the gyro offset"),)

    def bias_rps(self, t):
        return math.radians(1.0) * self.rate_dps_per_s * np.asarray(t, dtype=float)

    def gyro_rps(self, rate, t):
        return np.asarray(rate, dtype=float) + self.bias_rps(t)

    def gyro_correct(self, reading, t):
        """Inverse: the lean rate the reading means (used by the lab's estimator)."""
        return reading - self.bias_rps(t)


class GyroScale(Effect):
    """Gyro scale error: the gyro reads ``scale`` times what the model expects.

    Story: the thesis measured a 0.985 gain for its gyro (2.6); another gyro,
    or the same one mounted slightly tilted, has another sensitivity.
    Acts on the gyro reading: ``reading = scale * rate``.
    Signature: the gyro residual is proportional to the gyro signal itself;
    lag-0 residual-output correlation.
    """

    name = "gyro_scale"
    stage = "gyro"
    params = (Param("scale", "-", 0.5, 2.0, 1.0, 1.1, "gyro sensitivity relative to the model"),)

    def gyro_rps(self, rate, t):
        return self.scale * np.asarray(rate, dtype=float)

    def gyro_correct(self, reading, t):
        return reading / self.scale


class Speed(Effect):
    """Speed dependence: the lateral dynamics run at ``v_mps``, not at the model's frozen speed.

    Story: the gains and the nominal lab model are computed at one design speed
    (0.9 * 0.59 = 0.531 m/s in the thesis), but the bike rides at the speed its
    drive motor and battery give it; the lateral dynamics change a lot with
    speed (the lqrd gain at 0.3 m/s is twice that at 0.531 m/s).
    Acts on the speed: ``v = v_mps``. In the simulator the bike always rides at
    its world's speed, so this effect is what the lab adds to a model frozen at
    the design speed; the fitted ``v_mps`` should match the logged speed.
    Signature: errors correlate with the speed; the unstable modes' growth rate
    is wrong, so k-step errors grow with the horizon in every window.
    """

    name = "speed"
    stage = "speed"
    params = (Param("v_mps", "m/s", 0.05, 3.0, float("nan"), 0.4,
                    "forward speed of the lateral dynamics"),)

    def speed_mps(self, v):
        return np.full_like(np.asarray(v, dtype=float), self.v_mps)


#: The library, by name, in the order the lab tries them.
EFFECTS = {cls.name: cls for cls in (
    DeadZone, Coulomb, Backlash, Delay, Lag, Gain, Battery, Saturation,
    GyroBias, GyroScale, Speed)}

STAGES = ("duty", "torque", "steer", "gyro", "speed")


def make_effect(name, **values):
    """The effect ``name`` with the given parameter values (others at their defaults)."""
    cls = EFFECTS.get(name)
    if cls is None:
        raise ConfigError("effect", "unknown effect %r (known: %s)" % (name, ", ".join(EFFECTS)))
    return cls(**values)


def parse_effect(spec):
    """``"deadzone:width=0.08"`` -> ``DeadZone(width=0.08)``; ``"lag"`` -> default size.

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


def by_stage(effects, stage):
    return [e for e in effects if e.stage == stage]


def apply_duty(effects, u, t, dt, battery_v=None):
    """Chain every duty-stage effect in order (the plant's duty hook)."""
    for e in effects:
        if e.stage == "duty":
            u = e.duty(u, t, dt, battery_v)
    return u


def apply_torque(effects, x, T):
    for e in effects:
        if e.stage == "torque":
            T = e.steer_torque(x, T)
    return T


def apply_steer(effects, delta):
    for e in effects:
        if e.stage == "steer":
            delta = e.steer_rad(delta)
    return delta


def apply_gyro(effects, rate, t):
    for e in effects:
        if e.stage == "gyro":
            rate = e.gyro_rps(rate, t)
    return rate


def apply_speed(effects, v):
    for e in effects:
        if e.stage == "speed":
            v = e.speed_mps(v)
    return v
