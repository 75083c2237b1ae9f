"""The control law a gains file chooses (``controller.kind``): the loader, the brick's arithmetic.

The ``lqr_delay`` gains here are the design tool's own (``ev3bike design`` with a
4 ms latency and a duty-change weight, at 0.531 and 0.6 m/s); the brick's
controller and predictor are checked against the design's equations written
in numpy (``ev3bike.design.delay``: ``u = -K x - K_u u_prev``,
``x+ = Ad x + Bd u + Bd_prev u_prev + L (y - C x)``).
"""
import io

import numpy as np
import pytest
import yaml

from ev3bike.design.gainsfile import render_gains
from ev3bike.design.schedule import DesignSettings, design_schedule
from ev3bike.errors import ConfigError
from ev3bike.onboard.controller import SteerController
from ev3bike.onboard.estimator import KalmanPredictor
from ev3bike.onboard.gains import load_gains, parse_gains
from ev3bike.onboard.laws import LAWS, kind_of, law, law_of, lqr, lqr_current, lqr_delay
from ev3bike.onboard.main import main
from ev3bike.physics import load_params
from onboard_helpers import by_latency_document, sheet_document


@pytest.fixture(scope="module", params=[0.004, 0.022], ids=["latency-4ms", "delay-22ms"])
def delay_doc(request):
    """Within the tick (one past duty) and over two ticks (three past duties)."""
    p = load_params("lego")
    settings = DesignSettings.from_params(p, latency_s=request.param)
    settings.duty_change_weight = 0.05
    s = design_schedule(p, [0.531, 0.6], settings=settings)
    return yaml.safe_load(render_gains(s, date="2000-01-01T00:00:00Z"))


def test_the_writer_names_the_law_and_the_loader_reads_its_keys(delay_doc):
    assert delay_doc["controller"] == {"kind": "lqr_delay"}
    g = parse_gains(delay_doc, "t.yaml")
    assert g.controller == {"kind": "lqr_delay"}
    e = g.schedule[0]
    assert e.K_u == delay_doc["schedule"][0]["K_u"]
    h = 1 if not isinstance(e.K_u, list) else len(e.K_u)
    assert h == (1 if delay_doc["provenance"]["latency_s"] < 0.01 else 3)
    assert (len(e.Bd_prev) == 4) if h == 1 else (len(e.Bd_prev) == h and len(e.Bd_prev[0]) == 4)


def test_a_file_without_controller_is_the_thesis_law(gains_doc):
    g = parse_gains(gains_doc, "t.yaml")
    assert g.controller == {"kind": "lqr"} and not hasattr(g.schedule[0], "K_u")


def test_lqr_delay_without_its_keys_is_refused_naming_the_key(delay_doc):
    doc = yaml.safe_load(yaml.safe_dump(delay_doc))
    del doc["schedule"][1]["Bd_prev"]
    with pytest.raises(ConfigError, match=r"schedule\[1\]\.Bd_prev"):
        parse_gains(doc, "t.yaml")


def test_an_unstable_previous_duty_gain_is_refused(delay_doc):
    """The loader's Schur-Cohn check runs on the 5x5 loop over [x; u_prev]."""
    doc = yaml.safe_load(yaml.safe_dump(delay_doc))
    ku = doc["schedule"][0]["K_u"]        # u = ... - 3 u_prev: the duty oscillates with growing size
    doc["schedule"][0]["K_u"] = 3.0 if not isinstance(ku, list) else [3.0] + ku[1:]
    with pytest.raises(ConfigError, match=r"schedule\[0\]\.K: .*K_u"):
        parse_gains(doc, "t.yaml")


def test_unknown_kind_is_refused_in_one_line_before_any_motor_moves(tmp_path, delay_doc):
    doc = yaml.safe_load(yaml.safe_dump(delay_doc))
    doc["controller"]["kind"] = "pid"
    path = tmp_path / "pid.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match="controller.kind"):
        load_gains(str(path))
    opened = []

    def factory(args, backend):
        opened.append(backend)
        raise AssertionError("hardware opened")

    out, err = io.StringIO(), io.StringIO()
    status = main(["--once", "--backend", "fake", "--gains", str(path)], hardware_factory=factory,
                  stdin=io.StringIO(), out=out, err=err)
    assert status != 0 and opened == []
    lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
    assert len(lines) == 1 and "controller.kind" in lines[0] and "'pid'" in lines[0] and "lqr_delay" in lines[0]


def test_brick_law_and_predictor_follow_the_design_equations(delay_doc):
    g = parse_gains(delay_doc, "t.yaml")
    v = 0.56                                   # between the two entries: interpolated
    ctl = SteerController(g.schedule, 200, 1.0, speed_mps=v)
    est = KalmanPredictor(g.schedule, g.output_matrix, speed_mps=v)
    w = (v - 0.531) / (0.6 - 0.531)
    a, b = g.schedule

    def at(name):
        return (1 - w) * np.array(getattr(a, name), dtype=float) + w * np.array(getattr(b, name), dtype=float)

    K, Ku, Ad, Bd, Bp, L = at("K"), np.atleast_1d(at("K_u")), at("Ad"), at("Bd"), at("Bd_prev"), at("L")
    Bp = Bp.reshape(-1, 4).T                 # 4 x h, the column of u[k-1] first
    C = np.array(g.output_matrix)
    rng = np.random.default_rng(4)
    past = np.zeros(len(Ku))                 # u[k-1], u[k-2], ... as applied
    for k in range(300):
        u, pct, cut = ctl.command(est.x, 0.0, 10)
        u_np = float(np.clip(-K @ np.array(est.x) - Ku @ past, -1, 1))
        assert u == pytest.approx(u_np, rel=1e-12, abs=1e-15) and not cut
        assert pct == (int(np.floor(100 * u_np + 0.5)) if u_np >= 0 else -int(np.floor(0.5 - 100 * u_np)))
        applied = pct * 0.01
        y = np.array([rng.normal(0, 0.01), rng.normal(0, 0.1)])
        expect = Ad @ np.array(est.x) + Bd * applied + Bp @ past + L @ (y - C @ np.array(est.x))
        got = est.update(applied, float(y[0]), float(y[1]))
        assert got == pytest.approx(list(expect), rel=1e-11, abs=1e-14)
        past = np.concatenate([[applied], past[:-1]])
    assert np.max(np.abs(est.x)) > 1e-4


def test_the_current_law_commands_from_this_ticks_readings_as_the_design_says(current_doc):
    """lqr_current: u = -K (x + M (y - C x)) - K_u u_prev with this tick's y, K, K_u, M interpolated in speed
    (the design's equations in numpy, ev3bike.design.schedule: M = P C' (C P C' + Rn)^-1); the predictor is
    lqr_delay's, fed the same readings after the command."""
    g = parse_gains(current_doc, "t.yaml")
    assert g.schedule.kind == "lqr_current" and law_of(g.schedule) is lqr_current
    v = 0.56
    ctl = SteerController(g.schedule, 200, 1.0, speed_mps=v, output_matrix=g.output_matrix)
    est = KalmanPredictor(g.schedule, g.output_matrix, speed_mps=v)
    assert ctl.command.__func__ is lqr_current.command and est.update.__func__ is lqr_delay.update
    w = (v - 0.531) / (0.6 - 0.531)
    a, b = g.schedule

    def at(name):
        return (1 - w) * np.array(getattr(a, name), dtype=float) + w * np.array(getattr(b, name), dtype=float)

    K, Ku, M, C = at("K"), float(at("K_u")), at("M"), np.array(g.output_matrix)
    rng = np.random.default_rng(7)
    prev = 0.0
    for k in range(200):
        y = np.array([rng.normal(0, 0.01), rng.normal(0, 0.1)])
        x = np.array(est.x)
        u, pct, cut = ctl.command(est.x, 0.0, 10, float(y[0]), float(y[1]))
        u_np = float(np.clip(-K @ (x + M @ (y - C @ x)) - Ku * prev, -1, 1))
        assert u == pytest.approx(u_np, rel=1e-11, abs=1e-14) and not cut
        prev = pct * 0.01
        est.update(prev, float(y[0]), float(y[1]))
    assert np.max(np.abs(est.x)) > 1e-4
    # without the readings (a caller that gives none) the command is not lqr_delay's: the correction is there
    ctl2 = SteerController(g.schedule, 200, 1.0, speed_mps=v, output_matrix=g.output_matrix)
    x = [0.01, 0.02, 0.0, 0.0]
    assert ctl2.command(x, 0.0, 0)[0] != pytest.approx(float(np.clip(-K @ np.array(x), -1, 1)))


def test_the_current_law_needs_the_output_matrix(current_doc):
    g = parse_gains(current_doc, "t.yaml")
    with pytest.raises(ValueError, match="output_matrix"):
        SteerController(g.schedule, 200, 1.0, speed_mps=0.531)


def test_thesis_law_keeps_its_own_tick(gains_doc):
    """A thesis gains file runs its law's own command and update (no previous-duty arithmetic)."""
    g = parse_gains(gains_doc, "t.yaml")
    assert g.schedule.kind == "lqr"
    ctl = SteerController(g.schedule, 200, 1.0)
    est = KalmanPredictor(g.schedule, g.output_matrix)
    assert ctl.command.__func__ is lqr.command and est.update.__func__ is lqr.update
    assert ctl.command.__self__ is ctl and est.update.__self__ is est


def test_the_delay_law_takes_the_path_for_its_number_of_past_duties(delay_doc):
    """One past duty (a latency within the tick): the short path; several: the history path."""
    g = parse_gains(delay_doc, "t.yaml")
    assert g.schedule.kind == "lqr_delay" and law_of(g.schedule) is law("lqr_delay") is lqr_delay
    ctl = SteerController(g.schedule, 200, 1.0)
    est = KalmanPredictor(g.schedule, g.output_matrix)
    one = not isinstance(g.schedule[0].K_u, list)
    assert ctl.command.__func__ is (lqr_delay.command if one else lqr_delay.command_history)
    assert est.update.__func__ is (lqr_delay.update if one else lqr_delay.update_history)
    # a hand-built list of entries (no kind named) is taken by the keys its entries carry
    assert law_of(list(g.schedule)) is lqr_delay
    assert SteerController(list(g.schedule), 200, 1.0).command.__func__ is ctl.command.__func__


#: what every law module holds (ev3bike/onboard/laws/__init__.py's docstring)
PROTOCOL = ("KEYS", "past_duties", "controller_loop", "command_at", "command", "predictor_at", "update")


@pytest.fixture(scope="module")
def current_doc():
    """``ev3bike design --current-estimate``'s law (lqr_current) at 0.531 and 0.6 m/s."""
    p = load_params("lego")
    s = design_schedule(p, [0.531, 0.6], settings=DesignSettings.from_params(p, current=True))
    return yaml.safe_load(render_gains(s, date="2000-01-01T00:00:00Z"))


@pytest.fixture(scope="module")
def by_latency_doc(current_doc):
    """``lqr_current_by_latency``: current_doc's design as the 2-ms sheet and the same design at 9 ms."""
    return by_latency_document({0.002: current_doc, 0.009: sheet_document(0.009, [0.531, 0.6])})


@pytest.fixture
def law_documents(gains_doc, delay_doc, current_doc, by_latency_doc):
    """A gains document of each registered law, by the ``controller.kind`` it names (the thesis's file
    names none: the thesis's law)."""
    docs = {}
    for doc in (gains_doc, delay_doc, current_doc, by_latency_doc):
        docs[(doc.get("controller") or {"kind": "lqr"})["kind"]] = doc
    return docs


@pytest.mark.parametrize("kind", sorted(LAWS))
def test_every_registered_law_holds_the_whole_law(kind, law_documents):
    """Each entry of LAWS is a module with all the pieces the loader, controller and estimator take
    from it, and its loop over its own state has the size its past duties say."""
    module = law(kind)
    missing = [name for name in PROTOCOL if not hasattr(module, name)]
    assert not missing, "%s lacks %s" % (kind, ", ".join(missing))
    assert kind in law_documents, "no gains document of the law %r: add one to the law_documents fixture" % kind
    g = parse_gains(law_documents[kind], "t.yaml")
    assert g.schedule.kind == kind and [name for name, _ in module.KEYS] == [
        name for name in vars(g.schedule[0]) if name in dict(module.KEYS)]
    for entry in g.schedule:
        what, loop = module.controller_loop(entry)
        n = 4 + module.past_duties(entry)
        assert isinstance(what, str) and len(loop) == n and all(len(row) == n for row in loop)


def test_a_hand_built_schedule_is_the_law_whose_keys_its_entries_carry(gains_doc, delay_doc, monkeypatch):
    """Without a kind named (a plain list of entries): the law with the most of the entries' keys, the
    thesis's among laws with as many (a registered law without keys of its own does not take over)."""
    import types
    monkeypatch.setitem(LAWS, "zz_keyless", types.ModuleType("zz_keyless"))
    LAWS["zz_keyless"].KEYS = ()
    assert kind_of(list(parse_gains(gains_doc, "t.yaml").schedule)) == "lqr"
    assert kind_of(list(parse_gains(delay_doc, "t.yaml").schedule)) == "lqr_delay"
    assert kind_of(parse_gains(gains_doc, "t.yaml").schedule) == "lqr"      # the loader's names it


#: duty fractions at and around the rounding's edges (100 u = n + 0.5), beyond the clip, and 0
EDGES = (0.0, 0.005, -0.005, 0.015, -0.015, 0.125, -0.125, 0.004999, -0.004999, 0.335, -0.335,
         0.995, -0.995, 1.0, -1.0, 1.7, -1.7, 0.2963, -0.6049)


def _half_away(u):
    """The reference: ``round(100 u)`` half away from zero by decimal arithmetic on the float's exact
    value of ``100 u`` (not the brick's int() trick)."""
    from decimal import ROUND_HALF_UP, Decimal
    return int(Decimal(100.0 * max(-1.0, min(1.0, u))).quantize(Decimal(1), rounding=ROUND_HALF_UP))


@pytest.mark.parametrize("kind", sorted(LAWS))
@pytest.mark.parametrize("compensation", [None, {"deadzone": 0.05, "friction_duty": 0.02}], ids=["plain", "compensated"])
def test_every_law_rounds_its_duty_as_duty_pct_does(kind, compensation, law_documents):
    """The laws inline the duty's rounding (a call fewer per tick); ``controller.duty_pct`` is the one
    the code off the tick (the lab's law_duties) calls. On the estimate 0 the command is the excitation
    alone, so each edge value is rounded as it is: both agree with decimal half-away rounding."""
    from ev3bike.onboard.controller import compensates, duty_pct
    g = parse_gains(law_documents[kind], "t.yaml")
    ctl = SteerController(g.schedule, 200, 1.0, speed_mps=g.schedule[0].speed_mps, compensation=compensation,
                          output_matrix=g.output_matrix)
    assert ctl.compensated == compensates(compensation) == (compensation is not None)
    for e in EDGES:
        ctl.reset()
        u, pct, cut = ctl.command([0.0, 0.0, 0.0, 0.0], e, 0)
        assert duty_pct(u) == _half_away(u) and not cut, e
        if compensation is None:
            assert pct == duty_pct(u), e
        else:       # the law's duty, then the dead zone in its direction (the rate is 0: no friction term)
            m = duty_pct(u) * 0.01
            want = m + (0.05 if m > 0 else (-0.05 if m < 0 else 0.0))
            assert ctl.u_model == m and pct == duty_pct(max(-1.0, min(1.0, want))), e
