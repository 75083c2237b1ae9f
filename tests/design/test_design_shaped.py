"""The duty filter on the current estimate (``ev3bike/design/shaping.py``, ``lqr_shaped``).

That the filter with unit gain and no delay (``pole = zero = 0``, no command weight) is today's
``lqr_current`` design and loop exactly; that the shaped loop (``schedule.observer_loop`` with
``shaping``, what ``envelope.py``, the stability check and ``design_box.py`` use) is the law written
out one step; that ``envelope.noise_figures`` of it is its own long run; that state feedback keeps
the filter's zero (the Nyquist zero takes the duty's 50 Hz out whatever the gains); and that the
command's weight is what shapes (without it the optimum inverts the filter).
"""
import dataclasses

import numpy as np
import pytest

from ev3bike.design import envelope
from ev3bike.design.schedule import DesignSettings, design_at, observer_loop, shaping_of
from ev3bike.design.shaping import filter_coefficients, shaped_sampled_cost
from ev3bike.errors import ConfigError
from ev3bike.physics import load_params, state_space
from loop_noise import simulated_duty

V_MPS = 0.531


@pytest.fixture(scope="module")
def lego():
    p = load_params("lego")
    s = DesignSettings.from_params(p, current=True)
    return p, state_space(p, V_MPS), s


def test_the_identity_filter_is_todays_current_estimate_exactly(lego):
    _, ss, s = lego
    d0 = design_at(ss, s, V_MPS)
    d = design_at(ss, dataclasses.replace(s, duty_filter=(0.0, 0.0, 0.0)), V_MPS)
    assert s.kind == "lqr_current" and dataclasses.replace(s, duty_filter=(0.0, 0.0, 0.0)).kind == "lqr_shaped"
    assert d.duty_filter == (0.0, 0.0, 1.0)
    np.testing.assert_allclose(d.K, d0.K, rtol=1e-9)
    np.testing.assert_allclose(d.K_u, d0.K_u, rtol=1e-9)
    assert abs(d.K_f) < 1e-9 * np.abs(d0.K).max()
    np.testing.assert_array_equal(d.L, d0.L)
    np.testing.assert_array_equal(d.M, d0.M)
    for gain, latency in ((1.0, 0.042), (0.4, 0.002), (2.5, 0.009)):
        T0, h = envelope.loop(d0, gain, latency)
        T, _ = envelope.loop(d, gain, latency)
        # the filter's state is one more row and column: its eigenvalue is 0 (f+ = v, u = v) and the rest is today's
        np.testing.assert_allclose(T[:-1, :-1], T0, rtol=1e-9, atol=1e-12)
        assert np.allclose(T[:-1, -1], 0.0, atol=1e-9)
        assert envelope.max_abs_eig(d, gain, latency) == pytest.approx(envelope.max_abs_eig(d0, gain, latency),
                                                                        rel=1e-9)
    W, Vn = envelope.simulated_bike_noise(load_params("lego"))
    f0, f = envelope.noise_figures(d0, W, Vn), envelope.noise_figures(d, W, Vn)
    assert f.sign_change_share == pytest.approx(f0.sign_change_share, rel=1e-9)
    assert f.duty_rms == pytest.approx(f0.duty_rms, rel=1e-9)
    assert f.lean_rms_rad == pytest.approx(f0.lean_rms_rad, rel=1e-9)


def test_the_filter_has_unit_gain_at_dc_and_its_zero(lego):
    for pole, zero in ((0.0, -1.0), (0.3, -0.5), (0.6, 0.2)):
        a, cf, df = filter_coefficients(pole, zero)

        def H(z):
            return cf / (z - a) + df       # f = v / (z - pole), u = cf f + df v
        assert H(1.0) == pytest.approx(1.0, rel=1e-12)
        assert abs(H(zero)) < 1e-12
    with pytest.raises(ValueError, match="pole"):
        filter_coefficients(1.0, 0.0)
    _, ss, s = lego
    with pytest.raises(ConfigError, match="duty_filter"):
        dataclasses.replace(s, duty_filter=(0.2, -1.5, 1.0)).check()
    with pytest.raises(ConfigError, match="current estimate"):
        dataclasses.replace(s, current_estimate=False, duty_filter=(0.2, -1.0, 1.0)).check()


def _shaped(lego, filt=(0.3, -1.0, 1.0)):
    _, ss, s = lego
    return design_at(ss, dataclasses.replace(s, duty_filter=filt), V_MPS)


def test_the_shaped_loop_is_the_law_written_out_one_step(lego):
    d = _shaped(lego)
    pole, cf, df = d.duty_filter
    Ad, Bd, Bp = envelope.true_plant(d, gain=0.6, latency_s=0.005)
    T = observer_loop((Ad, Bd, Bp), (d.K, d.K_u, d.Ad, d.Bd, d.Bd_prev, d.L), d.C, d.M, shaping_of(d))
    rng = np.random.RandomState(7)
    x, xh, p, f = rng.normal(size=4), rng.normal(size=4), rng.normal(), rng.normal()
    # as the brick would: read, correct, command, filter, then predict with the duty the motor gets
    y = d.C @ x
    v = float(-(d.K @ (xh + d.M @ (y - d.C @ xh)))[0] - d.K_u[0] * p - d.K_f * f)
    u = cf * f + df * v
    want = np.concatenate([Ad @ x + Bd.ravel() * u + Bp.ravel() * p, [u],
                           d.Ad @ xh + d.Bd.ravel() * u + np.ravel(d.Bd_prev) * p + d.L @ (y - d.C @ xh),
                           [pole * f + v]])
    np.testing.assert_allclose(T @ np.concatenate([x, [p], xh, [f]]), want, rtol=1e-12, atol=1e-12)


def test_at_its_own_model_the_shaped_loop_has_the_separation_principles_eigenvalues(lego):
    d = _shaped(lego)
    got = np.sort_complex(np.linalg.eigvals(envelope.loop(d, 1.0, d.latency_s)[0]))
    want = np.sort_complex(np.r_[d.closed_loop_eig, d.estimator_eig])
    np.testing.assert_allclose(got, want, atol=1e-9)
    assert len(d.closed_loop_eig) == 6 and np.max(np.abs(want)) < 1.0


def test_the_noise_figures_are_the_shaped_loops_own_long_run(lego):
    p, _, _ = lego
    d = _shaped(lego)
    W, Vn = envelope.simulated_bike_noise(p)
    f = envelope.noise_figures(d, W, Vn, latency_s=0.002)
    u = simulated_duty(d, W, Vn, seed=3)
    assert np.sqrt(np.mean(u ** 2)) == pytest.approx(f.duty_rms, rel=0.05)
    assert np.mean(u[1:] * u[:-1] < 0) == pytest.approx(f.sign_change_share, abs=0.01)


def test_the_nyquist_zero_stays_in_the_duty_whatever_the_gains(lego):
    """From this tick's sensor noise to the duty the shaped law is a transfer function with the filter's
    zero: at z = -1 (50 Hz) nothing of the noise reaches the duty, for any K, K_u, K_f, L, M."""
    d = _shaped(lego, (0.2, -1.0, 2.0))
    Ad, Bd, Bp = envelope.true_plant(d, 1.0, 0.002)
    # the controller alone, from the sensor reading y to the duty u, the plant's states cut away: state
    # [p; xh; f], u = -df K M y + (rows of the loop over the controller's states)
    T = observer_loop((np.zeros((4, 4)), np.zeros(4), np.zeros(4)),
                      (d.K, d.K_u, d.Ad, d.Bd, d.Bd_prev, d.L), d.C, d.M, shaping_of(d))
    ctl = np.r_[4:T.shape[0]]
    Ac = T[np.ix_(ctl, ctl)]
    _, _, df = d.duty_filter
    v_v = -(d.K @ d.M)[0]
    Bc = np.zeros((len(ctl), 2))
    Bc[0] = df * v_v
    Bc[1:5] = d.L + np.outer(d.Bd.ravel(), df * v_v)
    Bc[-1] = v_v
    Cc, Dc = T[4, ctl], df * v_v

    def G(z):
        return Cc @ np.linalg.solve(z * np.eye(len(ctl)) - Ac, Bc) + Dc
    assert np.abs(G(-1.0)).max() < 1e-9 * np.abs(G(np.exp(0.3j))).max()
    d_unshaped = design_at(state_space(load_params("lego"), V_MPS), DesignSettings.from_params(
        load_params("lego"), current=True), V_MPS)
    assert np.abs(d_unshaped.K @ d_unshaped.M).max() > 0       # today's law does pass it


def test_without_the_commands_weight_the_optimum_inverts_the_filter(lego):
    """The cost on the filtered duty alone is met by v = H^-1 u*: the same loop as without the filter, the
    filter's zero one of its eigenvalues; the command's weight is what moves the design."""
    _, ss, s = lego
    d0 = design_at(ss, s, V_MPS)
    d = _shaped(lego, (0.3, -0.5, 0.0))
    np.testing.assert_allclose(np.sort(np.abs(d.closed_loop_eig))[1:], np.sort(np.abs(np.r_[d0.closed_loop_eig, -0.5]))[1:],
                               atol=1e-6)
    shaped = _shaped(lego, (0.3, -0.5, 1.0))
    assert abs(shaped.K_f) > 0 and not np.allclose(shaped.K, d.K, rtol=1e-3)
    Phi, Gamma, Qs, Rs, Ns = shaped_sampled_cost(ss.A, ss.B, s.Q, s.R, s.sample_time_s, s.latency_s,
                                                 s.duty_change_weight, 0.3, -0.5, 1.0)
    _, _, _, Rs0, _ = shaped_sampled_cost(ss.A, ss.B, s.Q, s.R, s.sample_time_s, s.latency_s,
                                          s.duty_change_weight, 0.3, -0.5, 0.0)
    assert Rs[0, 0] == pytest.approx(Rs0[0, 0] + 1.0, rel=1e-12) and Phi.shape == (6, 6) and Gamma.shape == (6, 1)
