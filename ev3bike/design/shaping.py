"""A filter state on the duty: frequency shaping of the latency law (``lqr_shaped``).

The duty the sensors' 1-deg / 1-deg/s steps drive chatters near the Nyquist frequency (50 Hz),
while the delay and the weak motor bind near the crossover (a few Hz; the lean's unstable pole is
9 rad/s). A low-pass on the duty *inside the design model* cuts the first for little phase at the
second (frequency-shaped LQ: B. D. O. Anderson and J. B. Moore, *Optimal Control: Linear Quadratic
Methods*, 1990, ch. 9, "frequency shaping"; S. Skogestad and I. Postlethwaite, *Multivariable Feedback
Control*, 2nd ed., 2005, ch. 2, loop shaping). The law computes a command ``v[k]``; the motor gets

    u[k] = H(z) v[k],   H(z) = b0 (1 - zero z^-1) / (1 - pole z^-1),   b0 = (1 - pole) / (1 - zero)

(unit gain at z = 1, the duty's steady state unchanged; ``zero = -1`` is the Nyquist zero
``(1 + z^-1) / 2`` at ``pole = 0``; ``pole = zero = 0`` is no filter). As a state space of one state
``f`` (the filter's memory):

    f[k+1] = pole f[k] + v[k],   u[k] = cf f[k] + df v[k],   df = b0,   cf = b0 (pole - zero).

The design model is the latency plant of :mod:`ev3bike.design.delay` on ``z = [x; u[k-1]]`` with the
filter in front of it, ``s = [x; u[k-1]; f]`` and the input ``v``:

    s[k+1] = [[Phi_z, Gamma_z cf], [0, pole]] s[k] + [Gamma_z df; 1] v[k],

and the cost is the sampled continuous cost of the *filtered* duty (what reaches the motor, with the
duty-change weight on ``u[k] - u[k-1]``), ``[z; u]' W [z; u]`` with ``[z; u] = T [s; v]``,
``T = [[I, 0, 0], [0, cf, df]]``, plus ``command_weight v[k]^2`` per tick. ``dlqr`` gives
``v = -K x - K_u u[k-1] - K_f f``. The command's own weight is what shapes: with the cost on ``u``
alone the optimum inverts the filter (``v = H^-1 u*``, the unfiltered optimum, the filter's zero
then a pole of the loop that cancels it: no change to the noise's path, and a mode on the unit
circle for the Nyquist zero). A cost on ``v = H^-1 u`` is a cost on ``u`` weighted by ``|H^-1|^2``,
large where ``H`` is small (Anderson & Moore's frequency-shaped control weighting): the optimum keeps
the filter's roll-off where the cost says, the duty smoother near Nyquist.

The estimator is the current-estimate law's (:mod:`ev3bike.onboard.laws.lqr_current`): the filter's
state is the brick's own number, known exactly, and the Kalman predictor is fed the filtered duty
``u`` the motor gets. With ``pole = zero = 0`` the filter state touches nothing (``cf = 0``,
``df = 1``) and, with ``command_weight`` 0, the design is ``lqr_current``'s exactly, ``K_f = 0``.
"""
import numpy as np

from ev3bike.design.delay import delayed_sampled_cost
from ev3bike.design.lqr import dlqr


def filter_coefficients(pole, zero):
    """``(pole, cf, df)`` of the duty filter ``b0 (1 - zero z^-1) / (1 - pole z^-1)`` (module docstring)."""
    pole, zero = float(pole), float(zero)
    if not (0.0 <= pole < 1.0 and -1.0 <= zero < 1.0 and np.isfinite(pole) and np.isfinite(zero)):
        raise ValueError("duty filter pole %r must be in [0, 1) and zero %r in [-1, 1)" % (pole, zero))
    df = (1.0 - pole) / (1.0 - zero)
    return pole, df * (pole - zero), df


def shaped_sampled_cost(A, B, Q, R, Ts, tau, duty_change_weight, pole, zero, command_weight):
    """``(Phi_s, Gamma_s, Qs, Rs, Ns)``: the latency plant with the duty filter in front, on ``s = [x; u[k-1]; f]``.

    ``tau`` within the tick (one past duty: the current-estimate law's); the cost as the module docstring.
    """
    Phi_z, Gamma_z, Qd, Rd, Nd = delayed_sampled_cost(A, B, Q, R, Ts, tau, duty_change_weight)
    nz = Phi_z.shape[0]
    if nz != 5:
        raise ValueError("the duty filter takes a latency within the tick (one past duty), got %r s" % tau)
    a, cf, df = filter_coefficients(pole, zero)
    Phi_s = np.zeros((nz + 1, nz + 1))
    Phi_s[:nz, :nz] = Phi_z
    Phi_s[:nz, nz] = Gamma_z[:, 0] * cf
    Phi_s[nz, nz] = a
    Gamma_s = np.r_[Gamma_z[:, 0] * df, 1.0].reshape(-1, 1)
    W = np.block([[Qd, Nd], [Nd.T, Rd]])
    T = np.zeros((nz + 1, nz + 2))       # [z; u] over [s; v]
    T[:nz, :nz] = np.eye(nz)
    T[nz, nz] = cf
    T[nz, nz + 1] = df
    Ws = T.T @ W @ T
    Ws = (Ws + Ws.T) / 2.0
    Ws[nz + 1, nz + 1] += float(command_weight)
    return Phi_s, Gamma_s, Ws[:nz + 1, :nz + 1], Ws[nz + 1:, nz + 1:], Ws[:nz + 1, nz + 1:]


def lqr_shaped(A, B, Q, R, Ts, tau, duty_change_weight, pole, zero, command_weight):
    """``(K_s, S, E)``: ``v[k] = -K_s [x; u[k-1]; f]`` on :func:`shaped_sampled_cost`; ``E`` the loop's eigenvalues."""
    return dlqr(*shaped_sampled_cost(A, B, Q, R, Ts, tau, duty_change_weight, pole, zero, command_weight))
