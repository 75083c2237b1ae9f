"""The sampled plant and cost when the duty reaches the motor ``tau`` after the sensors are read.

On the brick a tick reads the sensors at ``t_k``, computes, and writes the duty
``u[k]`` at ``t_k + tau`` (``0 <= tau < Ts``); until then the previous duty
``u[k-1]`` still drives the steer. Over one sample the input is piecewise
constant and the zero-order-hold model becomes (Astrom & Wittenmark,
*Computer-Controlled Systems*, 3rd ed., sec. 2.3, "systems with time delay",
eq. 2.12 with ``0 <= tau < h``)

    x[k+1] = Phi x[k] + Gamma1 u[k-1] + Gamma0 u[k],
    Phi    = e^{A Ts},
    Gamma0 = int_0^{Ts - tau} e^{A s} ds B,
    Gamma1 = e^{A (Ts - tau)} int_0^{tau} e^{A s} ds B,

which is a delay-free system in the augmented state ``z = [x; u_prev]``:

    z[k+1] = [[Phi, Gamma1], [0, 0]] z[k] + [Gamma0; I] u[k].

The continuous cost ``int x'Q x + u(t)'R u(t) dt`` of ``lqrd`` is sampled on the
same piecewise-constant input: over ``[0, tau)`` the held input is ``u_prev``,
over ``[tau, Ts)`` it is ``u``. With ``xi = [x; u_prev; u]`` (both inputs held),
``xi' = A1 xi`` with cost weight ``Q1 = blkdiag(Q, R, 0)`` on the first part and
``xi' = A2 xi``, ``Q2 = blkdiag(Q, 0, R)`` on the second, so

    W = W1 + e^{A1 tau}' W2 e^{A1 tau},
    W1 = int_0^tau e^{A1' t} Q1 e^{A1 t} dt,   W2 = int_0^{Ts-tau} e^{A2' t} Q2 e^{A2 t} dt,

each by Van Loan's block exponential (C. F. Van Loan, IEEE TAC 23(3), 1978),
and ``xi[k]' W xi[k]`` is the cost of one sample, split as ``[[Qd, Nd], [Nd', Rd]]``
over ``z`` and ``u``. A cost on the duty's change per tick,
``w (u[k] - u[k-1])^2 = w u^2 - 2 w u u_prev + w u_prev^2``, adds ``w`` to the
``u_prev`` diagonal of ``Qd``, ``w`` to ``Rd`` and ``-w`` to ``Nd``'s ``u_prev`` row:
it needs the augmented state even at ``tau = 0``.

A delay of a tick or more, ``D = n Ts + tau`` (an actuator delay the lab found,
on top of the brick's latency), is the same with more history: the plant's
inputs over the sample are ``u[k-n-1]`` then ``u[k-n]``, and the state carries
the last ``n + 1`` duties, ``z = [x; u[k-1]; ...; u[k-n-1]]`` (Astrom &
Wittenmark sec. 2.3, "longer time delays"). The law is then
``u[k] = -K x - sum_i K_u[i] u[k-1-i]`` and the predictor's model
``x[k+1] = Ad x + Bd u[k] + sum_i Bd_prev[:, i] u[k-1-i]`` (``Bd = 0`` for n >= 1).
The duty's own cost then falls on states only, so such a design needs
``duty_change_weight > 0``.

With ``tau = 0`` and ``w = 0`` everything about ``u_prev`` vanishes
(``Gamma1 = 0``, its rows of the cost are zero) and the gain is ``[K_lqrd, 0]``:
the thesis's design.
"""
import numpy as np
import scipy.linalg

from ev3bike.design.lqr import as_matrices, dlqr


def _van_loan(At, Qt, T):
    """``(e^{At T}, int_0^T e^{At' t} Qt e^{At t} dt)`` from one block exponential (Van Loan 1978)."""
    N = At.shape[0]
    H = np.block([[-At.T, Qt], [np.zeros((N, N)), At]])
    F = scipy.linalg.expm(H * T)
    Phi = F[N:, N:]
    return Phi, Phi.T @ F[:N, N:]


def _check_delay(Ts, delay):
    if not (0.0 <= delay < 10.0 * Ts):
        raise ValueError("delay %r s must be in [0, 10 Ts) with Ts = %r s" % (delay, Ts))


def split_delay(Ts, delay):
    """``(n, tau)`` with ``delay = n Ts + tau``, ``0 <= tau < Ts`` (a hair under a whole tick counts as it)."""
    n = int(np.floor(delay / Ts + 1e-9))
    return n, max(0.0, delay - n * Ts)


def delayed_sampled_cost(A, B, Q, R, Ts, tau, duty_change_weight=0.0):
    """The augmented sampled plant and cost: ``(Phi_z, Gamma_z, Qd, Rd, Nd)``.

    ``tau`` is the whole delay from the sensor read to the duty acting, s, in
    ``[0, 10 Ts)``. ``Phi_z`` and ``Gamma_z`` act on ``z = [x; u[k-1]; ...; u[k-n-1]]``
    (``n = floor(tau / Ts)``; one past duty for a latency within the tick);
    ``Qd, Rd, Nd`` are the exactly sampled continuous cost plus the per-tick
    ``duty_change_weight`` on ``u[k] - u[k-1]`` (module docstring).
    """
    A, B, Q, R, _ = as_matrices(A, B, Q, R)
    _check_delay(Ts, tau)
    n_ticks, tau = split_delay(Ts, tau)
    n, m = B.shape
    N = n + 2 * m
    prev, now = slice(n, n + m), slice(n + m, N)
    A1 = np.zeros((N, N))
    A1[:n, :n] = A
    A1[:n, prev] = B
    A2 = np.zeros((N, N))
    A2[:n, :n] = A
    A2[:n, now] = B
    Q1 = scipy.linalg.block_diag(Q, R, np.zeros((m, m)))
    Q2 = scipy.linalg.block_diag(Q, np.zeros((m, m)), R)
    Phi1, W1 = _van_loan(A1, Q1, tau)
    Phi2, W2 = _van_loan(A2, Q2, Ts - tau)
    W = W1 + Phi1.T @ W2 @ Phi1
    W = (W + W.T) / 2.0  # symmetric in exact arithmetic
    Phi = Phi2 @ Phi1
    Ad, Gamma1, Gamma0 = Phi[:n, :n], Phi[:n, prev], Phi[:n, now]
    # [z; u] -> xi = [x; earlier input; later input]
    h = n_ticks + 1                     # past duties in the state
    nz = n + h * m
    S = np.zeros((N, nz + m))
    S[:n, :n] = np.eye(n)
    S[prev, n + n_ticks * m:n + h * m] = np.eye(m)                 # u[k-n-1]
    if n_ticks == 0:
        S[now, nz:] = np.eye(m)                                     # u[k]
    else:
        S[now, n + (n_ticks - 1) * m:n + n_ticks * m] = np.eye(m)  # u[k-n]
    Wz = S.T @ W @ S
    Phi_z = np.zeros((nz, nz))
    Gamma_z = np.zeros((nz, m))
    Phi_z[:n, :] = np.hstack([Ad, np.zeros((n, h * m))])
    Phi_z[:n, n + n_ticks * m:] += Gamma1
    if n_ticks == 0:
        Gamma_z[:n] = Gamma0
    else:
        Phi_z[:n, n + (n_ticks - 1) * m:n + n_ticks * m] += Gamma0
    Gamma_z[n:n + m] = np.eye(m)                                    # u[k-1] <- u[k]
    for i in range(1, h):                                           # the shift register
        Phi_z[n + i * m:n + (i + 1) * m, n + (i - 1) * m:n + i * m] = np.eye(m)
    Qd = Wz[:nz, :nz].copy()
    Nd = Wz[:nz, nz:].copy()
    Rd = Wz[nz:, nz:].copy()
    w = np.asarray(duty_change_weight, dtype=float)
    w = w * np.eye(m) if w.ndim == 0 else w.reshape(m, m)
    Qd[n:n + m, n:n + m] += w
    Rd += w
    Nd[n:n + m, :] -= w
    if n_ticks > 0 and not np.all(np.linalg.eigvalsh(Rd) > 0):
        raise ValueError("a delay of %d tick(s) or more needs duty_change_weight > 0 (the duty's own cost "
                         "falls on the delayed states)" % n_ticks)
    return Phi_z, Gamma_z, Qd, Rd, Nd


def delayed_zoh(A, B, Ts, tau):
    """``(Phi, Gamma0, Gamma1)`` of the zero-order hold with the input acting ``tau`` late.

    For ``tau`` within a tick: ``x[k+1] = Phi x + Gamma0 u[k] + Gamma1 u[k-1]``. For longer delays
    ``Gamma0`` is zero and ``Gamma1`` (4 x (n+1)) holds the columns of ``u[k-1] ... u[k-n-1]``.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = len(A)
    B = np.asarray(B, dtype=float).reshape(n, -1)
    Phi_z, Gamma_z, _, _, _ = delayed_sampled_cost(A, B, np.zeros((n, n)), np.eye(B.shape[1]), Ts, tau,
                                                   duty_change_weight=1.0)
    return Phi_z[:n, :n], Gamma_z[:n], Phi_z[:n, n:]


def lqrd_delayed(A, B, Q, R, Ts, tau, duty_change_weight=0.0):
    """``lqrd`` on the latency-augmented plant: ``(K_z, S, E)`` with ``u[k] = -K_z [x[k]; u[k-1]]``.

    ``K_z`` is 1x(n+m) for one input: the first n entries act on the state, the
    last on the previous duty. ``E`` are the eigenvalues of the augmented
    closed loop ``Phi_z - Gamma_z K_z`` (the latency included).
    """
    Phi_z, Gamma_z, Qd, Rd, Nd = delayed_sampled_cost(A, B, Q, R, Ts, tau, duty_change_weight)
    return dlqr(Phi_z, Gamma_z, Qd, Rd, Nd)
