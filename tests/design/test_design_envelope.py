"""The analytic envelope and noise figures (``ev3bike.design.envelope``) against independent computations.

- The noise figures against a long run of the brick's own law and predictor
  (``onboard.controller``, ``onboard.estimator``, reading a gains file the tool wrote)
  on the sampled plant, with Gaussian noise drawn by numpy: what the covariance
  says the duty, its change, its sign and the lean do, the run does.
- The actuator-gain band from eigenvalues against ``margins.py``'s phase crossovers
  (themselves checked against python-control's ``stability_margins``,
  ``test_design_margins.py``), and the delay the loop stands against its delay margin.
"""
import numpy as np
import pytest
import yaml

from ev3bike.design import envelope
from ev3bike.design.delay import delayed_zoh
from ev3bike.design.gainsfile import render_gains
from ev3bike.design.margins import margins
from ev3bike.design.schedule import DesignSettings, design_schedule
from ev3bike.onboard.controller import SteerController
from ev3bike.onboard.estimator import KalmanPredictor
from ev3bike.onboard.gains import parse_gains
from ev3bike.physics import load_params

V = 0.531


@pytest.fixture(scope="module")
def lego():
    return load_params("lego")


@pytest.fixture(scope="module", params=["default", "thesis"])
def schedule(request, lego):
    return design_schedule(lego, [V], settings=DesignSettings.from_params(lego, thesis=request.param == "thesis"))


def _ride(schedule, gain, latency_s, W, Vn, ticks, seed):
    """The brick's law and predictor on the sampled plant: duty (before rounding) and lean per tick."""
    d = schedule.designs[0]
    g = parse_gains(yaml.safe_load(render_gains(schedule, date="2000-01-01T00:00:00Z")), "t.yaml")
    ctl = SteerController(g.schedule, 1e9, 1.0, speed_mps=V)
    est = KalmanPredictor(g.schedule, g.output_matrix, speed_mps=V)
    Ad, Bd, Bp = delayed_zoh(d.A, np.asarray(d.B).reshape(-1, 1) * gain, d.sample_time_s, latency_s)
    Bd, h = Bd.ravel(), Bp.shape[1]
    rng = np.random.default_rng(seed)
    w = rng.multivariate_normal(np.zeros(2), W, ticks)
    v = rng.multivariate_normal(np.zeros(2), Vn, ticks)
    C = np.asarray(d.C)
    x, past = np.zeros(4), np.zeros(h)
    u_log, lean = np.empty(ticks), np.empty(ticks)
    for k in range(ticks):
        y = C @ x + v[k]
        u, pct, _ = ctl.command(est.x, 0.0, 0)
        est.update(pct * 0.01, float(y[0]), float(y[1]))
        u_log[k], lean[k] = u, x[0]
        x = Ad @ x + Bd * (pct * 0.01) + Bp @ past + d.Gd @ w[k]
        past = np.concatenate([[pct * 0.01], past[:-1]])
    return u_log[1000:], lean[1000:]


@pytest.mark.parametrize("gain,latency_s", [(1.0, 0.002), (0.6, 0.009)])
def test_noise_figures_are_what_the_brick_s_law_does_on_the_sampled_plant(lego, gain, latency_s):
    s = design_schedule(lego, [V])
    W, Vn = envelope.simulated_bike_noise(lego)
    f = envelope.noise_figures(s.designs[0], W, Vn, gain=gain, latency_s=latency_s)
    u, lean = _ride(s, gain, latency_s, W, Vn, 60000, seed=5)
    # the brick rounds the duty it applies to whole percent: a little extra noise the analysis leaves out
    assert np.sqrt(np.mean(u ** 2)) == pytest.approx(f.duty_rms, rel=0.05)
    assert np.sqrt(np.mean(np.diff(u) ** 2)) == pytest.approx(f.duty_change_rms, rel=0.06)
    assert np.mean(u[1:] * u[:-1] < 0) == pytest.approx(f.sign_change_share, abs=0.02)
    assert np.sqrt(np.mean(lean ** 2)) == pytest.approx(f.lean_rms_rad, rel=0.05)


def test_the_thesis_s_duty_changes_sign_far_more_often_than_the_default_s(lego):
    """The figure the design weights trade against (issue 10's 50 % against 8.5 % on the simulated bike)."""
    W, Vn = envelope.simulated_bike_noise(lego)
    share = {}
    for thesis in (True, False):
        s = design_schedule(lego, [V], settings=DesignSettings.from_params(lego, thesis=thesis))
        share[thesis] = envelope.noise_figures(s.designs[0], W, Vn).sign_change_share
    assert share[True] > 0.5 > 0.25 > share[False]


def test_gain_band_is_margins_phase_crossover_band(schedule):
    d = schedule.designs[0]
    m = margins(d)
    low, high = envelope.gain_band(d)
    assert low == pytest.approx(m.gain_low, rel=1e-4)
    assert high == pytest.approx(m.gain_high, rel=1e-4)
    assert envelope.max_abs_eig(d, 0.98 * low) > 1.0 > envelope.max_abs_eig(d, 1.02 * low)


def test_the_loop_stands_an_extra_delay_up_to_its_delay_margin(schedule):
    """An extra latency of the sampled plant is the frequency-domain delay margin's pure lag (to 3 %)."""
    d = schedule.designs[0]
    dm = margins(d).delay_margin_s
    assert envelope.max_abs_eig(d, 1.0, d.latency_s + 0.97 * dm) < 1.0
    assert envelope.max_abs_eig(d, 1.0, d.latency_s + 1.03 * dm) > 1.0
    # past a tick the plant's duty history is longer than the law's: padded, not refused
    assert envelope.loop(d, 1.0, d.latency_s + 0.025)[1] == 3


def test_an_unstable_loop_has_no_band_and_no_noise_figures(schedule, lego):
    d = schedule.designs[0]
    W, Vn = envelope.simulated_bike_noise(lego)
    assert envelope.max_abs_eig(d, 1.0, d.latency_s + 0.06) > 1.0
    assert envelope.gain_band(d, latency_s=d.latency_s + 0.06) is None
    assert envelope.noise_figures(d, W, Vn, latency_s=d.latency_s + 0.06) is None


def _kick(schedule, gain, latency_s, ticks, lean0_rad):
    """The brick's law and predictor (its duty clipped to [-1, 1]) on the sampled linear plant, no noise,
    from a lean of ``lean0_rad``: the true lean per tick."""
    d = schedule.designs[0]
    g = parse_gains(yaml.safe_load(render_gains(schedule, date="2000-01-01T00:00:00Z")), "t.yaml")
    ctl = SteerController(g.schedule, 1e9, 1.0, speed_mps=V)
    est = KalmanPredictor(g.schedule, g.output_matrix, speed_mps=V)
    Ad, Bd, Bp = delayed_zoh(d.A, np.asarray(d.B).reshape(-1, 1) * gain, d.sample_time_s, latency_s)
    Bd, h, C = Bd.ravel(), Bp.shape[1], np.asarray(d.C)
    x, past = np.array([lean0_rad, 0.0, 0.0, 0.0]), np.zeros(h)
    lean = np.empty(ticks)
    for k in range(ticks):
        y = C @ x
        u, pct, _ = ctl.command(est.x, 0.0, 0)
        est.update(pct * 0.01, float(y[0]), float(y[1]))
        lean[k] = x[0]
        x = Ad @ x + Bd * (pct * 0.01) + Bp @ past
        past = np.concatenate([[pct * 0.01], past[:-1]])
        if abs(x[0]) > 1.0:           # past any lean a bike survives: it has fallen
            return lean[:k + 1]
    return lean


def test_the_saturated_window_tells_which_loop_a_saturating_duty_holds_40_ms_late(schedule):
    """With 40 ms more latency both loops are unstable at the nominal gain; the thesis's has a window (a gain
    below 1 with a stable loop, rho 0.982 at 0.5), the default's has none (1.013 at best). Run as the brick
    runs it, the duty clipped at +-1 from a 1-deg lean: the thesis's oscillation saturates and stays bounded
    for 30 s (within 2.3 deg, as docs/design.md says), the default's grows until the bike falls."""
    d = schedule.designs[0]
    late = d.latency_s + 0.04
    rho, at = envelope.saturated_window(d, late)
    assert rho == min(envelope.max_abs_eig(d, g, late) for g in envelope.WINDOW_GAINS)
    assert envelope.max_abs_eig(d, at, late) == rho
    assert envelope.max_abs_eig(d, 1.0, late) > 1.0
    lean = _kick(schedule, 1.0, late, 3000, np.radians(1.0))
    if rho < 1.0:
        assert len(lean) == 3000 and np.max(np.abs(lean)) < np.radians(2.3)
    else:
        assert len(lean) < 3000
