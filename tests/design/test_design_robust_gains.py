"""``gains/robust.yaml``: the tuned design that stands the 0.04-s delay, written by ``ev3bike design lego --tune``.

The tool's search (:mod:`ev3bike.design.tune`) from nothing but lego.yaml's ``design.tuned_design``: SLSQP on the
current-estimate law's own numbers at every scheduled speed, from the riding speed outward, each entry from its
neighbour's, with the goals' loops, the sign share, the lean, the 42-ms transient and the 42-ms duty RMS bounded.
Here: the brick loads it as the ``lqr_current`` law it is, unforced; its loops are stable at every entry and
half-way (the brick's interpolation); everything in it but the searched numbers is what the tool computes now
(the start weights, the model, the whole-loop check); and (slow) every entry is what the tool's search gives
from the file's own neighbouring entry (the drift check, one sweep of the search: docs/design.md, "Tuning").
"""
import os
import shlex

import numpy as np
import pytest

from ev3bike.design import tune
from ev3bike.design.delay import delayed_zoh
from ev3bike.design.schedule import DesignSettings, design_at
from ev3bike.onboard.gains import load_gains
from ev3bike.physics import load_params, state_space

from benchmark_modules import load

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
ROBUST = os.path.join(REPO, "gains", "robust.yaml")
design_box = load("design_box")


def _command():
    for line in open(ROBUST):
        if line.startswith("# Regenerate with:"):
            return shlex.split(line.split(":", 1)[1].strip())
    raise AssertionError("gains/robust.yaml has no 'Regenerate with' line")


def test_the_brick_loads_it_unforced_as_the_current_estimate_law_the_tool_wrote():
    g = load_gains(ROBUST)
    assert g.controller["kind"] == "lqr_current" and g.provenance["forced"] is False and not g.warnings
    assert [e.speed_mps for e in g.schedule] == [0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.531, 0.6, 0.65]
    assert _command() == ["ev3bike", "design", "lego", "--tune", "--out", "gains/robust.yaml"]
    assert "FORCED" not in open(ROBUST).read()


def test_all_but_the_searched_numbers_is_what_the_tool_computes_now():
    """The provenance's weights and latency are lego.yaml's design.tuned_design; each entry's model (Ad, Bd, Bd_prev)
    is the Riccati design's at that speed; the whole loop on the bike at the brick's 2 ms is stable everywhere."""
    p = load_params("lego")
    s = DesignSettings.from_params(p, tuned=True)
    g = load_gains(ROBUST)
    prov = g.provenance
    np.testing.assert_array_equal(np.array(prov["Q"]), s.Q)
    np.testing.assert_array_equal(np.array(prov["Qn"]), s.Qn)
    np.testing.assert_array_equal(np.array(prov["Rn"]), s.Rn)
    assert (prov["latency_s"], prov["duty_change_weight"]) == (s.latency_s, s.duty_change_weight)
    assert prov["params_sha256"] == p.sha256
    designs = []
    for e in g.schedule:
        d0 = design_at(state_space(p, e.speed_mps), s, e.speed_mps)
        np.testing.assert_array_equal(np.array(e.Ad), d0.Ad)
        np.testing.assert_array_equal(np.array(e.Bd), d0.Bd.ravel())
        np.testing.assert_array_equal(np.array(e.Bd_prev), d0.Bd_prev.ravel())
        designs.append(tune.perturbed(d0, tune.thetas_of(d0, e)))

    def plant_at(v):
        ss = state_space(p, v)
        return delayed_zoh(ss.A, np.asarray(ss.B, dtype=float).reshape(-1, 1), 0.01, p.design.latency_s)
    checks = tune.whole_loop_checks(designs, plant_at)
    assert len(checks) == 9 + 17 and max(c.max_abs_eig for c in checks) < 1.0


def test_its_goal_loops_are_stable_at_every_entry_and_half_way():
    """The delay, the weak motor and the brick's latencies on the true plant with the brick's interpolated law:
    every largest |eig| below 1 (docs/design.md, "Tuning", has the figures)."""
    p = load_params("lego")
    loops = [(1.0, 0.042), (1.0, 0.032), (0.4, 0.002), (1.5, 0.002), (1.0, 0.0), (1.0, 0.009)]
    rows = design_box.schedule_loops(p, ROBUST, loops)
    assert len(rows) == 17
    worst = max(max(r) for _, _, r in rows)
    assert worst < 1.0, worst
    # without the hidden delay's bound a Riccati law is unstable at 42 ms at every speed (gains/delay.yaml's)
    riccati = design_box.schedule_loops(p, os.path.join(REPO, "gains", "delay.yaml"), [(1.0, 0.042)])
    assert min(r[0] for _, _, r in riccati) > 1.0


@pytest.mark.slow
def test_every_entry_is_what_the_tools_search_gives_from_the_file():
    """The drift check: each entry re-searched by the tool (``tune.retuned``: its inner neighbour's entry as
    written is the start and the half-way bound, the riding speed's from nothing) gives the file's K, K_u, L, M
    to 1e-6 (the last digits may move with the BLAS kernel). One sweep of the search: 1-3 min of CPU."""
    rows = tune.retuned(load_params("lego"), load_gains(ROBUST))
    assert [v for v, _ in rows][0] == 0.531 and len(rows) == 9
    worst = max(diff for _, diff in rows)
    assert worst < 1e-6, rows
