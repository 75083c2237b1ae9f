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
torques. Over a substep ``h`` (``FILTER_SUBSTEPS`` a tick, zero-order hold,
exact inside a mode): ``Phi_j = expm(A_j h)``, ``Gamma_j = int_0^h expm(A_j r) dr B_j``.
A substep whose mean starts in one mode and would end in another switches at
the instant the gap reaches the contact's edge (the gap taken as linear over
the substep, the instant rounded to ``h / CONTACT_SPLIT``): ``h1`` in the first
mode, then ``h - h1`` in the second.

Extended Kalman filter, one tick ``Ts`` = ``n`` substeps in the modes of the
mean (the filter's Jacobian is the product of the substeps' transition
matrices: the derivative of the piecewise-affine map away from the contact
instants)::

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
numpy batch: the Python loop runs over the ticks of one window, not of the log.
"""

import numpy as np

from ev3bike.design.kalman import c2d_zoh

MODES = ("free", "pushing +", "pushing -")
#: Substeps per tick. Inside a mode each is exact (a matrix exponential), so they only need to be
#: short enough that the teeth meet or part at most once in one: 2 ms.
FILTER_SUBSTEPS = 5
#: A substep in which the teeth meet or part switches mode at the instant the gap reaches the
#: edge, rounded to this fraction of it (the contact's ~130 rad/s makes a whole substep in the
#: wrong mode a visible error).
CONTACT_SPLIT = 8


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
        eps = min(1e-6, 0.1 * half_width)     # inside the mode: the free one spans +-half_width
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
        self.n_sub = FILTER_SUBSTEPS
        self.Qn = np.asarray(Qn, dtype=float)
        self.R = np.asarray(R, dtype=float)
        self.q_floor = float(q_floor)
        self.H = np.zeros((2, 6))
        self.H[0, 4] = 1.0
        self.H[1, 2] = float(gyro_gain)
        # per mode, in homogeneous form z = [s, tau, T_theta, T_delta, 1] (the inputs held):
        # M = [[Phi, Gamma], [0, I]] (10, 10) over one substep, and over j / CONTACT_SPLIT of
        # one, j = 0 .. CONTACT_SPLIT (for a substep in which the teeth meet or part)
        modes = contact_modes(plant, speed_mps)
        self.part = np.zeros((len(modes), CONTACT_SPLIT + 1, 10, 10))
        for i, (A, B) in enumerate(modes):
            for j in range(CONTACT_SPLIT + 1):
                Phi, Gam = c2d_zoh(A, B, dt / self.n_sub * j / CONTACT_SPLIT)
                self.part[i, j, :6, :6], self.part[i, j, :6, 6:] = Phi, Gam
                self.part[i, j, 6:, 6:] = np.eye(4)
        self.sub = self.part[:, CONTACT_SPLIT]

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
        noise = self.q_floor * np.eye(6)
        z = np.zeros((W, 10))
        z[:, 9] = 1.0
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
            z[:, :6] = s
            z[:, 6] = tau_nm[:, k] if torque_of_rate is None else tau_nm[:, k] + torque_of_rate(s[:, 5])
            M_tick = None
            mode = self.modes(z)
            for _ in range(self.n_sub):
                M = self.sub[mode]
                z_end = np.einsum("wij,wj->wi", M, z)
                end_mode = self.modes(z_end)
                hit = np.nonzero(end_mode != mode)[0]
                if len(hit):
                    # the teeth meet or part inside the substep: those runs switch mode there
                    M[hit] = self._switching(z[hit], z_end[hit], mode[hit], end_mode[hit])
                    z_end[hit] = np.einsum("wij,wj->wi", M[hit], z[hit])
                    end_mode = self.modes(z_end)
                z, mode = z_end, end_mode
                M_tick = M if M_tick is None else M @ M_tick
            s = z[:, :6]
            F, Gw = M_tick[:, :6, :6], M_tick[:, :6, 7:9]
            P = F @ P @ np.swapaxes(F, 1, 2) + Gw @ self.Qn @ np.swapaxes(Gw, 1, 2) + noise
        return out

    def _switching(self, z, z_end, mode, end_mode):
        """The map ``M`` (n, 10, 10) of a substep that starts in ``mode`` and ends in ``end_mode``.

        The gap ``m - delta`` is taken as linear over the substep: it meets the contact's edge
        (``+-b``) after a fraction ``a`` of it, rounded to ``j / CONTACT_SPLIT``; the map is
        ``j`` parts in the first mode, then the rest in the second.
        """
        g0, g1 = z[:, 4] - z[:, 1], z_end[:, 4] - z_end[:, 1]
        edge = np.where((mode == 1) | (end_mode == 1), self.half_width, -self.half_width)
        step = g1 - g0
        a = np.clip((edge - g0) / np.where(step == 0.0, 1.0, step), 0.0, 1.0)
        j = np.rint(a * CONTACT_SPLIT).astype(np.intp)
        return self.part[end_mode, CONTACT_SPLIT - j] @ self.part[mode, j]

    def modes(self, z):
        """0 free, 1 pushing +, 2 pushing - (``MODES``), per row of a state (or homogeneous state)."""
        gap = z[:, 4] - z[:, 1]
        return (gap > self.half_width).view(np.int8).astype(np.intp) + 2 * (gap < -self.half_width)
