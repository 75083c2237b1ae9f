"""The design against independent oracles on the same matrices.

Oracles:
- python-control 0.10 (``control.lqr``, ``control.dlqr``, ``control.lqe``,
  ``control.dlqe``, ``control.sample_system``), MATLAB-compatible functions;
- numpy-only fixed-point iteration of the Riccati difference equations
  (no scipy solver involved: python-control without slycot uses scipy's too);
- numerical quadrature of the sampled cost (scipy.integrate.quad_vec), against
  Van Loan's closed form in ``lqrd``.
Plant matrices: ``state_space(load_params("lego"), V)``.
"""
import control
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from design_reference import rel_err
from ev3bike.design.kalman import c2d_zoh, kalman_delayed, kalman_predictor, lqe
from ev3bike.design.lqr import dlqr, lqr, lqrd, sampled_cost
from ev3bike.design.schedule import DesignSettings
from ev3bike.physics import load_params, state_space

SPEEDS = [0.25, 0.3, 0.531, 0.65]
TOL = 1e-8


@pytest.fixture(scope="module")
def lego():
    return load_params("lego")


@pytest.fixture(scope="module")
def settings(lego):
    return DesignSettings.from_params(lego, thesis=True)


@pytest.mark.parametrize("speed", SPEEDS)
def test_lqr_matches_python_control(lego, settings, speed):
    ss = state_space(lego, speed)
    K, S, E = lqr(ss.A, ss.B, settings.Q, settings.R)
    K2, S2, E2 = control.lqr(ss.A, ss.B, settings.Q, settings.R)
    assert rel_err(K, K2) < TOL
    assert rel_err(S, S2) < TOL
    assert rel_err(np.sort_complex(E).real, np.sort_complex(E2).real) < TOL


@pytest.mark.parametrize("speed", SPEEDS)
def test_lqrd_is_python_control_dlqr_on_the_quadrature_sampled_cost(lego, settings, speed):
    """lqrd = dlqr(Ad, Bd, Qd, Rd, Nd) with the sampled cost integrated numerically."""
    ss = state_space(lego, speed)
    Ts = settings.sample_time_s
    sysd = control.sample_system(control.ss(ss.A, ss.B, np.eye(4), np.zeros((4, 1))), Ts, method="zoh")
    At = np.zeros((5, 5))
    At[:4, :4] = ss.A
    At[:4, 4:] = ss.B
    Qt = scipy.linalg.block_diag(settings.Q, settings.R)

    def integrand(t):
        E = scipy.linalg.expm(At * t)
        return (E.T @ Qt @ E).ravel()

    W = scipy.integrate.quad_vec(integrand, 0.0, Ts, epsabs=0.0, epsrel=1e-13)[0].reshape(5, 5)
    Ad, Bd, Qd, Rd, Nd = sampled_cost(ss.A, ss.B, settings.Q, settings.R, Ts)
    assert rel_err(Ad, sysd.A) < 1e-12 and rel_err(Bd, sysd.B) < 1e-12
    assert rel_err(Qd, W[:4, :4]) < 1e-10
    assert rel_err(Nd, W[:4, 4:]) < 1e-10
    assert rel_err(Rd, W[4:, 4:]) < 1e-10
    K_oracle, S_oracle, _ = control.dlqr(sysd.A, sysd.B, W[:4, :4], W[4:, 4:], W[:4, 4:])
    K, S, E = lqrd(ss.A, ss.B, settings.Q, settings.R, Ts)
    assert rel_err(K, K_oracle) < 1e-8
    assert rel_err(S, S_oracle) < 1e-8
    assert np.max(np.abs(E)) < 1


@pytest.mark.parametrize("speed", SPEEDS)
def test_dlqr_matches_value_iteration(lego, settings, speed):
    """numpy-only: iterate S <- Q + A'S A - (A'S B + N)(R + B'S B)^-1 (B'S A + N') to its fixed point."""
    ss = state_space(lego, speed)
    Ad, Bd, Qd, Rd, Nd = sampled_cost(ss.A, ss.B, settings.Q, settings.R, settings.sample_time_s)
    S = Qd.copy()
    for _ in range(4000):
        G = np.linalg.solve(Rd + Bd.T @ S @ Bd, Bd.T @ S @ Ad + Nd.T)
        S = Qd + Ad.T @ S @ Ad - (Ad.T @ S @ Bd + Nd) @ G
    K_iter = np.linalg.solve(Rd + Bd.T @ S @ Bd, Bd.T @ S @ Ad + Nd.T)
    K, S_mine, _ = dlqr(Ad, Bd, Qd, Rd, Nd)
    assert rel_err(K, K_iter) < 1e-9
    assert rel_err(S_mine, S) < 1e-9


@pytest.mark.parametrize("speed", SPEEDS)
def test_kalman_predictor_matches_python_control_dlqe(lego, settings, speed):
    """control.dlqe returns the predictor gain A P C'(C P C' + R)^-1 and the a-priori P."""
    ss = state_space(lego, speed)
    Ad, Bd, Gd, L, P = kalman_delayed(ss.A, ss.B, ss.G, ss.C, settings.Qn, settings.Rn, settings.sample_time_s)
    L2, P2, E2 = control.dlqe(Ad, Gd, ss.C, settings.Qn, settings.Rn)
    assert rel_err(L, L2) < TOL
    assert rel_err(P, P2) < TOL
    assert np.max(np.abs(np.linalg.eigvals(Ad - L @ ss.C))) < 1


@pytest.mark.parametrize("speed", SPEEDS)
def test_kalman_predictor_matches_riccati_iteration(lego, settings, speed):
    """numpy-only: iterate the predictor's covariance P <- Ad P Ad' - Ad P C' (C P C' + Rn)^-1 C P Ad' + Gd Qn Gd'."""
    ss = state_space(lego, speed)
    Ad, Bd, Gd, L, P = kalman_delayed(ss.A, ss.B, ss.G, ss.C, settings.Qn, settings.Rn, settings.sample_time_s)
    C, Qn, Rn = ss.C, settings.Qn, settings.Rn
    X = Gd @ Qn @ Gd.T
    for _ in range(6000):
        X = Ad @ X @ Ad.T - Ad @ X @ C.T @ np.linalg.solve(C @ X @ C.T + Rn, C @ X @ Ad.T) + Gd @ Qn @ Gd.T
    L_iter = Ad @ X @ C.T @ np.linalg.inv(C @ X @ C.T + Rn)
    assert rel_err(P, X) < 1e-8
    assert rel_err(L, L_iter) < 1e-8


@pytest.mark.parametrize("speed", SPEEDS)
def test_continuous_kalman_matches_python_control_lqe(lego, settings, speed):
    ss = state_space(lego, speed)
    L, P, E = lqe(ss.A, ss.G, ss.C, settings.Qn, settings.Rn)
    # python-control checks G Qn G' for exact symmetry, which round-off breaks:
    # hand it the same noise as G = I with the symmetrised covariance.
    W = ss.G @ settings.Qn @ ss.G.T
    L2, P2, E2 = control.lqe(ss.A, np.eye(4), ss.C, (W + W.T) / 2, settings.Rn)
    assert rel_err(L, L2) < TOL
    assert rel_err(P, P2) < TOL


def test_c2d_zoh_matches_python_control():
    rng = np.random.default_rng(7)
    A = rng.normal(size=(4, 4))
    B = rng.normal(size=(4, 3))
    Ad, Bd = c2d_zoh(A, B, 0.05)
    sysd = control.sample_system(control.ss(A, B, np.eye(4), np.zeros((4, 3))), 0.05, method="zoh")
    assert rel_err(Ad, sysd.A) < 1e-12
    assert rel_err(Bd, sysd.B) < 1e-12


def test_cross_terms_match_python_control():
    """The N (lqr, dlqr) cross term, against python-control on a seeded random plant."""
    rng = np.random.default_rng(11)
    A = rng.normal(size=(4, 4))
    B = rng.normal(size=(4, 1))
    Q = np.eye(4) * 3.0
    R = np.array([[2.0]])
    N = rng.normal(size=(4, 1)) * 0.1
    K, S, _ = lqr(A, B, Q, R, N)
    K2, S2, _ = control.lqr(A, B, Q, R, N)
    assert rel_err(K, K2) < TOL and rel_err(S, S2) < TOL
    Ad, Bd = c2d_zoh(A, B, 0.1)
    K, S, _ = dlqr(Ad, Bd, Q, R, N)
    K2, S2, _ = control.dlqr(Ad, Bd, Q, R, N)
    assert rel_err(K, K2) < TOL and rel_err(S, S2) < TOL


def test_kalman_predictor_current_gain_and_covariance():
    """M = P C'(C P C' + R)^-1 is the measurement-update gain: L = Ad M when Nn = 0; Z = (I - M C) P."""
    rng = np.random.default_rng(3)
    Ad = rng.normal(size=(4, 4)) * 0.5
    Gd = rng.normal(size=(4, 2))
    C = rng.normal(size=(2, 4))
    L, P, M, Z = kalman_predictor(Ad, Gd, C, np.eye(2), np.eye(2) * 0.1)
    assert rel_err(L, Ad @ M) < 1e-12
    # P is the prediction of Z: P = Ad Z Ad' + Gd Qn Gd'
    assert rel_err(P, Ad @ Z @ Ad.T + Gd @ Gd.T) < 1e-9
