"""The tuning's figures and their exact gradient in the law's relative changes ``theta`` (:mod:`ev3bike.design.tune`).

For the current-estimate law ``u = -K (xh + M (y - C xh)) - K_u u[k-1]`` with the predictor gain ``L``,
``theta`` scales ``K, K_u, L, M`` element-wise (``tune.perturbed``). The loop (``schedule.observer_loop``) over
``z = [x; u[k-1..k-h]; xh]`` is

    T = T0 + b u_row + E_xh L C [I, 0, -I],     b = [g Bd; 1; 0..; Bdh],
    u_row = [-K M C, -K_u, 0.., -(K - K M C)]   (the duty as a row over z),

so one number of ``theta`` moves ``T`` by a matrix of rank one, ``dT = c r``: ``c = b`` and ``r = d u_row``
for a number of ``K``, ``K_u`` or ``M``; ``c = e_(xh_a)`` and ``r = L0_ab [C_b, 0, -C_b]`` for ``L_ab``. From
these the gradients, with no finite difference:

- an eigenvalue ``lam`` of ``T`` (right vector ``v``, left ``w``): ``d lam = (w^H c)(r v) / (w^H v)``
  (J. H. Wilkinson, *The Algebraic Eigenvalue Problem*, 1965, ch. 2 sec. 8), ``d|lam| = Re(conj(lam) d lam) / |lam|``;
- a quadratic form ``a' X c`` of the stationary covariance ``X = T X T' + Bw S Bw'`` (discrete Lyapunov; ``S``
  the torque and sensor noise, ``Bw``'s sensor columns ``E_xh L + b u_v`` with ``u_v = -K M`` this tick's
  reading in the duty): ``d(a' X c) = da' X c + a' X dc + tr(Y G)``, ``G = dT X T' + T X dT' + dQ``, with the
  adjoint ``Y = T' Y T + (a c' + c a') / 2`` (one more Lyapunov equation per figure, not one per number);
  ``tr(Y (dT X T' + T X dT')) = 2 r X T' Y c`` for ``dT = c r``;
- the sign share ``arccos(rho) / pi``, ``rho = (u X e_p) / (u X u' + u_v V u_v')``, the duty's and lean's RMS
  by the chain rule; the transient ``Ts z0' P z0``, ``P = T' P T + u' u``, through the adjoint
  ``Yt = T Yt T' + z0 z0'``: ``d(z0' P z0) = 2 r Yt T' P c + 2 du Yt u'``.

``tests/design/test_design_tuning.py`` checks every gradient against central differences.
"""
import numpy as np
import scipy.linalg

from ev3bike.design import envelope
from ev3bike.design.tune import CHATTER_S, EPIGRAPH_EIGS, mixed, perturbed

#: the eigenvalue moduli per loop the tuning bounds: the epigraph round's own count (its constraint rows)
TOP = EPIGRAPH_EIGS


def _directions(d0, law, scale, plant_Bd, h, cache=None):
    """``(b, R, Cols, dU, dUv)`` of one loop: ``b`` the duty's column of the loop, ``R`` (n x N) the rows ``r_i``
    and ``Cols`` (N x n) the columns ``c_i`` of ``dT_i = c_i r_i``, ``dU`` (n x N) the duty row's change, ``dUv``
    (n x 2) that of ``u_v``. ``law``: the loop's own ``K, M, Bdh, C`` (the entry's, or the half-way mix, whose
    numbers move by ``scale`` = 1/2 of the entry's). ``theta``'s order: ``K`` (4), ``K_u``, ``L`` (8, row-major),
    ``M`` (8, row-major)."""
    K, M, Bdh, C = law
    N = 8 + h
    xs, xh = slice(0, 4), slice(4 + h, 8 + h)
    b = np.zeros(N)
    b[xs] = np.asarray(plant_Bd, dtype=float).ravel()
    b[4] = 1.0
    b[xh] = np.asarray(Bdh, dtype=float).ravel()
    if cache is not None and h in cache:        # the rows depend on the law and h, not on the plant
        R, dU, dUv = cache[h]
    else:
        R, dU, dUv = _rows(d0, K, M, C, scale, h)
        if cache is not None:
            cache[h] = (R, dU, dUv)
    Cols = np.repeat(b[:, None], 21, axis=1)
    Cols[:, 5:13] = 0.0
    Cols[4 + h + np.repeat(np.arange(4), 2), np.arange(5, 13)] = 1.0
    return b, R, Cols, dU, dUv


def _rows(d0, K, M, C, scale, h):
    """``(R, dU, dUv)`` of :func:`_directions` (the law's part)."""
    K = np.asarray(K, dtype=float).ravel()
    N = 8 + h
    xs, xh = slice(0, 4), slice(4 + h, 8 + h)
    MC = M @ C
    K0 = d0.K.ravel() * scale
    C_rep = np.tile(C, (4, 1))                     # row 2a + c is C[c]
    m_coef = (K[:, None] * d0.M * scale).ravel()   # K_a M0_ac, a-major
    l_coef = (d0.L * scale).ravel()
    dU = np.zeros((21, N))
    dU[0:4, xs] = -K0[:, None] * MC
    dU[0:4, xh] = K0[:, None] * MC - np.diag(K0)
    dU[4, 4] = -np.atleast_1d(d0.K_u).ravel()[0] * scale
    dU[13:21, xs] = -m_coef[:, None] * C_rep
    dU[13:21, xh] = m_coef[:, None] * C_rep
    dUv = np.zeros((21, 2))
    dUv[0:4] = -K0[:, None] * M
    dUv[13:21] = -m_coef[:, None] * np.tile(np.eye(2), (4, 1))
    R = dU.copy()
    R[5:13, xs] = l_coef[:, None] * C_rep
    R[5:13, xh] = -l_coef[:, None] * C_rep
    return R, dU, dUv


def _lyap(A, Q):
    return scipy.linalg.solve_discrete_lyapunov(A, Q)


class LoopGradient:
    """One loop of a design on a true plant, and the gradients of its figures in ``theta``."""

    def __init__(self, d0, design, plant, gain=1.0, law=None, scale=1.0, cache=None):
        Ad, Bd, Bp = plant
        self.design = design
        self.T, self.h = envelope.loop_on(design, (Ad, gain * Bd, gain * Bp))
        own = (design.K, design.M, design.Bd, design.C)
        self.b, self.R, self.Cols, self.dU, self.dUv = _directions(d0, own if law is None else law, scale,
                                                                   gain * np.asarray(Bd), self.h, cache)

    def moduli(self, count=TOP):
        """``(the count largest |eig|, their gradients count x n)``."""
        lam, vr = np.linalg.eig(self.T)
        order = np.argsort(-np.abs(lam), kind="stable")[:count]
        # the left eigenvectors as the rows of V^-1 (normalised: w^H v = 1)
        wl = np.linalg.inv(vr)[order]
        lam, vr = lam[order], vr[:, order]
        dlam = (wl @ self.Cols) * (self.R @ vr).T
        mods = np.abs(lam)
        return mods, np.real(np.conj(lam)[:, None] * dlam) / mods[:, None]

    def _noise(self, W, V):
        """``X``, ``Bw``, ``S``, ``u``, ``u_v`` of :func:`envelope.noise_figures` (the same equations)."""
        d, T, h = self.design, self.T, self.h
        N = T.shape[0]
        xh = slice(4 + h, 8 + h)
        u_v = -(np.asarray(d.K, dtype=float).reshape(1, 4) @ d.M)[0]
        Bw = np.zeros((N, 4))
        Bw[:4, :2] = d.Gd
        Bw[xh, 2:] = d.L
        Bw[:, 2:] += np.outer(self.b, u_v)
        S = scipy.linalg.block_diag(W, V)
        X = _lyap(T, Bw @ S @ Bw.T)
        return X, Bw, S, T[4].copy(), u_v

    def _form(self, X, Bw, S, q):
        """The ``tr(Y G)`` part of ``d(a' X c)`` per number (the adjoint, module docstring) for the symmetric
        ``q = (a c' + c a') / 2`` (a sum of such forms is the form of the sum: one adjoint for a combination)."""
        Y = _lyap(self.T.T, q)
        XTY = X @ self.T.T @ Y
        Z = (Y @ Bw @ S)[:, 2:]
        first = 2.0 * np.einsum("in,ni->i", self.R, XTY @ self.Cols)
        # dBw_i = c_Bw,i row2_i: the K and M numbers move u_v (b u_v), the L numbers L's own column
        rows2 = self.dUv.copy()
        rows2[5:13] = self._L0.ravel()[:, None] * np.tile(np.eye(2), (4, 1))
        second = 2.0 * np.einsum("ni,nk,ik->i", self.Cols, Z, rows2)
        return first + second

    def noise(self, W, V, L0, need=("sign", "lean", "duty")):
        """``{name: (value, gradient)}`` of the noise figures (``envelope.NoiseFigures``'s sign share, lean RMS rad,
        duty RMS); None when the loop is unstable. ``L0``: the predictor gain ``theta`` scales (the entry's)."""
        if np.max(np.abs(np.linalg.eigvals(self.T))) >= 1.0:
            return None
        self._L0 = L0
        X, Bw, S, u, u_v = self._noise(W, V)
        N = self.T.shape[0]
        e_p = np.zeros(N)
        e_p[4] = 1.0
        var = float(u @ X @ u + u_v @ V @ u_v)
        dvar_direct = 2.0 * (self.dU @ X @ u) + 2.0 * (self.dUv @ V @ u_v)
        out = {}
        uu = np.outer(u, u)
        if "duty" in need:
            dvar = dvar_direct + self._form(X, Bw, S, uu)
            out["duty"] = (np.sqrt(var), dvar / (2.0 * np.sqrt(var)))
        if "sign" in need:
            cov = float(u @ X @ e_p)
            rho = cov / var
            # d rho = (d cov - rho d var) / var, one adjoint for the combination
            q_part = self._form(X, Bw, S, 0.5 * (np.outer(u, e_p) + np.outer(e_p, u)) - rho * uu)
            drho = ((self.dU @ X @ e_p) - rho * dvar_direct + q_part) / var
            rho_c = float(np.clip(rho, -1.0, 1.0))
            ds = -drho / (np.pi * np.sqrt(max(1e-300, 1.0 - rho_c ** 2)))
            out["sign"] = (float(np.arccos(rho_c) / np.pi), ds)
        if "lean" in need:
            e0 = np.zeros(N)
            e0[0] = 1.0
            dx00 = self._form(X, Bw, S, np.outer(e0, e0))
            out["lean"] = (float(np.sqrt(X[0, 0])), dx00 / (2.0 * np.sqrt(X[0, 0])))
        return out

    def transient(self, sample_time_s):
        """``(sqrt(Ts z0' P z0), gradient)`` from a 1-deg lean (``tune.LoopsCriterion.transient_energy``); None when
        the loop is unstable."""
        T = self.T
        if np.max(np.abs(np.linalg.eigvals(T))) >= 1.0:
            return None
        u = T[4].copy()
        z0 = np.zeros(T.shape[0])
        z0[0] = np.radians(1.0)
        P = _lyap(T.T, np.outer(u, u))
        Yt = _lyap(T, np.outer(z0, z0))
        e2 = max(0.0, float(z0 @ P @ z0)) * sample_time_s
        d_inner = (2.0 * np.einsum("in,ni->i", self.R, Yt @ T.T @ P @ self.Cols)
                   + 2.0 * (self.dU @ Yt @ u))
        E = float(np.sqrt(e2))
        return E, sample_time_s * d_inner / (2.0 * E)


def constraints(crit, d0, x):
    """``(values, jacobian)`` of ``tune.epigraph_round``'s constraints over ``x`` without the epigraph variable
    ``r``: ``-|eig|`` (the :data:`TOP` largest of each loop, own then half-way; add ``r``), then 10 x the margins
    of the sign shares (at ``crit.brick_s`` and 9 ms), the lean (at ``brick_s``, and at 9 ms where
    ``lean_goal``), and where bounded the long-delay loop's transient energy (``crit.transient``:
    ``sqrt(sum u^2 Ts)`` from a 1-deg lean) and its duty RMS (``crit.long_duty``), in that order:
    ``crit.n_bounds()`` margins. A sign share's margin is ``sign_max - share``, the lean's ``1 - lean / cap``,
    the transient's and the duty's ``1 - min(value / cap, 10)`` (:func:`_bounded`)."""
    d = perturbed(d0, x)
    vals, jac = [], []
    rows, loops = {}, {}

    def loop(t, g=1.0):         # the entry's own loops, each built once
        if (t, g) not in loops:
            loops[(t, g)] = LoopGradient(d0, d, crit.plants[t], g, cache=rows)
        return loops[(t, g)]
    for g, t in crit.loops:
        m, dm = loop(t, g).moduli()
        vals.append(-m)
        jac.append(-dm)
    if crit.neighbour is not None:
        tuned, plants = crit.neighbour
        mid = mixed(d, tuned)
        mid_rows = {}
        for g, t in crit.loops:
            m, dm = LoopGradient(d0, mid, plants[t], g, law=(mid.K, mid.M, mid.Bd, mid.C), scale=0.5,
                                 cache=mid_rows).moduli()
            vals.append(-m)
            jac.append(-dm)
    n = len(x)
    f2 = loop(crit.brick_s).noise(crit.W, crit.V, d0.L, ("sign", "lean"))
    f9 = loop(CHATTER_S).noise(crit.W, crit.V, d0.L, ("sign", "lean") if crit.lean_at_9 else ("sign",))
    if f2 is None or f9 is None:
        vals.append(-10.0 * np.ones(crit.n_bounds()))
        jac.append(np.zeros((crit.n_bounds(), n)))
        return np.concatenate(vals), np.vstack(jac)
    chat = [(crit.sign_max[0] - f2["sign"][0], -f2["sign"][1]), (crit.sign_max[1] - f9["sign"][0], -f9["sign"][1]),
            (1.0 - f2["lean"][0] / crit.cap, -f2["lean"][1] / crit.cap)]
    if crit.lean_at_9:
        chat.append((1.0 - f9["lean"][0] / crit.cap, -f9["lean"][1] / crit.cap))
    if crit.transient is not None:
        got = loop(crit.transient[0]).transient(d.sample_time_s)
        chat.append(_bounded(got, crit.transient[1], n))
    if crit.long_duty is not None:
        got = loop(crit.long_duty[0]).noise(crit.W, crit.V, d0.L, ("duty",))
        chat.append(_bounded(None if got is None else got["duty"], crit.long_duty[1], n))
    vals.append(10.0 * np.array([c[0] for c in chat]))
    jac.append(10.0 * np.array([c[1] for c in chat]))
    return np.concatenate(vals), np.vstack(jac)


def _bounded(got, cap, n):
    """``(1 - min(value / cap, 10), its gradient)``: flat at -9 where the loop is unstable or the value past 10 caps."""
    if got is None or got[0] / cap >= 10.0:
        return -9.0, np.zeros(n)
    return 1.0 - got[0] / cap, -got[1] / cap
