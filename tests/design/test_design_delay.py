"""The latency-augmented design (``ev3bike.design.delay``) and its reduction to the thesis's.

References:
- the thesis's gains: Octave running the repaired Appendix A script
  (``tests/data/thesis/reference-corrected*.json``, key ``K_lqrd``);
- an independent computation of the augmented lqrd: the sampled plant from two
  plain zero-order holds (``Gamma0 = c2d(A, B, Ts - tau)``,
  ``Gamma1 = e^{A (Ts - tau)} c2d(A, B, tau)``, Astrom & Wittenmark sec. 2.3),
  the sampled cost by numerical quadrature (scipy.integrate.quad_vec) of the
  piecewise-constant input, the duty-change cost written as an output penalty
  ``w (C_du [z; u])^2``, and python-control's ``dlqr``.
"""
import control
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from design_reference import REFERENCE_FILES, RefStateSpace, load_reference, rel_err
from ev3bike.design.delay import delayed_sampled_cost, delayed_zoh, lqrd_delayed
from ev3bike.design.kalman import c2d_zoh
from ev3bike.design.schedule import DesignSettings, design_at, quantisation_covariance
from ev3bike.physics import load_params, state_space

Q = np.diag([10.0, 5.0, 10.0, 1.0])
R = np.array([[1.0]])
TS = 0.01


@pytest.mark.parametrize("speed", sorted(REFERENCE_FILES))
def test_latency_zero_no_extra_cost_is_the_thesis_lqrd(speed):
    """tau = 0, w = 0: the augmented gain is [K_lqrd, 0] with K_lqrd the thesis script's, to 1e-9."""
    ref = load_reference(speed)
    s = RefStateSpace(ref)
    Kz, S, E = lqrd_delayed(s.A, s.B, Q, R, TS, 0.0, 0.0)
    assert rel_err(Kz[:, :4], ref["K_lqrd"]) < 1e-9
    assert abs(Kz[0, 4]) < 1e-12 * np.max(np.abs(Kz))
    # and the closed loop is the thesis's plus one eigenvalue at 0 (u_prev forgotten)
    mags = np.sort(np.abs(E))
    ref_mags = np.sort([abs(complex(a, b)) for a, b in ref["closed_loop_eig_lqrd"]])
    assert mags[0] < 1e-12 and rel_err(mags[1:], ref_mags) < 1e-9


@pytest.mark.parametrize("speed", [0.3, 0.531])
def test_thesis_design_through_design_at_is_unchanged_by_the_new_settings_at_zero(speed):
    p = load_params("lego")
    ref = load_reference(speed)
    d = design_at(state_space(p, speed), DesignSettings.from_params(p, thesis=True), speed)
    assert d.K_u == 0.0 and not np.any(d.Bd_prev)
    assert rel_err(d.K, ref["K_lqrd"]) < 1e-9


def _oracle(A, B, Ts, tau, w):
    """The augmented lqrd written another way (module docstring)."""
    n = A.shape[0]
    _, G0 = c2d_zoh(A, B, Ts - tau)
    _, Btau = c2d_zoh(A, B, tau)
    G1 = scipy.linalg.expm(A * (Ts - tau)) @ Btau
    Phi = scipy.linalg.expm(A * Ts)
    Phi_z = np.block([[Phi, G1], [np.zeros((1, n)), np.zeros((1, 1))]])
    Gam_z = np.vstack([G0, [[1.0]]])

    # xi = [x; u_prev; u]: the state at time t within the sample from xi(0)
    def transition(t):
        M = np.zeros((n, n + 2))
        if t <= tau:
            M[:, :n] = scipy.linalg.expm(A * t)
            M[:, n:n + 1] = c2d_zoh(A, B, t)[1]
        else:
            E1 = scipy.linalg.expm(A * tau)
            E2 = scipy.linalg.expm(A * (t - tau))
            M[:, :n] = E2 @ E1
            M[:, n:n + 1] = E2 @ c2d_zoh(A, B, tau)[1]
            M[:, n + 1:] = c2d_zoh(A, B, t - tau)[1]
        return M

    def integrand(t):
        M = transition(t)
        sel = np.zeros((1, n + 2))
        sel[0, n if t < tau else n + 1] = 1.0     # the input acting at time t
        return (M.T @ Q @ M + sel.T @ R @ sel).ravel()

    points = [tau] if 0.0 < tau < Ts else None
    W = scipy.integrate.quad_vec(integrand, 0.0, Ts, epsabs=0.0, epsrel=1e-13, points=points)[0]
    W = W.reshape(n + 2, n + 2)
    c_du = np.zeros((1, n + 2))
    c_du[0, n], c_du[0, n + 1] = -1.0, 1.0
    W = W + w * c_du.T @ c_du
    K, S, _ = control.dlqr(Phi_z, Gam_z, W[:n + 1, :n + 1], W[n + 1:, n + 1:], W[:n + 1, n + 1:])
    return Phi_z, Gam_z, W, K, S


@pytest.mark.parametrize("speed,tau,w", [(0.531, 0.003, 0.0), (0.531, 0.006, 0.05), (0.3, 0.009, 0.0),
                                         (0.65, 0.004, 0.2), (0.4, 0.0, 0.05)])
def test_delayed_lqrd_matches_quadrature_and_python_control(speed, tau, w):
    ss = state_space(load_params("lego"), speed)
    A, B = np.asarray(ss.A), np.asarray(ss.B).reshape(4, 1)
    Phi_o, Gam_o, W, K_o, S_o = _oracle(A, B, TS, tau, w)
    Phi_z, Gam_z, Qd, Rd, Nd = delayed_sampled_cost(A, B, Q, R, TS, tau, w)
    assert rel_err(Phi_z, Phi_o) < 1e-10 and rel_err(Gam_z, Gam_o) < 1e-10
    assert rel_err(Qd, W[:5, :5]) < 1e-9 and rel_err(Rd, W[5:, 5:]) < 1e-9 and rel_err(Nd, W[:5, 5:]) < 1e-9
    K, S, E = lqrd_delayed(A, B, Q, R, TS, tau, w)
    assert rel_err(K, K_o) < 1e-8
    assert rel_err(S, S_o) < 1e-8
    assert np.max(np.abs(E)) < 1


def test_delayed_zoh_pieces_sum_to_the_plain_zoh():
    """Gamma0 + Gamma1 is the whole sample's input column whatever the latency."""
    ss = state_space(load_params("lego"), 0.531)
    Ad, Bd = c2d_zoh(ss.A, ss.B, TS)
    for tau in (0.0, 0.002, 0.0099):
        Phi, G0, G1 = delayed_zoh(ss.A, ss.B, TS, tau)
        assert rel_err(Phi, Ad) < 1e-12
        assert rel_err(G0 + G1, Bd) < 1e-10
    assert not np.any(delayed_zoh(ss.A, ss.B, TS, 0.0)[2])


def test_delays_of_ten_ticks_or_a_tick_without_duty_change_cost_are_refused():
    ss = state_space(load_params("lego"), 0.531)
    with pytest.raises(ValueError, match="delay"):
        lqrd_delayed(ss.A, ss.B, Q, R, TS, 10 * TS)
    with pytest.raises(ValueError, match="duty_change_weight"):
        lqrd_delayed(ss.A, ss.B, Q, R, TS, 0.015, 0.0)


@pytest.mark.parametrize("ticks", [1, 2])
def test_whole_tick_boundary_is_continuous(ticks):
    """Just under n ticks (latency form, n past duties) and just over (n + 1 past duties, the oldest
    acting a hair): the same plant, so the same gain on x and on the duties both forms share."""
    ss = state_space(load_params("lego"), 0.531)
    eps = 1e-7
    K_lo, _, E_lo = lqrd_delayed(ss.A, ss.B, Q, R, TS, ticks * TS - eps, 0.1)
    K_hi, _, E_hi = lqrd_delayed(ss.A, ss.B, Q, R, TS, ticks * TS + eps, 0.1)
    assert K_lo.shape == (1, 4 + ticks) and K_hi.shape == (1, 5 + ticks)
    assert rel_err(K_hi[:, :4 + ticks], K_lo) < 1e-4
    assert abs(K_hi[0, -1]) < 1e-4 * np.max(np.abs(K_hi))
    assert np.max(np.abs(E_hi)) < 1 and np.max(np.abs(E_lo)) < 1


def test_two_tick_delay_design_against_its_plant():
    """delay 22 ms: x[k+1] = Ad x + Gamma0 u[k-2] + Gamma1 u[k-3] (two plain ZOH pieces), the law's
    closed loop over [x; u[k-1..k-3]] is the one dlqr reports."""
    ss = state_space(load_params("lego"), 0.531)
    A, B = np.asarray(ss.A), np.asarray(ss.B).reshape(4, 1)
    K, S, E = lqrd_delayed(A, B, Q, R, TS, 0.022, 0.1)
    tau = 0.002
    _, G0 = c2d_zoh(A, B, TS - tau)
    G1 = scipy.linalg.expm(A * (TS - tau)) @ c2d_zoh(A, B, tau)[1]
    Phi = scipy.linalg.expm(A * TS)
    M = np.zeros((7, 7))
    M[:4, :4] = Phi
    M[:4, 5:6] = G0          # u[k-2]
    M[:4, 6:7] = G1          # u[k-3]
    M[4, :] = -K[0]          # u[k-1] <- u[k]
    M[5, 4] = M[6, 5] = 1.0
    # (two eigenvalues sit at 0, a defective pair: their computed size is ~1e-8 either way)
    assert np.allclose(np.sort(np.abs(np.linalg.eigvals(M))), np.sort(np.abs(E)), atol=1e-6)
    Phi_z, G_z, _, _, _ = delayed_sampled_cost(A, B, Q, R, TS, 0.022, 0.1)
    assert rel_err(Phi_z - G_z @ K, M) < 1e-10


def test_duty_change_weight_lowers_the_duty_s_high_frequency_response():
    """A cost on u[k] - u[k-1] makes the law's response to a one-tick state kick smoother."""
    ss = state_space(load_params("lego"), 0.531)
    K0, _, _ = lqrd_delayed(ss.A, ss.B, Q, R, TS, 0.004, 0.0)
    K1, _, _ = lqrd_delayed(ss.A, ss.B, Q, R, TS, 0.004, 0.05)
    # the gain on the fast states (the rates) and on the lean falls a lot
    assert abs(K1[0, 0]) < 0.7 * abs(K0[0, 0]) and abs(K1[0, 2]) < 0.7 * abs(K0[0, 2])


def test_quantisation_noise_is_a_twelfth_of_the_step_squared():
    p = load_params("lego")
    qc = quantisation_covariance(p.sensors)
    step = np.pi / 180.0     # 1 deg and 1 deg/s (thesis 2.6)
    assert qc == pytest.approx(np.diag([step ** 2 / 12, step ** 2 / 12]), rel=1e-15)
    plain = DesignSettings.from_params(p, thesis=True)
    assert np.array_equal(plain.Rn, p.design.Rn)


def test_design_for_the_latency_a_ride_measured(tmp_path, capsys):
    """``ev3bike design lego --latency-log LOG``: the median of the log's steer_latency_us."""
    import io
    import glob
    import yaml
    from ev3bike.cli import main
    from ev3bike.onboard.main import main as ride
    status = ride(["--once", "--backend", "fake", "--obstacle-m", "none", "--time-limit", "4",
                   "--world", "steer_latency_s=0.006", "--log-dir", str(tmp_path / "logs")],
                  stdin=io.StringIO(), out=io.StringIO(), err=io.StringIO())
    assert status == 0
    log = glob.glob(str(tmp_path / "logs" / "*.csv"))[0]
    out = tmp_path / "g.yaml"
    assert main(["design", "lego", "--speed", "0.531", "--latency-log", log, "--out", str(out)]) == 0
    capsys.readouterr()
    doc = yaml.safe_load(out.read_text())
    # the fake backend logs the latency it applied to each duty: the world's 6 ms
    assert doc["provenance"]["latency_s"] == pytest.approx(0.006, abs=1e-6)
