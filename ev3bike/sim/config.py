"""The simulated bike's world parameters: what is not in the bike parameters file.

The bike itself (bodies, steer motor, sensor gains and noise, drive table,
wheel radius, drive lag) comes from the parameters file
(:func:`ev3bike.physics.load_params`).  This holds the rest of the world:
kickstand, battery, fall, obstacle, torque disturbances, the integration step.
Each default says where it comes from; "assumed" means the thesis gives no
figure and the value is a plausible one for the LEGO bike.
"""
import math
import typing
from dataclasses import field, fields, replace
from typing import Optional, Tuple

from ev3bike.errors import ConfigError
from ev3bike.physics.records import Frozen, frozen

NO_OBSTACLE = None
#: No number of the simulated world is larger than this (SI units or the unit in its name).
MAGNITUDE_LIMIT = 1e6
#: The farthest obstacle (m); the ultrasonic sees 2.55 m, so anything farther is "none".
MAX_OBSTACLE_M = 1e4


#: When the brick's steer duty takes effect after the tick's gyro read, s: what the simulated bike
#: assumes unless told (``--world steer_latency_s=...``, or a log's own with ``--latency-log``).
#: From the measured costs (docs/runtime.md "Latency" has the arithmetic): on the emulated
#: brick (benchmarks/emulated.py, run phase) 20 400 instructions lie between the gyro read and
#: the end of the steer write, x1.74 for CPython 3.5 at CPI 1.5-3.0 on 300 MHz: 0.18-0.35 ms;
#: and 2.4 sysfs accesses, 0.3-0.9 ms each (the measured ev3dev sysfs costs, docs/benchmarks.md): 0.7-2.1 ms. 0.9-2.5 ms in all;
#: 2 ms lies inside it on the world's 2 ms substep grid (and is the design's latency,
#: gains/default.yaml).
STEER_LATENCY_S = 0.002


@frozen
class WorldConfig(Frozen):
    # -- integration ----------------------------------------------------------
    substep_s: float = 0.002            # world step: 5 per 100 Hz tick; the plant's RK4 step (physics.plant), at most;
                                        # finer where an effect asks (delay, backlash: 1 ms)

    # -- initial state ----------------------------------------------------------
    initial_lean_deg: float = 0.0       # fork state at t = 0 ...
    initial_steer_deg: float = 0.0      # ... the encoders still read 0 there (they count from power-up)
    steer_turned_deg: float = 0.0       # the fork turned this far after the encoder's zero (by hand, or a ride)

    # -- timing of the brick -----------------------------------------------------
    steer_latency_s: float = STEER_LATENCY_S   # a steer duty acts this long after the tick began (fake backend)

    # -- obstacle ahead (ultrasonic) -------------------------------------------
    obstacle_m: Optional[float] = 3.0   # sensor to obstacle at t = 0; None: nothing ahead
    ultrasonic_noise_mm: float = 0.0    # std of a Gaussian error per reading (thesis 1.2: +-1 cm accuracy)

    # -- torque disturbances on lean and steer (appendix-a.m) -------------------
    torque_noise_power: Tuple[float, float] = (1e-7, 1e-7)   # pr_theta, pr_delta, N^2 m^2 s
    torque_noise_hold_s: float = 0.01                        # Ts: variance = power / Ts = 1e-5

    # -- gyro noise sampling ------------------------------------------------------
    # Simulink's block draws a sample every band_s (0.03 s in appendix-a.m) and
    # holds it; the Kalman design assumes white noise at the 10 ms tick.  None:
    # hold for the parameters' gyro_noise_band_s (the thesis's block exactly).
    gyro_noise_hold_s: Optional[float] = 0.01

    # -- kickstand (assumed; see ev3bike.sim.kickstand) ----------------------------
    kick_initial_deg: float = 4.0        # foot just above the ground at power-up
    kick_rate_dps_per_pct: float = 10.2  # EV3 large motor ~170 rpm no-load at 100 %
    kick_lag_s: float = 0.05
    kick_hold_deg: float = 6.0           # full support up to here ...
    kick_release_deg: float = 15.0       # ... none from here (thesis: up 30 deg is clear)
    kick_max_deg: float = 110.0          # mechanical stop
    kick_natural_hz: float = 5.0         # lean spring-damper on the ground: stiff ...
    kick_damping_ratio: float = 1.0      # ... and well damped
    kick_rest_lean_deg: float = 0.0      # the lean it holds ("vertical position", thesis 3.2)

    # -- tyre scrub at standstill (assumed; see World._scrub_torque) ----------------
    scrub_torque_nm: float = 0.01        # the front tyre's pivot friction at rest (> the fork's flop torque) ...
    scrub_rate_rps: float = 0.1          # ... reached at this steer rate (smooth Coulomb: tanh) ...
    scrub_fade_mps: float = 0.1          # ... and gone once the bike rolls this fast

    # -- steer end stop (assumed): the fork meets the frame --------------------------
    steer_stop_deg: Optional[float] = 90.0   # |delta| where it stops; None: no stop
    steer_stop_nm_per_rad: float = 1.0       # stiffness of the stop ...
    steer_stop_damping_ratio: float = 0.7    # ... and its damping (with the fork and motor inertia)

    # -- the steer motor off the bike, for its identification (thesis 2.4) ---------------------
    # None: on the bike, driving the fork; a number: taken off the fork with a load of this
    # inertia on its shaft (0: a free shaft; 0.0076: the thesis's inertial bar, l = 0.62 m, m = 0.237 kg)
    steer_bench_inertia_kgm2: Optional[float] = None

    # -- fall ----------------------------------------------------------------------------
    ground_lean_deg: float = 60.0        # |lean| where the bike hits the ground and lies (assumed)

    # -- battery (assumed; see ev3bike.sim.battery) -------------------------------------
    battery_full_v: float = 7.9          # open-circuit voltage of a charged pack
    battery_r0_ohm: float = 0.25
    battery_rp_ohm: float = 0.15
    battery_tau_p_s: float = 20.0
    battery_drop_v_per_ah: float = 0.4   # ~ (7.9 - 7.1) V over 2.05 Ah
    battery_idle_a: float = 0.15         # brick and sensors
    battery_motor_full_a: float = 0.6    # one motor at 100 % duty

    # -- gyro offsets, deg/s, one per gyro (None: the parameters' gyro_offset_dps for each, or where
    #    that is 0, sensors.DEFAULT_GYRO_OFFSET_DPS = 0.31; (0,) simulates an offset-free gyro) ---
    gyro_offsets_dps: Optional[Tuple[float, ...]] = None

    def with_(self, **changes):
        """A copy with some fields changed; unknown names raise ConfigError."""
        names = {f.name for f in fields(self)}
        for key in changes:
            if key not in names:
                raise ConfigError(key, "not a simulated-world parameter (known: %s)"
                                  % ", ".join(sorted(names)))
        return replace(self, **changes)

    def check(self):
        """Raise ConfigError naming the first field out of range.

        Every number finite and of a size a LEGO bike's world can have; each
        physical quantity on the side of zero it lives on (a resistance, a
        noise, a rate or a stiffness is never negative).
        """
        for f in fields(self):
            value = getattr(self, f.name)
            for v in (value if isinstance(value, tuple) else (value,)):
                if v is None:
                    continue
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise ConfigError(f.name, "must be a finite number, got %r" % (value,))
                if abs(v) > MAGNITUDE_LIMIT:
                    raise ConfigError(f.name, "%r is too large (|value| <= %g)" % (v, MAGNITUDE_LIMIT))
        for name in NONNEGATIVE:
            if getattr(self, name) < 0:
                raise ConfigError(name, "must be >= 0, got %r" % (getattr(self, name),))
        positive = ("substep_s", "torque_noise_hold_s", "kick_lag_s", "kick_natural_hz",
                    "ground_lean_deg", "battery_full_v", "battery_tau_p_s", "kick_rate_dps_per_pct",
                    "steer_stop_nm_per_rad")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(name, "must be > 0, got %r" % (getattr(self, name),))
        if not 0 <= self.steer_latency_s < 0.01:
            raise ConfigError("steer_latency_s", "must be in [0, 0.01) s (within the 10 ms tick), got %r"
                              % (self.steer_latency_s,))
        # the plant's RK4 substep is at most DEFAULT_SUBSTEP_S (an effect may ask for a finer one): a
        # coarser world step would not be honoured, so it is refused (the world steps finer when asked)
        from ev3bike.physics.plant import DEFAULT_SUBSTEP_S
        if not 1e-5 <= self.substep_s <= DEFAULT_SUBSTEP_S:
            raise ConfigError("substep_s", "must be in [1e-05, %g] s (the plant's largest RK4 substep), got %r"
                              % (DEFAULT_SUBSTEP_S, self.substep_s))
        if not abs(self.initial_lean_deg) < self.ground_lean_deg:
            raise ConfigError("initial_lean_deg", "must be within +-ground_lean_deg (%g), got %r"
                              % (self.ground_lean_deg, self.initial_lean_deg))
        for name in ("initial_steer_deg", "steer_turned_deg", "kick_rest_lean_deg"):
            if not abs(getattr(self, name)) <= 180:
                raise ConfigError(name, "must be within +-180 deg, got %r" % (getattr(self, name),))
        if self.gyro_offsets_dps is not None and not 1 <= len(self.gyro_offsets_dps) <= 2:
            raise ConfigError("gyro_offsets_dps", "one offset per gyro (one or two), got %r"
                              % (self.gyro_offsets_dps,))
        if self.gyro_noise_hold_s is not None and not self.gyro_noise_hold_s > 0:
            raise ConfigError("gyro_noise_hold_s", "must be > 0 or None")
        if self.obstacle_m is not None and not 0 <= self.obstacle_m <= MAX_OBSTACLE_M:
            raise ConfigError("obstacle_m", "must be in [0, %g] m or none, got %r" % (MAX_OBSTACLE_M, self.obstacle_m))
        if self.scrub_torque_nm < 0 or self.scrub_rate_rps <= 0 or self.scrub_fade_mps <= 0:
            raise ConfigError("scrub_torque_nm", "need scrub_torque_nm >= 0, scrub_rate_rps > 0, scrub_fade_mps > 0")
        if self.steer_bench_inertia_kgm2 is not None and not self.steer_bench_inertia_kgm2 >= 0:
            raise ConfigError("steer_bench_inertia_kgm2", "must be >= 0 (kg m^2) or none, got %r"
                              % (self.steer_bench_inertia_kgm2,))
        if self.steer_stop_deg is not None and not self.steer_stop_deg > 0:
            raise ConfigError("steer_stop_deg", "must be > 0 or none, got %r" % (self.steer_stop_deg,))
        if not 0 <= self.kick_hold_deg < self.kick_release_deg <= self.kick_max_deg:
            raise ConfigError("kick_hold_deg", "need 0 <= kick_hold_deg < kick_release_deg <= kick_max_deg")
        if not 0 < self.ground_lean_deg <= 90:
            raise ConfigError("ground_lean_deg", "must be in (0, 90]")
        if len(self.torque_noise_power) != 2 or min(self.torque_noise_power) < 0:
            raise ConfigError("torque_noise_power", "two numbers >= 0 (lean, steer)")
        return self


#: Fields that are physical magnitudes: never negative.
NONNEGATIVE = ("ultrasonic_noise_mm", "kick_damping_ratio", "scrub_torque_nm", "steer_stop_damping_ratio",
               "battery_r0_ohm", "battery_rp_ohm", "battery_drop_v_per_ah", "battery_idle_a",
               "battery_motor_full_a", "kick_initial_deg", "kick_hold_deg")


def field_kind(name):
    """``(optional, shape)`` of a WorldConfig field, read from its own type annotation.

    ``shape`` is ``None`` for a number, ``n`` for a tuple of ``n`` numbers, ``...``
    for a tuple of any length. Unknown names raise ConfigError listing the known ones.
    """
    hints = typing.get_type_hints(WorldConfig)
    if name not in hints:
        raise ConfigError(name, "not a simulated-world parameter (known: %s)" % ", ".join(sorted(hints)))
    hint, optional = hints[name], False
    args = typing.get_args(hint)
    if typing.get_origin(hint) is typing.Union:
        optional = type(None) in args
        (hint,) = [a for a in args if a is not type(None)]
        args = typing.get_args(hint)
    if typing.get_origin(hint) is tuple:
        return optional, (Ellipsis if args[-1] is Ellipsis else len(args))
    return optional, None


def parse_setting(item):
    """``"initial_lean_deg=1.5"`` -> ``("initial_lean_deg", 1.5)``, typed by the field's annotation.

    A value is a number (``1``, ``-0.5``, ``2e-3``), ``none`` where the field
    is Optional, or a list ``[a, b]`` where the field is a tuple (one number
    is a one-element tuple for a tuple of any length). Read with ``float()``,
    not YAML (which reads ``2e-3`` as text); non-finite numbers are refused
    here, ranges by :meth:`WorldConfig.check`.
    """
    key, eq, text = str(item).partition("=")
    key = key.strip()
    if not eq:
        raise ConfigError("--world", "expected KEY=VALUE, got %r" % (item,))
    optional, shape = field_kind(key)
    option = "--world %s" % key
    text = text.strip()
    expected = "expected %s, got %r" % (_expected(shape, optional), text)
    if text.lower() in ("none", "null", "~"):
        if not optional:
            raise ConfigError(option, expected)
        return key, None
    is_list = text.startswith("[") and text.endswith("]")
    cells = [c.strip() for c in text[1:-1].split(",")] if is_list else [text]
    if (is_list and shape is None) or (not is_list and shape not in (None, Ellipsis)) or (
            isinstance(shape, int) and len(cells) != shape):
        raise ConfigError(option, expected)
    values = []
    for cell in cells:
        try:
            v = float(cell)
        except ValueError:
            raise ConfigError(option, expected)
        if not math.isfinite(v):
            raise ConfigError(option, expected)
        values.append(v)
    return key, (tuple(values) if shape is not None else values[0])


def _expected(shape, optional=False):
    if shape is None:
        what = "a finite number"
    elif shape is Ellipsis:
        what = "a finite number or a list [a, b, ...] of them"
    else:
        what = "a list [%s] of %d finite numbers" % (", ".join("abcdef"[:shape]), shape)
    return what + (" or none" if optional else "")
