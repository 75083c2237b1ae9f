"""Kalman gains, MATLAB-compatible: ``c2d_zoh``, ``lqe``, ``kalman_predictor``.

The thesis (ch. 3.1.2, Appendix A) estimates the bike's state with MATLAB's
discrete ``kalman(sysd, Qn, Rn, 'delayed')`` where
``sysd = c2d(ss(A, [B G], C, 0), Ts, 'zoh')``: the torque disturbances ``w``
enter through the *zero-order-hold discretised* ``G`` (as if they were held
inputs), ``Qn`` and ``Rn`` are used as discrete covariances as they are, and the
filter is the one-step *predictor*

    x[k+1|k] = Ad x[k|k-1] + Bd u[k] + L (y[k] - C x[k|k-1]).

This is what the brick runs (no separate measurement update), so the gains
file stores this ``L``.
"""
import numpy as np
import scipy.linalg


def c2d_zoh(A, B, Ts):
    """Zero-order-hold discretisation, as MATLAB's ``c2d(ss(A, B, C, D), Ts, 'zoh')``.

    With ``u`` constant over ``[k Ts, (k+1) Ts)``,

        Ad = expm(A Ts),   Bd = integral_0^Ts expm(A t) dt B,

    both read off one block exponential
    ``expm([[A, B], [0, 0]] Ts) = [[Ad, Bd], [0, I]]``. ``C`` and ``D`` are
    unchanged by the discretisation. Returns ``(Ad, Bd)``.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float)
    if B.ndim == 1:
        B = B.reshape(-1, 1)
    n, m = B.shape
    H = np.zeros((n + m, n + m))
    H[:n, :n] = A
    H[:n, n:] = B
    F = scipy.linalg.expm(H * Ts)
    return F[:n, :n], F[:n, n:]


def _noise_matrices(G, C, Qn, Rn, Nn):
    G = np.atleast_2d(np.asarray(G, dtype=float))
    C = np.atleast_2d(np.asarray(C, dtype=float))
    Qn = np.atleast_2d(np.asarray(Qn, dtype=float))
    Rn = np.atleast_2d(np.asarray(Rn, dtype=float))
    if Qn.shape != (G.shape[1], G.shape[1]):
        raise ValueError("Qn must be %dx%d to match G, got %s" % (G.shape[1], G.shape[1], Qn.shape))
    if Rn.shape != (C.shape[0], C.shape[0]):
        raise ValueError("Rn must be %dx%d to match C, got %s" % (C.shape[0], C.shape[0], Rn.shape))
    if Nn is None:
        Nn = np.zeros((G.shape[1], C.shape[0]))
    else:
        Nn = np.asarray(Nn, dtype=float).reshape(G.shape[1], C.shape[0])
    return G, C, Qn, Rn, Nn


def lqe(A, G, C, Qn, Rn, Nn=None):
    """Continuous Kalman(-Bucy) gain, as MATLAB's ``[L, P, E] = lqe(A, G, C, Qn, Rn, Nn)``.

    For ``x' = A x + B u + G w``, ``y = C x + v`` with ``E[w w'] = Qn``,
    ``E[v v'] = Rn``, ``E[w v'] = Nn``, the error covariance ``P`` solves

        A P + P A' - (P C' + G Nn) Rn^-1 (C P + Nn' G') + G Qn G' = 0

    and ``L = (P C' + G Nn) Rn^-1``, ``E = eig(A - L C)``. (The dual of
    :func:`ev3bike.design.lqr.lqr`.) The thesis's Appendix A computes it with
    ``kalman(ss(A, [B G], C, 0), Qn, Rn)``, which returns the same ``L`` and ``P``.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    G, C, Qn, Rn, Nn = _noise_matrices(G, C, Qn, Rn, Nn)
    P = scipy.linalg.solve_continuous_are(A.T, C.T, G @ Qn @ G.T, Rn, s=G @ Nn)
    L = np.linalg.solve(Rn, C @ P + Nn.T @ G.T).T
    E = np.linalg.eigvals(A - L @ C)
    return L, P, E


def kalman_predictor(Ad, Gd, C, Qn, Rn, Nn=None):
    """Discrete Kalman predictor, as MATLAB's ``[kest, L, P, M, Z] = kalman(sysd, Qn, Rn, Nn, 'delayed')``.

    For ``x[k+1] = Ad x[k] + Bd u[k] + Gd w[k]``, ``y[k] = C x[k] + v[k]`` with
    ``E[w w'] = Qn``, ``E[v v'] = Rn``, ``E[w v'] = Nn``, the one-step-ahead
    error covariance ``P = E[(x[k] - x[k|k-1])(...)']`` solves

        P = Ad P Ad' - (Ad P C' + Gd Nn) (C P C' + Rn)^-1 (C P Ad' + Nn' Gd') + Gd Qn Gd'

    and the predictor gain is

        L = (Ad P C' + Gd Nn) (C P C' + Rn)^-1,
        x[k+1|k] = Ad x[k|k-1] + Bd u[k] + L (y[k] - C x[k|k-1]).

    Also returned, for a current estimator: the innovation gain
    ``M = P C' (C P C' + Rn)^-1`` (``x[k|k] = x[k|k-1] + M (y[k] - C x[k|k-1])``)
    and its covariance ``Z = (I - M C) P`` (exact for ``Nn = 0``).
    Returns ``(L, P, M, Z)``.
    """
    Ad = np.atleast_2d(np.asarray(Ad, dtype=float))
    Gd, C, Qn, Rn, Nn = _noise_matrices(Gd, C, Qn, Rn, Nn)
    P = scipy.linalg.solve_discrete_are(Ad.T, C.T, Gd @ Qn @ Gd.T, Rn, s=Gd @ Nn)
    Sy = C @ P @ C.T + Rn
    L = np.linalg.solve(Sy, C @ P @ Ad.T + Nn.T @ Gd.T).T
    M = np.linalg.solve(Sy, C @ P).T
    Z = (np.eye(Ad.shape[0]) - M @ C) @ P
    Z = (Z + Z.T) / 2.0
    return L, P, M, Z


def kalman_delayed(A, B, G, C, Qn, Rn, Ts, Nn=None):
    """The thesis's discrete estimator design from the continuous plant.

    ``sysd = c2d(ss(A, [B G], C, 0), Ts, 'zoh')`` then
    ``kalman(sysd, Qn, Rn, 'delayed')`` with ``u`` known and ``w`` the noise
    inputs (Appendix A). Returns ``(Ad, Bd, Gd, L, P)`` with ``Bd`` the ZOH
    columns of ``B`` and ``Gd`` those of ``G``.
    """
    B = np.asarray(B, dtype=float)
    if B.ndim == 1:
        B = B.reshape(-1, 1)
    G = np.atleast_2d(np.asarray(G, dtype=float))
    Ad, BGd = c2d_zoh(A, np.hstack([B, G]), Ts)
    m = B.shape[1]
    Bd, Gd = BGd[:, :m], BGd[:, m:]
    L, P, _, _ = kalman_predictor(Ad, Gd, C, Qn, Rn, Nn)
    return Ad, Bd, Gd, L, P
