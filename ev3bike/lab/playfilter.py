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
        # powers[i, j]: j substeps in mode i (j = 0 .. n_sub), the product in the order the substeps run
        self.powers = np.empty((len(modes), self.n_sub + 1, 10, 10))
        self.powers[:, 0] = np.eye(10)
        for j in range(1, self.n_sub + 1):
            self.powers[:, j] = self.sub @ self.powers[:, j - 1]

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
        return run_together([(self, y, tau_nm, s0, P0, torque_of_rate)])[0]

    def modes(self, z):
        """0 free, 1 pushing +, 2 pushing - (``MODES``), per row of a state (or homogeneous state)."""
        return modes_of_gap(z[:, 4] - z[:, 1], self.half_width)

    def shares_noise_with(self, other):
        """Whether ``other`` filters with the same sensors, torque noise and substeps (it may differ in
        its play, its speed or its plant): then the two run in one batch (:func:`run_together`)."""
        return (self.n_sub == other.n_sub and self.q_floor == other.q_floor and self.H[1, 2] == other.H[1, 2]
                and np.array_equal(self.R, other.R) and np.array_equal(self.Qn, other.Qn))


def modes_of_gap(gap, half_width):
    """The contact mode of each motor-fork gap ``m - delta`` (any shape; ``half_width`` broadcast to it)."""
    return (gap > half_width).view(np.int8).astype(np.intp) + 2 * (gap < -half_width)


def run_together(jobs):
    """``[s[k|k]]``, one (W_i, T, 6) array a job, of several filters' runs stepped as one numpy batch.

    ``jobs``: ``(filter, y, tau_nm, s0, P0, torque_of_rate)`` as :meth:`PlayFilter.run` takes them, the
    same number of ticks ``T`` each, filters that :meth:`PlayFilter.shares_noise_with` each other (a
    fit's candidate widths of the play: each row keeps its own filter's play and maps). The Python
    loop runs over the ticks; its cost hardly grows with the rows, so a grid of widths costs about
    what one width does.
    """
    pf0 = jobs[0][0]
    for job in jobs[1:]:
        if not pf0.shares_noise_with(job[0]):
            raise ValueError("run_together: the filters differ in their noise or sensors")
    filters = []
    fid = []
    for job in jobs:
        if job[0] not in filters:
            filters.append(job[0])
        fid.append(np.full(len(job[3]), filters.index(job[0]), dtype=np.intp))
    fid = np.concatenate(fid)
    bank = _Bank(filters, fid)
    y = np.concatenate([np.asarray(job[1], dtype=float) for job in jobs])
    tau_nm = np.concatenate([np.asarray(job[2], dtype=float) for job in jobs])
    T = y.shape[1]
    if any(np.shape(job[1])[1] != T for job in jobs):
        raise ValueError("run_together: the jobs' runs differ in length")
    bounds = np.cumsum([0] + [len(job[3]) for job in jobs])
    frictions = [(slice(bounds[i], bounds[i + 1]), job[5]) for i, job in enumerate(jobs) if job[5] is not None]
    W = len(fid)
    out = np.empty((W, T, 6))
    s = np.concatenate([np.asarray(job[3], dtype=float) for job in jobs])
    P = np.concatenate([np.asarray(job[4], dtype=float) for job in jobs])
    g = pf0.H[1, 2]
    (r00, r01), (r10, r11) = pf0.R.tolist()
    noise = pf0.q_floor * np.eye(6)
    Qn = pf0.Qn
    z = np.zeros((W, 10))
    z[:, 9] = 1.0
    for k in range(T):
        # update with the readings of tick k: H s = [m, g theta_dot]; S = H P H' + R (2 x 2)
        h0, h1 = P[:, :, 4], g * P[:, :, 2]                               # the columns of P H'
        a = h0[:, 4] + r00
        b = h1[:, 4] + r01
        c = h0[:, 2] * g + r10
        d = h1[:, 2] * g + r11
        det = a * d - b * c
        k0 = (h0 * d[:, None] - h1 * c[:, None]) / det[:, None]           # K = P H' S^-1, by columns
        k1 = (h1 * a[:, None] - h0 * b[:, None]) / det[:, None]
        n0 = y[:, k, 0] - s[:, 4]
        n1 = y[:, k, 1] - g * s[:, 2]
        s = s + k0 * n0[:, None] + k1 * n1[:, None]
        P = P - (k0[:, :, None] * h0[:, None, :] + k1[:, :, None] * h1[:, None, :])
        P = 0.5 * (P + np.swapaxes(P, 1, 2))
        out[:, k] = s
        # predict to tick k + 1, substep by substep in the mode of the mean
        z[:, :6] = s
        z[:, 6] = tau_nm[:, k]
        for rows, torque_of_rate in frictions:
            z[rows, 6] += torque_of_rate(s[rows, 5])
        z, M_tick = bank.tick(z)
        s = z[:, :6]
        F, Gw = M_tick[:, :6, :6], M_tick[:, :6, 7:9]
        P = F @ P @ np.swapaxes(F, 1, 2) + Gw @ Qn @ np.swapaxes(Gw, 1, 2) + noise
    return [out[bounds[i]:bounds[i + 1]] for i in range(len(jobs))]


class _Bank(object):
    """The per-row maps of a batch of runs of one or more filters (row ``w`` runs ``filters[fid[w]]``)."""

    def __init__(self, filters, fid):
        self.n_sub = filters[0].n_sub
        self.fid = fid
        self.half_width = np.array([f.half_width for f in filters])[fid]
        self.powers = np.stack([f.powers for f in filters])          # (F, modes, n_sub + 1, 10, 10)
        self.part = np.stack([f.part for f in filters])              # (F, modes, CONTACT_SPLIT + 1, 10, 10)

    def tick(self, z):
        """``(z, M)``: the homogeneous states after one tick's ``n_sub`` substeps and each run's map.

        Each substep runs in the mode of its start; one whose end would be in another mode switches
        there (:meth:`switching`). The substeps of a run up to its next switch are one power of its
        mode's map (``powers``), all of them at once, so a tick takes one round per switch of the
        teeth rather than one per substep."""
        n_sub = self.n_sub
        W = len(z)
        z_out = np.empty_like(z)
        M_out = np.empty((W, 10, 10))
        rows = np.arange(W)
        fid, hw = self.fid, self.half_width
        done = np.zeros(W, dtype=np.intp)             # substeps each pending run has taken
        M_acc = None                                  # their map so far (None: the identity)
        mode = modes_of_gap(z[:, 4] - z[:, 1], hw)
        while len(rows):
            ahead = n_sub - done                      # substeps left, >= 1
            Z = np.einsum("wjab,wb->wja", self.powers[fid, mode, 1:], z)     # (w, n_sub, 10)
            changed = ((modes_of_gap(Z[:, :, 4] - Z[:, :, 1], hw[:, None]) != mode[:, None])
                       & (np.arange(n_sub)[None, :] < ahead[:, None]))
            any_change = changed.any(axis=1)
            first = np.where(any_change, np.argmax(changed, axis=1), ahead)  # the clean substeps before it
            M_clean = self.powers[fid, mode, first]
            M_run = M_clean if M_acc is None else M_clean @ M_acc
            z_clean = np.where((first > 0)[:, None], Z[np.arange(len(rows)), np.maximum(first - 1, 0)], z)
            fin = ~any_change
            z_out[rows[fin]] = z_clean[fin]
            M_out[rows[fin]] = M_run[fin]
            sw = np.nonzero(any_change)[0]
            if not len(sw):
                break
            # the switching substep of each remaining run, then on from its new mode
            z0 = z_clean[sw]
            z_try = Z[sw, first[sw]]
            fid, hw = fid[sw], hw[sw]
            M_sw = self.switching(z0, z_try, mode[sw], modes_of_gap(z_try[:, 4] - z_try[:, 1], hw), fid, hw)
            z = np.einsum("wij,wj->wi", M_sw, z0)
            M_acc = M_sw @ M_run[sw]
            done = done[sw] + first[sw] + 1
            rows = rows[sw]
            mode = modes_of_gap(z[:, 4] - z[:, 1], hw)
            left = done < n_sub
            if not left.all():
                z_out[rows[~left]] = z[~left]
                M_out[rows[~left]] = M_acc[~left]
                rows, z, M_acc, done, mode, fid, hw = (v[left] for v in (rows, z, M_acc, done, mode, fid, hw))
        return z_out, M_out

    def switching(self, z, z_end, mode, end_mode, fid, hw):
        """The map ``M`` (n, 10, 10) of a substep that starts in ``mode`` and ends in ``end_mode``.

        The gap ``m - delta`` is taken as linear over the substep: it meets the contact's edge
        (``+-b``) after a fraction ``a`` of it, rounded to ``j / CONTACT_SPLIT``; the map is
        ``j`` parts in the first mode, then the rest in the second.
        """
        g0, g1 = z[:, 4] - z[:, 1], z_end[:, 4] - z_end[:, 1]
        edge = np.where((mode == 1) | (end_mode == 1), hw, -hw)
        step = g1 - g0
        a = np.clip((edge - g0) / np.where(step == 0.0, 1.0, step), 0.0, 1.0)
        j = np.rint(a * CONTACT_SPLIT).astype(np.intp)
        return self.part[fid, end_mode, CONTACT_SPLIT - j] @ self.part[fid, mode, j]
