"""The simulated bike and its world, stepped on a simulated clock.

:class:`World` puts the lateral physics (:class:`ev3bike.physics.plant.Plant`,
the one implementation of the Whipple bicycle, steer motor and physical
effects) together with what surrounds it on the real bike: the drive motor and
its encoder, the kickstand, the gyro(s), the steer encoder, the ultrasonic
sensor and an obstacle, the battery, the torque disturbances, and the fall.

It is driven by three verbs and read in the devices' own units::

    world = World(load_params("lego"), seed=1)
    world.set_duties(drive_pct=90, kick_pct=-20)   # held until changed
    world.advance_to(0.01)                        # simulated seconds
    world.gyro_dps(), world.steer_deg(), world.dist_mm(), ...   # ints
    world.truth()                                 # the true state, for tests and plots

Signs are the bike's (lean and steer positive to the right, drive forward,
kickstand up): a fake sysfs tree writes ``sign * value`` for a motor mounted
with ``sign`` so that the ev3 backend, applying the sign again, reads these.

Each substep (``WorldConfig.substep_s``, 1 ms) with the duties last set:

1. battery: load current from the duties -> voltage;
2. drive: duty -> table speed through the lag; distance and wheel angle;
3. kickstand: duty -> angle (stalls on the ground); its support gives a lean
   torque that holds the bike near upright; at a standstill the front tyre's
   scrub damps the steer; the fork has an end stop;
4. plant: ``Plant.step`` at the current forward speed and battery voltage with
   the steer duty and the lean/steer torques (kickstand + disturbances);
5. fall: once ``|lean|`` reaches ``ground_lean_deg`` the bike lies there.

The obstacle is a wall: a bike that reaches it stops there, its drive stalled.

Random streams (torque noise, each gyro's noise, ultrasonic noise) come from
one seed and depend on simulated time only: the same seed and the same duties
give the same readings, however often they are read.
"""
import math
from collections import namedtuple

import numpy as np

from ev3bike.errors import ConfigError
from ev3bike.sim import sensors
from ev3bike.sim.battery import BatteryPack
from ev3bike.sim.config import WorldConfig
from ev3bike.sim.drive import DriveMotor
from ev3bike.sim.kickstand import Kickstand
from ev3bike.sim.noise import HeldNoise

#: substeps of a drive's speed ramp whose maps the plant computes at once (0.5 s at 2 ms), under a
#: drive duty held at least DUTY_HELD_S (two ticks)
MAPS_AHEAD = 256
DUTY_HELD_S = 0.02
#: substeps between two looks whether the ramp's next map is kept (a look cost a few us a call, two
#: calls a tick; a map not kept between looks is computed as it comes, the same numbers)
MAPS_LOOK_EVERY = 32

Readings = namedtuple("Readings", "gyro_dps steer_deg drive_deg kick_deg dist_mm battery_uv")
Readings.__doc__ = """Every device's value in its own units (ints); ``gyro_dps`` is a tuple, one per gyro."""

Truth = namedtuple("Truth", "t lean_rad steer_rad lean_rate_rps steer_rate_rps speed_mps "
                            "travelled_m kick_angle_deg kick_support fallen against_obstacle battery_v")
Truth.__doc__ = """The simulated bike's true state (SI; the kickstand angle in degrees above the ground)."""


def _duty(name, value):
    if not -100 <= value <= 100:
        raise ValueError("%s must be in -100..100, got %r" % (name, value))
    return value


def _clear_of_scrub(first_mps, last_mps, fade_mps):
    """Whether every speed of a drive's ramp from ``first_mps`` to ``last_mps`` is at least ``fade_mps``
    in size (no tyre scrub on any substep): both ends on one side, the lag's steps monotonic between."""
    return (first_mps >= fade_mps and last_mps >= fade_mps) or (first_mps <= -fade_mps and last_mps <= -fade_mps)


def _short_of(obstacle_m, travelled_m, now_mps, last_mps, seconds):
    """Whether a ramp's run of ``seconds`` from ``now_mps`` to ``last_mps`` (monotonic) cannot reach the
    obstacle: the distance at the larger speed's size, with room for rounding."""
    return travelled_m + seconds * max(abs(now_mps), abs(last_mps)) * 1.001 + 1e-9 < obstacle_m


def params_of(params):
    if params is None or isinstance(params, str):
        from ev3bike.physics import load_params
        return load_params(params or "lego")
    return params


class World:
    """The simulated bike.  See the module docstring for the stepping order.

    ``params``: :class:`ev3bike.physics.params.BikeParams`, a name or a path
    (default ``"lego"``); ``config``: :class:`WorldConfig`; ``effects``: effect
    objects or ``--effect`` specs (``"deadzone:width=0.08"``), passed to the
    plant; ``seed``: an int or a :class:`numpy.random.SeedSequence`;
    ``n_gyros``: 1, or 2 for the thesis's averaged pair (3.3).
    """

    def __init__(self, params=None, config=None, effects=(), seed=0, n_gyros=1, duty_offsets_s=()):
        from ev3bike.physics import whipple_matrices
        from ev3bike.physics.effects import parse_effect
        from ev3bike.physics.plant import Plant

        self.params = p = params_of(params)
        self.config = cfg = (config or WorldConfig()).check()
        if p.motor is None:
            raise ConfigError("motor", "missing: the simulated bike needs a steer motor", p.source)
        if p.drive is None:
            raise ConfigError("drive", "missing: the simulated bike needs a drive motor table", p.source)
        if n_gyros < 1:
            raise ValueError("n_gyros must be >= 1")
        self.effects = tuple(parse_effect(e) if isinstance(e, str) else e for e in effects)
        self.plant = Plant(p, effects=self.effects, bench_inertia=cfg.steer_bench_inertia_kgm2)
        # The plant tells how fine a step its effects tolerate.
        self.dt = self._substep_s(cfg)
        # A delay effect's line holds whole substeps (physics.effects.Delay), which rounds a delay off the
        # grid, or a duty written between grid points (``duty_offsets_s``, the fake backend's latencies):
        # the world delays the steer duty itself instead (_delayed_duties), exactly, where the duty
        # effects before the delay commute with it; else the line, on the grid only.
        self._line_s = tuple(e.line_s for e in self.effects if getattr(e, "line_s", None))
        self._queue = None          # (instant, steer duty) the plant is to take, in time order; None: no such delay
        if self._line_s:
            blocking = self._before_delay_not_commuting()
            if blocking is None:
                self._delayed_duties(p, cfg)
            elif not all(self.on_grid(x) for x in self._line_s + tuple(duty_offsets_s)):
                raise ConfigError("effect %s" % blocking.name, "comes before a delay off the simulated bike's %g-ms "
                                  "substeps and does not commute with it: put it after the delay, or give a "
                                  "delay (and latencies) of whole substeps" % (self.dt * 1e3))
        if self._queue is not None:
            # the plant without the delay's line steps as finely as its other effects ask: the line's 1 ms
            # (Delay.max_substep_s, so that it counts whole substeps) is not needed where the world delays
            # the duty itself, and the bike is then, float for float, the one without the delay whose duty
            # is written that much later, on the substeps of every other ride (2 ms)
            self.dt = self._substep_s(cfg)
        else:
            self._check_line(cfg)
        self._plant_pct = 0         # the steer duty the plant takes (steer_pct, or it delayed)

        seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        torque_seq, us_seq, *gyro_seqs = seq.spawn(2 + n_gyros)
        self._torque_noise = HeldNoise.from_power(np.random.default_rng(torque_seq), 1.0,
                                                  cfg.torque_noise_hold_s, 2)
        self._torque_std = tuple(math.sqrt(float(p)) for p in cfg.torque_noise_power)
        hold = cfg.gyro_noise_hold_s or p.sensors.gyro_noise_band_s
        self._gyro_noise = [HeldNoise(np.random.default_rng(s), p.sensors.gyro_variance, hold)
                            for s in gyro_seqs]
        self._us_noise = HeldNoise(np.random.default_rng(us_seq), cfg.ultrasonic_noise_mm ** 2, 0.01)
        # The world's offsets, else the parameters' (when not zero), else a realistic default.
        offsets = tuple(cfg.gyro_offsets_dps or ()) or (
            p.sensors.gyro_offset_dps or sensors.DEFAULT_GYRO_OFFSET_DPS,)
        self._gyro_offsets_rps = [math.radians(offsets[min(i, len(offsets) - 1)]) for i in range(n_gyros)]
        self.n_gyros = n_gyros

        W = whipple_matrices(p)
        self.drive = DriveMotor([d for d, _ in p.drive.duty_speed], [v for _, v in p.drive.duty_speed],
                                p.drive.wheel_radius, p.drive.lag_s)
        self.kickstand = Kickstand(cfg.kick_initial_deg, cfg.kick_rate_dps_per_pct, cfg.kick_lag_s,
                                   cfg.kick_hold_deg, cfg.kick_release_deg, cfg.kick_max_deg,
                                   *self._kick_spring(p, W, cfg),
                                   rest_lean_rad=math.radians(cfg.kick_rest_lean_deg))
        self.battery = BatteryPack(cfg.battery_full_v, cfg.battery_r0_ohm, cfg.battery_rp_ohm,
                               cfg.battery_tau_p_s, cfg.battery_drop_v_per_ah,
                               cfg.battery_idle_a, cfg.battery_motor_full_a)

        self._stop_rad = None if cfg.steer_stop_deg is None else math.radians(cfg.steer_stop_deg)
        self._stop_k = cfg.steer_stop_nm_per_rad
        steer_inertia = float(W.M[1, 1]) + p.motor.inertia
        self._stop_c = 2 * cfg.steer_stop_damping_ratio * math.sqrt(self._stop_k * steer_inertia)

        x0 = np.array([math.radians(cfg.initial_lean_deg), math.radians(cfg.initial_steer_deg), 0.0, 0.0])
        state = self.plant.initial_state(x0)
        # the encoder reads 0 at power-up: a float, not measure's 0-d view into this state array (the
        # turn below, or a substep that writes the fork into the array, would move the zero with it)
        self._steer0_rad = float(self.plant.measure(state)[0])
        if cfg.steer_turned_deg:
            # fork and motor shaft turned together since then: the encoder reads the turn
            turned = math.radians(cfg.steer_turned_deg)
            state[1] += turned
            if self.plant.play:
                state[4] += turned
        # The bike steps in plain floats (Plant.step_floats): the mechanical states (the fork's, with
        # steer play the motor's too: Plant.n_mech) live in self._x, the effects' states in the state
        # array, whose mechanical part is brought up to date when it is asked for (the ``state``
        # property). The motor off the bike takes numpy's Plant.step on the state array.
        self._floats = self.plant.bench_inertia is None
        # ... and with effects that take floats (the library's), the sensors read those floats
        # (Plant.measure_floats)
        self._plain_reads = self._floats and self.plant.float_hooks
        # ... and with effects whose hooks take their states as lists (the library's delay and lag:
        # Plant.list_states), those states live in lists of their own while it advances (self._fx),
        # written into the state array when it is asked for, like the mechanical part
        self._lists = self._plain_reads and bool(self.plant.effects) and self.plant.list_states
        self._fx = None
        # a steer write held until the world is next advanced, read or set (write_steer_at): (substep, duty)
        self._write = None
        self.state = state
        self._ground_rad = math.radians(cfg.ground_lean_deg)
        self._n = 0
        # seconds into substep _n already stepped (a partial substep, advance_exactly_to); 0.0 on the grid
        self._part = 0.0
        self._steer_pct = self.drive_pct = self.kick_pct = 0
        self.travelled_m = 0.0
        self.fallen = False
        self.against_obstacle = False
        self._fallen_x = None
        # the drive duty of the last advance and the substep it was set at (maps are prefetched under a held one)
        self._drive_pct_before, self._drive_pct_since = None, 0
        self._maps_looked_n = -MAPS_LOOK_EVERY      # the substep of the last look at the ramp's next map
        self._plan = None                           # _substeps' parts and flags (_make_plan), when first stepped
        self._fixed_speed = None                    # (drive duty, speed) found a fixed point of the drive's lag

    def _check_line(self, cfg):
        """A delay effect whose line the plant keeps (:meth:`_delayed_duties` not taken) must hold its
        delay at the world's substep: a finer ``substep_s`` than the line's resolution is refused
        (one line naming the effect and the key) before anything moves, where the line cut short would
        shorten the delay (session 8's review #6)."""
        for e in self.plant.effects:
            if getattr(e, "line_s", None):
                try:
                    e.line_substeps(self.dt)
                except ValueError as error:
                    raise ConfigError("substep_s", str(error)) from None

    def _before_delay_not_commuting(self):
        """The first duty effect before a delay that does not commute with it (None: none). A dead
        zone, gain, saturation or lag does (memoryless, or linear and time-invariant); the battery's
        does not (the voltage at the write, not at the delay's end), nor one the world does not know."""
        from ev3bike.physics.effectbase import Effect
        from ev3bike.physics.effects import DeadZone, Gain, Lag, Saturation
        for e in self.effects:
            if getattr(e, "line_s", None):
                return None
            if type(e).duty is not Effect.duty and not isinstance(e, (DeadZone, Gain, Lag, Saturation)):
                return e
        return None

    def _delayed_duties(self, p, cfg):
        """The delay, exactly: the world takes the steer duty written at ``t`` to the plant at
        ``t + delay_s`` (the delays' sum), cutting the substep there (:meth:`advance_exactly_to`), and
        the plant steps without the delay effects: ``u_eff(t) = u_cmd(t - delay_s)`` for any delay and
        any write instant, and no hook a substep; on the world's own substeps (2 ms by default, since
        session 9; a delay ride took 1-ms ones before), so its rows are not the effect line's. The
        battery's load current takes the duty as written, as with the line."""
        from collections import deque
        from ev3bike.physics.plant import Plant
        self.plant = Plant(p, effects=[e for e in self.effects if not getattr(e, "line_s", None)],
                           bench_inertia=cfg.steer_bench_inertia_kgm2)
        self._delay_s = sum(self._line_s)
        self._line_s = ()
        self._queue = deque()

    @staticmethod
    def _kick_spring(p, W, cfg):
        """Stiffness and damping (per rad) of the kickstand's hold on the lean.

        Chosen so that the lean on the kickstand alone is a second-order system
        of ``kick_natural_hz`` and ``kick_damping_ratio`` (lean inertia M11,
        gravity's negative stiffness g K0_11 cancelled).
        """
        m11 = float(W.M[0, 0])
        gravity = float(p.gravity * W.K0[0, 0])            # < 0: gravity topples
        w = 2 * math.pi * cfg.kick_natural_hz
        return m11 * w * w - gravity, 2 * cfg.kick_damping_ratio * w * m11

    @property
    def state(self):
        """The plant's state array (the fork's four states, then the effects'): a new array after
        each advance, as :meth:`Plant.step` returns one (the plain-float substeps step an array of
        the world's own, whose fork part is brought up to date here)."""
        if self._write is not None:
            self._written()
        if self._stale:
            if self._state is self._shown:      # never write into an array handed out (or given)
                self._state = np.array(self._state)
            self._state[:len(self._x)] = self._x
            if self._lists:
                self.plant.store_float_states(self._fx, self._state)
            self._shown = np.array(self._state)
            self._stale = False
        return self._shown

    @state.setter
    def state(self, state):
        if self._write is not None:
            self._written()
        self._state = self._shown = state
        self._x = state[:self.plant.n_mech].tolist()
        if self._lists:
            self._fx = self.plant.float_states(state)
        self._stale = False

    # -- driving the world ----------------------------------------------------
    @property
    def t(self):
        """Simulated time, s: a whole number of substeps, or between two after :meth:`advance_exactly_to`."""
        if self._write is not None:
            self._written()
        return self._n * self.dt + self._part

    @property
    def steer_pct(self):
        """The steer duty last set (percent)."""
        if self._write is not None:
            self._written()
        return self._steer_pct

    def set_duties(self, steer_pct=None, drive_pct=None, kick_pct=None):
        """Set motor duties (percent, -100..100); ``None`` leaves one unchanged."""
        if self._write is not None:
            self._written()
        # each by name, not in a loop over the three: the steer's is set on every tick
        if steer_pct is not None:
            self._steer_pct = _duty("steer_pct", steer_pct)
            if self._queue is None:
                self._plant_pct = steer_pct
            else:
                self._queue.append((self.t + self._delay_s, steer_pct))
        if drive_pct is not None:
            self.drive_pct = _duty("drive_pct", drive_pct)
        if kick_pct is not None:
            self.kick_pct = _duty("kick_pct", kick_pct)

    def write_steer_at(self, t, steer_pct):
        """:meth:`advance_exactly_to` ``t`` (s), then ``set_duties(steer_pct=steer_pct)``: the fake
        backend's steer write at its latency after the tick.

        Where ``t`` is ahead on the grid (and no duty the world delays itself comes due before it),
        the world steps there only when it is next advanced, read or set: the next
        :meth:`advance_to` past ``t`` takes the substeps to the write and those after it in one call
        of its loop, the duty set between them (a tick was two calls, each with its setup), the same
        numbers as the two calls. Every method and property of the world (its reads, ``t``, ``state``,
        ``truth``, ``steer_pct``, ``set_duties``, the advances) first brings it to the write; its plain
        attributes (``fallen``, ``travelled_m``, ``drive.speed_mps``, ``battery.voltage_v`` ...) read
        while a write is held are from before it: read :meth:`truth` instead (and a state that is no
        longer finite before the write is raised by what brings the world there, not by this call).
        With a delay the world takes (:meth:`_delayed_duties`), the delayed duties due at the write's
        instant are the plant's from there, and the write's own is queued at once.
        """
        if self._write is not None:
            self._written()
        if not -100 <= steer_pct <= 100:
            _duty("steer_pct", steer_pct)           # its error
        k = t / self.dt
        at = math.floor(k + 1e-6)
        queue = self._queue
        # (on_grid's test, inline: a call fewer a tick)
        if self._part or at <= self._n or abs(k - round(k)) > 1e-6 or (queue and queue[0][0] < t - 1e-12):
            self.advance_exactly_to(t)
            self.set_duties(steer_pct=steer_pct)
            return
        plant_pct = steer_pct
        if queue is not None:
            plant_pct = self._plant_pct
            while queue and queue[0][0] <= t + 1e-12:      # _take_delayed's: due at the write's instant
                plant_pct = queue.popleft()[1]
            queue.append((at * self.dt + self._delay_s, steer_pct))     # set_duties' (self.t there: at dt)
        self._write = (at, steer_pct, plant_pct)

    def _written(self):
        """The steer write :meth:`write_steer_at` holds, done: the world at its substep, the duties set."""
        at, steer_pct, plant_pct = self._write
        self._write = None
        if self._n < at:
            self._substeps(at)
        self._steer_pct, self._plant_pct = steer_pct, plant_pct

    @property
    def encoder_zero_rad(self):
        """The steer motor's angle (rad) at which the encoder reads 0: its power-up angle, kept
        across a fall (a test's ``truth`` counts the plant's angles from it, as the log does)."""
        if self._write is not None:
            self._written()
        return self._steer0_rad

    def advance_to(self, t):
        """Step the world to simulated time ``t`` (s); nothing happens if ``t`` has passed.

        The world moves in whole substeps: it stops at the last one not after ``t`` (finishing a
        substep :meth:`advance_exactly_to` left part-way on the way).
        """
        target = math.floor(t / self.dt + 1e-6)        # an int (math.floor of a float)
        write = self._write
        if write is not None:
            # in one call where no delayed duty comes due after the write by the target (none is before it)
            if target > write[0] and not (self._queue and self._queue[0][0] <= target * self.dt + 1e-12):
                self._write = None
                self._substeps(target, write=write)     # to the write, the duty set, on to the target
                return
            self._written()
        if self._queue:
            self._take_delayed(target * self.dt)
        if self._n >= target:
            return
        self._substeps(target)

    def _take_delayed(self, until):
        """The delayed steer duties due by ``until`` (s), each at its instant (_delayed_duties)."""
        queue = self._queue
        while queue and queue[0][0] <= until + 1e-12:
            at, pct = queue.popleft()
            self._advance_exactly(at)
            self._plant_pct = pct

    def on_grid(self, seconds):
        """Whether ``seconds`` is a whole number of substeps (within 1e-6 of one)."""
        k = seconds / self.dt
        return abs(k - round(k)) <= 1e-6

    def advance_exactly_to(self, t):
        """Step the world to simulated time ``t`` (s) exactly (to the nanosecond), where a duty is
        to take effect at that instant (the fake backend's steer write, its latency after the tick).

        On the grid (within 1e-6 of a substep) this is :meth:`advance_to`. Between two grid points
        the plant steps the substep that straddles ``t`` in two RK4 steps, grid point -> ``t`` now
        and ``t`` -> the next grid point with the duties then set, so the world stays on its grid
        and a latency off it is ridden as asked, not at the nearest substep. The drive, the
        kickstand and the battery take their whole substeps as they begin (they follow their own
        duties, which the runtime writes on the grid or, after the steer, take at the next substep).
        With a delay effect the world delays the duty itself (:meth:`_delayed_duties`); where it keeps
        the effect's line of whole substeps instead (a battery effect before the delay), an instant
        off the grid is refused.
        """
        if self._write is not None:
            self._written()
        if self._queue:
            self._take_delayed(t)
        self._advance_exactly(t)

    def _advance_exactly(self, t):
        """:meth:`advance_exactly_to`, the delayed duties aside."""
        dt = self.dt
        n = int(math.floor(t / dt + 1e-6))
        if self.on_grid(t):                 # advance_to's substeps (no float is rounded here)
            if self._n < n:
                self._substeps(n)
            return
        end = round((t - n * dt) * 1e9) / 1e9   # seconds into substep n, to 1 ns (the log's latency has 1 us)
        if self._line_s:
            raise ValueError("the simulated bike cannot act at t=%.9f s, between its %g-ms substeps: its "
                             "delay effect's line counts whole substeps" % (t, dt * 1e3))
        if n < self._n or (n == self._n and end <= self._part):
            return                          # passed
        self._substeps(n, end)

    def advance(self, seconds):
        self.advance_to(self.t + seconds)

    def _substeps(self, target, end=0.0, write=None):
        """Substeps (the module docstring's order) until substep number ``target``, then ``end``
        seconds into it (:meth:`advance_exactly_to`; 0.0: on the grid); ``write``: ``(substep,
        steer duty, the plant's duty)`` of :meth:`write_steer_at`, a substep of this call on the grid:
        the duties are set as that substep begins (the duties hold from there to the call's end), as if the call had
        been two, the write's between them.

        The duties hold over the call; what does not change between substeps is looked up
        once (this loop is most of a simulated ride's time). The scrub and the end stop are
        called only where they act: elsewhere they are 0.0, and adding 0.0 changes nothing.
        A substep cut in two (one begun part-way, ``self._part``, or ``end``) is two steps of the
        plant; the battery, drive and kickstand take it whole where it begins.
        """
        (dt, battery, drive, kickstand, plant, obstacle, scrub_below, stop, noise, noise_changes, std_lean, std_steer,
         step_floats, bench, effects, lists, battery_each, drive_roll, ground, rigid) = self._plan or self._make_plan()
        part = self._part
        # the substeps that begin in this call (the surroundings step each once, as it begins)
        begun = target - self._n
        if part or end:
            begun += (1 if end else 0) - (1 if part else 0)
        kick_begun = begun          # the kickstand's duty holds over the write
        write_n = -1                # the substep the write is set at (-1: none in this call)
        if write is not None:
            write_n, write_plant_pct = write[0], write[2]
            write_u = write_plant_pct / 100.0       # the plant's duty from the write
            begun = write_n - self._n       # the battery's before the write, those after it at the write
        duties, drive_pct, kick_pct = (self._steer_pct, self.drive_pct, self.kick_pct), self.drive_pct, self.kick_pct
        u = self._plant_pct / 100.0
        # the state array: the effects' states for their hooks, or what numpy's Plant.step steps
        state = self._state if effects or step_floats is None else None
        if lists:
            state = self._fx            # the effects' states in their lists (the array's part then stale)
        if step_floats is not None:
            if effects and not lists and state is self._shown:
                # an array handed out (or given) stays as it was: the effects' hooks step a copy,
                # the same one from advance to advance (the plant keeps its hooks' views of it)
                state = self._state = np.array(state)
            self._stale = True      # the fork moves in self._x: the array's fork part when next asked for
        # The battery and the kickstand depend on their duties alone: where the substeps do not need
        # them as they go (no effect reads the battery's voltage, Plant.reads_battery; the kickstand's
        # support stays as it is, Kickstand.put_support: clear of the ground, or pressed on it at rest),
        # they take all the call's substeps at once, the same numbers; the stand's lean torque is
        # asked for on each substep where it has support (it depends on the lean).
        kick_support = kickstand.put_support(kick_pct)     # None: it moves (not stays_put)
        kick_each = kick_support is None
        # the write's battery steps at once too where no effect is there to read the voltage between
        # (_write_in_call's call then does nothing): the same numbers as its second call
        write_battery = battery_each or (write is not None and not effects)
        if not battery_each:
            if write_battery:
                battery.step(duties, dt, begun, ((write[1], drive_pct, kick_pct), target - write_n))
            elif begun:
                battery.step(duties, dt, begun)
        if not kick_each and kick_begun:
            # all the call's substeps: where it stays put it stays so after any steps (and the write
            # leaves its duty as it is), so the second call's look would have found the same
            kickstand.step(kick_pct, dt, kick_begun)
        kick_torque = kick_each or kick_support > 0.0      # (put: its support after the steps too)
        # the effects' battery voltage: the same all call long when the battery took the call's substeps at once
        voltage = battery.voltage_v if effects and not battery_each else None
        if drive_pct != self._drive_pct_before:
            self._drive_pct_before, self._drive_pct_since = drive_pct, self._n
            self._maps_looked_n = -MAPS_LOOK_EVERY      # a new ramp: look at once when it has held
        steady = (self._n - self._drive_pct_since) * dt >= DUTY_HELD_S
        if (steady and step_floats is not None and self._n >= self._maps_looked_n + MAPS_LOOK_EVERY
                and not self.fallen and not self.against_obstacle
                and drive.speed_mps != drive.target_mps(drive_pct)):
            self._maps_looked_n = self._n
            # the drive's lag makes the speed a new float each substep of its ramp: the plant's maps
            # of the next speeds in one product, where the next one is not kept yet; only under a duty
            # held a while (one that changes every tick, the runtime's soft stop, would use 5 maps of
            # each block: those are computed one by one as they come). With steer play the contact modes'
            # maps (PlayFloats.prefetch_maps), where a first-met speed took the piecewise RK4
            if not plant.has_map(drive.speeds_ahead(drive_pct, dt, 1)[0], dt):
                plant.prefetch_maps(drive.speeds_ahead(drive_pct, dt, MAPS_AHEAD), dt)
        # the loop's own state in locals, written back when it ends (or leaves by an exception) and
        # before a fall, which reads it: attribute reads and writes were a good part of a substep
        n, x, travelled, fallen = self._n, self._x, self.travelled_m, self.fallen
        # the torque noise's sample, asked for again only from the time it may change (held 10 ms)
        noise_from = -math.inf
        # Runs of whole substeps in one call of the plant where nothing else changes what it is given:
        # the drive at its steady speed (its lag's step gives the same float again: ~11 s after a new
        # duty, often 1 ulp off the table's speed), above the scrub's fade, no stand,
        # no battery stepped substep by substep, nothing ahead, one noise sample; the plant's run ends
        # where the fork passes its end stop or the bike reaches the ground (Plant.step_floats'
        # limits), and the substeps go on one by one from there. The same numbers as one by one.
        runnable = (step_floats is not None and not bench and not battery_each and not kick_each and not kick_torque
                    and not self.against_obstacle)
        steady = (runnable and obstacle is None and abs(drive.speed_mps) >= scrub_below
                  and ((drive_pct, drive.speed_mps) == self._fixed_speed or self._at_fixed_speed(drive_pct)))
        # ... and on the stand at rest (the calibration): the stand's lean torque and the tyre scrub from
        # the state each substep begins with, in the plant's run (Plant.step_floats' torques), where the
        # drive rests (the speed stays 0.0, the distance adds 0.0) and the plant takes them
        # (Plant.takes_torques: no effect's hook a substep but a rate's friction, memoryless duties run
        # once; with steer play each substep by its mode's map, as one by one, where its ~3 000 1-ms
        # substeps went through this loop); the same sums as one by one
        stand_runs = (step_floats is not None and not bench and not battery_each and kick_torque
                      and plant.takes_torques and not self.against_obstacle)
        rest = stand_runs and drive.speed_mps == 0.0 and drive.target_mps(drive_pct) == 0.0
        # ... and on the drive's ramp, each substep at its own speed (speeds_ahead's, the drive's own
        # arithmetic), where every one of them is above the scrub's fade and the run cannot reach the
        # obstacle (with steer play too: its ~9 300 1-ms substeps of a ramp went one by one; a run its blocks
        # hold is one composed segment since session 13, PlayFloats.run, to rounding); with the stand
        # down too (a ride's start before the stand lifts, its stop once it is down again: ~1 000 1-ms
        # substeps of a 64-s play ride went one by one), its lean torque in the run as at rest, the scrub's
        # 0.0 past its fade no steer torque of the state (steer_of None)
        ramp = (runnable and not steady) or (stand_runs and not rest)
        # The stand staying put (pressed, its support held) gives its lean torque of its support now;
        # moving (lowered, lifted: ~500 1-ms substeps of a 64-s play ride) a run's supports step by step
        # (Kickstand.supports_ahead, each step as one by one), the kickstand stepped after the run by
        # the substeps it took
        steer_of = self._scrub_of(0.0) if rest else None
        torques = (kickstand.lean_torque_of(), steer_of) if stand_runs and not kick_each else None
        batch = runnable or stand_runs  # steady, on the ramp or on the stand
        limits = (stop, ground)
        # the call's runs of substeps, each (the substep number it ends before, its step, where in
        # the substep it starts, whether the substep begins there): the rest of one begun part-way,
        # the whole ones, the first part of the last one (a cut substep's second run ends at
        # substep n + 1 and then goes back to n: it did not finish it)
        if part or end:
            runs = []
            if part:
                runs.append((n + 1, (dt if n < target else end) - part, part, False))
            if n + (1 if part else 0) < target:
                runs.append((target, dt, 0.0, True))
            if end and (target > n or not part):
                runs.append((target + 1, end, 0.0, True))
        else:
            runs = ((target, dt, 0.0, True),)           # whole substeps only (on the grid)
        try:
            for until, h, offset, begins in runs:
                while n < until:
                    if n == write_n:
                        u, duties, voltage = self._write_in_call(write, target - n, write_battery, effects)
                        write_n = -1
                    t = n * dt + offset
                    if batch and begins and until - n > 1 and not fallen and (stop is None or abs(x[1]) <= stop):
                        if t >= noise_from:
                            noise_lean, noise_steer = noise(t)
                            noise_from = noise_changes()
                        m = until - n               # the run's substeps: while the noise's sample holds
                        while m > 1 and (n + m - 1) * dt >= noise_from:
                            m -= 1
                        speeds = None
                        if m > 1 and ramp:
                            speeds = drive.speeds_ahead(drive_pct, dt, m)
                            if not (_clear_of_scrub(speeds[0], speeds[-1], scrub_below) and (
                                    obstacle is None or _short_of(obstacle, travelled, drive.speed_mps, speeds[-1],
                                                                  m * dt))):
                                batch = ramp = False        # one by one, this call
                                m = 0
                        if m > 1:
                            if kick_each:           # the stand moving (runnable: it is not): its run's supports
                                torques = (kickstand.lean_torque_of(kickstand.supports_ahead(kick_pct, dt, m)),
                                           steer_of)
                            # the one-by-one substep's torques with no stand, scrub or end stop, to the bit;
                            # a write within the run: the plant's duty from its substep on (nothing in a
                            # run reads the battery, stepped to the write: its voltage is the effects' only)
                            then = (write_n - n, write_u) if n < write_n < n + m else None
                            # (the stand down: the lean's sum is the stand's torque + the noise's, as one by one;
                            # the steer's scrub + (0.0 + noise) is (scrub + 0.0) + noise to the bit, zeros' signs too)
                            x = step_floats(x, u, drive.speed_mps if speeds is None else speeds[0], dt,
                                            std_lean * noise_lean if stand_runs else 0.0 + std_lean * noise_lean,
                                            0.0 + 0.0 + std_steer * noise_steer, t,
                                            voltage, state, m, limits, then, speeds, torques)
                            done = plant.steps_done
                            if kick_each:
                                kickstand.step(kick_pct, dt, done)
                            travelled = drive_roll(drive_pct, dt, done, travelled)
                            n += done
                            if n > write_n >= 0:         # the run took the write: the world's side of it
                                u, duties, voltage = self._write_in_call(write, target - write_n, write_battery,
                                                                         effects)
                                write_n = -1
                            if not math.isfinite(x[0] + x[1] + x[2] + x[3]):
                                raise self._not_finite(n * dt)
                            if abs(x[0]) >= ground:
                                x, fallen, state = self._fall_from(x, travelled, lists)
                            continue
                    if begins:
                        # a substep begins: the surroundings take it whole
                        if battery_each:
                            battery.step(duties, dt)
                        travelled = drive_roll(drive_pct, dt, 1, travelled, not fallen)
                        if obstacle is not None and travelled >= obstacle:
                            # Against the obstacle: the wheel stalls (the lateral dynamics then run at speed 0).
                            drive.wheel_rad -= (travelled - obstacle) / drive.wheel_radius_m
                            travelled = obstacle
                            drive.speed_mps = 0.0
                            self.against_obstacle = True
                        if kick_each:
                            kickstand.step(kick_pct, dt)
                    if not fallen:
                        x0, x1, x2, x3 = x if rigid else x[:4]
                        if t >= noise_from:
                            noise_lean, noise_steer = noise(t)
                            noise_from = noise_changes()
                        speed = drive.speed_mps
                        # 0.0 + ...: what lean_torque_nm gives with no support, so the sum is the same to the bit
                        torque_lean = (kickstand.lean_torque_nm(x0, x2) if kick_torque else 0.0) + std_lean * noise_lean
                        scrub = self._scrub_torque(x3) if abs(speed) < scrub_below else 0.0
                        end_stop = self._stop_torque(x1, x3) if stop is not None and abs(x1) > stop else 0.0
                        torque_steer = scrub + end_stop + std_steer * noise_steer
                        if bench:
                            torque_lean = torque_steer = 0.0   # off the bike: no fork, tyre or stop on the shaft
                        if step_floats is not None:
                            x = step_floats(x, u, speed, h, torque_lean, torque_steer, t,
                                            battery.voltage_v if battery_each else voltage, state)
                            finite = math.isfinite(x[0] + x[1] + x[2] + x[3])   # nan and inf survive the sum
                        else:
                            self.state = state = plant.step(state, u, speed, h, t=t, battery_v=battery.voltage_v,
                                                            torque=(torque_lean, torque_steer))
                            x = self._x
                            finite = bool(np.all(np.isfinite(state)))
                        if not finite:
                            raise self._not_finite(t + h)
                        if abs(x[0]) >= ground:
                            x, fallen, state = self._fall_from(x, travelled, lists)
                    n += 1
            if end:
                n, part = target, end
            else:
                part = 0.0
        finally:
            self._n, self._part, self._x, self.travelled_m = n, part, x, travelled

    def _at_fixed_speed(self, drive_pct):
        """Whether the drive's speed is a fixed point of its lag at this duty (its next step gives the
        same float); where it is, ``(duty, speed)`` is kept: a fixed point stays one while the duty holds."""
        speed = self.drive.speed_mps
        if self.drive.speeds_ahead(drive_pct, self.dt, 1)[0] != speed:
            return False
        self._fixed_speed = (drive_pct, speed)
        return True

    def _write_in_call(self, write, substeps_after, battery_each, effects):
        """A held write (:meth:`write_steer_at`) at its substep within :meth:`_substeps`' call: the duties
        set, the battery's substeps after it at once (where it is not stepped substep by substep, nor by
        the call's set-up: ``battery_each`` true), as a second call's set-up did; ``(u, duties, voltage)``
        for the loop from there."""
        self._steer_pct, self._plant_pct = write[1], write[2]
        duties = (self._steer_pct, self.drive_pct, self.kick_pct)
        if not battery_each:
            self.battery.step(duties, self.dt, substeps_after)
        return self._plant_pct / 100.0, duties, (self.battery.voltage_v if effects and not battery_each else None)

    def _make_plan(self):
        """What :meth:`_substeps` takes from the world and does not change over its life (its parts,
        settings and flags), looked up once: it was a good part of a call's setup, ~2 calls a tick.
        Built at the first step: ``plant.step_floats`` (and the drive's ``roll``) are bound then, so a
        test that patches them does so before the world first moves."""
        cfg, plant = self.config, self.plant
        step_floats = plant.step_floats if self._floats else None
        effects = bool(plant.effects)
        self._plan = (
            self.dt, self.battery, self.drive, self.kickstand, plant, cfg.obstacle_m, cfg.scrub_fade_mps,
            self._stop_rad, self._torque_noise.floats, self._torque_noise.changes_from, *self._torque_std,
            step_floats, plant.bench_inertia is not None, effects, self._lists and step_floats is not None,
            effects and plant.reads_battery, self.drive.roll, self._ground_rad,
            plant.n_mech == 4)                  # rigid: else x holds the motor shaft's two states after the fork's
        return self._plan

    def _substep_s(self, cfg):
        """The world's substep: the configured one, or finer where the plant's effects ask (``max_substep_s``)."""
        return min(cfg.substep_s, self.plant.max_substep_s)

    def _not_finite(self, t):
        """The error of a state that is no longer finite at ``t`` (s), naming the effects."""
        return FloatingPointError("the simulated bike's state is not finite at t=%.3f s (effects: %s)"
                                  % (t, ", ".join(e.name for e in self.effects) or "none"))

    def _fall_from(self, x, travelled, lists):
        """``(x, True, state)`` after the fall the lean ``x[0]`` reached, for :meth:`_substeps`' loop."""
        self._x, self.travelled_m = x, travelled
        self._fall(x[0])
        return self._x, True, self._fx if lists else self._state

    def _scrub_torque(self, steer_rate):
        """The front tyre's pivot friction on the ground while the bike stands or creeps.

        The Whipple model's wheels roll without slip and turn freely about the
        contact point; a standing tyre resists being twisted.  Without it the
        linear model's steer falls over at rest (an unstable pole near +3.6 1/s
        on the kickstand) and drags the bike over.  Modelled as a smooth Coulomb
        friction ``-T_s tanh(delta_dot / w_s)`` that holds the fork's small flop
        torque yet lets the motor turn it, fading linearly to nothing at
        ``scrub_fade_mps`` (below the kickstand's lift speed: the riding bike
        never feels it). :meth:`_scrub_of`'s function writes the same expression:
        change it with this one (tests/sim/test_world.py pins both to the formula).
        """
        cfg = self.config
        fade = 1.0 - abs(self.drive.speed_mps) / cfg.scrub_fade_mps
        if fade <= 0.0:
            return 0.0
        return -fade * cfg.scrub_torque_nm * math.tanh(steer_rate / cfg.scrub_rate_rps)

    def _scrub_of(self, speed_mps):
        """:meth:`_scrub_torque` as a function of the steer rate at a forward speed held (the stand's runs
        at rest), its fade and size worked out once (they were half of each call); None where it has
        faded out. The same expression, so the same floats: ``-fade * T_s * tanh(..)`` is ``(-fade * T_s) *
        tanh(..)`` (tests/sim/test_world.py pins both to the formula; the one-by-one substeps keep the
        method: a function made each call cost them more than it saved)."""
        cfg = self.config
        fade = 1.0 - abs(speed_mps) / cfg.scrub_fade_mps
        if fade <= 0.0:
            return None
        size, rate_rps, tanh = -fade * cfg.scrub_torque_nm, cfg.scrub_rate_rps, math.tanh

        def scrub_torque(steer_rate):
            return size * tanh(steer_rate / rate_rps)
        return scrub_torque

    def _stop_torque(self, steer, steer_rate):
        """The fork's end stop: a stiff spring-damper beyond ``steer_stop_deg``.

        The linear model lets the steer turn without limit; uncontrolled at
        speed its steer mode is unstable (lean held by the kickstand), and an
        unbounded steer angle would drag the bike over through the linear
        coupling terms.  A torque between frame and fork acts on the steer
        coordinate only (a generalised force ``[0, T]``).
        """
        limit = self._stop_rad
        if limit is None or abs(steer) <= limit:
            return 0.0
        excess = steer - math.copysign(limit, steer)
        return -self._stop_k * excess - self._stop_c * steer_rate

    def _fall(self, lean):
        """The bike hits the ground: it lies at the ground lean, still, from now on."""
        x = np.array(self.plant.lean_steer(self.state), float)
        x[0] = math.copysign(math.radians(self.config.ground_lean_deg), lean)
        x[2:] = 0.0
        self.fallen = True
        self._fallen_x = x
        # A fresh plant state at rest there: the gyro then reads its offset only.
        steer_motor = float(self.plant.measure(self.state)[0])
        state = self.plant.initial_state(x)
        for sl in getattr(self.plant, "slices", ()):
            state[..., sl] = self.state[..., sl]     # effects keep their own states (a gyro's bias)
        self.state = state
        self._x = state[:self.plant.n_mech].tolist()
        self._steer0_rad += self.plant.measure(self.state)[0] - steer_motor

    # -- reading the devices ------------------------------------------------------
    def _measure(self):
        if self._plain_reads:
            if not self.plant.gyro_hooked:
                return self.plant.measure_floats(self._x)   # nothing acts on the reading: the fork's floats alone
            # the effects' states as they are (the fork's part of the array may be stale: not read)
            return self.plant.measure_floats(self._x, self._fx if self._lists else self._state, self.t, self.drive.speed_mps,
                                             self.battery.voltage_v)
        return self.plant.measure(self.state, t=self.t, speed=self.drive.speed_mps,
                                  battery_v=self.battery.voltage_v)

    def gyro_dps(self, index=0):
        """GYRO-RATE of gyro ``index``: int deg/s (:meth:`gyro_steer` writes the same reading out for
        the tick's first read: change both together)."""
        if self._write is not None:
            self._written()
        rate = self._measure()[1] + self._gyro_offsets_rps[index]
        noise = self._gyro_noise[index].floats(self.t)[0]
        return sensors.gyro_dps(rate, noise, self.params.sensors.gyro_resolution_dps)

    def gyro_steer(self):
        """``(gyro_dps(0), steer_deg())``, the fake backend's tick's first two reads, in one call: where
        the reading is the fork's floats alone (no gyro effect: :meth:`_measure` a function of the
        fork's state), one measure for both; the same two numbers."""
        if self._write is not None:
            self._written()
        if not self._plain_reads or self.plant.gyro_hooked:
            return self.gyro_dps(0), self.steer_deg()
        angle, rate = self.plant.measure_floats(self._x)
        noise = self._gyro_noise[0].floats(self._n * self.dt + self._part)[0]       # at self.t
        resolution = self.params.sensors
        return (sensors.gyro_dps(rate + self._gyro_offsets_rps[0], noise, resolution.gyro_resolution_dps),
                sensors.encoder_deg(angle - self._steer0_rad, resolution.encoder_resolution_deg))

    def steer_deg(self):
        """Steer motor encoder, int degrees from where it was at power-up (:meth:`gyro_steer` writes the
        same reading out for the tick's second read: change both together)."""
        if self._write is not None:
            self._written()
        angle = self._measure()[0] - self._steer0_rad
        return sensors.encoder_deg(angle, self.params.sensors.encoder_resolution_deg)

    def drive_deg(self):
        if self._write is not None:
            self._written()
        return sensors.encoder_deg(self.drive.wheel_rad)

    def kick_deg(self):
        if self._write is not None:
            self._written()
        return sensors.encoder_deg(math.radians(self.kickstand.motor_deg))

    def dist_mm(self):
        if self._write is not None:
            self._written()
        if self.config.obstacle_m is None:
            return sensors.US_NOTHING_MM
        noise = self._us_noise.floats(self.t)[0]
        return sensors.ultrasonic_mm(self.config.obstacle_m - self.travelled_m, noise)

    def battery_uv(self):
        if self._write is not None:
            self._written()
        return int(round(self.battery.voltage_v * 1e6))

    def read(self):
        """Every device at once (:data:`Readings`)."""
        return Readings(tuple(self.gyro_dps(i) for i in range(self.n_gyros)), self.steer_deg(),
                        self.drive_deg(), self.kick_deg(), self.dist_mm(), self.battery_uv())

    @property
    def lean_rad(self):
        """The true lean now (rad): ``truth().lean_rad`` without building the record or the state
        array (a sweep samples it every tick: ``benchmarks/control.py``'s lean RMS)."""
        if self._write is not None:
            self._written()
        # the fork moves in self._x while the array's fork part is stale (the state property's rule)
        return float(self._x[0]) if self._stale else float(self._state[0])

    def truth(self):
        """The true state now (:data:`Truth`), for tests, plots and summaries."""
        if self._write is not None:
            self._written()
        x = self.plant.lean_steer(self.state)
        return Truth(self.t, float(x[0]), float(x[1]), float(x[2]), float(x[3]), self.drive.speed_mps,
                     self.travelled_m, self.kickstand.phi_deg, self.kickstand.support, self.fallen,
                     self.against_obstacle, self.battery.voltage_v)
