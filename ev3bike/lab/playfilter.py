"""A Kalman filter over the two-body steer: motor shaft and fork coupled through the play.

Why: with steer play (:class:`ev3bike.physics.effects.Backlash`) the encoder
reads the motor shaft, not the fork. Inside the play the fork is a free body
(its own small inertia, pushed by the lean through the bicycle's coupling,
thesis eq. 2.5, and falling to one side: the free fork is statically unstable),
so no rule on the encoder alone says where it is. On a simulated ride with
0.06 rad of play the fork is free about half the time and a "play operator"
(the fork stays put until a tooth drags it) misplaces it by as much as the gap
itself; the k-step predictions started from there are worse than the rigid
model's. The fork is seen, though, through the lean: its motion drives the lean
acceleration, which the gyro reads. This filter estimates all six states.

Model (the simulator's own: :meth:`ev3bike.physics.plant.Plant.derivative`).
State ``s = [theta, delta, theta_dot, delta_dot, m, m_dot]`` (lean, fork, the
motor shaft ``m`` in steer radians). In each contact mode ``j`` (free:
``|m - delta| <= b``; pushing + : ``m - delta > b``; pushing - : ``< -b``) the
plant is affine; its matrices are read off the plant's derivative by finite
differences (exact: the derivative is affine inside a mode), so this filter
carries no physics of its own::

    s' = A_j s + B_j [tau, T_theta, T_delta, 1]'

with ``tau = k u_eff + T_extra`` the motor torque and ``T`` the disturbance
torques. Over the plant's substep ``h`` (zero-order hold, exact):
``Phi_j = expm(A_j h)``, ``Gamma_j = int_0^h expm(A_j r) dr B_j``.

Extended Kalman filter, one tick ``Ts`` = ``n`` substeps, the mode of each
substep taken at the current mean (the filter's Jacobian is the product of the
modes' transition matrices: the exact derivative of the piecewise-affine map
away from the contact instants)::

    predict:  s <- Phi_j s + Gamma_j [tau, 0, 0, 1]'   (n times)
              F  = prod Phi_j,  G_w = sum (prod of later Phi) Gamma_j[:, T]
              P <- F P F' + G_w Qn G_w' + q I
    update:   nu = y - H s,  S = H P H' + R,  K = P H' S^-1
              s <- s + K nu,  P <- (I - K H) P

``H = [[0 0 0 0 1 0], [0 0 g 0 0 0]]``: the encoder reads the motor shaft, the
gyro ``g theta_dot`` (thesis 2.6); ``Qn`` the torque-noise covariance of the
design (held over the tick, as the thesis's discrete Kalman design), ``R`` the
sensors' noise.

Runs are independent filters over windows of a log, stepped together as one
numpy batch (a Python loop over 10 000 ticks one at a time would cost
seconds per model; over 20 windows of 800 ticks at once, a tenth of that).
"""
import math

import numpy as np

from ev3bike.design.kalman import c2d_zoh

MODES = ("free", "pushing +", "pushing -")


def contact_modes(plant, speed_mps):
    """``[(A_j, B_j)]`` for the three contact modes of ``plant``'s play at ``speed_mps``.

    ``B_j``'s columns: motor torque, lean torque, fork torque, constant (the
    contact spring's preload ``-+ k_c b`` when the teeth touch).
    """
    half_width = plant.play.steer_play()[0]
    out = []
    for gap in (0.0, half_width + 0.01, -half_width - 0.01):
        base = np.zeros(6)
        base[4] = gap

        def f(s, tau=0.0, torque=(0.0, 0.0)):
            return plant.derivative(s, speed_mps, tau, np.asarray(torque, dtype=float))

        f0 = f(base)
        eps = 1e-6       # far inside the mode: the teeth engage only 0.01 rad away
        A = np.column_stack([(f(base + eps * e) - f0) / eps for e in np.eye(6)])
        B = np.column_stack([f(base, tau=1.0) - f0, f(base, torque=(1.0, 0.0)) - f0,
                             f(base, torque=(0.0, 1.0)) - f0, f0 - A @ base])
        out.append((A, B))
    return out


class PlayFilter(object):
    """The extended Kalman filter of the module docstring for ``plant`` (which has steer play)."""

    def __init__(self, plant, speed_mps, dt, Qn, R, gyro_gain, q_floor=1e-12):
        if plant.play is None:
            raise ValueError("PlayFilter needs a plant with steer play")
        self.half_width = float(plant.play.steer_play()[0])
        self.n_sub = max(1, int(math.ceil(dt / plant.max_substep_s - 1e-9)))
        self.Qn = np.asarray(Qn, dtype=float)
        self.R = np.asarray(R, dtype=float)
        self.q_floor = float(q_floor)
        self.H = np.zeros((2, 6))
        self.H[0, 4] = 1.0
        self.H[1, 2] = float(gyro_gain)
        # per mode: Phi (6, 6), Gamma (6, 4) over one substep
        self.sub = [c2d_zoh(A, B, dt / self.n_sub) for A, B in contact_modes(plant, speed_mps)]

    def initial(self, steer_rad, encoder_variance):
        """Starts at rest with the fork anywhere in the play about the measured motor angles ``steer_rad`` (W,)."""
        steer_rad = np.asarray(steer_rad, dtype=float)
        W = len(steer_rad)
        s0 = np.zeros((W, 6))
        s0[:, 1] = s0[:, 4] = steer_rad
        b2 = self.half_width ** 2
        P0 = np.diag([1e-4, b2 / 3.0 + encoder_variance, 1e-2, 1e-1, encoder_variance, 1e-1])
        P0[1, 4] = P0[4, 1] = encoder_variance
        return s0, np.broadcast_to(P0, (W, 6, 6)).copy()

    def run(self, y, tau_nm, s0, P0, torque_of_rate=None):
        """``s[k|k]`` (W, T, 6) of ``W`` independent runs at once (a numpy batch).

        ``y`` (W, T, 2): encoder rad, gyro rad/s (offset removed); ``tau_nm`` (W, T): the motor
        torque ``k u_eff`` held over each tick; ``s0`` (W, 6), ``P0`` (W, 6, 6) the starts;
        ``torque_of_rate(m_dot)`` (arrays): extra steer torque of the motor rate (friction),
        taken at the tick's filtered mean and held over the tick.
        """
        y = np.asarray(y, dtype=float)
        tau_nm = np.asarray(tau_nm, dtype=float)
        W, T = tau_nm.shape
        out = np.empty((W, T, 6))
        s = np.array(s0, dtype=float)
        P = np.array(P0, dtype=float)
        g = self.H[1, 2]
        (r00, r01), (r10, r11) = self.R.tolist()
        phi = np.stack([m[0] for m in self.sub])
        gam = np.stack([m[1] for m in self.sub])
        noise = self.q_floor * np.eye(6)
        v = np.zeros((W, 4))
        v[:, 3] = 1.0
        for k in range(T):
            # update with the readings of tick k: H s = [m, g theta_dot]
            PHt = np.stack([P[:, :, 4], g * P[:, :, 2]], axis=-1)             # (W, 6, 2)
            a = PHt[:, 4, 0] + r00
            b = PHt[:, 2, 0] * g + r01
            c = PHt[:, 4, 1] + r10
            d = PHt[:, 2, 1] * g + r11
            det = a * d - b * c
            Sinv = np.stack([np.stack([d, -b], -1), np.stack([-c, a], -1)], -2) / det[:, None, None]
            K = PHt @ Sinv
            nu = y[:, k] - np.stack([s[:, 4], g * s[:, 2]], axis=-1)
            s = s + np.einsum("wij,wj->wi", K, nu)
            P = P - K @ np.swapaxes(PHt, 1, 2)
            P = 0.5 * (P + np.swapaxes(P, 1, 2))
            out[:, k] = s
            # predict to tick k + 1, substep by substep in the mode of the mean
            v[:, 0] = tau_nm[:, k] if torque_of_rate is None else tau_nm[:, k] + torque_of_rate(s[:, 5])
            F = None
            for _ in range(self.n_sub):
                mode = self.modes(s)
                Phi, Gam = phi[mode], gam[mode]
                s = np.einsum("wij,wj->wi", Phi, s) + np.einsum("wij,wj->wi", Gam, v)
                if F is None:
                    F, Gw = Phi, Gam[:, :, 1:3]
                else:
                    F, Gw = Phi @ F, Phi @ Gw + Gam[:, :, 1:3]
            P = F @ P @ np.swapaxes(F, 1, 2) + Gw @ self.Qn @ np.swapaxes(Gw, 1, 2) + noise
        return out

    def modes(self, s):
        """0 free, 1 pushing +, 2 pushing - (``MODES``), per row of ``s`` (W, 6)."""
        gap = s[:, 4] - s[:, 1]
        return np.where(gap > self.half_width, 1, np.where(gap < -self.half_width, 2, 0))
