"""The simulation plant: the one implementation of the bike's lateral physics.

The simulated bike (``ev3bike.sim``), the fake backend and the model lab's
candidate models all step this class. It integrates thesis eq. 2.5 at the
*current* forward speed,

    M_t q'' + (V C1 + beta e2 e2') q' + (g K0 + V^2 K2) q = [T_theta, k u_eff] + xi,

where ``T_theta`` (N m, about the lean axis) is the effects' ``lean_torque`` and ``xi``
the disturbance torques the caller gives (kickstand, noise);
plus the physical effects of :mod:`ev3bike.physics.effects` (the hooks of
:mod:`ev3bike.physics.effectbase`). The duty ``u`` is held over a step (zero-order
hold, as the brick writes it once a tick); the step is cut into substeps
integrated with the classical Runge-Kutta method, inputs held over each substep.

State array (last axis): ``[theta, delta, theta_dot, delta_dot]`` — the fork —,
then, when an effect introduces steer play, ``[motor_angle, motor_rate]`` (the
steer motor shaft in steer radians), then each effect's own states. A leading
batch axis runs many bikes (or many predictions) at once.

With play (``Effect.steer_play``) the motor and the fork are two bodies:

    fork:   M q'' + V C1 q' + (g K0 + V^2 K2) q = [T_theta, T_c] + xi
    motor:  J m'' = k u_eff - beta m' - T_c + T_extra
    T_c = k_c dz(m - delta, b) + c_c (m' - delta') [engaged]

where ``dz`` is the dead zone of half-width ``b`` (the play) and ``k_c``, ``c_c``
the stiffness and damping of the plastic when the teeth touch.

Off the bike (``bench_inertia`` not None: the motor identification of thesis 2.4,
the steer motor taken off the fork with a load of that inertia on its shaft, 0 for
a free shaft, 0.0076 kg m^2 for the thesis's inertial bar) the shaft alone moves,
through the same duty path and steer-torque effects:

    (J + I_load) m'' = k u_eff - beta m' + T_extra

and the bike's own states stay at rest.
"""
import math
import struct

import numpy as np

from .effectbase import Context, Effect, TorqueEffect
from .statespace import motor_constants, speed_polynomial
from .whipple import whipple_matrices

DEFAULT_SUBSTEP_S = 0.002
#: highest power of the speed in the rigid substep's map (``(h A(V))^4`` with ``A`` quadratic in ``V``)
MAP_DEGREE = 8
#: ``M(V)`` as row lists (:meth:`Plant.step_floats`) kept per bike, over all its plants in a process:
#: the drive's lag makes the speed a new float on every substep of its ~11-s approach to the table's
#: speed (1 ulp is ~36 lag times away), the same floats in every ride that drives the same duty from
#: the same tick, so a sweep's later rides find their maps here instead of computing them
#: (a map is ~1 kB: the bound keeps it under ~20 MB). A ride on 1-ms substeps (a delay line the
#: world keeps, a battery effect before it) meets ~11 000 speeds on its ramp: with 8192 kept the
#: store overflowed in every such ride, and each later ride computed its ramp's maps again
SHARED_ROWS_KEPT = 16384
#: and for this many bikes (sets of matrices) at the most, the most recently built last: the lab's
#: parameter fits and a design sweep build a plant per bike, each adding a map, so without a bound
#: the maps of every bike met in a process would stay (a plant keeps its own bike's maps either way)
SHARED_BIKES_KEPT = 4
#: the bike's matrices (bytes) -> {(speed, h): M(V) as 28 floats, row by row (a tuple)}
shared_rows = {}
#: whether the maps of a block of speeds, computed a coefficient at a time (np.dot of the block's
#: powers, column-major, with one column of the coefficients), give np.dot's numbers for each speed:
#: both are BLAS's matrix-vector kernel over the 9 powers in order, and for a block of a multiple of
#: 4 rows (as the 28 of one speed's product are) it rounds each row alike (other row counts take a
#: tail that rounds otherwise); checked on rows of the first block a process computes (None: not
#: yet), so that another numpy or BLAS only loses the speed-up
block_maps_agree = None
#: substep lengths whose RK4 map coefficients a plant keeps (the world's whole substep and the latest
#: cut ones: a --latency-log replay of a brick's latencies cuts ~2 new lengths a tick, ~1 kB each kept)
SUBSTEPS_KEPT = 64
#: the effects' hooks a substep calls, in the protocol's order (:mod:`ev3bike.physics.effectbase`)
HOOK_ORDER = ("model_speed", "duty", "steer_torque", "lean_torque", "advance")


def _is_static_duty(effect):
    """Whether ``effect``'s duty hook is a memoryless map of the duty and the battery voltage alone: the
    class that says so (``duty_is_static``, :class:`ev3bike.physics.effects.StaticDuty`) defines the
    hook, and no subclass overrode it."""
    for cls in type(effect).__mro__:
        if "duty_is_static" in vars(cls):
            return bool(cls.duty_is_static) and type(effect).duty is cls.duty
    return False


def _is_rate_torque(effect):
    """Whether ``effect``'s steer torque is a function of the shaft's rate alone: :class:`TorqueEffect`'s
    hook (``torque - friction_nm(ctx.steer_rate)``), not overridden, and no states of its own."""
    return (isinstance(effect, TorqueEffect) and type(effect).steer_torque is TorqueEffect.steer_torque
            and not effect.n_states)


def shared_rows_of(key):
    """The shared maps of the bike ``key`` (:func:`most_recent` of :data:`shared_rows`)."""
    return most_recent(shared_rows, key, SHARED_BIKES_KEPT)


def most_recent(store, key, kept):
    """``store[key]``, a process's maps of one bike (made empty for a new one, which drops the bike built
    longest ago when ``kept`` are kept); the bike becomes the most recent."""
    maps = store.pop(key, None)
    if maps is None:
        maps = {}
        while len(store) >= kept:
            del store[next(iter(store))]
    store[key] = maps
    return maps


def rk4_map_coefficients(poly, k, h):
    """The classical Runge-Kutta substep of the rigid plant as one matrix, by powers of the speed.

    For ``x' = A x + c`` with ``c`` held over the substep (thesis eq. 2.5:
    ``c = B/k (k u + T_extra) + G xi``, the plant's zero-order hold), the four
    stages of RK4 reduce exactly to

        x+ = P x + Q c,   P = sum_{j<=4} (h A)^j / j!,   Q = h sum_{j<=3} (h A)^j / (j+1)!

    (the degree-4 Taylor polynomials of ``exp(h A)`` and of its integral; e.g.
    Hairer, Norsett & Wanner, *Solving ODEs I*, II.1 on RK methods applied to
    linear systems). With ``A(V) = A0 + V A1 + V^2 A2`` the 4x7 matrix
    ``M(V) = [P | Q B/k | Q G]``, acting on ``[x, drive, T_theta, T_delta]``, is a
    polynomial of degree :data:`MAP_DEGREE` in ``V``; returned are its coefficients,
    shape ``(MAP_DEGREE + 1, 4, 7)``, lowest power first.
    """
    P, Q = rk4_polynomials([poly.A0, poly.A1, poly.A2], h)
    inputs = np.hstack([poly.B / k, poly.G])             # drive (N m) and the two disturbance torques
    return np.array([np.hstack([Pi, Qi @ inputs]) for Pi, Qi in zip(P, Q)])


def rk4_polynomials(A, h):
    """``(P, Q)`` of :func:`rk4_map_coefficients` for ``A(V) = A[0] + V A[1] + V^2 A[2]`` (square
    matrices of any size), each a list of its :data:`MAP_DEGREE` + 1 coefficient matrices by powers of
    ``V``, lowest first: ``P = sum_{j<=4} (h A)^j / j!``, ``Q = h sum_{j<=3} (h A)^j / (j+1)!``."""
    n = A[0].shape[0]
    A = [h * a for a in A]                               # h A(V) by powers of V

    def times(a, b):                                     # product of two matrix polynomials in V
        out = [np.zeros((n, n)) for _ in range(len(a) + len(b) - 1)]
        for i, ai in enumerate(a):
            for j, bj in enumerate(b):
                out[i + j] = out[i + j] + ai @ bj
        return out

    P = [np.zeros((n, n)) for _ in range(MAP_DEGREE + 1)]
    Q = [np.zeros((n, n)) for _ in range(MAP_DEGREE + 1)]
    power = [np.eye(n)]                                  # (h A)^j
    for j in range(5):
        for i, term in enumerate(power):
            P[i] = P[i] + term / math.factorial(j)
            if j < 4:
                Q[i] = Q[i] + h * term / math.factorial(j + 1)
        power = times(power, A)
    return P, Q


def _powers(v):
    """``(1, V, ..., V^MAP_DEGREE)`` by products (plain float arithmetic for one speed; arrays elementwise)."""
    v2 = v * v
    v4 = v2 * v2
    return 1.0, v, v2, v2 * v, v4, v4 * v, v4 * v2, v4 * v2 * v, v4 * v4


#: packs one speed's powers into the array ``np.dot`` reads: one C call, where assigning the
#: sequence to a slice of the array converted each float through numpy's generic path
_PACK_POWERS = struct.Struct("%dd" % (MAP_DEGREE + 1)).pack_into
#: a map's 28 floats from its array's bytes, as a tuple (a few times faster than ndarray.tolist)
_MAP = struct.Struct("28d")


class Plant(object):
    """A bike to step: ``s = plant.step(s, u, speed, dt)``.

    ``effects`` is a sequence of :class:`ev3bike.physics.effectbase.Effect`.
    """

    def __init__(self, params, effects=(), bench_inertia=None):
        self.params = params
        self.bench_inertia = None if bench_inertia is None else float(bench_inertia)
        self.effects = list(effects)
        self.whipple = whipple_matrices(params)
        self.poly = speed_polynomial(params, self.whipple)
        self.k, self.beta, self.J = motor_constants(params)
        self.gravity = params.gravity
        self.gyro_gain = params.sensors.gyro_gain
        plays = [e for e in self.effects if e.steer_play is not None]
        if len(plays) > 1:
            raise ValueError("at most one effect may add steer play, got %s" % ", ".join(e.name for e in plays))
        self.play = plays[0] if plays else None
        offset = 6 if self.play else 4
        #: the mechanical states at the front of the state array (the fork's four, with play the motor's two)
        self.n_mech = offset
        # where the steer motor's angle and rate are among them (steer_motor): the fork's steer, or the shaft's
        self._motor_angle_i, self._motor_rate_i = (4, 5) if self.play else (1, 3)
        self.slices = []
        for effect in self.effects:
            self.slices.append(slice(offset, offset + effect.n_states))
            offset += effect.n_states
        self.n_states = offset
        # Each hook is asked only of the effects that define it, in their order: the base class's
        # passes its signal through unchanged, so leaving it out changes no number (a dead zone's
        # substep calls its duty hook alone, not also its speed, torque and advance hooks).
        # Only the effects that define a lean torque are asked for one (none in the lab's library):
        # a plant without them steps as before, at no cost per substep.
        self.lean_effects = self._defining("lean_torque")
        #: per hook, in the protocol's order, the effects that define it and their slices
        self._hook_plan = tuple((hook, self._defining(hook)) for hook in HOOK_ORDER)
        self._hooked = any(defining for _, defining in self._hook_plan)    # some effect has a plant hook
        #: the only hooks are duty hooks that map the duty and the battery voltage alone (``duty_is_static``:
        #: effects.StaticDuty's, not overridden), and every effect takes floats: step_floats runs them once a call
        self.duty_once = (self._hooked and not any(defining for hook, defining in self._hook_plan if hook != "duty")
                          and all(e.float_hooks for e in self.effects)
                          and all(_is_static_duty(e) for e, _ in self._defining("duty")))
        self._gyro_effects = self._defining("gyro")
        #: whether some effect acts on the gyro reading (measure_floats reads the effects' states then)
        self.gyro_hooked = bool(self._gyro_effects)
        self._hooks_for = self._hooks = None     # step_floats: the state array last stepped, its hooks
        # step_floats' Context, its fields set anew each substep (a new object each cost more than most hooks;
        # a hook reads its ctx during the call, keeps nothing of it)
        self._float_ctx = Context(0.0, 0.0, 0.0, None, None, 0.0, 0.0)
        #: every effect takes floats in its hooks (``Effect.float_hooks``): step_floats need not keep
        #: the state array's fork part up to date for them, measure_floats may read them
        self.float_hooks = all(e.float_hooks for e in self.effects)
        #: ... and those with states take them as a Python list too (``list_states``): the float
        #: path may keep each effect's states in a list of its own (:meth:`float_states`), where a
        #: float read from or written into the state array cost more than the rest of a delay's hook
        self.list_states = self.float_hooks and all(not e.n_states or getattr(e, "list_states", False)
                                                    for e in self.effects)
        self._list_of = dict((id(sl), i) for i, sl in enumerate(self.slices))   # a slice -> its effect's list
        torques = self._defining("steer_torque")
        #: the only hooks are one steer torque of the shaft's rate alone (``_is_rate_torque``: Coulomb
        #: friction) and memoryless duty maps, every effect taking floats: its friction as a function of
        #: the rate (``TorqueEffect.friction_of_rate``), which step_floats asks at each substep's rate
        #: (the duty's hooks once a call) without the general hook path (a context, _hooks_in, two calls
        #: a hook: most of such a substep); else None
        self.rate_friction = (torques[0][0].friction_of_rate() if (
            len(torques) == 1 and _is_rate_torque(torques[0][0]) and self.float_hooks
            and not any(defining for hook, defining in self._hook_plan if hook not in ("duty", "steer_torque"))
            and all(_is_static_duty(e) for e, _ in self._defining("duty"))) else None)
        #: step_floats takes ``torques`` (the disturbance torques of the fork's state each substep): no hooks
        #: a substep, or only memoryless duty maps (run once), and for a rigid steer a rate's friction too
        self.takes_torques = (not self._hooked or self.duty_once
                              or (self.rate_friction is not None and self.play is None))
        #: some effect reads the battery's voltage (or may: one that does not take floats)
        self.reads_battery = any(not e.float_hooks or "battery_v" in getattr(e, "extra_signals", ())
                                 for e in self.effects)
        limits = [e.max_substep_s for e in self.effects if e.max_substep_s]
        self.max_substep_s = min([DEFAULT_SUBSTEP_S] + limits)
        self._map_coefficients = {}     # substep h -> rk4_map_coefficients (at most SUBSTEPS_KEPT)
        self._kept_h = None             # the first substep computed (the world's whole one): always kept
        self._columns = {}              # substep h -> its coefficients by map entry (prefetch_maps)
        self._maps = {}                 # (speed, h) -> M(V), a 4x7 array
        # (speed, h) -> M(V) as lists of floats (step_floats), shared with every plant of the same
        # matrices (they alone make the map, rk4_map_coefficients)
        key = b"".join(np.ascontiguousarray(a, dtype=float).tobytes()
                       for a in (self.poly.A0, self.poly.A1, self.poly.A2, self.poly.B, self.poly.G)) + repr(self.k).encode()
        self._rows = shared_rows_of(key)
        self._powers = np.empty(MAP_DEGREE + 1)     # the speed's powers for np.dot, filled in place
        self._powers_buffer = memoryview(self._powers)
        self._map_out = np.empty(28)                # step_floats' M(V), before it becomes a list
        self._substeps_of = {}          # dt -> (substeps, substep) of step_floats
        if self.play:
            if self.J <= 0:
                raise ValueError("steer play needs a steer motor with inertia")
            W = self.whipple
            self.fork_Minv = np.linalg.inv(W.M)
            # the derivative's constant matrices, formed once (the same arrays, views and numbers
            # as formed in each call)
            self._gravity_K0_T = (self.gravity * W.K0).T
        self._play_floats = None        # play_floats(): the plain-float steps of the play, when first stepped
        if self.play and not self._hooked:
            self.step_floats = self._play_step_floats
        elif self.play and self.duty_once:
            self.step_floats = self._play_duty_step_floats
        self.steps_done = 0             # substeps the last step_floats stepped

    # ------------------------------------------------------------------
    def initial_state(self, x0=None, batch=None):
        """A state array for fork state ``x0`` (default upright, at rest), optionally batched."""
        shape = (self.n_states,) if batch is None else (batch, self.n_states)
        s = np.zeros(shape)
        if x0 is not None:
            s[..., :4] = x0
        if self.play:
            s[..., 4] = s[..., 1]
            s[..., 5] = s[..., 3]
        for effect, sl in zip(self.effects, self.slices):
            effect.initial_states(s[..., sl], s[..., :4])
        return s

    @staticmethod
    def lean_steer(s):
        """The fork state ``[theta, delta, theta_dot, delta_dot]``."""
        return s[..., :4]

    def steer_motor(self, s):
        """The steer motor shaft's angle and rate (steer radians): what the encoder sees."""
        if self.play:
            return s[..., 4], s[..., 5]
        return s[..., 1], s[..., 3]

    def measure(self, s, t=0.0, speed=0.0, battery_v=None):
        """Noise-free, unquantised sensors: ``(steer motor angle rad, gyro rate rad/s)``.

        The gyro reads ``gyro_gain * theta_dot`` (thesis 2.6: 0.985), then the
        gyro effects (bias, scale).
        """
        angle, rate = self.steer_motor(s)
        gyro = self.gyro_gain * s[..., 2]
        if not self.effects:
            return angle, gyro
        ctx = Context(0.0, t, speed, battery_v, s[..., :4], rate, None)
        for effect, sl in zip(self.effects, self.slices):
            gyro = effect.gyro(gyro, s[..., sl], ctx)
        return angle, gyro

    def measure_floats(self, x, s=None, t=0.0, speed=0.0, battery_v=None):
        """:meth:`measure` of one bike from its mechanical states as floats (the fork's four, with
        steer play then the motor's two: :attr:`n_mech`) and, with effects, their states in the state
        array ``s`` (its mechanical part is not read): the same numbers, as Python floats (the
        simulated bike's reads; numpy's arithmetic on the state array's 0-d items cost most of a
        read). Its effects must take floats (``float_hooks``)."""
        if self.bench_inertia is not None or not self.float_hooks:
            raise ValueError("measure_floats is for the steer on the bike (not the bench), with effects that take floats")
        gyro = self.gyro_gain * x[2]
        if self._gyro_effects:
            ctx = Context(0.0, t, speed, battery_v, None, x[self._motor_rate_i], None)
            lists = type(s) is list                      # the effects' lists of float_states
            for effect, sl in self._gyro_effects:        # the others pass the reading through
                gyro = effect.gyro(gyro, s[self._list_of[id(sl)]] if lists else s[sl], ctx)
        return x[self._motor_angle_i], gyro

    # ------------------------------------------------------------------
    def step(self, s, u, speed, dt, t=0.0, battery_v=None, torque=None):
        """Advance ``dt`` seconds with duty fraction ``u`` held; returns the new state array.

        ``speed`` (m/s) and ``u`` may be scalars or arrays over the batch;
        ``torque`` is the disturbance ``[T_theta, T_delta]`` (N m, ``(..., 2)``),
        e.g. the kickstand's or the thesis's torque noise.
        """
        s = np.array(s, dtype=float, copy=True)
        u = np.minimum(np.maximum(np.asarray(u, dtype=float), -1.0), 1.0)   # np.clip, without its wrapper's cost
        n = max(1, int(math.ceil(dt / self.max_substep_s - 1e-9)))
        h = dt / n
        shape = s.shape[:-1] + (2,)
        if torque is None:
            dist = np.zeros(shape)
        else:
            dist = np.asarray(torque, dtype=float)
            if dist.shape != shape:
                dist = np.broadcast_to(dist, shape)
        hooks = self._hooks_on(s)
        for i in range(n):
            self._substep(s, hooks, u, speed, h, t + i * h, battery_v, dist)
        return s

    def _substep(self, s, hooks, u_cmd, speed, h, t, battery_v, dist):
        angle_rate = s[..., 5] if self.play else s[..., 3]
        ctx = Context(h, t, speed, battery_v, s[..., :4], angle_rate, u_cmd)
        v, u, extra, lean = self._hooks_in(hooks, u_cmd, speed, ctx, np.zeros_like(np.asarray(angle_rate, dtype=float)))
        drive = self.k * np.asarray(u, dtype=float) + extra
        if lean is not None:
            dist = np.array(dist, dtype=float)          # a fresh array: the caller's may be a broadcast view
            dist[..., 0] += lean
        if self.bench_inertia is not None:
            self._rk4(self._bench_derivative, s, 6 if self.play else 4, h, (v, drive, dist))
        elif self.play:
            v = np.asarray(v, dtype=float)[..., None] if np.ndim(v) else float(v)
            self._rk4(self._split_derivative, s, 6, h, (v, drive, dist))
        else:
            self._rigid_substep(s, v, h, drive, dist)
        self._hooks_out(hooks, ctx)

    def _defining(self, hook):
        """``[(effect, its slice)]`` for the effects whose class overrides :class:`Effect`'s ``hook``."""
        base = getattr(Effect, hook)
        return [(e, sl) for e, sl in zip(self.effects, self.slices) if getattr(type(e), hook, None) is not base]

    def _hooks_on(self, s):
        """:attr:`_hook_plan` bound to the state array ``s``: per hook, ``(effect's hook, its states
        as a view of s)``, made once for all the substeps that step ``s`` in place; or bound to the
        effects' lists of :meth:`float_states` (``s`` a list of them)."""
        if type(s) is list:
            return tuple([(getattr(e, hook), s[self._list_of[id(sl)]]) for e, sl in defining]
                         for hook, defining in self._hook_plan)
        return tuple([(getattr(e, hook), s[..., sl]) for e, sl in defining] for hook, defining in self._hook_plan)

    def float_states(self, s):
        """Each effect's states in the state array ``s`` (one bike) as a Python list of its own, for
        :meth:`step_floats` and :meth:`measure_floats` to take as ``s`` where :attr:`list_states`
        (their hooks then read and write floats in lists); :meth:`store_float_states` writes them back."""
        return [s[sl].tolist() for sl in self.slices]

    def store_float_states(self, states, s):
        """Write the lists of :meth:`float_states` back into the state array ``s`` (the same floats)."""
        for sl, values in zip(self.slices, states):
            if values:
                s[sl] = values

    def _hooks_in(self, hooks, u_cmd, speed, ctx, extra):
        """The effects before the mechanics, in the protocol's order: the speed the dynamics
        use, the effective duty, the extra steer torque (added to ``extra``), and the lean torque
        (N m about the lean axis, None when no effect has one). ``hooks``: :meth:`_hooks_on`."""
        speed_hooks, duty_hooks, torque_hooks, lean_hooks, _ = hooks
        v = speed
        for hook, _states in speed_hooks:
            v = hook(v, ctx)
        u = u_cmd
        for hook, states in duty_hooks:
            u = hook(u, states, ctx)
        for hook, states in torque_hooks:
            extra = hook(extra, states, ctx)
        lean = None
        if lean_hooks:
            lean = 0.0 * extra
            for hook, states in lean_hooks:
                lean = hook(lean, states, ctx)
        return v, u, extra, lean

    @staticmethod
    def _hooks_out(hooks, ctx):
        """The effects after the mechanics: their own states' evolution."""
        for hook, states in hooks[4]:
            hook(states, ctx)

    # ------------------------------------------------------------------
    def substep_map(self, speed, h):
        """``M(V)`` of :func:`rk4_map_coefficients` at ``speed`` (scalar: (4, 7); array: (..., 4, 7))."""
        if np.ndim(speed):
            speed = np.asarray(speed, dtype=float)
            powers = np.stack(np.broadcast_arrays(*_powers(speed)), axis=-1)
            return (powers @ self._flat_coefficients(h)).reshape(speed.shape + (4, 7))
        key = (float(speed), h)
        M = self._maps.get(key)
        if M is None:
            if len(self._maps) > 64:          # a changing speed: keep only the few speeds that recur
                self._maps.clear()
            M = self._maps[key] = self._scalar_map(float(speed), h).reshape(4, 7)
        return M

    def _scalar_map(self, v, h, out=None):
        """``M(V)`` at one speed, flat (28,): one ``np.dot`` (a matrix-vector product: the same BLAS
        call for every speed, so the same numbers to the bit whichever way its input is filled; a
        batch of speeds is a matrix product, whose kernel rounds otherwise). On an array filled in
        place (a list would be converted first), into ``out`` when given (no new array)."""
        _PACK_POWERS(self._powers_buffer, 0, *_powers(v))
        if out is None:
            return np.dot(self._powers, self._flat_coefficients(h))
        return np.dot(self._powers, self._flat_coefficients(h), out)

    def _split(self, dt):
        """``(n, h)``: the ``n`` substeps of ``h`` that :meth:`step_floats` cuts ``dt`` into (kept per dt)."""
        nh = self._substeps_of.get(dt)
        if nh is None:
            if len(self._substeps_of) >= 4 * SUBSTEPS_KEPT:   # the cut lengths of a replay: start again
                self._substeps_of.clear()
            n = max(1, int(math.ceil(dt / self.max_substep_s - 1e-9)))
            nh = self._substeps_of[dt] = (n, dt / n)
        return nh

    def substeps_h(self, dt):
        """The substep :meth:`step_floats` cuts ``dt`` into."""
        return self._split(dt)[1]

    def has_map(self, speed, dt):
        """Whether :meth:`step_floats` finds ``M(speed)`` for a step of ``dt`` without computing it
        (with steer play: the contact modes' maps of :meth:`prefetch_maps`)."""
        if self.play:
            return self.play_floats().has_ramp_map(speed, self.substeps_h(dt))
        return (speed, self.substeps_h(dt)) in self._rows

    def prefetch_maps(self, speeds, dt):
        """Compute the maps ``M(V)`` of :meth:`step_floats` for the ``speeds`` it is about to meet
        (a drive's speed ramp, :meth:`ev3bike.sim.drive.DriveMotor.speeds_ahead`) in 28 numpy calls,
        one per coefficient, where each speed took one np.dot of BLAS's (and its fixed cost): the
        same numbers as one :meth:`_scalar_map` each (:data:`block_maps_agree`). With steer play, the
        contact modes' maps of those speeds (:meth:`ev3bike.physics.playfloats.PlayFloats.prefetch_maps`)."""
        global block_maps_agree
        h = self.substeps_h(dt)
        if self.play:
            self.play_floats().prefetch_maps(speeds, h)
            return
        rows = self._rows
        new = [v for v in dict.fromkeys(speeds) if (v, h) not in rows]
        if not new or block_maps_agree is False:
            return
        if len(rows) + len(new) > SHARED_ROWS_KEPT:
            rows.clear()
        block = new + new[-1:] * (-len(new) % 4)         # a multiple of 4 rows (block_maps_agree)
        powers = np.empty((len(block), MAP_DEGREE + 1), order="F")
        for i, column in enumerate(_powers(np.array(block))):   # elementwise: each speed's own products
            powers[:, i] = column
        out = np.empty((28, len(block)))
        for j, column in enumerate(self._coefficient_columns(h)):
            np.dot(powers, column, out[j])
        maps = list(_MAP.iter_unpack(memoryview(out.T.copy()).cast("B")))
        if block_maps_agree is None:
            probe = sorted(set(range(min(4, len(block)))) | set(range(max(0, len(block) - 4), len(block))))
            block_maps_agree = all(maps[i] == _MAP.unpack(self._scalar_map(block[i], h).tobytes()) for i in probe)
            if not block_maps_agree:
                return
        for v, m in zip(new, maps):
            rows[(v, h)] = m

    def _coefficient_columns(self, h):
        """The 28 columns of :meth:`_flat_coefficients` (one map entry's 9 coefficients each), contiguous."""
        columns = self._columns.get(h)
        if columns is None:
            flat = self._flat_coefficients(h)
            columns = self._columns[h] = [np.ascontiguousarray(flat[:, j]) for j in range(28)]
        return columns

    def _flat_coefficients(self, h):
        """:func:`rk4_map_coefficients` for substep ``h`` as ``(MAP_DEGREE + 1, 28)``, computed once."""
        coeffs = self._map_coefficients.get(h)
        if coeffs is None:
            if len(self._map_coefficients) >= SUBSTEPS_KEPT:
                # a replayed log's latencies cut substeps of many lengths (each ~0.7 ms to compute): keep
                # the whole substep's and the latest others, not every one met (ordered by insertion)
                del self._map_coefficients[next(k for k in self._map_coefficients if k != self._kept_h)]
            coeffs = self._map_coefficients[h] = rk4_map_coefficients(self.poly, self.k, h).reshape(MAP_DEGREE + 1, 28)
            if self._kept_h is None:
                self._kept_h = h
        return coeffs

    def _rigid_substep(self, s, speed, h, drive, dist):
        """One RK4 substep of the rigid mechanics, as the map ``M(V)``, on a (batch of) state array(s)."""
        M = self.substep_map(speed, h)
        x = s[..., :4]
        if M.ndim == 2:
            new = x @ M[:, :4].T + np.asarray(drive)[..., None] * M[:, 4] + dist @ M[:, 5:].T
        else:
            new = (np.einsum("...ij,...j->...i", M[..., :4], x) + np.asarray(drive)[..., None] * M[..., 4]
                   + np.einsum("...ij,...j->...i", M[..., 5:], dist))
        s[..., :4] = new

    def step_floats(self, x, u, speed, dt, torque_theta=0.0, torque_delta=0.0, t=0.0, battery_v=None, s=None,
                    substeps=None, limits=None, then=None, speeds=None, torques=None):
        """:meth:`step` for one bike on the bike (not the bench) in plain floats (no numpy in the mechanics).

        ``x`` is the mechanical state as floats (:attr:`n_mech`: the fork's four, with steer play
        then the motor's two); returns the new ones. With effects, ``s`` is the bike's state array
        (as :meth:`step` takes it): their hooks run on it as in :meth:`step` (their states updated
        in place; its mechanical part set to ``x`` for them, unless every effect takes floats,
        ``float_hooks``: then the caller keeps that part).
        The same substeps, hooks and mechanics as :meth:`step`, rounding aside (a rigid steer through
        the same RK4 map, the same numbers; the two-body steer of steer play through each contact
        mode's RK4 map in floats, :mod:`ev3bike.physics.playfloats`: numpy's 2x2 products round
        otherwise; a run's substeps in one contact mode composed, :meth:`PlayFloats.step_segment`),
        but for one case: a run of ``substeps`` with steer play and no hooks (or only memoryless duty
        maps, run once for the call: ``duty_is_static``) steps two substeps at once (one RK4 step of
        ``2 dt``) where it stays in the gap, another integrator there than :meth:`step`'s, within a
        bound of its error (tests/physics/test_plant.py). For the simulated bike's loop, where numpy's
        per-call overhead on 4-vectors was most of the time.

        ``substeps``: a run of that many substeps of ``dt`` each, all inputs held, substep ``i``
        at time ``(t / dt + i) dt`` for the hooks (``t`` a whole number of ``dt``: the world's
        grid, whose substep ``n`` is at ``n dt``). ``limits``: ``(steer_rad or None, lean_rad)``:
        the run ends after the substep that leaves ``|steer| <= steer_rad`` or ``|lean| < lean_rad``
        (the world's end stop and fall, which the next substep must see); :attr:`steps_done` then
        says how many it stepped. ``then``: ``(k, u_then)``, ``0 < k < substeps``: the duty is
        ``u_then`` from the run's substep ``k`` on (the world's steer write within a tick's
        substeps): the same numbers as a run of ``k`` substeps at ``u`` and one of the rest at
        ``u_then`` from where it ended (its time ``k`` substeps on). ``speeds``: a run at a speed of
        its own each substep (``speeds[i]``, a drive's ramp; ``speed`` the first), the same numbers as
        the substeps one by one at those speeds (with steer play: each its own substep, but for a run the
        latest blocks hold, one composed segment, equal to rounding: ``PlayFloats.run``).
        ``torques``: ``(lean_of, steer_of)``, where :attr:`takes_torques`: each substep's disturbance
        torques ``lean_of(lean, lean_rate) + torque_theta`` and ``steer_of(steer_rate) + torque_delta``
        (``steer_of`` None: ``torque_delta``) from the fork's state it begins with (the world's kickstand
        and tyre scrub on the stand), the same numbers as the substeps one by one given those sums (with
        steer play each its own substep, ``PlayFloats.run``).
        """
        effects = self.effects
        if self.bench_inertia is not None:
            raise ValueError("step_floats is for a steer on the bike (not the bench)")
        if effects and s is None:
            raise ValueError("step_floats with effects needs the state array s (their states)")
        if torques is not None and not self.takes_torques:
            # before the write's split below, whose two calls would step without them
            raise ValueError("torques= is for a steer without hooks a substep but memoryless duty maps "
                             "(and a rate's friction for a rigid steer)")
        u = -1.0 if u < -1.0 else 1.0 if u > 1.0 else float(u)
        if then is not None and self._hooked and not (self.duty_once or self.rate_friction):
            # the two runs, one after the other (hooks a substep: as two calls)
            k, u_then = then
            x = self.step_floats(x, u, speed, dt, torque_theta, torque_delta, t, battery_v, s, k, limits,
                                 speeds=None if speeds is None else speeds[:k])
            if self.steps_done < k or (limits is not None and (
                    abs(x[0]) >= limits[1] or (limits[0] is not None and abs(x[1]) > limits[0]))):
                return x                                 # ended by the limits (at the run's last substep too)
            x = self.step_floats(x, u_then, speed if speeds is None else speeds[k], dt, torque_theta, torque_delta,
                                 (round(t / dt) + k) * dt, battery_v, s, substeps - k, limits,
                                 speeds=None if speeds is None else speeds[k:])
            self.steps_done += k
            return x
        switch_i = -1 if then is None else then[0]       # the substep of the run whose duty is u_then
        if substeps is None:
            nh = self._substeps_of.get(dt)
            n, h = nh if nh is not None else self._split(dt)
            grid = None
        else:
            n, h = substeps, dt
            grid = int(round(t / dt))                # the world's substep number at t
        drive, v, t0, t1 = self.k * u, speed, torque_theta, torque_delta
        play = self.play is not None
        if play:
            stepper = self._play_floats or self.play_floats()
            y = tuple(x)
            x3 = y[5]                                    # the shaft's rate, for the effects' hooks
        else:
            x0, x1, x2, x3 = x
        rows, v_map = self._rows, None
        # the hooks run where some effect defines one (a play alone has none: its mechanics are the plant's)
        hooked = self._hooked
        fork = hooked and not self.float_hooks       # an effect may read the fork's states: keep them
        if hooked:
            if s is not self._hooks_for:                 # the hooks' views of s, kept while s is stepped
                self._hooks_for, self._hooks = s, self._hooks_on(s)
            hooks = self._hooks
            advancing = bool(hooks[4])                   # some effect's states evolve on their own
            # only duty hooks (a delay, dead zone, gain, lag ...): _hooks_in's duty loop, inline
            duty_only = not (hooks[0] or hooks[2] or hooks[3])
            duty_hooks = hooks[1]
            ctx = self._float_ctx
            static = self.duty_once and n > 1
            if static:
                # memoryless maps of the duty and the voltage alone (a dead zone, gain, saturation,
                # battery), both held over the call: the first substep's effective duty is every
                # substep's, the same float, so the hooks run once (they were most of such a substep)
                drive = self._static_drive(duty_hooks, ctx, h, t if grid is None else grid * h, speed, battery_v, x3, u)
                hooked = False
            else:
                friction = self.rate_friction
                if friction is not None:
                    # the duty's part of the drive held over the call (its memoryless hooks run once, as
                    # above), the friction's added at each substep's rate in the loop: the general path's sum
                    static = bool(duty_hooks)
                    ku = (self._static_drive(duty_hooks, ctx, h, t if grid is None else grid * h, speed, battery_v,
                                             x3, u) if static else float(self.k * u))
        else:
            static = False
        if torques is not None:
            lean_of, steer_of = torques
            if hooked and self.rate_friction is None:
                # memoryless duty maps on one substep (more ran them once above): once, the same float
                drive = self._static_drive(duty_hooks, ctx, h, t if grid is None else grid * h, speed, battery_v, x3, u)
                static, hooked = True, False
            if not hooked and not play:     # no hooks, or memoryless duty maps run once: the torques alone a substep
                hooked, fork, advancing, friction = True, False, False, None
        if play and not hooked:
            # inputs held, no hooks (or a memoryless duty's, run once above): play's run, its mechanics
            # alone, the write within it (then) its drive from substep k on
            if then is not None:
                k, u_then = then
                u_then = -1.0 if u_then < -1.0 else 1.0 if u_then > 1.0 else float(u_then)
                then = (k, self._static_drive(duty_hooks, ctx, h, (grid + k) * h,
                                              speed if speeds is None else speeds[k], battery_v, x3, u_then)
                        if static else self.k * u_then)
            y, self.steps_done = stepper.run(y, v, h, n, drive, t0, t1, limits, speeds, then, torques)
            return list(y)
        if limits is not None:
            stop, ground = limits
        for i in range(n):
            if speeds is not None:
                speed = v = speeds[i]
            if i == switch_i:
                # the duty from here on (then): the first substep of what was a second run, its hooks once
                u = then[1]
                u = -1.0 if u < -1.0 else 1.0 if u > 1.0 else float(u)
                if static:
                    drive = self._static_drive(duty_hooks, ctx, h, (grid + i) * h, speed, battery_v, x3, u)
                else:       # no duty hooks (where they run a substep, the two runs above)
                    drive = self.k * u
                if hooked:                  # the friction's run (other hooks a substep took the two runs)
                    ku = float(drive)
            if hooked:
                if fork:
                    s[:self.n_mech] = y if play else (x0, x1, x2, x3)
                if torques:
                    t0 = lean_of(x0, x2) + torque_theta
                    if steer_of is not None:
                        t1 = steer_of(x3) + torque_delta
                if friction:
                    # the general path's drive, float(k u_eff + extra), its torque hook's extra 0.0 -
                    # friction_nm at the rate the substep begins with (floats all: no float() needed)
                    drive = ku + (0.0 - friction(x3))
                elif not torques:
                    ctx.dt, ctx.t, ctx.speed, ctx.battery_v = (h, t + i * h if grid is None else (grid + i) * h, speed,
                                                               battery_v)
                    ctx.x, ctx.steer_rate, ctx.u_cmd = s[:4] if fork else None, x3, u
                    if duty_only:
                        u_eff = u
                        for hook, states in duty_hooks:
                            u_eff = hook(u_eff, states, ctx)
                        drive = float(self.k * u_eff + 0.0)      # _hooks_in's extra torque: 0.0, none added
                    else:
                        v, u_eff, extra, lean = self._hooks_in(hooks, u, speed, ctx, 0.0)
                        v, drive = float(v), float(self.k * u_eff + extra)
                        if lean is not None:
                            t0 = torque_theta + float(lean)
            if play:
                y = stepper.mode_substep(y, v, h, drive, t0, t1)
                x3 = y[5]
            else:
                if v != v_map:
                    # M(V) of this speed, its entries as locals: looked up and unpacked again only where a
                    # hook gives another speed (the call's speed is held otherwise: one lookup a call)
                    key = (v, h)
                    m = rows.get(key)
                    if m is None:
                        if len(rows) > SHARED_ROWS_KEPT:
                            rows.clear()
                        m = rows[key] = _MAP.unpack_from(self._scalar_map(float(v), h, self._map_out))   # row by row
                    v_map = v
                    (a0, a1, a2, a3, a4, a5, a6, b0, b1, b2, b3, b4, b5, b6,
                     c0, c1, c2, c3, c4, c5, c6, d0, d1, d2, d3, d4, d5, d6) = m
                x0, x1, x2, x3 = (
                    a0 * x0 + a1 * x1 + a2 * x2 + a3 * x3 + a4 * drive + a5 * t0 + a6 * t1,
                    b0 * x0 + b1 * x1 + b2 * x2 + b3 * x3 + b4 * drive + b5 * t0 + b6 * t1,
                    c0 * x0 + c1 * x1 + c2 * x2 + c3 * x3 + c4 * drive + c5 * t0 + c6 * t1,
                    d0 * x0 + d1 * x1 + d2 * x2 + d3 * x3 + d4 * drive + d5 * t0 + d6 * t1)
            if hooked:
                if fork:
                    s[:self.n_mech] = y if play else (x0, x1, x2, x3)
                if advancing:
                    self._hooks_out(hooks, ctx)
            if limits is not None:
                if play:
                    lean, steer = y[0], y[1]
                else:
                    lean, steer = x0, x1
                if abs(lean) >= ground or (stop is not None and abs(steer) > stop):
                    n = i + 1
                    break
        self.steps_done = n
        return list(y) if play else [x0, x1, x2, x3]

    def _play_step_floats(self, x, u, speed, dt, torque_theta=0.0, torque_delta=0.0, t=0.0, battery_v=None, s=None,
                          substeps=None, limits=None, then=None, speeds=None, torques=None):
        """:meth:`step_floats` of a bike with steer play and no effect's hook (this plant's ``step_floats``:
        :meth:`__init__` sets it): play's run of its mechanics (``PlayFloats.run``), the same call as the
        general path reaches, without that path's set-up (a seventh of a tick's run), and no check of it
        in a rigid bike's calls. Being the instance's attribute, it is what a patch or a wrapper of
        ``Plant.step_floats`` on the class does not reach: patch the plant's own attribute for such a bike."""
        if self.bench_inertia is not None:
            raise ValueError("step_floats is for a steer on the bike (not the bench)")
        if s is None:
            raise ValueError("step_floats with effects needs the state array s (their states)")
        n, h = (substeps, dt) if substeps is not None else self._substeps_of.get(dt) or self._split(dt)
        if then is not None:
            k, u_then = then
            then = (k, self.k * (-1.0 if u_then < -1.0 else 1.0 if u_then > 1.0 else float(u_then)))
        y, self.steps_done = (self._play_floats or self.play_floats()).run(
            tuple(x), speed, h, n, self.k * (-1.0 if u < -1.0 else 1.0 if u > 1.0 else float(u)), torque_theta,
            torque_delta, limits, speeds, then, torques)
        return list(y)

    def _play_duty_step_floats(self, x, u, speed, dt, torque_theta=0.0, torque_delta=0.0, t=0.0, battery_v=None,
                               s=None, substeps=None, limits=None, then=None, speeds=None, torques=None):
        """:meth:`step_floats` of a bike with steer play whose only hooks are memoryless duty maps (``duty_once``: a
        gain, a dead zone; this plant's ``step_floats``, set by :meth:`__init__`): the maps run once at the call's
        first substep (and at the write's, ``then``) and play's run takes their drives, as the general path does
        for a run (:meth:`_static_drive`), without that path's set-up (a tenth of a tick's run); a substep alone
        the same (its hooks run once there too, at the same instant); torques of the state (``torques``: the
        stand's) to play's run, as the general path hands them. The bench and a missing state array go to the
        general path."""
        if s is None or self.bench_inertia is not None:
            return Plant.step_floats(self, x, u, speed, dt, torque_theta, torque_delta, t, battery_v, s, substeps,
                                     limits, then, speeds, torques)
        if substeps is None:
            n, h = self._substeps_of.get(dt) or self._split(dt)
            grid = None
        else:
            n, h, grid = substeps, dt, int(round(t / dt))    # the world's substep number at t
        if s is not self._hooks_for:                     # the hooks' views of s, kept while s is stepped
            self._hooks_for, self._hooks = s, self._hooks_on(s)
        duty_hooks, ctx, x5 = self._hooks[1], self._float_ctx, x[5]
        drive = self._static_drive(duty_hooks, ctx, h, t if grid is None else grid * h, speed, battery_v, x5,
                                   -1.0 if u < -1.0 else 1.0 if u > 1.0 else float(u))
        if then is not None and n > 1:
            k, u_then = then
            then = (k, self._static_drive(duty_hooks, ctx, h, (grid + k) * h, speed if speeds is None else speeds[k],
                                          battery_v, x5, -1.0 if u_then < -1.0 else 1.0 if u_then > 1.0 else float(u_then)))
        y, self.steps_done = (self._play_floats or self.play_floats()).run(
            tuple(x), speed, h, n, drive, torque_theta, torque_delta, limits, speeds, None if n == 1 else then, torques)
        return list(y)

    def _static_drive(self, duty_hooks, ctx, h, t, speed, battery_v, steer_rate, u):
        """The drive (``k u_eff``) of memoryless duty hooks (``duty_once``) run once at ``t`` for duty ``u``."""
        ctx.dt, ctx.t, ctx.speed, ctx.battery_v = h, t, speed, battery_v
        ctx.x, ctx.steer_rate, ctx.u_cmd = None, steer_rate, u
        u_eff = u
        for hook, states in duty_hooks:
            u_eff = hook(u_eff, states, ctx)
        return float(self.k * u_eff + 0.0)

    def play_floats(self):
        """The plain-float steps of this plant's steer play (:class:`ev3bike.physics.playfloats.PlayFloats`),
        made when first asked for: a bike without play never imports them."""
        if self._play_floats is None:
            from .playfloats import PlayFloats
            self._play_floats = PlayFloats(self)
        return self._play_floats

    def derivative(self, y, speed, drive, torque=None):
        """Time derivative of the mechanical states ``y`` (the fork's four, then with play the motor's two).

        ``drive`` is the steer motor's torque ``k u_eff + T_extra`` (N m), ``torque`` the
        disturbance ``[T_theta, T_delta]``; the equations of the module docstring. The lab's
        state filter over the two-body steer (:mod:`ev3bike.lab.playfilter`) differentiates
        this, so that it filters the same physics as the simulated bike.
        """
        y = np.asarray(y, dtype=float)
        dist = np.zeros(y.shape[:-1] + (2,)) if torque is None else np.asarray(torque, dtype=float)
        v = np.asarray(speed, dtype=float)[..., None] if np.ndim(speed) else float(speed)
        drive = np.asarray(drive, dtype=float)
        if self.play:
            return self._split_derivative(y, v, drive, dist)
        return self._rigid_derivative(y, v, drive, dist)

    @staticmethod
    def _rk4(f, s, n, h, args):
        """Classical Runge-Kutta on the first ``n`` states, inputs held over the substep."""
        y = s[..., :n].copy()
        k1 = f(y, *args)
        k2 = f(y + 0.5 * h * k1, *args)
        k3 = f(y + 0.5 * h * k2, *args)
        k4 = f(y + h * k3, *args)
        s[..., :n] = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)

    def _rigid_derivative(self, x, v, drive, dist):
        """``x' = A(V) x + B/k (k u + T_extra) + G xi`` (thesis eq. 2.5)."""
        P = self.poly
        dx = x @ P.A0.T + v * (x @ P.A1.T) + v * v * (x @ P.A2.T)
        dx = dx + np.asarray(drive / self.k)[..., None] * P.B[:, 0]
        return dx + dist @ P.G.T

    def _bench_derivative(self, y, v, drive, dist):
        """The steer motor off the bike: its shaft (the steer coordinate, or with play the motor's)
        with the load's inertia; the bike at rest (module docstring)."""
        dy = np.zeros_like(y)
        i, j = (4, 5) if self.play else (1, 3)
        rate = y[..., j]
        dy[..., i] = rate
        dy[..., j] = (drive - self.beta * rate) / (self.J + self.bench_inertia)
        return dy

    def _split_derivative(self, y, v, drive, dist):
        """Fork and motor shaft coupled through the play (module docstring)."""
        W = self.whipple
        half_width, stiffness, damping = self.play.steer_play()
        q, qd = y[..., :2], y[..., 2:4]
        m, md = y[..., 4], y[..., 5]
        gap = m - q[..., 1]
        # the dead zone dz(gap, b): gap - b above b, gap + b (= gap - (-b), the same float) below -b,
        # else gap - gap = 0.0; three numpy calls where two nested wheres took six
        excess = gap - np.minimum(np.maximum(gap, -half_width), half_width)
        engaged = excess != 0.0
        coupling = stiffness * excess + np.where(engaged, damping * (md - qd[..., 1]), 0.0)
        # [0, T_c]: the coupling acts on the steer coordinate only (np.stack's numbers, without its cost)
        pair = np.zeros(np.shape(coupling) + (2,))
        pair[..., 1] = coupling
        forces = dist + pair
        forces = forces - v * (qd @ W.C1.T) - q @ self._gravity_K0_T - v * v * (q @ W.K2.T)
        qdd = forces @ self.fork_Minv.T
        mdd = (drive - self.beta * md - coupling) / self.J
        return np.concatenate([qd, qdd, md[..., None], mdd[..., None]], axis=-1)
