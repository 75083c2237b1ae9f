"""The fake backend: the simulated bike behind the hardware interface (PC only).

:class:`FakeHardware` implements :class:`ev3bike.hal.interface.Hardware` on a
**simulated clock**: :meth:`~FakeHardware.now` is the world's time and
:meth:`~FakeHardware.sleep_until` advances the simulated bike
(:class:`ev3bike.sim.World`) to that time with the duties last written.  The
onboard loop runs unchanged, as fast as the PC computes it.  Readings are the
devices' own units with the bike's signs, as the ev3 backend returns them.

``python3 -m ev3bike`` exposes the simulation's options through
:func:`add_arguments` / :func:`from_args`; ``docs/sim.md`` lists them.

The log header (:meth:`~FakeHardware.describe`) says ``backend: fake`` and the
seed, nothing about the effects: a hidden effect stays hidden from the lab.
"""
import argparse
import math

import numpy as np

from ev3bike.errors import ConfigError, UserError
from ev3bike.hal.interface import DeviceLost, Hardware

DEVICES = ("gyro", "steer", "drive", "kickstand", "ultrasonic", "battery")
DEFAULT_OBSTACLE_M = 3.0


class FakeHardware(Hardware):
    """The simulated bike as hardware.

    ``params``: bike parameters (object, built-in name or file; default
    ``"lego"``); ``seed``: int; ``obstacle_m``: distance to an obstacle ahead
    at the start (None: nothing); ``effects``: effect objects or specs for the
    plant; ``config``: a :class:`ev3bike.sim.WorldConfig` (``obstacle_m``
    overrides its field); ``unplug``: ``{device: t}``, every access to that
    device from simulated time ``t`` on raises :class:`DeviceLost` (devices:
    gyro, steer, drive, kickstand, ultrasonic, battery); ``access_cost_s``:
    simulated time each device access takes (0: none; the brick spends ~1 ms
    per sysfs access, docs/benchmarks.md), so ticks can be late and overrun;
    ``steer_latencies_s``: a sequence of latencies the steer duties take in
    turn (a logged ride's, :func:`latencies_from_log`), instead of the
    config's one ``steer_latency_s``.

    A steer duty written in a tick acts ``steer_latency_s`` after the tick
    began (the brick reads the sensors, computes and writes: the duty reaches
    the motor milliseconds after the gyro was read), at that instant (to 1 ns;
    :meth:`ev3bike.sim.World.advance_exactly_to` cuts the substep it falls in);
    the clock reads that moment after the write, so the runtime logs the
    latency it was given (the log's ``steer_latency_us``). With a delay effect
    and a latency off the world's grid the world delays the duty itself
    (:meth:`ev3bike.sim.World._delayed_duties`).
    """

    name = "fake"
    simulated_clock = True

    def __init__(self, params=None, seed=0, obstacle_m=DEFAULT_OBSTACLE_M, effects=(), config=None,
                 unplug=None, access_cost_s=0.0, steer_latencies_s=None):
        from ev3bike.sim import World, WorldConfig
        from ev3bike.sim.world import params_of

        self.params = params_of(params)
        self.seed = int(seed)
        if self.seed < 0:
            raise ConfigError("seed", "must be an integer >= 0, got %r" % (seed,))
        self.config = (config or WorldConfig()).with_(obstacle_m=obstacle_m).check()
        self.effects = tuple(effects)
        self.unplug = dict(unplug or {})
        for device in self.unplug:
            if device not in DEVICES:
                raise ConfigError("unplug", "unknown device %r (devices: %s)" % (device, ", ".join(DEVICES)))
        self.access_cost_s = float(access_cost_s)
        self.steer_latencies_s = tuple(float(x) for x in steer_latencies_s) if steer_latencies_s else None
        self._latency_i = 0
        self._tick_t = 0.0
        self._World = World
        self._rides = 0
        self._n_gyros = 1
        self.world = self._new_world()
        self._t = 0.0
        self._opened = False

    def _new_world(self):
        # Ride 0 uses the seed as given; a later ride of a resident runtime gets its own stream.
        seed = np.random.SeedSequence(self.seed if self._rides == 0 else [self.seed, self._rides])
        # the instants after a tick's start at which the steer is written: a delay effect's world takes them exactly
        offsets = self.steer_latencies_s or (self.config.steer_latency_s,)
        return self._World(self.params, self.config, self.effects, seed=seed, n_gyros=self._n_gyros,
                           duty_offsets_s=offsets)

    # -- set-up -----------------------------------------------------------
    def open(self, hardware_config, roles=None):
        """A fresh simulated bike (standing on its kickstand at t = 0) with the section's gyro count."""
        gyros = _get(hardware_config, "gyros", None) if hardware_config is not None else None
        self._n_gyros = len(gyros) if gyros else 1
        offsets = self.config.gyro_offsets_dps
        if offsets is not None and len(offsets) > self._n_gyros:
            raise ConfigError("--world gyro_offsets_dps", "%d offsets for %d gyro%s (the gains file's "
                              "hardware.gyros)" % (len(offsets), self._n_gyros, "" if self._n_gyros == 1 else "s"))
        if self._opened or self.world.n_gyros != self._n_gyros or self.world.t > 0:
            self._rides += 1 if self._opened else 0
            self.world = self._new_world()
            self._t = 0.0
        self._opened = True

    def new_ride(self):
        """A fresh simulated bike for the next ride: the user carried it back to the start.

        Its own random stream (seed, ride number), the simulated clock back at 0.
        """
        self._rides += 1
        self.world = self._new_world()
        self._t = 0.0
        self._tick_t = 0.0

    # -- time -------------------------------------------------------------
    def now(self):
        return self._t

    def sleep_until(self, t):
        if t > self._t:
            self._t = t
        self.world.advance_to(self._t)
        self._tick_t = self._t

    # -- devices ------------------------------------------------------------
    def _access(self, device):
        # nothing to do without an access cost or an unplugged device: the reads every tick test that first
        if self.access_cost_s:
            self._t += self.access_cost_s
            self.world.advance_to(self._t)
        lost_at = self.unplug.get(device)
        if lost_at is not None and self._t >= lost_at:
            raise DeviceLost("%s unplugged at t=%.3f s (simulated)" % (device, lost_at))

    def gyro_steer(self):
        """``(gyro_dps(), steer_deg())``: where neither access takes time or finds a device unplugged, one
        gyro and neither read replaced on the instance (a test's recorder), one read of the world
        (:meth:`ev3bike.sim.World.gyro_steer`: the same two numbers, a tick's first reads in one call)."""
        if self.access_cost_s or self.unplug or self.world.n_gyros != 1 or (
                "gyro_dps" in self.__dict__ or "steer_deg" in self.__dict__):
            return self.gyro_dps(), self.steer_deg()
        return self.world.gyro_steer()

    def gyro_dps(self):
        self._access("gyro")
        if self.world.n_gyros == 1:
            return self.world.gyro_dps(0)
        return sum(self.world.gyro_dps(i) for i in range(self.world.n_gyros)) / float(self.world.n_gyros)

    def steer_deg(self):
        self._access("steer")
        return self.world.steer_deg()

    def set_steer_pct(self, pct):
        if self.access_cost_s or self.unplug:
            self._access("steer")
        if type(pct) is not int or not -100 <= pct <= 100:      # _duty's first test, without its call
            pct = _duty(pct, "steer")
        latencies = self.steer_latencies_s
        if latencies:
            latency = latencies[self._latency_i % len(latencies)]
            self._latency_i += 1
        else:
            latency = self.config.steer_latency_s
        due = self._tick_t + latency
        if due > self._t:
            self._t = due
            # at that instant, between two substeps if it falls there (the world cuts the one it is in;
            # on its grid it steps there with the next tick's substeps, World.write_steer_at)
            self.world.write_steer_at(due, pct)
        else:
            self.world.set_duties(steer_pct=pct)

    def drive_deg(self):
        if self.access_cost_s or self.unplug:
            self._access("drive")
        return self.world.drive_deg()

    def set_drive_pct(self, pct):
        self._access("drive")
        self.world.set_duties(drive_pct=_duty(pct, "drive"))

    def kick_deg(self):
        self._access("kickstand")
        return self.world.kick_deg()

    def set_kick_pct(self, pct):
        self._access("kickstand")
        self.world.set_duties(kick_pct=_duty(pct, "kickstand"))

    def dist_mm(self):
        if self.access_cost_s or self.unplug:
            self._access("ultrasonic")
        return self.world.dist_mm()

    def battery_uv(self):
        if self.access_cost_s or self.unplug:
            self._access("battery")
        return self.world.battery_uv()

    def stop_motor(self, role, action):
        """Duty 0 on the simulated motor: its model has no coast, brake or hold (the fake sysfs tree's kernel does).

        At once, not at the steer's write latency: a stop is no duty of the law's (a logged stop has no
        latency either, so a replayed ``--latency-log`` stays in step with the duties it was logged with).
        """
        if action not in ("coast", "brake", "hold"):
            raise ValueError("stop action must be coast, brake or hold, got %r" % (action,))
        self._access(role)
        self.world.set_duties(**{{"steer": "steer_pct", "drive": "drive_pct", "kickstand": "kick_pct"}[role]: 0})

    # -- ending -------------------------------------------------------------
    def stop_all(self):
        self.world.set_duties(steer_pct=0, drive_pct=0, kick_pct=0)

    def close(self):
        self.stop_all()

    def describe(self):
        # Only what the lab may know: effects and world settings stay hidden.
        return {"backend": self.name, "seed": str(self.seed)}


def _duty(pct, motor):
    if type(pct) is int and -100 <= pct <= 100:     # what the runtime writes: no isinstance against numpy's types
        return pct
    if isinstance(pct, bool) or not isinstance(pct, (int, np.integer)):
        raise TypeError("%s duty must be an int percent, got %r" % (motor, pct))
    if not -100 <= pct <= 100:
        raise ValueError("%s duty %r is outside -100..100" % (motor, pct))
    return int(pct)


def _get(config, key, default=None):
    if isinstance(config, dict):
        return config.get(key, default)
    return getattr(config, key, default)


# ---------------------------------------------------------------------- options
def add_arguments(parser):
    """Add the simulated bike's options to an argparse parser (``python3 -m ev3bike``)."""
    group = parser.add_argument_group("simulated bike (fake backend)")
    group.add_argument("--seed", type=_seed, default=0, help="random seed of the simulated bike, an integer >= 0 (default 0)")
    group.add_argument("--obstacle-m", default=str(DEFAULT_OBSTACLE_M), metavar="M",
                       help="obstacle this far ahead at the start, m, or 'none' (default %(default)s)")
    group.add_argument("--effect", action="append", default=[], metavar="NAME:PARAM=VALUE",
                       help="a physical effect the simulated bike has (repeatable), e.g. deadzone:width=0.08")
    group.add_argument("--model", metavar="FILE",
                       help="a lab model file (bike parameters + effects) to simulate")
    group.add_argument("--params", metavar="NAME_OR_FILE",
                       help="bike parameters, built-in name or YAML file (default lego)")
    group.add_argument("--world", action="append", default=[], metavar="KEY=VALUE",
                       help="a simulated-world setting (repeatable), e.g. initial_lean_deg=1; see docs/sim.md")
    group.add_argument("--unplug", action="append", default=[], metavar="DEVICE@SECONDS",
                       help="the device vanishes at that simulated time (repeatable), e.g. gyro@4.5")
    group.add_argument("--latency-log", metavar="LOG",
                       help="a ride log whose steer_latency_us the steer duties take in turn (a brick's "
                            "timing replayed; default: --world steer_latency_s, 2 ms)")
    return parser


def latencies_from_log(path):
    """The steer latencies of a ride log, s, in tick order: its ``steer_latency_us`` where a duty was written.

    A ConfigError names the file when it has no such column (a log from before the column) or no value.
    """
    from ev3bike.logs import read_log        # the one reader of ride logs: every bad file is one line
    try:
        log = read_log(path)
    except UserError as exc:
        raise ConfigError("--latency-log", str(exc))
    if "steer_latency_us" not in log.columns:
        raise ConfigError("--latency-log", "%s has no steer_latency_us column (a log written before "
                                            "the runtime logged it)" % path)
    values = [us * 1e-6 for us in log.columns["steer_latency_us"].tolist() if us >= 0]
    if not values:
        raise ConfigError("--latency-log", "%s has no tick with a steer duty written" % path)
    for v in values:
        if not v < 0.01:
            raise ConfigError("--latency-log", "%s: a steer latency of %.1f ms is not within the 10 ms tick"
                              % (path, v * 1e3))
    return values


def _seed(text):
    """``--seed``: an integer >= 0 (numpy's SeedSequence refuses negative entropy)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError("expected an integer >= 0, got %r" % text)
    if value < 0:
        raise argparse.ArgumentTypeError("must be >= 0, got %r" % text)
    return value


def from_args(args):
    """A :class:`FakeHardware` from the options of :func:`add_arguments`."""
    from ev3bike.physics.effects import parse_effect
    from ev3bike.sim import WorldConfig

    params_arg = getattr(args, "params", None)
    model_arg = getattr(args, "model", None)
    effects = []
    params = params_arg
    if model_arg:
        if params_arg:
            raise UserError("give --params or --model, not both (a model file names its parameters)")
        params, effects = load_model(model_arg)
    effects += [parse_effect(spec) for spec in getattr(args, "effect", None) or ()]
    config = WorldConfig()
    changes = dict(_world_setting(item) for item in getattr(args, "world", None) or ())
    config = config.with_(**changes)
    unplug = dict(_unplug(item) for item in getattr(args, "unplug", None) or ())
    latency_log = getattr(args, "latency_log", None)
    return FakeHardware(params=params or "lego", seed=getattr(args, "seed", 0) or 0,
                        obstacle_m=parse_obstacle(getattr(args, "obstacle_m", DEFAULT_OBSTACLE_M)),
                        effects=effects, config=config, unplug=unplug,
                        steer_latencies_s=latencies_from_log(latency_log) if latency_log else None)


#: Options whose values would tell the lab what the simulated bike hides.
HIDDEN_OPTIONS = ("--effect", "--model", "--params", "--world", "--obstacle-m", "--unplug")


def redact_argv(argv):
    """``argv`` with the values of :data:`HIDDEN_OPTIONS` replaced by ``...``, for a log header.

    ``["--seed", "3", "--effect", "deadzone:width=0.1"]`` -> ``["--seed", "3", "--effect", "..."]``.
    """
    out, hide_next = [], False
    for arg in argv:
        if hide_next:
            out.append("...")
            hide_next = False
            continue
        name, eq, _ = arg.partition("=")
        if name in HIDDEN_OPTIONS:
            if eq:
                out.append(name + "=...")
            else:
                out.append(arg)
                hide_next = True
            continue
        out.append(arg)
    return out


def parse_obstacle(text):
    """``"3.0"`` -> 3.0, ``"none"`` -> None (nothing ahead); a ConfigError otherwise."""
    if text is None or isinstance(text, (int, float)):
        return None if text is None else float(text)
    if str(text).strip().lower() in ("none", "no", "off", "inf"):
        return None
    try:
        value = float(text)
    except ValueError:
        raise ConfigError("--obstacle-m", "expected metres or 'none', got %r" % text)
    from ev3bike.sim.config import MAX_OBSTACLE_M
    if not (0 <= value <= MAX_OBSTACLE_M):
        raise ConfigError("--obstacle-m", "must be in [0, %g] m (or 'none': nothing ahead), got %r"
                          % (MAX_OBSTACLE_M, text))
    return value


def _world_setting(item):
    """``--world KEY=VALUE``, typed by the WorldConfig field's own annotation (:func:`ev3bike.sim.config.parse_setting`)."""
    from ev3bike.sim.config import parse_setting
    if str(item).partition("=")[0].strip() == "obstacle_m":
        raise ConfigError("--world obstacle_m", "use --obstacle-m")
    return parse_setting(item)


def _unplug(item):
    device, at, text = str(item).partition("@")
    if not at or device not in DEVICES:
        raise ConfigError("--unplug", "expected DEVICE@SECONDS with DEVICE one of %s, got %r"
                          % (", ".join(DEVICES), item))
    try:
        t = float(text)
    except ValueError:
        raise ConfigError("--unplug %s" % device, "not a time in seconds: %r" % text)
    if not (t >= 0 and math.isfinite(t)):
        raise ConfigError("--unplug %s" % device, "expected a finite time >= 0 s, got %r" % text)
    return device, t


def load_model(path):
    """A lab model file (``ev3bike-model/1``, read by :func:`ev3bike.physics.model.load_model`) -> (params, effects).

    The simulated bike takes the file's parameters and effects; its frozen
    ``speed_mps`` is the lab's and does not apply: the simulated bike rides at
    the speed its drive motor gives it.
    """
    from ev3bike.physics.model import load_model as load_lab_model

    model = load_lab_model(path)
    return model.params, list(model.effects)
