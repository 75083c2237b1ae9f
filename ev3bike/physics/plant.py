"""The simulation plant: the one implementation of the bike's lateral physics.

The simulated bike (``ev3bike.sim``), the fake backend and the model lab's
candidate models all step this class. It integrates thesis eq. 2.5 at the
*current* forward speed,

    M_t q'' + (V C1 + beta e2 e2') q' + (g K0 + V^2 K2) q = [T_theta, k u_eff] + xi,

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

import numpy as np

from .effectbase import Context
from .statespace import motor_constants, speed_polynomial
from .whipple import whipple_matrices

DEFAULT_SUBSTEP_S = 0.002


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
        self.slices = []
        for effect in self.effects:
            self.slices.append(slice(offset, offset + effect.n_states))
            offset += effect.n_states
        self.n_states = offset
        limits = [e.max_substep_s for e in self.effects if e.max_substep_s]
        self.max_substep_s = min([DEFAULT_SUBSTEP_S] + limits)
        if self.play:
            if self.J <= 0:
                raise ValueError("steer play needs a steer motor with inertia")
            W = self.whipple
            self.fork_Minv = np.linalg.inv(W.M)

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
        ctx = Context(0.0, t, speed, battery_v, s[..., :4], rate, None)
        for effect, sl in zip(self.effects, self.slices):
            gyro = effect.gyro(gyro, s[..., sl], ctx)
        return angle, gyro

    # ------------------------------------------------------------------
    def step(self, s, u, speed, dt, t=0.0, battery_v=None, torque=None):
        """Advance ``dt`` seconds with duty fraction ``u`` held; returns the new state array.

        ``speed`` (m/s) and ``u`` may be scalars or arrays over the batch;
        ``torque`` is the disturbance ``[T_theta, T_delta]`` (N m, ``(..., 2)``),
        e.g. the kickstand's or the thesis's torque noise.
        """
        s = np.array(s, dtype=float, copy=True)
        u = np.clip(np.asarray(u, dtype=float), -1.0, 1.0)
        n = max(1, int(math.ceil(dt / self.max_substep_s - 1e-9)))
        h = dt / n
        dist = np.zeros(s.shape[:-1] + (2,)) if torque is None else np.broadcast_to(np.asarray(torque, float), s.shape[:-1] + (2,))
        for i in range(n):
            self._substep(s, u, speed, h, t + i * h, battery_v, dist)
        return s

    def _substep(self, s, u_cmd, speed, h, t, battery_v, dist):
        angle_rate = s[..., 5] if self.play else s[..., 3]
        ctx = Context(h, t, speed, battery_v, s[..., :4], angle_rate, u_cmd)
        v = speed
        for effect in self.effects:
            v = effect.model_speed(v, ctx)
        u = u_cmd
        for effect, sl in zip(self.effects, self.slices):
            u = effect.duty(u, s[..., sl], ctx)
        extra = np.zeros_like(np.asarray(angle_rate, dtype=float))
        for effect, sl in zip(self.effects, self.slices):
            extra = effect.steer_torque(extra, s[..., sl], ctx)
        v = np.asarray(v, dtype=float)[..., None] if np.ndim(v) else float(v)
        drive = self.k * np.asarray(u, dtype=float) + extra
        if self.bench_inertia is not None:
            self._rk4(self._bench_derivative, s, 6 if self.play else 4, h, (v, drive, dist))
        elif self.play:
            self._rk4(self._split_derivative, s, 6, h, (v, drive, dist))
        else:
            self._rk4(self._rigid_derivative, s, 4, h, (v, drive, dist))
        for effect, sl in zip(self.effects, self.slices):
            effect.advance(s[..., sl], ctx)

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
        W, g = self.whipple, self.gravity
        half_width, stiffness, damping = self.play.steer_play()
        q, qd = y[..., :2], y[..., 2:4]
        m, md = y[..., 4], y[..., 5]
        gap = m - q[..., 1]
        excess = np.where(gap > half_width, gap - half_width, np.where(gap < -half_width, gap + half_width, 0.0))
        engaged = excess != 0.0
        coupling = stiffness * excess + np.where(engaged, damping * (md - qd[..., 1]), 0.0)
        forces = dist + np.stack([np.zeros_like(coupling), coupling], axis=-1)
        forces = forces - v * (qd @ W.C1.T) - q @ (g * W.K0).T - v * v * (q @ W.K2.T)
        qdd = forces @ self.fork_Minv.T
        mdd = (drive - self.beta * md - coupling) / self.J
        return np.concatenate([qd, qdd, md[..., None], mdd[..., None]], axis=-1)
