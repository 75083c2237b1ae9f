"""Linearised Whipple bicycle: the matrices of Meijaard et al. (2007).

Equations of motion for lean ``phi`` (the thesis's theta) and steer ``delta``
about the upright straight run at forward speed ``v``:

    M q'' + v C1 q' + (g K0 + v^2 K2) q = f,    q = [phi, delta],  f = [T_phi, T_delta]

(Meijaard et al. 2007, eq. 5.3). The thesis (eq. 2.1, after Astrom, Klein and
Lennartsson 2005) writes the same model as ``M q'' + C(V) q' + K(V) q = T`` with
``C = V C1`` and ``K = g K0 + V^2 K2``; its ``T``, ``F``, ``H`` and ``nu`` are the
quantities below (``T_xx = I_Txx``, ``F_ll = I_All``, ``H_t = S_T V``, ``nu = S_A``).

The entries come from the four bodies through Meijaard et al. (2007), Appendix A,
eqs. A1-A26; each line below names its equation.
"""

import numpy as np

from .records import Frozen, frozen


@frozen
class WhippleMatrices(Frozen):
    """``M``, ``C1``, ``K0``, ``K2`` (2x2, ``[lean, steer]``) and the intermediate quantities."""

    M: np.ndarray
    C1: np.ndarray
    K0: np.ndarray
    K2: np.ndarray
    quantities: dict  # the thesis's names (T_xx, F_ll, nu, ...) -> value, per unit speed where it scales


def whipple_matrices(params):
    """The Meijaard (2007) matrices of a bike from its four bodies, wheelbase, trail and tilt.

    Follows Appendix A of Meijaard et al. (2007); in brackets the names of the
    thesis's Appendix A script.
    """
    b = params.bodies
    rw, rf, ff, fw = b["rear_wheel"], b["rear_frame"], b["front_frame"], b["front_wheel"]
    w, c, lam = params.wheelbase, params.trail, params.steer_axis_tilt
    r_R, m_R, I_R = rw.radius, rw.mass, rw.inertia
    r_F, m_F, I_F = fw.radius, fw.mass, fw.inertia
    m_B, (x_B, _, z_B), I_B = rf.mass, rf.com, rf.inertia
    m_H, (x_H, _, z_H), I_H = ff.mass, ff.com, ff.inertia
    sl, cl = np.sin(lam), np.cos(lam)

    # Total mass and centre of mass (A1-A3) [m_t, x_t, z_t]
    m_T = m_R + m_B + m_H + m_F
    x_T = (x_B * m_B + x_H * m_H + w * m_F) / m_T
    z_T = (-r_R * m_R + z_B * m_B + z_H * m_H - r_F * m_F) / m_T
    # Whole-bike inertia about the rear contact point (A4-A6) [T_xx, T_xz, T_zz]
    I_Txx = I_R[0, 0] + I_B[0, 0] + I_H[0, 0] + I_F[0, 0] + m_R * r_R ** 2 + m_B * z_B ** 2 + m_H * z_H ** 2 + m_F * r_F ** 2
    I_Txz = I_B[0, 2] + I_H[0, 2] - m_B * x_B * z_B - m_H * x_H * z_H + m_F * w * r_F
    I_Tzz = I_R[2, 2] + I_B[2, 2] + I_H[2, 2] + I_F[2, 2] + m_B * x_B ** 2 + m_H * x_H ** 2 + m_F * w ** 2
    # Front assembly A = H + F (A7-A12) [m_f, x_f, z_f, F_xx, F_xz, F_zz]
    m_A = m_H + m_F
    x_A = (x_H * m_H + w * m_F) / m_A
    z_A = (z_H * m_H - r_F * m_F) / m_A
    I_Axx = I_H[0, 0] + I_F[0, 0] + m_H * (z_H - z_A) ** 2 + m_F * (r_F + z_A) ** 2
    I_Axz = I_H[0, 2] - m_H * (x_H - x_A) * (z_H - z_A) + m_F * (w - x_A) * (r_F + z_A)
    I_Azz = I_H[2, 2] + I_F[2, 2] + m_H * (x_H - x_A) ** 2 + m_F * (w - x_A) ** 2
    # Offset of A's centre of mass from the steer axis (A13) [u]
    u_A = (x_A - w - c) * cl - z_A * sl
    # Front-assembly inertias about the steer axis (A14-A16) [F_ll, F_lx, F_lz]
    I_All = m_A * u_A ** 2 + I_Axx * sl ** 2 + 2 * I_Axz * sl * cl + I_Azz * cl ** 2
    I_Alx = -m_A * u_A * z_A + I_Axx * sl + I_Axz * cl
    I_Alz = m_A * u_A * x_A + I_Axz * sl + I_Azz * cl
    # Trail ratio (A17) [cf/w with cf = t cos(lambda)]
    mu = c / w * cl
    # Gyrostatic coefficients (A18-A20) [H_r / V, H_f / V, H_t / V]
    S_R = I_R[1, 1] / r_R
    S_F = I_F[1, 1] / r_F
    S_T = S_R + S_F
    # Static moment of the front assembly (A21) [nu]
    S_A = m_A * u_A + mu * m_T * x_T

    # Mass matrix (A22)
    M = np.array([[I_Txx, I_Alx + mu * I_Txz],
                  [I_Alx + mu * I_Txz, I_All + 2 * mu * I_Alz + mu ** 2 * I_Tzz]])
    # Gravity stiffness (A23)
    K0 = np.array([[m_T * z_T, -S_A],
                   [-S_A, -S_A * sl]])
    # Velocity-squared stiffness (A24)
    K2 = np.array([[0.0, (S_T - m_T * z_T) / w * cl],
                   [0.0, (S_A + S_F * sl) / w * cl]])
    # Velocity damping (A25-A26)
    C1 = np.array([[0.0, mu * S_T + S_F * cl + I_Txz / w * cl - mu * m_T * z_T],
                   [-(mu * S_T + S_F * cl), I_Alz / w * cl + mu * (S_A + I_Tzz / w * cl)]])

    quantities = {
        "m_t": m_T, "x_t": x_T, "z_t": z_T, "m_f": m_A, "x_f": x_A, "z_f": z_A,
        "T_xx": I_Txx, "T_xz": I_Txz, "T_zz": I_Tzz,
        "F_xx": I_Axx, "F_xz": I_Axz, "F_zz": I_Azz,
        "F_ll": I_All, "F_lx": I_Alx, "F_lz": I_Alz,
        "u": u_A, "mu": mu, "nu": S_A, "S_R": S_R, "S_F": S_F, "S_T": S_T,
    }
    return WhippleMatrices(M=M, C1=C1, K0=K0, K2=K2, quantities=quantities)


def lateral_matrices(W, speed, gravity):
    """The thesis's ``C(V) = V C1`` and ``K(V) = g K0 + V^2 K2`` (eq. 2.1)."""
    return speed * W.C1, gravity * W.K0 + speed ** 2 * W.K2
