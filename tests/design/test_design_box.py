"""``benchmarks/design_box.py``: centred designs over a box of true delays and motor gains.

The search itself takes minutes (docs/design.md, "Session 7", names the commands and what they gave);
these check in seconds that the box is ``ev3bike.design.envelope``'s loop at each corner, that a design
centred on a delay of several ticks closes the loop it was designed for with the eigenvalues the
separation principle gives, that the tuning starts where it says, and that bad input is refused in
one line.
"""
import numpy as np
import pytest

from ev3bike.design import envelope, tune
from ev3bike.design.schedule import DesignSettings, design_at
from ev3bike.errors import UserError
from ev3bike.physics import load_params, state_space

from benchmark_modules import load

design_box = load("design_box")
design_search = load("design_search")
V = 0.531


@pytest.fixture(scope="module")
def lego():
    p = load_params("lego")
    return p, state_space(p, V), DesignSettings.from_params(p, current=True)


def test_loading_it_leaves_python_control_visible():
    """The benchmark it imports (design_search) is found through benchmarks/ on sys.path only
    while importing: left there, benchmarks/control.py would hide python-control from every later test."""
    import os
    import sys
    assert os.path.dirname(design_box.__file__) not in [os.path.abspath(p) for p in sys.path if p]
    import control
    assert hasattr(control, "dlqr")


def test_the_box_is_the_envelopes_loop_at_every_corner(lego):
    p, ss, base = lego
    d = design_at(ss, design_box.centred(base, 0.02), V)
    delays, gains = [0.0, 0.009, 0.042], [0.4, 1.0, 2.5]
    b = design_box.box(d, delays, gains)
    for i, t in enumerate(delays):
        for j, g in enumerate(gains):
            assert b[i, j] == pytest.approx(envelope.max_abs_eig(d, g, t), rel=1e-12)
    plants = {t: envelope.true_plant(d, 1.0, t) for t in delays}
    np.testing.assert_allclose(design_box.box(d, delays, gains, plants), b, rtol=1e-12)
    assert b.max() > 1.0 > b.min()          # neither all stable nor all unstable: the box has corners to name


@pytest.mark.parametrize("design_latency_s", [0.002, 0.03])
def test_a_centred_design_on_its_own_delay_has_the_separation_principles_eigenvalues(lego, design_latency_s):
    """At the true delay it was designed for (three whole ticks for 30 ms) and the model's gain, the loop
    of the plant, the current estimate and the law is block-triangular in (state, estimation error): its
    eigenvalues are the state feedback's on [x; past duties] and the predictor's ``Ad - L C``."""
    _, ss, base = lego
    d = design_at(ss, design_box.centred(base, design_latency_s), V)
    assert np.atleast_1d(d.K_u).size == int(design_latency_s / 0.01 + 1e-9) + 1
    got = np.sort_complex(np.linalg.eigvals(envelope.loop(d, 1.0, design_latency_s)[0]))
    want = np.sort_complex(np.r_[d.closed_loop_eig, d.estimator_eig])
    _same_spectrum(got, want)
    assert np.max(np.abs(want)) < 1.0


def _same_spectrum(a, b):
    """Equal eigenvalues: the non-zero ones to 1e-9; the zeros (the shift register of past duties, a
    Jordan block whose computed eigenvalues scatter by eps^(1/k)) counted and within 1e-4."""
    a, b = np.sort_complex(a), np.sort_complex(b)
    small_a, small_b = np.abs(a) < 1e-3, np.abs(b) < 1e-3
    assert small_a.sum() == small_b.sum() and np.all(np.abs(a[small_a]) < 1e-4)
    np.testing.assert_allclose(a[~small_a], b[~small_b], atol=1e-9)


def test_the_generalised_perturbation_keeps_the_design_at_zero_and_scales_m(lego):
    """``tune.perturbed`` with several past duties and the current estimate's ``M``."""
    _, ss, base = lego
    d0 = design_at(ss, design_box.centred(base, 0.025), V)
    n = tune.n_theta(d0)
    assert n == 4 + 3 + 8 + 8
    same = tune.perturbed(d0, np.zeros(n))
    _same_spectrum(same.closed_loop_eig, d0.closed_loop_eig)
    theta = np.zeros(n)
    theta[5], theta[4 + 3 + 8 + 3] = 0.5, -0.5          # K_u[1] x1.5, M[1, 1] x0.5
    d = tune.perturbed(d0, theta)
    assert d.K_u[1] == pytest.approx(1.5 * d0.K_u[1]) and d.K_u[0] == d0.K_u[0]
    assert d.M[1, 1] == pytest.approx(0.5 * d0.M[1, 1]) and d.M[1, 0] == d0.M[1, 0]
    # and the loop the envelope closes with it is another (the M reaches the duty)
    spectrum = [np.sort_complex(np.linalg.eigvals(envelope.loop(x)[0])) for x in (d, d0)]
    assert np.max(np.abs(spectrum[0] - spectrum[1])) > 1e-3


def test_the_riccati_search_starts_at_the_centred_design(lego):
    _, ss, base = lego
    s = design_box.riccati_settings(base, design_box.riccati_start(base, 0.012))
    for key in ("Q", "R", "Qn", "Rn"):
        np.testing.assert_allclose(getattr(s, key), getattr(base, key), rtol=1e-12, err_msg=key)
    assert s.duty_change_weight == pytest.approx(base.duty_change_weight, rel=1e-12)
    assert s.latency_s == 0.012 and s.current_estimate
    # the criterion is the largest |eig| over the loops when the chatter and lean are within bounds
    p = load_params("lego")
    crit = design_box.LoopsCriterion(p, V, [(1.0, 0.042), (0.4, 0.002)], sign_max=1.0, lean_cap=10.0)
    d = design_at(ss, s, V)
    crit.sample(d)
    assert crit(d) == pytest.approx(max(envelope.max_abs_eig(d, 1.0, 0.042), envelope.max_abs_eig(d, 0.4, 0.002)),
                                    rel=1e-12)


def test_a_design_latency_out_of_range_is_refused_in_one_line(capsys):
    assert design_box.main(["--design-latency-ms", "2,50"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "50 ms" in err[0]


@pytest.mark.parametrize("argv, words", [
    (["--design-latency-ms", "20,x"], "--design-latency-ms"),
    (["--tune", "--loops", "1@42,0.4"], "--loops"),
])
def test_malformed_lists_are_refused_by_the_parser_naming_the_option(argv, words, capsys):
    with pytest.raises(SystemExit) as exc:
        design_box.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert words in err[-1] and "error" in err[-1]


def test_weights_given_as_a_string_are_the_searchs_settings_on_the_chosen_law():
    p = load_params("lego")
    w = "5390,25.65,0.1016,1.003;1.168;1.176e-07,2.099e-08;0.9986"
    s = design_box.settings_for("current", p, w)
    want = design_search.settings_of(design_search.parse_weights(w), DesignSettings.from_params(p))
    for key in ("Q", "R", "Qn", "Rn"):
        np.testing.assert_allclose(getattr(s, key), getattr(want, key), rtol=1e-12, err_msg=key)
    assert s.current_estimate and not design_box.settings_for("delay", p, w).current_estimate
    with pytest.raises(UserError) as err:
        design_box.settings_for("current", p, "thesis")
    assert "--weights" in str(err.value)


def test_out_writes_the_schedule_it_tuned_as_a_gains_file_the_brick_loads(tmp_path, capsys):
    """``--out`` with no rounds: every entry is the centred design (theta 0 above ``--below``), written by the
    design tool's writer; the brick's loader reads it back as ``lqr_current`` with those numbers."""
    from ev3bike.onboard.gains import load_gains
    out = str(tmp_path / "box.yaml")
    assert design_box.main(["--tune", "--free", "law", "--design-latency-ms", "9", "--rounds", "0",
                            "--below", "0.5", "--out", out]) == 0
    p = load_params("lego")
    g = load_gains(out)
    assert g.controller["kind"] == "lqr_current"
    entry = [e for e in g.schedule if abs(e.speed_mps - V) < 1e-9][0]
    d = design_at(state_space(p, V), design_box.centred(DesignSettings.from_params(p, current=True), 0.009), V)
    np.testing.assert_allclose(entry.K, d.K[0], rtol=1e-12)
    np.testing.assert_allclose(entry.M, d.M, rtol=1e-12)
    assert "wrote " + out in capsys.readouterr().out


def test_check_is_the_envelopes_loop_of_the_files_law_at_its_entries_and_half_way(tmp_path, capsys):
    """``--check FILE``: at an entry the file's numbers are the design's, so its loops are ``envelope``'s of
    the design; half-way they are the brick's interpolated numbers, which ``LoopsCriterion.beside`` (the
    ``--chain`` bound) mixes the same way."""
    out = str(tmp_path / "box.yaml")
    assert design_box.main(["--tune", "--free", "law", "--design-latency-ms", "9", "--rounds", "0",
                            "--below", "0.5", "--out", out]) == 0
    p = load_params("lego")
    loops = [(1.0, 0.042), (0.4, 0.002)]
    rows = {(round(v, 6), kind): rhos for v, kind, rhos in design_box.schedule_loops(p, out, loops)}
    s = design_box.centred(DesignSettings.from_params(p, current=True), 0.009)
    d = design_at(state_space(p, V), s, V)
    for (g, t), got in zip(loops, rows[(V, "entry")]):
        assert got == pytest.approx(envelope.max_abs_eig(d, g, t), rel=1e-9)
    d6 = design_at(state_space(p, 0.6), s, 0.6)
    crit = design_box.LoopsCriterion(p, 0.6, loops, sign_max=1.0)
    crit.sample(d6)
    crit.beside(d)
    half = [float(m[0]) for m in crit.moduli(d6)][len(loops):]
    np.testing.assert_allclose(half, rows[(round(0.5 * (V + 0.6), 6), "between")], rtol=1e-9)
    assert design_box.main(["--check", out, "--loops", "1@42"]) == 0
    assert "between" in capsys.readouterr().out


def test_the_epigraph_round_ends_no_worse_than_it_starts(lego):
    """``--method slsqp``: a few SLSQP iterations on the law's numbers from the centred design never return a
    point with a larger criterion (the round keeps its start when SLSQP ends worse)."""
    p, ss, base = lego
    d0 = design_at(ss, design_box.centred(base, 0.009), V)
    crit = design_box.LoopsCriterion(p, V, [(1.0, 0.042), (0.4, 0.002), (1.0, 0.0)], sign_max=0.12)
    crit.sample(d0)

    def make(x):
        return tune.perturbed(d0, x)
    x0 = np.zeros(tune.n_theta(d0))
    x = design_box.epigraph_round(crit, make, x0, 15)
    assert crit(make(x)) <= crit(make(x0)) and x.shape == x0.shape


@pytest.mark.parametrize("text", ["0.3,-1", "1.0,-1,1", "0.2,-1.5,1", "0.2,-1,-1", "a,b,c"])
def test_a_bad_duty_filter_is_refused_by_the_parser(text, capsys):
    with pytest.raises(SystemExit) as exc:
        design_box.main(["--filter", text])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "--filter" in err[-1]


def test_the_filter_needs_the_current_estimate(capsys):
    assert design_box.main(["--law", "delay", "--filter", "0,-1,1", "--speeds", "0.531"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--filter" in err[0]


def test_the_transient_energy_is_the_loops_own_response_to_a_lean(lego):
    """``--transient``: ``sqrt(sum u^2 Ts)`` from the discrete Lyapunov equation against the loop stepped from a
    1-deg lean (estimate 0) until it has died out; infinite when that loop is unstable."""
    p, ss, base = lego
    d = design_at(ss, design_box.centred(base, 0.009), V)
    crit = design_box.LoopsCriterion(p, V, [(1.0, 0.032)], sign_max=1.0)
    crit.transient = (0.002, 1.0)
    crit.sample(d)
    T, _ = envelope.loop(d, 1.0, 0.002)
    z = np.zeros(T.shape[0])
    z[0] = np.radians(1.0)
    total = 0.0
    for _ in range(5000):
        total += (T[4] @ z) ** 2
        z = T @ z
    assert crit.transient_energy(d) == pytest.approx(np.sqrt(total * 0.01), rel=1e-9)
    crit.transient = (0.042, 1.0)
    crit.sample(d)
    assert envelope.max_abs_eig(d, 1.0, 0.042) > 1.0 and crit.transient_energy(d) == float("inf")


@pytest.mark.parametrize("text", ["42", "42:0", "x:1", "200:1"])
def test_a_bad_transient_is_refused_by_the_parser(text, capsys):
    with pytest.raises(SystemExit) as exc:
        design_box.main(["--tune", "--transient", text])
    assert exc.value.code == 2
    assert "--transient" in capsys.readouterr().err.strip().splitlines()[-1]


def test_thetas_are_read_per_speed_and_a_bad_line_is_named(tmp_path):
    good = tmp_path / "t.txt"
    good.write_text("0.531 0.1 -0.2\n\n0.6 0 1.5\n")
    got = design_box.read_thetas(str(good))
    assert sorted(got) == [0.531, 0.6] and list(got[0.6]) == [0.0, 1.5]
    bad = tmp_path / "bad.txt"
    bad.write_text("0.531 0.1\n0.6 x\n")
    with pytest.raises(UserError) as err:
        design_box.read_thetas(str(bad))
    assert "line 2" in str(err.value) and "\n" not in str(err.value)


def test_the_long_delay_duty_rms_is_the_envelopes_noise_figure_there(lego):
    """``--duty-rms-at``: the duty's RMS under the simulated bike's noise in the loop at that delay is
    ``envelope.noise_figures``' there (infinite where that loop is unstable)."""
    p, ss, base = lego
    d = design_at(ss, design_box.centred(base, 0.009), V)
    crit = design_box.LoopsCriterion(p, V, [(1.0, 0.0)], sign_max=1.0)
    crit.long_duty = (0.02, 0.1)
    crit.sample(d)
    W, Vn = envelope.simulated_bike_noise(p)
    want = envelope.noise_figures(d, W, Vn, latency_s=0.02).duty_rms
    assert crit.long_duty_rms(d) == pytest.approx(want, rel=1e-9) and want > 0
    crit.long_duty = (0.042, 0.1)
    crit.sample(d)
    assert crit.long_duty_rms(d) == float("inf")
    with pytest.raises(SystemExit):
        design_box.main(["--tune", "--duty-rms-at", "42"])
