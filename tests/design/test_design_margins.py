"""Gain, phase and delay margins of the loop broken at the duty (``ev3bike.design.margins``).

Oracles:
- python-control 0.10's ``stability_margins`` (``returnall=True``) on the same loop's frequency
  response (an ``frd`` of ``Lz(e^{jwTs})`` on a dense grid; its state-space route finds the
  crossovers from the polynomial form, which is too ill-conditioned for this 10th-order loop);
- our frequency response against python-control's ``evalfr`` of the loop's state space;
- the gain margins against the closed loop's eigenvalues with the actuator gain scaled
  (``A - k B Cl``): stable exactly between ``gain_low`` and ``gain_high``;
- the delay margin against the loop with the extra delay modelled by the design's own
  augmentation: a latency ``tau`` in the plant only (the controller unchanged).
"""
import control
import numpy as np
import pytest

from ev3bike.design.delay import delayed_zoh
from ev3bike.design.margins import frequency_response, loop_state_space, margins
from ev3bike.design.schedule import DesignSettings, design_schedule, observer_loop
from ev3bike.physics import load_params, state_space


@pytest.fixture(scope="module", params=["thesis", "new", "current"])
def designs(request):
    p = load_params("lego")
    if request.param == "current":      # lqr_current: this tick's readings in the duty (u_c depends on x)
        return design_schedule(p, [0.3, 0.531, 0.65], settings=DesignSettings.from_params(p, current=True)).designs
    return design_schedule(p, [0.3, 0.531, 0.65], thesis=request.param == "thesis").designs


def test_frequency_response_is_python_control_s(designs):
    d = designs[1]
    ss = loop_state_space(d)
    sys = control.ss(*ss, d.sample_time_s)
    for f in (0.1, 1.0, 7.0, 30.0):
        w = 2 * np.pi * f
        assert frequency_response(ss, [w], d.sample_time_s)[0] == pytest.approx(
            complex(control.evalfr(sys, np.exp(1j * w * d.sample_time_s))), rel=1e-10)


def test_margins_match_python_control_stability_margins(designs):
    for d in designs:
        m = margins(d)
        ss = loop_state_space(d)
        om = np.geomspace(1e-3, np.pi / d.sample_time_s * (1 - 1e-9), 20000)
        frd = control.frd(frequency_response(ss, om, d.sample_time_s), om, dt=d.sample_time_s)
        gm, pm, _, wpc, wgc, _ = control.stability_margins(frd, returnall=True)
        gm = np.atleast_1d(gm)
        # the frd's grid starts above w = 0, where Lz is real too: a slow real mode crossing z = 1 (the
        # current-estimate law's high end at 0.3 m/s) is then a crossing the grid cannot see; its gain
        # comes from python-control's own value of the loop at z = 1 (w = 0), not from ours
        dc = complex(control.evalfr(control.ss(*ss, d.sample_time_s), 1.0))
        if dc.real < 0:
            gm = np.append(gm, 1.0 / abs(dc))
        ours = [g for g in (m.gain_low, m.gain_high) if g is not None]
        for g in ours:                                   # our two ends are among its crossings
            assert np.min(np.abs(gm - g) / g) < 1e-4
        assert len(m.crossovers) == len(np.atleast_1d(pm))
        for (w, p), w2, p2 in zip(sorted(m.crossovers), *zip(*sorted(zip(np.atleast_1d(wgc), np.atleast_1d(pm))))):
            assert w == pytest.approx(w2, rel=1e-4) and p == pytest.approx(p2, abs=0.05)


def test_gain_margins_bound_the_stable_actuator_gains(designs):
    for d in designs:
        m = margins(d)
        A, B, Cl, _ = loop_state_space(d)

        def rho(k):
            return np.max(np.abs(np.linalg.eigvals(A - k * B @ Cl)))
        assert rho(1.0) < 1
        assert rho(m.gain_low * 1.01) < 1 < rho(m.gain_low * 0.99)
        assert rho(m.gain_high * 0.99) < 1 < rho(m.gain_high * 1.01)


def test_delay_margin_is_where_an_extra_plant_latency_destabilises():
    """The thesis's design at 0.531 m/s: its delay margin (~21 ms) is over two ticks; check it with the
    plant's latency modelled exactly (ticks of pure delay plus a fraction, the augmentation of delay.py)."""
    p = load_params("lego")
    d = design_schedule(p, [0.531], thesis=True).designs[0]
    m = margins(d)
    assert 0.005 < m.delay_margin_s < 0.05
    ss = state_space(p, 0.531)
    Ts = d.sample_time_s
    law = (d.K, d.K_u, d.Ad, d.Bd, d.Bd_prev, d.L)

    def stable(extra):
        # whole ticks as a chain of held duties, the fraction as the latency of the last one
        n, frac = int(extra // Ts), extra % Ts
        Ad, G0, G1 = delayed_zoh(ss.A, ss.B, Ts, frac)
        # the plant sees the duty n ticks late: states [x, u_{k-1}, ..., u_{k-n-1}]
        N = 4 + n + 1
        Ap = np.zeros((N, N))
        Bp = np.zeros((N, 1))
        Ap[:4, :4] = Ad
        if n == 0:
            Bp[:4] = G0
            Ap[:4, 4:5] = G1
        else:
            Ap[:4, 4 + n - 1:4 + n] = G0
            Ap[:4, 4 + n:4 + n + 1] = G1
        Bp[4, 0] = 1.0
        for i in range(1, n + 1):
            Ap[4 + i, 4 + i - 1] = 1.0
        # controller states [xh]: xh+ = (Ad - L C - Bd K) xh + L C x ; u = -K xh (thesis: K_u = 0)
        K, Adh, Bdh, L, C = d.K, d.Ad, d.Bd, d.L, d.C
        M = np.zeros((N + 4, N + 4))
        M[:N, :N] = Ap
        M[:N, N:] = -Bp @ K
        M[N:, :4] = L @ C
        M[N:, N:] = Adh - L @ C - Bdh @ K
        return np.max(np.abs(np.linalg.eigvals(M))) < 1
    assert stable(0.0) and stable(0.95 * m.delay_margin_s)
    assert not stable(1.05 * m.delay_margin_s)
    assert law[1] == 0.0


def test_report_eigenvalues_are_the_observer_loop_s(designs):
    d = designs[0]
    m = margins(d)
    loop = observer_loop((d.Ad, d.Bd, d.Bd_prev), (d.K, d.K_u, d.Ad, d.Bd, d.Bd_prev, d.L), d.C, d.M)
    assert np.allclose(np.sort(np.abs(m.closed_loop_eig)), np.sort(np.abs(np.linalg.eigvals(loop))))
    assert m.max_abs_eig < 1


def test_margins_are_printed_and_in_the_gains_file_s_comments(tmp_path, capsys):
    from ev3bike.cli import main
    out = str(tmp_path / "g.yaml")
    assert main(["design", "lego", "--speeds", "0.3,0.531", "--out", out]) == 0
    printed = capsys.readouterr().out
    text = open(out).read()
    p = load_params("lego")
    s = design_schedule(p, [0.3, 0.531], settings=DesignSettings.from_params(p, current=True))   # the default law
    for m in s.margins:
        line = m.describe()
        assert line in printed
        assert "# " + line.split("m/s", 1)[1].strip() in text
