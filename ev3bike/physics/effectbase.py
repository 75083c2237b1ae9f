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
4. the mechanics (rigid steer, or motor and fork split by ``steer_play``);
5. ``advance(states, ctx)``      internal states that evolve on their own (gyro bias);

and ``gyro(rate, states, ctx)`` when it reads the sensors. Hooks work on batches:
``u``, ``ctx.speed`` and so on are arrays with a leading batch axis (or scalars),
``states`` is a writable view of shape ``(..., n_states)``. A hook changes its
states in place and returns the transformed signal; the default hooks pass the
signal through unchanged.

Each effect documents ``story`` (what it is on the LEGO bike and where it acts)
and ``signature`` (how it shows in the residuals of a model that lacks it).
"""
from collections import namedtuple

ParamSpec = namedtuple("ParamSpec", "name default lower upper unit doc")
ParamSpec.__doc__ = "A parameter of an effect: default value, bounds (inclusive), unit and meaning."


class Context(object):
    """What a hook may read about the current substep.

    ``dt`` substep (s); ``t`` time (s); ``speed`` measured forward speed (m/s);
    ``battery_v`` battery voltage (V, None when unknown); ``x`` the fork state
    ``[theta, delta, theta_dot, delta_dot]`` (..., 4); ``steer_rate`` the motor
    shaft's rate in steer radians per second (equal to ``delta_dot`` for a rigid
    steer); ``u_cmd`` the duty fraction the brick sent.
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

    def advance(self, states, ctx):
        pass

    def gyro(self, rate, states, ctx):
        return rate

    #: ``None`` for a rigid steer, or a callable returning
    #: ``(half_width_rad, stiffness_nm_per_rad, damping_nms)``: the plant then
    #: gives the motor shaft and the fork their own angles, coupled through the play.
    steer_play = None
