"""Bike parameters files: reading, checking, and the built-in sets.

A parameters file (YAML, format ``ev3bike-params/1``) describes one bike: the
geometry (wheelbase, trail, steer-axis tilt), the four rigid bodies — given
directly as tensors (the Meijaard benchmark) or as the thesis's blocks that
compose into them (the LEGO bike) —, the steer motor, the sensors, the drive
and the design weights. Two sets ship with the package and serve as templates:
``lego`` (the thesis's bike) and ``benchmark`` (Meijaard et al. 2007, Table 1).
``ev3bike/physics/data/*.yaml`` documents every key.

Every key is checked; a problem raises :class:`ev3bike.errors.ConfigError`
naming the key path (``bodies.rear_frame.mass: -0.1 is out of range (0, 1e+06]``), worded as
the gains file's loader words it (the checks of :mod:`ev3bike.onboard.schema`).
"""
import hashlib
import math
import os
from typing import Optional, Tuple

import numpy as np

from ev3bike.errors import ConfigError
from ev3bike.onboard.gains import fresh
from ev3bike.onboard.schema import (MATRIX_LIMIT, a_mapping, file_format, join, matrix, missing, no_unknown, number,
                                    vector)   # the gains loader's checks: one wording for both files
from . import inertia as _inertia
from .bodies import BODY_NAMES, Block, Body, inertia_from_blocks
from .records import Frozen, frozen

FORMAT = "ev3bike-params/1"
DATA_DIR = os.path.join(os.path.dirname(__file__), "data")


def builtin_names():
    """Names of the parameter sets shipped with the package."""
    return sorted(f[:-5] for f in os.listdir(DATA_DIR) if f.endswith(".yaml"))


@frozen
class MotorParams(Frozen):
    """Steer motor (thesis eq. 2.2, 2.7): ``T_delta = k u - beta delta_dot``, ``k = v_max kt/Ra``.

    ``inertia`` is the motor's J, added to ``M22`` (Appendix A: ``M22 = ... + J``).
    """

    kt_over_ra: float   # N m / V
    v_max: float        # V, the voltage at duty 100 %
    beta: float         # N m s / rad
    inertia: float      # kg m^2

    @property
    def k(self):
        """Torque at full duty, N m."""
        return self.v_max * self.kt_over_ra

    @property
    def tau(self):
        """Mechanical time constant ``J / beta`` (s): the thesis's tau = 0.043 s."""
        return self.inertia / self.beta


@frozen
class SensorParams(Frozen):
    """Encoder and gyro (thesis 2.6; Appendix A "sensors parameters")."""

    gyro_gain: float = 1.0               # measured rate = gain * theta_dot (thesis: 0.985)
    gyro_resolution_dps: float = 1.0     # quantisation step
    gyro_noise_power: float = 0.0        # white-noise power, (rad/s)^2 s
    gyro_noise_band_s: float = 0.03      # band of the noise block; variance = power / band
    gyro_offset_dps: float = 0.0
    encoder_resolution_deg: float = 1.0
    encoder_variance: float = 1e-7       # rad^2, the Kalman filter's Rn[0]

    @property
    def gyro_variance(self):
        """(rad/s)^2: ``varGyro = WN_power / WN_Ts`` (Appendix A)."""
        return self.gyro_noise_power / self.gyro_noise_band_s


@frozen
class DriveParams(Frozen):
    """Drive motor and rear wheel: duty (%) to steady forward speed (m/s)."""

    duty_speed: Tuple[Tuple[float, float], ...]   # ((duty_pct, speed_mps), ...)
    wheel_radius: float
    lag_s: float = 0.3


@frozen
class DesignParams(Frozen):
    """Weights and noise of the LQR + Kalman design (thesis 3.1, Appendix A)."""

    sample_time_s: float
    Q: np.ndarray           # 4x4 state weight
    R: np.ndarray           # 1x1 input weight
    Qn: np.ndarray          # 2x2 torque-noise covariance (lean, steer), N^2 m^2
    Rn: np.ndarray          # 2x2 measurement-noise covariance (encoder, gyro)
    design_speed: float
    speeds: Tuple[float, ...]
    # Beyond the thesis (docs/design.md, "latency and chatter"); 0 / False = the thesis's design.
    latency_s: float = 0.0             # sensor read -> duty write on the brick, s, in [0, Ts)
    duty_change_weight: float = 0.0    # per-tick weight on (u[k] - u[k-1])^2
    quantisation_noise: bool = False   # add q^2/12 of the encoder and gyro steps to Rn
    new_design: Optional[dict] = None  # Q, R, Qn, Rn of `ev3bike design --prediction` (lqr_delay) where they differ from the thesis's
    current_design: Optional[dict] = None  # those of `ev3bike design`'s lqr_current (no law flag) over new_design, and its duty_change_weight
    tuned_design: Optional[dict] = None    # `ev3bike design --tune`'s start weights over current_design and its search (_tuned)


@frozen
class BikeParams(Frozen):
    """Everything the model and the design need about one bike."""

    name: str
    gravity: float
    wheelbase: float        # w, m
    trail: float            # c, m
    steer_axis_tilt: float  # lambda, rad from vertical
    bodies: dict            # name -> Body, keys BODY_NAMES
    motor: Optional[MotorParams]
    sensors: SensorParams
    drive: Optional[DriveParams]
    design: DesignParams
    source: str             # built-in name or file path
    sha256: str             # of the file's bytes
    raw: dict               # the parsed YAML, for writers that copy it


# --------------------------------------------------------------------------
# checking helpers: the gains loader's (ev3bike.onboard.schema), so both files word a fault alike


class _Section:
    """A mapping being read key by key: remembers its path and every name asked for, and at the end
    refuses any other key, naming the ones it knows (:func:`ev3bike.onboard.schema.no_unknown`)."""

    def __init__(self, data, path, source):
        self.data, self.path, self.source = a_mapping(data, path, source), path, source
        self.known = []

    def key(self, name):
        return join(self.path, name)

    def has(self, name):
        if name not in self.known:
            self.known.append(name)
        return name in self.data

    def raw(self, name, default=None, required=True):
        if not self.has(name):
            if required:
                raise missing(self.key(name), self.source)
            return default
        return self.data[name]

    def number(self, name, default=None, required=True, **checks):
        value = self.raw(name, default, required)
        if value is None and not required:
            return default          # "key:" with nothing after it is the key left out
        return _number(value, self.key(name), self.source, **checks)

    def section(self, name, required=True):
        value = self.raw(name, None, required)
        if value is None and not required:
            return None
        return _Section(value, self.key(name), self.source)     # "key:" with nothing: not a mapping

    def done(self):
        no_unknown(self.data, self.path, self.source, self.known)


#: The largest magnitude any parameter may have (SI units: 1000 km, 1000 t, ...): no quantity of a
#: bike is this large, and the matrices would overflow or be singular (the gains file's limit too).
MAGNITUDE_LIMIT = MATRIX_LIMIT


def _number(value, key, source, positive=False, nonnegative=False, lower=None, upper=None):
    """A finite number within the file's range: ``(0, LIMIT]`` positive, ``[0, LIMIT]`` nonnegative,
    else ``[lower, upper]`` (each end +-:data:`MAGNITUDE_LIMIT` when not given)."""
    low = 0.0 if positive or nonnegative else (-MAGNITUDE_LIMIT if lower is None else lower)
    return number(value, key, source, low, MAGNITUDE_LIMIT if upper is None else upper, low_open=positive)


def _vector(value, key, source, length, **checks):
    return tuple(vector(value, key, source, length, lambda v, k: _number(v, k, source, **checks), (list, tuple)))


def _matrix(value, key, source, rows, cols):
    if isinstance(value, tuple) or isinstance(value, list) and any(isinstance(r, tuple) for r in value):
        value = [list(r) if isinstance(r, tuple) else r for r in value]     # a document built in Python
    return np.array(matrix(value, key, source, rows, cols))


def _weights(value, key, source, n):
    """A weight/covariance matrix given as a full matrix, a diagonal list, or a scalar (n = 1)."""
    if n == 1 and not isinstance(value, (list, tuple)):
        return np.array([[_number(value, key, source, positive=True)]])
    if isinstance(value, (list, tuple)) and value and not isinstance(value[0], (list, tuple)):
        return np.diag(_vector(value, key, source, n, nonnegative=True))
    matrix = _matrix(value, key, source, n, n)
    if not np.allclose(matrix, matrix.T):
        raise ConfigError(key, "must be symmetric", source)
    if np.any(np.linalg.eigvalsh(matrix) < -1e-15):
        raise ConfigError(key, "must be positive semi-definite", source)
    return matrix


# --------------------------------------------------------------------------
# bodies

_SHAPE_DIMS = {
    "box": ("size",),
    "cylinder": ("length", "diameter", "axis"),
    "hollow_cylinder": ("length", "outer_radius", "inner_radius", "axis"),
    "group": ("blocks",),
}


def _axes_list(value, key, source):
    if not isinstance(value, (list, tuple)) or not value or any(a not in ("x", "y", "z") for a in value):
        raise ConfigError(key, "expected a list of axes among x, y, z", source)
    return tuple(value)


def _block(data, path, source):
    sec = _Section(data, path, source)
    name = str(sec.raw("name"))
    shape = sec.raw("shape")
    if not isinstance(shape, str) or shape not in _SHAPE_DIMS:
        raise ConfigError(sec.key("shape"), "must be one of %s, got %r" % (", ".join(sorted(_SHAPE_DIMS)), shape), source)
    mass, dims, axis, children = 0.0, (), None, ()
    if shape == "group":
        blocks = sec.raw("blocks")
        if not isinstance(blocks, list) or not blocks:
            raise ConfigError(sec.key("blocks"), "expected a non-empty list of blocks", source)
        children = tuple(_block(b, "%s[%d]" % (sec.key("blocks"), i), source) for i, b in enumerate(blocks))
    else:
        mass = sec.number("mass", positive=True)
        if shape == "box":
            dims = _vector(sec.raw("size"), sec.key("size"), source, 3, positive=True)
        elif shape == "cylinder":
            dims = (sec.number("length", positive=True), sec.number("diameter", positive=True))
        else:
            outer = sec.number("outer_radius", positive=True)
            inner = sec.number("inner_radius", nonnegative=True)
            if inner >= outer:
                raise ConfigError(sec.key("inner_radius"), "must be smaller than outer_radius", source)
            dims = (sec.number("length", positive=True), outer, inner)
        if shape != "box":
            axis = sec.raw("axis")
            if axis not in ("x", "y", "z"):
                raise ConfigError(sec.key("axis"), "must be x, y or z, got %r" % (axis,), source)
    distances = sec.raw("axis_distances", None, required=False)
    distances = (0.0, 0.0, 0.0) if distances is None else _vector(distances, sec.key("axis_distances"), source, 3, nonnegative=True)
    counted = sec.raw("counted_axes", None, required=False)
    counted = ("x", "y", "z") if counted is None else _axes_list(counted, sec.key("counted_axes"), source)
    draw_at = sec.raw("draw_at", None, required=False)
    draw_at = None if draw_at is None else _vector(draw_at, sec.key("draw_at"), source, 3)
    sec.done()
    return Block(name=name, shape=shape, mass=mass, dims=dims, axis=axis, axis_distances=distances,
                 counted_axes=counted, draw_at=draw_at, children=children)


def _body_inertia(sec, name, is_wheel):
    """The body's tensor from ``inertia`` (matrix, or xx/yy for a wheel) or from ``blocks``."""
    source = sec.source
    tilt = math.radians(sec.number("tilt_deg", 0.0, required=False, lower=-90, upper=90))
    blocks = ()
    if sec.has("inertia") == sec.has("blocks"):
        raise ConfigError(sec.key("inertia"), "give exactly one of 'inertia' or 'blocks'", source)
    if sec.has("blocks"):
        raw_blocks = sec.raw("blocks")
        if not isinstance(raw_blocks, list) or not raw_blocks:
            raise ConfigError(sec.key("blocks"), "expected a non-empty list of blocks", source)
        blocks = tuple(_block(b, "%s[%d]" % (sec.key("blocks"), i), source) for i, b in enumerate(raw_blocks))
        tensor = inertia_from_blocks(blocks, tilt)
    else:
        value = sec.raw("inertia")
        key = sec.key("inertia")
        if is_wheel and isinstance(value, dict):
            wheel = _Section(value, key, source)
            ixx, iyy = wheel.number("xx", positive=True), wheel.number("yy", positive=True)
            wheel.done()
            tensor = np.diag([ixx, iyy, ixx])
        else:
            tensor = _matrix(value, key, source, 3, 3)
            if not np.allclose(tensor, tensor.T):
                raise ConfigError(key, "must be symmetric", source)
        tensor = _inertia.rotate(tensor, _inertia.rotation_about_y(tilt))
    if not _inertia.is_positive_definite(tensor):
        raise ConfigError(sec.key("blocks" if blocks else "inertia"), "the inertia tensor is not positive definite", source)
    if tensor[0, 1] != 0 or tensor[1, 2] != 0:
        raise ConfigError(sec.key("inertia"), "the bike must be symmetric about its x-z plane (I_xy = I_yz = 0)", source)
    return tensor, blocks, tilt


def _bodies(sec, wheelbase):
    bodies = {}
    for name in BODY_NAMES:
        body = sec.section(name)
        is_wheel = name.endswith("wheel")
        mass = body.number("mass", positive=True)
        if is_wheel:
            radius = body.number("radius", positive=True)
            com = (0.0 if name == "rear_wheel" else wheelbase, 0.0, -radius)
        else:
            radius = None
            com = _vector(body.raw("com"), body.key("com"), sec.source, 3)
            if com[1] != 0:
                raise ConfigError(body.key("com") + "[1]", "must be 0: the bike is symmetric about its x-z plane", sec.source)
        tensor, blocks, tilt = _body_inertia(body, name, is_wheel)
        body.done()
        bodies[name] = Body(name=name, mass=mass, com=com, inertia=tensor, radius=radius, blocks=blocks, tilt=tilt,
                            source=body.data)
    sec.done()
    return bodies


# --------------------------------------------------------------------------
# the other sections


def _motor(sec):
    if sec is None:
        return None
    motor = MotorParams(
        kt_over_ra=sec.number("kt_over_ra", positive=True),
        v_max=sec.number("v_max", positive=True),
        beta=sec.number("beta", nonnegative=True),
        inertia=sec.number("inertia", nonnegative=True),
    )
    sec.done()
    return motor


def _sensors(sec):
    if sec is None:
        return SensorParams()
    defaults = SensorParams()
    sensors = SensorParams(
        gyro_gain=sec.number("gyro_gain", defaults.gyro_gain, required=False, positive=True),
        gyro_resolution_dps=sec.number("gyro_resolution_dps", defaults.gyro_resolution_dps, required=False, nonnegative=True),
        gyro_noise_power=sec.number("gyro_noise_power", defaults.gyro_noise_power, required=False, nonnegative=True),
        gyro_noise_band_s=sec.number("gyro_noise_band_s", defaults.gyro_noise_band_s, required=False, positive=True),
        gyro_offset_dps=sec.number("gyro_offset_dps", defaults.gyro_offset_dps, required=False),
        encoder_resolution_deg=sec.number("encoder_resolution_deg", defaults.encoder_resolution_deg, required=False, nonnegative=True),
        encoder_variance=sec.number("encoder_variance", defaults.encoder_variance, required=False, positive=True),
    )
    sec.done()
    return sensors


def _drive(sec, rear_radius):
    if sec is None:
        return None
    table = sec.raw("duty_speed")
    key = sec.key("duty_speed")
    if not isinstance(table, list) or len(table) < 2:
        raise ConfigError(key, "expected a list of at least two [duty_pct, speed_mps] pairs", sec.source)
    pairs = tuple(_vector(row, "%s[%d]" % (key, i), sec.source, 2, nonnegative=True) for i, row in enumerate(table))
    duties = [d for d, _ in pairs]
    if duties != sorted(duties) or len(set(duties)) != len(duties) or duties[-1] > 100:
        raise ConfigError(key, "duties must increase strictly and stay <= 100", sec.source)
    drive = DriveParams(
        duty_speed=pairs,
        wheel_radius=sec.number("wheel_radius", rear_radius, required=False, positive=True),
        lag_s=sec.number("lag_s", DriveParams.lag_s, required=False, positive=True),
    )
    sec.done()
    return drive


def _noise_and_weights(sec, ts, defaults=None):
    """Q, R, Qn (``torque_noise_power`` or ``Qn``) and Rn of a design section; ``defaults`` for missing keys."""
    out = dict(defaults or {})
    if sec.has("Q") or defaults is None:
        out["Q"] = _weights(sec.raw("Q"), sec.key("Q"), sec.source, 4)
    if sec.has("R") or defaults is None:
        out["R"] = _weights(sec.raw("R"), sec.key("R"), sec.source, 1)
    if sec.has("torque_noise_power"):
        # Appendix A: varTtheta = pr_theta / Ts, varTdelta = pr_delta / Ts.
        power = _vector(sec.raw("torque_noise_power"), sec.key("torque_noise_power"), sec.source, 2, nonnegative=True)
        out["Qn"] = np.diag([power[0] / ts, power[1] / ts])
    elif sec.has("Qn") or defaults is None:
        out["Qn"] = _weights(sec.raw("Qn"), sec.key("Qn"), sec.source, 2)
    if sec.has("Rn"):
        out["Rn"] = _weights(sec.raw("Rn"), sec.key("Rn"), sec.source, 2)
    return out


def _design(sec, sensors):
    """Design weights; measurement noise defaults to the sensors' figures (Appendix A)."""
    ts = sec.number("sample_time_s", positive=True, upper=1.0)
    w = _noise_and_weights(sec, ts)
    if "Rn" not in w:
        w["Rn"] = np.diag([sensors.encoder_variance, sensors.gyro_variance])
        if w["Rn"][1, 1] <= 0:
            raise ConfigError(sec.key("Rn"), "missing (and sensors.gyro_noise_power is 0)", sec.source)
    design_speed = sec.number("design_speed", positive=True)
    speeds = sec.raw("speeds", [design_speed], required=False)
    if not isinstance(speeds, list) or not speeds:
        raise ConfigError(sec.key("speeds"), "expected a non-empty list of speeds (m/s)", sec.source)
    speeds = tuple(_number(v, "%s[%d]" % (sec.key("speeds"), i), sec.source, positive=True) for i, v in enumerate(speeds))
    if list(speeds) != sorted(set(speeds)):
        raise ConfigError(sec.key("speeds"), "must increase strictly", sec.source)
    latency = sec.number("latency_s", 0.0, required=False, nonnegative=True)
    if latency >= ts:
        raise ConfigError(sec.key("latency_s"), "%g s must be below sample_time_s (%g s): the duty is written "
                          "within the tick" % (latency, ts), sec.source)
    du = sec.number("duty_change_weight", 0.0, required=False, nonnegative=True)
    quant = sec.raw("quantisation_noise", False, required=False)
    if not isinstance(quant, bool):
        raise ConfigError(sec.key("quantisation_noise"), "expected true or false, got %r" % (quant,), sec.source)
    new = sec.section("new_design", required=False)
    new_weights = None
    if new is not None:
        new_weights = _noise_and_weights(new, ts, w)
        new.done()
    cur = sec.section("current_design", required=False)
    current_weights = None
    if cur is not None:
        # missing keys are the default design's (the same objects: DesignSettings sees them as not given)
        current_weights = _noise_and_weights(cur, ts, new_weights or w)
        current_weights["duty_change_weight"] = cur.number("duty_change_weight", du, required=False, nonnegative=True)
        cur.done()
    tun = sec.section("tuned_design", required=False)
    tuned = None
    if tun is not None:
        tuned = _tuned(tun, ts, current_weights or new_weights or w,
                       current_weights["duty_change_weight"] if current_weights else du, latency)
    sec.done()
    return DesignParams(sample_time_s=ts, Q=w["Q"], R=w["R"], Qn=w["Qn"], Rn=w["Rn"], design_speed=design_speed,
                        speeds=speeds, latency_s=latency, duty_change_weight=du, quantisation_noise=quant,
                        new_design=new_weights, current_design=current_weights, tuned_design=tuned)


def _delay_and_cap(sec, name, cap_upper=None):
    """``[delay s, cap]`` of a tuned_design bound: the delay in [0, 0.1] s, the cap > 0 (and <= ``cap_upper``)."""
    value = sec.raw(name, None, required=False)
    if value is None:
        return None
    key = sec.key(name)
    pair = _vector(value, key, sec.source, 2, nonnegative=True)
    if pair[0] > 0.1:
        raise ConfigError(key + "[0]", "%g s: the loop's true delay must be in [0, 0.1] s" % pair[0], sec.source)
    if pair[1] <= 0 or (cap_upper is not None and pair[1] > cap_upper):
        raise ConfigError(key + "[1]", "%g: the cap must be > 0%s" % (pair[1], "" if cap_upper is None
                                                                       else " and <= %g" % cap_upper), sec.source)
    return pair


def _count(sec, name, default, lowest):
    """A whole number >= ``lowest`` (not a bool), or ``default``."""
    value = sec.raw(name, default, required=False)
    if isinstance(value, bool) or not isinstance(value, int) or value < lowest:
        raise ConfigError(sec.key(name), "expected a whole number >= %d, got %r" % (lowest, value), sec.source)
    return value


def _tuned(sec, ts, defaults, du, brick_latency):
    """``design.tuned_design``: the start weights of ``ev3bike design --tune`` (Q, R, torque_noise_power or Qn, Rn
    and duty_change_weight over the default design's; ``latency_s`` the design's, within the tick) and the
    search's settings (ev3bike.design.tune.TuneSettings; docs/design.md, "Tuning")."""
    out = _noise_and_weights(sec, ts, defaults)
    out["duty_change_weight"] = sec.number("duty_change_weight", du, required=False, nonnegative=True)
    out["latency_s"] = sec.number("latency_s", brick_latency, required=False, nonnegative=True)
    if out["latency_s"] >= ts:
        raise ConfigError(sec.key("latency_s"), "%g s must be below sample_time_s (%g s): the current estimate "
                          "takes one past duty" % (out["latency_s"], ts), sec.source)
    loops = sec.raw("loops")
    key = sec.key("loops")
    if not isinstance(loops, list) or not loops:
        raise ConfigError(key, "expected a non-empty list of [motor gain, true delay s] pairs", sec.source)
    out["loops"] = []
    for i, item in enumerate(loops):
        g, t = _vector(item, "%s[%d]" % (key, i), sec.source, 2, nonnegative=True)
        if g <= 0 or t > 0.1:
            raise ConfigError("%s[%d]" % (key, i), "[%g, %g]: the motor gain must be > 0 and the delay in [0, 0.1] s"
                              % (g, t), sec.source)
        out["loops"].append((g, t))
    share = sec.raw("sign_share_max")
    if isinstance(share, list):     # [at the brick's latency, at 9 ms]
        out["sign_share_max"] = _vector(share, sec.key("sign_share_max"), sec.source, 2, positive=True, upper=0.5)
    else:
        out["sign_share_max"] = (sec.number("sign_share_max", positive=True, upper=0.5),) * 2
    out["lean_cap"] = sec.number("lean_cap", positive=True)
    out["transient"] = _delay_and_cap(sec, "transient")
    out["duty_rms"] = _delay_and_cap(sec, "duty_rms", 1.0)
    out["iterations"] = _count(sec, "iterations", 300, 1)
    out["polish"] = _count(sec, "polish", 1, 0)
    out["below_mps"] = sec.number("below_mps", 0.0, required=False, nonnegative=True)
    goal = sec.raw("lean_goal", False, required=False)
    if not isinstance(goal, bool):
        raise ConfigError(sec.key("lean_goal"), "expected true or false, got %r" % (goal,), sec.source)
    out["lean_goal"] = goal
    out["sheets"] = _sheets(sec, ts, brick_latency)
    sec.done()
    return out


def _sheets(sec, ts, brick_latency):
    """``design.tuned_design.sheets``: ``((measured latency s, design), ...)``, the latencies the file's law is
    scheduled on, increasing, each in [0, ts); ``design`` is ``"tuned"`` (the search, at most one sheet, at the brick's
    ``design.latency_s``: its loops are the brick's) or the latency (s, in [0, ts)) a Riccati current-estimate design
    of ``current_design``'s weights is made for. Absent: one tuned sheet at the brick's latency (an ``lqr_current``
    file)."""
    raw = sec.raw("sheets", None, required=False)
    key = sec.key("sheets")
    if raw is None:
        return ((brick_latency, "tuned"),)
    if not isinstance(raw, list) or not raw:
        raise ConfigError(key, "expected a non-empty list of [measured latency s, tuned or design latency s] pairs",
                          sec.source)
    out = []
    for i, item in enumerate(raw):
        at = "%s[%d]" % (key, i)
        if not isinstance(item, (list, tuple)) or len(item) != 2:
            raise ConfigError(at, "expected [measured latency s, tuned or design latency s], got %r" % (item,),
                              sec.source)
        latency = _number(item[0], at + "[0]", sec.source, nonnegative=True)
        if latency >= ts:
            raise ConfigError(at + "[0]", "%g s: a measured latency is below sample_time_s (%g s)" % (latency, ts),
                              sec.source)
        if out and latency <= out[-1][0]:
            raise ConfigError(at + "[0]", "%g s after %g s: the sheets' latencies must increase strictly"
                              % (latency, out[-1][0]), sec.source)
        design = item[1]
        if design == "tuned":
            if latency != brick_latency:
                raise ConfigError(at + "[0]", "%g s: the tuned sheet is at the brick's design.latency_s (%g s), "
                                  "where its loops are" % (latency, brick_latency), sec.source)
        else:
            design = _number(design, at + "[1]", sec.source, nonnegative=True)
            if design >= ts:
                raise ConfigError(at + "[1]", "%g s: a Riccati sheet's design latency is below sample_time_s (%g s)"
                                  % (design, ts), sec.source)
        out.append((latency, design))
    if len(out) == 1 and out[0][1] != "tuned":
        # --tune would search anyway and write a tuned file, which the drift check would then call drifted
        raise ConfigError(key, "one sheet must be the tuned one; a Riccati design alone is "
                          "`ev3bike design --latency-ms MS`, not --tune", sec.source)
    return tuple(out)


# --------------------------------------------------------------------------


def parse_params(data, source="<string>", sha256=""):
    """Check a parsed parameters document and build :class:`BikeParams`."""
    top = _Section(data, "", source)
    file_format(top.raw("format"), "format", source, FORMAT)
    name = str(top.raw("name"))
    top.raw("description", None, required=False)
    gravity = top.number("gravity", 9.81, required=False, positive=True)
    wheelbase = top.number("wheelbase", positive=True)
    trail = top.number("trail")
    tilt = math.radians(top.number("steer_axis_tilt_deg", lower=-89, upper=89))
    bodies = _bodies(top.section("bodies"), wheelbase)
    motor = _motor(top.section("steer_motor", required=False))
    sensors = _sensors(top.section("sensors", required=False))
    drive = _drive(top.section("drive", required=False), bodies["rear_wheel"].radius)
    design = _design(top.section("design"), sensors)
    top.done()
    return BikeParams(name=name, gravity=gravity, wheelbase=wheelbase, trail=trail, steer_axis_tilt=tilt,
                      bodies=bodies, motor=motor, sensors=sensors, drive=drive, design=design,
                      source=source, sha256=sha256, raw=data)


def resolve(name_or_path):
    """The file a name or path refers to: a built-in set, or a YAML (or BicycleParameters text) file on disk."""
    if os.path.sep not in name_or_path and not name_or_path.endswith((".yaml", ".yml", ".txt")):
        path = os.path.join(DATA_DIR, name_or_path + ".yaml")
        if not os.path.exists(path):
            raise ConfigError("params", "unknown parameter set %r (built-in: %s; or give a path to a YAML file)"
                              % (name_or_path, ", ".join(builtin_names())))
        return path, name_or_path
    if not os.path.exists(name_or_path):
        raise ConfigError("params", "no such file: %s" % name_or_path)
    if not os.path.isfile(name_or_path):
        raise ConfigError("params", "not a file: %s" % name_or_path)
    return name_or_path, name_or_path


def _canonical(value, out):
    """Append a canonical byte form of ``value`` (the parsed parameters' numbers and names) to ``out``."""
    import dataclasses
    if dataclasses.is_dataclass(value):
        out.append(type(value).__name__.encode())
        for f in dataclasses.fields(value):
            if f.name not in ("source", "sha256", "raw") and f.compare:
                out.append(f.name.encode())
                _canonical(getattr(value, f.name), out)
    elif isinstance(value, np.ndarray):
        out.append(np.ascontiguousarray(value, dtype=float).tobytes() + repr(value.shape).encode())
    elif isinstance(value, dict):
        for k in sorted(value):
            out.append(str(k).encode())
            _canonical(value[k], out)
    elif isinstance(value, (tuple, list)):
        out.append(b"(%d" % len(value))
        for v in value:
            _canonical(v, out)
    else:
        out.append(repr(value).encode())


def params_key(params):
    """A hash of what ``params`` say about the bike (every number, not the file's name or bytes):
    two parameter sets with the same key give the same plant, so caches are keyed by it."""
    cached = params.__dict__.get("_content_key")
    if cached is None:
        out = []
        _canonical(params, out)
        cached = hashlib.sha256(b"|".join(out)).hexdigest()
        object.__setattr__(params, "_content_key", cached)
    return cached


#: How many parameters files :func:`load_params` keeps (path, name and bytes -> the checked result).
PARAMS_KEPT = 4
_KEPT = {}


def load_params(name_or_path):
    """Read a parameters file (a built-in name such as ``"lego"`` or a path) and check it.

    The file is read on every call. A file whose path, name and bytes are those of one of the files
    kept (up to :data:`PARAMS_KEPT` this process loaded; one more distinct file clears them) has that
    file's outcome (every check is a function of these alone), so it is not parsed and checked again:
    the caller gets a copy of the kept result (:func:`ev3bike.onboard.gains.fresh`: no array, list, dict or record shared with it; a
    sweep's rides, each building its bike). A file changed by one byte is read and checked in
    full; a refused file is never kept.
    """
    from ev3bike.onboard.safe_yaml import read_bytes, remember
    path, source = resolve(name_or_path)
    raw = read_bytes(path, source, "parameters file")
    key = (path, source, raw)
    kept = _KEPT.get(key)
    if kept is None:
        kept = remember(_KEPT, PARAMS_KEPT, key, _read_params(path, source, raw))
    return fresh(kept)


def _read_params(path, source, raw):
    """:func:`load_params` of a file not kept: its bytes ``raw`` parsed and checked."""
    from ev3bike.onboard.safe_yaml import load_yaml
    from ev3bike.physics import meijaard
    name = os.path.splitext(os.path.basename(path))[0]
    if path.endswith(".txt"):
        # BicycleParameters' text form: name = value+/-uncertainty (ev3bike.physics.meijaard)
        from ev3bike.onboard.safe_yaml import decode_text
        values = meijaard.read_benchmark_text(decode_text(raw, source, "parameters file"), source)
        data = meijaard.to_params_document(values, name, source)
    else:
        data = load_yaml(raw, source, "parameters file")
        if meijaard.is_meijaard_document(data):
            data = meijaard.to_params_document(data.get("values"), name, source)
    return parse_params(data, source=source, sha256=hashlib.sha256(raw).hexdigest())
