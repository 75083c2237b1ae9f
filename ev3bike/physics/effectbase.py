"""The protocol every physical effect follows, so that one plant can carry any of them.

An effect is a small object with named, bounded parameters and, if it needs
them, internal states stored beside the bike's state in the plant's state array.
The plant calls its hooks at fixed places of the signal path, in this order,
every integration substep:

1. ``model_speed(speed, ctx)``  the forward speed the dynamics use;
2. ``duty(u, states, ctx)``      the duty fraction between the brick and the motor
   (dead zone, saturation, delay, lag, gain and battery voltage);
3. ``steer_torque(torque, states, ctx)`` extra torque on the steer motor's shaft,
   N m (Coulomb friction); ``torque`` is the sum so far, starting at 0;
   ``lean_torque(torque, states, ctx)`` extra torque about the lean axis (the
   ``T_theta`` of thesis eq. 2.5), N m, likewise summed from 0, added to the
   disturbance torque the plant is given (a friction about the lean axis: the
   lab's library has none, a test's hidden effect does);
4. the mechanics (rigid steer, or motor and fork split by ``steer_play``);
5. ``advance(states, ctx)``      internal states that evolve on their own (gyro bias);

and ``gyro(rate, states, ctx)`` when it reads the sensors. Hooks work on batches:
``u``, ``ctx.speed`` and so on are arrays with a leading batch axis (or scalars),
``states`` is a writable view of shape ``(..., n_states)``. A hook changes its
states in place and returns the transformed signal; the default hooks pass the
signal through unchanged.

Each effect documents ``story`` (what it is on the LEGO bike and where it acts)
and ``signature`` (how it shows in the residuals of a model that lacks it).

An effect of the library derives from exactly one *stage* class below
(:class:`DutyEffect`, :class:`TorqueEffect`, :class:`PlayEffect`,
:class:`GyroEffect`, :class:`SpeedEffect`). Each declares the plant's hook for
its place in the signal path and the tick-level form the model lab calls on a
whole log, and gives the plant's hook from the lab's form where one follows
from the other; a new effect implements the methods its stage leaves abstract
(``tests/physics/test_effect_stages.py`` checks every entry of the library).
"""
from collections import namedtuple

import numpy as np

ParamSpec = namedtuple("ParamSpec", "name default lower upper unit doc")
ParamSpec.__doc__ = "A parameter of an effect: default value, bounds (inclusive), unit and meaning."


class Context(object):
    """What a hook may read about the current substep.

    ``dt`` substep (s); ``t`` time (s); ``speed`` measured forward speed (m/s);
    ``battery_v`` battery voltage (V, None when unknown); ``x`` the fork state
    ``[theta, delta, theta_dot, delta_dot]`` (..., 4); ``steer_rate`` the motor
    shaft's rate in steer radians per second (equal to ``delta_dot`` for a rigid
    steer); ``u_cmd`` the duty fraction the brick sent. A hook reads it during its call and
    keeps nothing of it: the plain-float step (``Plant.step_floats``) sets one object's fields
    anew for each substep.
    """

    __slots__ = ("dt", "t", "speed", "battery_v", "x", "steer_rate", "u_cmd")

    def __init__(self, dt, t, speed, battery_v, x, steer_rate, u_cmd):
        self.dt, self.t, self.speed, self.battery_v = dt, t, speed, battery_v
        self.x, self.steer_rate, self.u_cmd = x, steer_rate, u_cmd


class Effect(object):
    """Base class: identity hooks, parameter checking and a readable repr."""

    #: registry key, e.g. ``"deadzone"``
    name = "effect"
    #: one-line human name
    title = ""
    #: what it is on the LEGO bike and where it acts
    story = ""
    #: how it shows in the residuals of a model without it
    signature = ""
    #: tuple of :class:`ParamSpec`
    parameters = ()
    #: number of internal states this effect keeps in the plant's state array
    n_states = 0
    #: the largest integration substep it tolerates (s), or None
    max_substep_s = None
    #: True when its plant hooks also take one bike in Python floats (``u``, ``torque``, ``rate`` and
    #: ``ctx``'s signals floats, ``states`` a 1-D view of the state array) and give the numbers of
    #: their array form to the bit, reading neither ``ctx.x`` nor the fork's part of the state array:
    #: :meth:`ev3bike.physics.plant.Plant.step_floats` then steps the bike without keeping that part
    #: up to date each substep, and the simulated bike's battery need not be stepped substep by
    #: substep unless the effect reads its voltage (``extra_signals``)
    float_hooks = False

    def __init__(self, **values):
        specs = {p.name: p for p in self.parameters}
        unknown = sorted(set(values) - set(specs))
        if unknown:
            raise ValueError("%s: unknown parameter %r (known: %s)" % (self.name, unknown[0], ", ".join(sorted(specs)) or "none"))
        self.values = {}
        for spec in self.parameters:
            value = float(values.get(spec.name, spec.default))
            if not (spec.lower <= value <= spec.upper):
                raise ValueError("%s.%s: %r is outside [%r, %r] %s" % (self.name, spec.name, value, spec.lower, spec.upper, spec.unit))
            self.values[spec.name] = value
        # each parameter an attribute too: the hooks read them every substep, and a name found only
        # by __getattr__ costs the failed lookup's exception first (~1 us a read)
        self.__dict__.update(self.values)

    def __getattr__(self, item):
        values = self.__dict__.get("values")
        if values is not None and item in values:
            return values[item]
        raise AttributeError(item)

    def __repr__(self):
        inner = ", ".join("%s=%r" % kv for kv in self.values.items())
        return "%s(%s)" % (type(self).__name__, inner)

    # -- hooks ------------------------------------------------------------
    def initial_states(self, states, x):
        """Fill this effect's states for a plant starting at fork state ``x`` (default zeros)."""
        states[...] = 0.0

    def model_speed(self, speed, ctx):
        return speed

    def duty(self, u, states, ctx):
        return u

    def steer_torque(self, torque, states, ctx):
        return torque

    def lean_torque(self, torque, states, ctx):
        return torque

    def advance(self, states, ctx):
        pass

    def gyro(self, rate, states, ctx):
        return rate

    #: ``None`` for a rigid steer, or a callable returning
    #: ``(half_width_rad, stiffness_nm_per_rad, damping_nms)``: the plant then
    #: gives the motor shaft and the fork their own angles, coupled through the play.
    steer_play = None


class LabEffect(Effect):
    """An effect with what the model lab needs on top of the plant's protocol.

    The library's effects take floats in their plant hooks (``float_hooks``; each stage's hook does
    where its signal is a float, and ``tests/physics/test_effect_stages.py`` checks every entry of
    the library against its array form, bit for bit).
    """

    float_hooks = True

    #: parameter name -> value at which the effect vanishes (None: no such value)
    null = {}
    #: parameter name -> (low, high) the lab searches
    search = {}
    #: where it acts, for people (the code asks ``isinstance`` of the stage classes below)
    stage = None
    #: step of the numerical derivative behind the fit's standard error, as a fraction of ``search``
    stderr_step = 1e-3
    #: the stage's methods a concrete effect must implement (checked by the tests)
    required = ()

    def spec(self):
        """The ``--effect`` form (inverse of :func:`ev3bike.physics.effects.parse_effect`)."""
        return "%s:%s" % (self.name, ",".join("%s=%.6g" % (p.name, self.values[p.name])
                                              for p in self.parameters))

    def param(self, name):
        for p in self.parameters:
            if p.name == name:
                return p
        raise KeyError(name)

    def null_value(self, param, model_speed_mps):
        """The value of ``param`` at which the effect vanishes for a model frozen at ``model_speed_mps``."""
        return type(self).null.get(param)


class DutyEffect(LabEffect):
    """Acts on the duty between the brick and the motor.

    Plant: ``duty(u, states, ctx)`` every substep. Lab: ``duty_sequence(u, dt, battery_v)``,
    the effective duty of each tick over a whole log (its exact tick average; time along
    the last axis).
    """

    stage = "duty"
    required = ("duty", "duty_sequence")

    def duty_sequence(self, u, dt, battery_v=None):
        raise NotImplementedError


class TorqueEffect(LabEffect):
    """An extra torque on the steer motor's shaft that depends on the shaft's rate.

    Lab: ``friction_nm(rate)`` (N m, opposing); the plant's ``steer_torque`` subtracts it.
    """

    stage = "torque"
    required = ("friction_nm",)

    def friction_nm(self, rate):
        raise NotImplementedError

    def steer_torque(self, torque, states, ctx):
        return torque - self.friction_nm(ctx.steer_rate)

    def friction_of_rate(self):
        """``friction_nm`` of one rate as a function of it, a Python float in and out, the same number
        (:meth:`ev3bike.physics.plant.Plant.step_floats` asks it at each substep's rate where this
        hook is the only one a substep but memoryless duty maps, run once a call: ``steer_torque`` not
        overridden, no states). The plant asks it once, when it is built: the effect's parameters must
        not change after that (none of the library's do). An effect may give
        a cheaper function than its method (a bound method's call, its type test and attribute reads
        were most of a Coulomb substep's extra)."""
        friction_nm = self.friction_nm
        return lambda rate: float(friction_nm(rate))


class PlayEffect(LabEffect):
    """Splits the steer into motor shaft and fork coupled through a play (the mechanics).

    Plant and lab: ``steer_play()`` -> ``(half_width_rad, stiffness_nm_per_rad, damping_nms)``,
    or the attribute ``steer_play = None`` when the play vanishes. No tick-level form: the lab
    steps the plant itself from a filter over the two-body steer.
    """

    stage = "mechanics"
    required = ("steer_play",)

    def steer_play(self):
        raise NotImplementedError


class GyroEffect(LabEffect):
    """Acts on the gyro reading.

    Lab: ``gyro_forward(reading, t)`` (the reading with the effect) and its inverse
    ``gyro_correct(reading, t)``; the plant's ``gyro`` is ``gyro_forward`` at the substep's time.
    """

    stage = "gyro"
    required = ("gyro_forward", "gyro_correct")

    def gyro_forward(self, reading, t):
        raise NotImplementedError

    def gyro_correct(self, reading, t):
        raise NotImplementedError

    def gyro(self, rate, states, ctx):
        return self.gyro_forward(rate, ctx.t)


class SpeedEffect(LabEffect):
    """Sets the forward speed the lateral dynamics use.

    Lab: ``frozen_speed(speed_mps)`` for a model frozen at one speed; the plant's
    ``model_speed`` applies it to the (batched) speed of every substep.
    """

    stage = "speed"
    required = ("frozen_speed",)

    def frozen_speed(self, speed_mps):
        raise NotImplementedError

    def model_speed(self, speed, ctx):
        if np.ndim(speed):
            return np.full_like(np.asarray(speed, dtype=float), self.frozen_speed(speed))
        return self.frozen_speed(speed)

    def null_value(self, param, model_speed_mps):
        return model_speed_mps       # vanishes at the model's own frozen speed


#: The stage classes, in the order the plant applies them.
STAGES = (SpeedEffect, DutyEffect, TorqueEffect, PlayEffect, GyroEffect)


def of_stage(effects, stage):
    """The effects of ``effects`` that belong to the stage class ``stage``, in order."""
    return [e for e in effects if isinstance(e, stage)]
