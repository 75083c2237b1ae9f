"""Linear-quadratic regulators, MATLAB-compatible: ``lqr``, ``dlqr``, ``lqrd``.

Each function returns ``(K, S, E)`` as MATLAB does: the gain of the state
feedback ``u = -K x``, the solution ``S`` of the Riccati equation, and the
closed-loop eigenvalues ``E`` (of ``A - B K``). The Riccati equations are
solved by :mod:`scipy.linalg`; what is ours is the cost sampling of ``lqrd``.

The thesis (ch. 3.1, Appendix A) designs the bike's controller with MATLAB's
``lqrd(A, B, Q, R, Ts)`` at ``Ts = 0.01 s``: a discrete gain that minimises the
*continuous* cost when the input is held constant between samples. It differs
a lot from the continuous LQR gain on this plant (the continuous closed loop
has a pole near -229 1/s, far too fast for 100 Hz), so do not swap them.
"""
import numpy as np
import scipy.linalg


def as_matrices(A, B, Q, R, N=None):
    """``(A, B, Q, R, N)`` as float arrays of matching shapes (B a column if 1-D, N zero if None);
    ValueError naming the matrix whose shape does not fit."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float)
    if B.ndim == 1:
        B = B.reshape(-1, 1)
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    R = np.atleast_2d(np.asarray(R, dtype=float))
    n, m = B.shape
    if A.shape != (n, n):
        raise ValueError("A must be %dx%d to match B, got %s" % (n, n, A.shape))
    if Q.shape != (n, n):
        raise ValueError("Q must be %dx%d, got %s" % (n, n, Q.shape))
    if R.shape != (m, m):
        raise ValueError("R must be %dx%d, got %s" % (m, m, R.shape))
    if N is None:
        N = np.zeros((n, m))
    else:
        N = np.asarray(N, dtype=float).reshape(n, m)
    return A, B, Q, R, N


def lqr(A, B, Q, R, N=None):
    """Continuous-time LQR, as MATLAB's ``[K, S, E] = lqr(A, B, Q, R, N)``.

    Minimises ``J = integral of x'Q x + u'R u + 2 x'N u dt`` for
    ``x' = A x + B u``. ``S`` solves the continuous algebraic Riccati equation

        A'S + S A - (S B + N) R^-1 (B'S + N') + Q = 0

    and ``K = R^-1 (B'S + N')``, ``E = eig(A - B K)``.
    """
    A, B, Q, R, N = as_matrices(A, B, Q, R, N)
    S = scipy.linalg.solve_continuous_are(A, B, Q, R, s=N)
    K = np.linalg.solve(R, B.T @ S + N.T)
    E = np.linalg.eigvals(A - B @ K)
    return K, S, E


def dlqr(A, B, Q, R, N=None):
    """Discrete-time LQR, as MATLAB's ``[K, S, E] = dlqr(A, B, Q, R, N)``.

    Minimises ``J = sum of x[k]'Q x[k] + u[k]'R u[k] + 2 x[k]'N u[k]`` for
    ``x[k+1] = A x[k] + B u[k]``. ``S`` solves the discrete algebraic Riccati
    equation

        A'S A - S - (A'S B + N) (R + B'S B)^-1 (B'S A + N') + Q = 0

    and ``K = (R + B'S B)^-1 (B'S A + N')``, ``E = eig(A - B K)``.
    """
    A, B, Q, R, N = as_matrices(A, B, Q, R, N)
    S = scipy.linalg.solve_discrete_are(A, B, Q, R, s=N)
    K = np.linalg.solve(R + B.T @ S @ B, B.T @ S @ A + N.T)
    E = np.linalg.eigvals(A - B @ K)
    return K, S, E


def sampled_cost(A, B, Q, R, Ts, N=None):
    """ZOH model and exactly sampled quadratic cost (Van Loan 1978).

    With ``u`` held constant over a sample, ``z = [x; u]`` obeys ``z' = At z``
    with ``At = [[A, B], [0, 0]]``; the continuous cost over one sample is
    ``z[k]' W z[k]`` with

        W = integral_0^Ts of expm(At' t) [[Q, N], [N', R]] expm(At t) dt.

    Van Loan's block exponential gives it without quadrature:
    ``F = expm([[-At', Qt], [0, At]] Ts)``, ``Phi = F22 = expm(At Ts)``,
    ``W = Phi' F12``. Returns ``Ad, Bd, Qd, Rd, Nd`` (``Phi`` split as
    ``[[Ad, Bd], [0, I]]``, ``W`` as ``[[Qd, Nd], [Nd', Rd]]``).
    (C. F. Van Loan, "Computing integrals involving the matrix exponential",
    IEEE TAC 23(3), 1978; the algorithm of MATLAB's ``lqrd``.)
    """
    A, B, Q, R, N = as_matrices(A, B, Q, R, N)
    n, m = B.shape
    At = np.zeros((n + m, n + m))
    At[:n, :n] = A
    At[:n, n:] = B
    Qt = np.block([[Q, N], [N.T, R]])
    H = np.block([[-At.T, Qt], [np.zeros((n + m, n + m)), At]])
    F = scipy.linalg.expm(H * Ts)
    Phi = F[n + m:, n + m:]
    W = Phi.T @ F[:n + m, n + m:]
    W = (W + W.T) / 2.0  # symmetric in exact arithmetic; remove round-off
    return Phi[:n, :n], Phi[:n, n:], W[:n, :n], W[n:, n:], W[:n, n:]


def lqrd(A, B, Q, R, Ts, N=None):
    """Discrete LQR for a continuous cost, as MATLAB's ``[K, S, E] = lqrd(A, B, Q, R, N, Ts)``.

    The continuous plant ``x' = A x + B u`` is sampled with a zero-order hold
    at ``Ts`` and the continuous cost ``integral of x'Q x + u'R u + 2 x'N u``
    is sampled exactly (:func:`sampled_cost`), which gives a discrete cost with
    a cross term ``Nd`` even when ``N = 0``. Then

        [K, S, E] = dlqr(Ad, Bd, Qd, Rd, Nd).

    Note the argument order: MATLAB's is ``lqrd(A, B, Q, R, N, Ts)`` with
    ``N`` optional in the middle; here ``N`` is a keyword after ``Ts``.
    """
    Ad, Bd, Qd, Rd, Nd = sampled_cost(A, B, Q, R, Ts, N)
    return dlqr(Ad, Bd, Qd, Rd, Nd)
