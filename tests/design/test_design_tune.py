"""``benchmarks/design_tune.py``: its criterion is the envelope's figures, its start is the Riccati design.

The tuning itself takes minutes per speed (docs/design.md names the command and what it gave); these
check in seconds that the numbers it minimises are ``ev3bike.design.envelope``'s, computed on plants it
samples once, and that bad input is refused in one line before anything is written.
"""
import math

import numpy as np
import pytest

from ev3bike.design import envelope
from ev3bike.design.schedule import DesignSettings, design_at
from ev3bike.physics import load_params, state_space

from benchmark_modules import load

design_tune = load("design_tune")
V = 0.531


@pytest.fixture(scope="module")
def setup():
    p = load_params("lego")
    d0 = design_at(state_space(p, V), DesignSettings.from_params(p), V)
    W, Vn = envelope.simulated_bike_noise(p)
    return p, d0, W, Vn


def test_theta_zero_is_the_riccati_design_and_theta_scales_each_number(setup):
    _, d0, _, _ = setup
    same = design_tune.perturbed(d0, np.zeros(design_tune.N_THETA))
    for key in ("K", "K_u", "L"):
        np.testing.assert_array_equal(np.atleast_1d(getattr(same, key)), np.atleast_1d(getattr(d0, key)))
    np.testing.assert_allclose(np.sort(np.abs(same.closed_loop_eig)), np.sort(np.abs(d0.closed_loop_eig)), rtol=1e-9)
    theta = np.zeros(design_tune.N_THETA)
    theta[1], theta[4], theta[5 + 3] = 0.5, -0.25, 1.0      # K[1] x1.5, K_u x0.75, L[1, 1] x2
    d = design_tune.perturbed(d0, theta)
    assert d.K[0, 1] == pytest.approx(1.5 * d0.K[0, 1]) and d.K[0, 0] == d0.K[0, 0]
    assert d.K_u[0] == pytest.approx(0.75 * np.atleast_1d(d0.K_u)[0])
    assert d.L[1, 1] == pytest.approx(2 * d0.L[1, 1]) and d.L[1, 0] == d0.L[1, 0]
    assert d0.K[0, 1] != d.K[0, 1]            # the start design is left as it was


def test_the_criterion_is_the_envelopes_figures_on_plants_sampled_once(setup):
    """``Criterion`` scales the sampled plant by the gain instead of sampling it again: the same loops."""
    _, d0, W, Vn = setup
    theta = np.linspace(-0.2, 0.2, design_tune.N_THETA)
    d = design_tune.perturbed(d0, theta)
    crit = design_tune.Criterion(d0, 1.0, W, Vn, 0.16, 0.05)
    rhos, f2, f9 = crit.parts(d)
    assert rhos[0] == pytest.approx(envelope.max_abs_eig(d, 0.4, 0.002), rel=1e-10)
    assert rhos[1] == pytest.approx(envelope.max_abs_eig(d, 1.0, 0.009), rel=1e-10)
    assert rhos[2] == pytest.approx(envelope.saturated_window(d, 0.042, design_tune.WINDOW)[0], rel=1e-10)
    slow = envelope.noise_figures(d, W, Vn, latency_s=0.009)
    assert f9.sign_change_share == pytest.approx(slow.sign_change_share, rel=1e-9)
    assert f9.duty_rms == pytest.approx(slow.duty_rms, rel=1e-9)
    # J: the largest |eig| plus 5 x what the figures exceed
    over = (max(0, f2.sign_change_share - 0.16) + max(0, f9.sign_change_share - 0.16)
            + max(0, math.degrees(f2.lean_rms_rad) - 1.0) + max(0, f2.duty_rms - 0.05) + max(0, f9.duty_rms - 0.05))
    assert crit(d) == pytest.approx(max(rhos) + 5 * over, rel=1e-12)


def test_a_design_without_the_latency_is_refused_in_one_line_before_a_file_is_written(tmp_path, capsys):
    out = tmp_path / "tuned.yaml"
    assert design_tune.main(["--weights", "thesis", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "lqr_delay" in err and "\n" not in err and not out.exists()
