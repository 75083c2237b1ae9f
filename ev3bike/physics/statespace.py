"""The state-space plant of thesis eq. 2.5 at a forward speed V.

With the steer motor of eq. 2.2, ``T_delta = k u - beta delta_dot``, and its
inertia J on the steer axis (Appendix A: ``M22 = ... + J``):

    M_t q'' + (V C1 + beta e2 e2') q' + (g K0 + V^2 K2) q = [T_theta, k u] + xi
    M_t = M + J e2 e2'

and with ``x = [theta, delta, theta_dot, delta_dot]`` (eq. 2.3-2.5):

    x' = A x + B u + G xi,        y = C x + D u
    A = [[0, I], [-M_t^-1 K, -M_t^-1 (C + beta e2 e2')]]
    B = k [0; M_t^-1 e2],   G = [0; M_t^-1]
    C = [[0, 1, 0, 0], [0, 0, g_gyro, 0]]   (steer encoder, gyro with gain 0.985)

A bike without a motor (the benchmark) takes the steer torque itself as input:
``k = 1``, ``beta = J = 0``.
"""

import numpy as np

from .records import Frozen, frozen
from .whipple import whipple_matrices

E2 = np.array([[0.0, 0.0], [0.0, 1.0]])

#: No bicycle rides faster; beyond it ``V^2 K2`` only overflows the arithmetic.
MAX_SPEED_MPS = 100.0


def check_speed(speed, key="speed"):
    """``speed`` as a float if it is a finite forward speed within +-MAX_SPEED_MPS, else ConfigError."""
    from ev3bike.errors import ConfigError
    try:
        value = float(speed)
    except (TypeError, ValueError):
        raise ConfigError(key, "%r is not a number (m/s)" % (speed,))
    if not np.isfinite(value) or abs(value) > MAX_SPEED_MPS:
        raise ConfigError(key, "%r m/s is not a finite speed a bicycle rides at (|V| <= %g m/s)" % (speed, MAX_SPEED_MPS))
    return value


@frozen
class StateSpace(Frozen):
    """``x' = A x + B u + G xi``, ``y = C x + D u`` at ``speed``."""

    A: np.ndarray
    B: np.ndarray
    G: np.ndarray
    C: np.ndarray
    D: np.ndarray
    speed: float

    @property
    def eigenvalues(self):
        return np.linalg.eigvals(self.A)


@frozen
class SpeedPolynomial(Frozen):
    """``A(V) = A0 + V A1 + V^2 A2``: the plant at any speed from three matrices.

    Lets the simulator and the lab evaluate the dynamics at a different speed per
    sample without forming ``A`` each time.
    """

    A0: np.ndarray
    A1: np.ndarray
    A2: np.ndarray
    B: np.ndarray
    G: np.ndarray
    C: np.ndarray

    def A(self, speed):
        return self.A0 + speed * self.A1 + speed ** 2 * self.A2


def motor_constants(params):
    """``(k, beta, J)`` of the steer motor; ``(1, 0, 0)`` when the input is the torque itself."""
    if params.motor is None:
        return 1.0, 0.0, 0.0
    return params.motor.k, params.motor.beta, params.motor.inertia


def speed_polynomial(params, whipple=None):
    """The coefficients of ``A(V)``, and ``B``, ``G``, ``C`` (thesis eq. 2.5)."""
    W = whipple if whipple is not None else whipple_matrices(params)
    k, beta, J = motor_constants(params)
    Minv = np.linalg.inv(W.M + J * E2)
    zero, eye = np.zeros((2, 2)), np.eye(2)

    def lower(stiffness, damping):
        return np.block([[zero, zero], [-Minv @ stiffness, -Minv @ damping]])

    A0 = lower(params.gravity * W.K0, beta * E2)
    A0[:2, 2:] = eye
    A1 = lower(zero, W.C1)
    A2 = lower(W.K2, zero)
    B = k * np.vstack([np.zeros((2, 1)), Minv[:, 1:2]])
    G = np.vstack([zero, Minv])
    C = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, params.sensors.gyro_gain, 0.0]])
    return SpeedPolynomial(A0=A0, A1=A1, A2=A2, B=B, G=G, C=C)


def state_space(params, speed, whipple=None):
    """The continuous plant of thesis eq. 2.5 at forward speed ``speed`` (m/s)."""
    poly = speed_polynomial(params, whipple)
    return StateSpace(A=poly.A(speed), B=poly.B, G=poly.G, C=poly.C, D=np.zeros((2, 1)), speed=float(speed))
