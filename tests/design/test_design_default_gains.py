"""``gains/default.yaml``: the latency-scheduled design written by ``ev3bike design lego --tune``, the default.

Two sheets (lego.yaml's ``design.tuned_design.sheets``), blended by the brick on its measured steer latency: at 2 ms
the tuned law that stands the 0.04-s delay, the tool's search (:mod:`ev3bike.design.tune`) from nothing but
lego.yaml's ``design.tuned_design``: SLSQP on the current-estimate law's own numbers at every scheduled speed, from
the riding speed outward, each entry from its neighbour's, with the goals' loops, the sign share, the lean, the
42-ms transient and the 42-ms duty RMS bounded; at 9 ms the Riccati current-estimate design made for 2 ms (the
default before session 10). Here: the brick loads it as the ``lqr_current_by_latency`` law it is, unforced; the goal
loops (at the brick's measured 2 ms) are stable at every entry and half-way; everything in it but the searched numbers
is what the tool computes now (the start weights, the models, the Riccati sheet, the check at every measured latency
0-9.5 ms); its text, comments included, is what the tool's writer makes of those numbers; and (slow) every tuned
entry is what the tool's search gives from the file's own neighbouring entry (the drift check, one sweep of the
search: docs/design.md, "Tuning").
"""
import os
import shlex

import numpy as np
import pytest

from ev3bike.design import tune
from ev3bike.design.gainsfile import render_gains
from ev3bike.design.schedule import DesignSettings, design_at
from ev3bike.onboard.gains import load_gains
from ev3bike.physics import load_params, state_space

from benchmark_modules import load

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DEFAULT = os.path.join(REPO, "gains", "default.yaml")    # the tuned file is the default
design_box = load("design_box")


def _command():
    for line in open(DEFAULT):
        if line.startswith("# Regenerate with:"):
            return shlex.split(line.split(":", 1)[1].strip())
    raise AssertionError("gains/default.yaml has no 'Regenerate with' line")


SPEEDS = [0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.531, 0.6, 0.65]


def test_the_brick_loads_it_unforced_as_the_latency_scheduled_law_the_tool_wrote():
    g = load_gains(DEFAULT)
    assert g.controller["kind"] == "lqr_current_by_latency" and g.provenance["forced"] is False and not g.warnings
    assert [(e.latency_s, e.speed_mps) for e in g.schedule] == [(t, v) for t in (0.002, 0.009) for v in SPEEDS]
    assert _command() == ["ev3bike", "design", "lego", "--tune", "--out", "gains/default.yaml"]
    assert "FORCED" not in open(DEFAULT).read()


def _designs(p, g):
    """``[(entry, its model's design d0, the design as written)]``: a tuned entry's numbers as written on the
    Riccati start's model at its speed (its loops' eigenvalues formed from them), a Riccati entry made again."""
    tuned = DesignSettings.from_params(p, tuned=True)
    riccati = DesignSettings.from_params(p, current=True)
    out = []
    for e in g.schedule:
        if e.latency_s == 0.002:
            d0 = design_at(state_space(p, e.speed_mps), tuned, e.speed_mps)
            d = tune.perturbed(tune.as_written(d0, e), np.zeros(tune.n_theta(d0)))
        else:
            d0 = d = design_at(state_space(p, e.speed_mps), riccati, e.speed_mps)
        out.append((e, d0, d))
    return out


def _as_written(p, g):
    """The file's entries (:func:`_designs`) assembled and checked as the tool's search result is
    (``tune.sheets_assembled``, which ``tune.sheets_schedule`` ends with)."""
    triples = _designs(p, g)
    return triples, tune.sheets_assembled(p, p.design.tuned_design["sheets"], [d for _, _, d in triples],
                                          [e.latency_s for e, _, _ in triples])


def test_all_but_the_searched_numbers_is_what_the_tool_computes_now():
    """The provenance's weights and latency are lego.yaml's design.tuned_design; each 2-ms entry's model (Ad, Bd,
    Bd_prev) is the Riccati start's at that speed; each 9-ms entry is the Riccati current-estimate design made for
    2 ms (the default before session 10), to the bit; the whole loop on the bike at every measured latency 0-9.5 ms, the
    law blended there, is stable at every entry and half-way."""
    p = load_params("lego")
    s = DesignSettings.from_params(p, tuned=True)
    g = load_gains(DEFAULT)
    prov = g.provenance
    np.testing.assert_array_equal(np.array(prov["Q"]), s.Q)
    np.testing.assert_array_equal(np.array(prov["Qn"]), s.Qn)
    np.testing.assert_array_equal(np.array(prov["Rn"]), s.Rn)
    assert (prov["latency_s"], prov["duty_change_weight"]) == (s.latency_s, s.duty_change_weight)
    assert prov["params_sha256"] == p.sha256
    assert DesignSettings.from_params(p, current=True).latency_s == 0.002
    triples, schedule = _as_written(p, g)
    for e, d0, d in triples:
        for name in ("K", "K_u", "L", "M"):        # a Riccati entry's made again; a tuned one's as written
            np.testing.assert_array_equal(np.array(getattr(e, name), dtype=float).ravel(),
                                          np.asarray(getattr(d, name)).ravel())
        np.testing.assert_array_equal(np.array(e.Ad), d0.Ad)
        np.testing.assert_array_equal(np.array(e.Bd), d0.Bd.ravel())
        np.testing.assert_array_equal(np.array(e.Bd_prev), d0.Bd_prev.ravel())
    whole = [c for c in schedule.checks if c.kind != "scheduled"]     # the whole loop at 20 latencies, 17 places
    assert len(whole) == 20 * 17 and len(set(c.latency_s for c in whole)) == 20
    assert max(c.max_abs_eig for c in schedule.checks) < 1.0


def test_its_text_is_what_the_tool_writes_for_its_numbers():
    """The drift check of everything but the numbers (the slow test below checks those): the file's own entries
    (as written, the Riccati sheet made again), rendered by the tool's writer with the file's command and date,
    give the file's text to the byte: the header, the provenance, each entry's margin comment on the bike at its
    sheet's latency, each sheet's line, the closed-loop |eig|, the machine and hardware defaults."""
    p = load_params("lego")
    g = load_gains(DEFAULT)
    _, schedule = _as_written(p, g)
    text = render_gains(schedule, command=" ".join(_command()), date=g.provenance["date"])
    assert text == open(DEFAULT).read()


def test_its_goal_loops_are_stable_at_every_entry_and_half_way():
    """The delay, the weak motor and the brick's latencies on the true plant with the law the brick blends at its
    measured 2 ms (the hidden delay is not measured: the tuned sheet's) interpolated in speed: every largest |eig|
    below 1 (docs/design.md, "Tuning", has the figures)."""
    p = load_params("lego")
    loops = [(1.0, 0.042), (1.0, 0.032), (0.4, 0.002), (1.5, 0.002), (1.0, 0.0), (1.0, 0.009)]
    rows = design_box.schedule_loops(p, DEFAULT, loops)
    assert len(rows) == 17
    worst = max(max(r) for _, _, r in rows)
    assert worst < 1.0, worst
    # without the hidden delay's bound a Riccati law is unstable at 42 ms at every speed (gains/delay.yaml's)
    riccati = design_box.schedule_loops(p, os.path.join(REPO, "gains", "delay.yaml"), [(1.0, 0.042)])
    assert min(r[0] for _, _, r in riccati) > 1.0


@pytest.mark.slow
def test_every_entry_is_what_the_tools_search_gives_from_the_file():
    """The drift check: each tuned entry re-searched by the tool (``tune.retuned``: its inner neighbour's entry as
    written is the start and the half-way bound, the riding speed's from nothing) gives the file's K, K_u, L, M
    to 1e-6 (the last digits may move with the BLAS kernel), each Riccati entry made again its numbers and model.
    One sweep of the search: 1-3 min of CPU; the Riccati sheet costs nothing."""
    rows = tune.retuned(load_params("lego"), load_gains(DEFAULT))
    assert [(t, v) for t, v, _ in rows][:1] == [(0.002, 0.531)] and len(rows) == 18
    worst = max(diff for _, _, diff in rows)
    assert worst < 1e-6, rows


def test_the_drift_check_sees_a_changed_model_number_in_a_tuned_entry(tmp_path, monkeypatch):
    """``tune.retuned`` compares each entry's model (``Ad, Bd, Bd_prev``: what the brick's predictor runs) as well as
    its law: a tuned entry's model is its sheet's design at that speed, which no search changes (the search takes
    the model from that design, not from the file). The loader refuses an edited model by ``model_sha256``; with
    the digest deleted (docs/gains.md: to ride an edit on purpose) it warns, and the drift check must say the file
    is not the tool's. The search is replaced here by the file's own law (the slow test above runs it), so the
    model is all that can differ."""
    import types
    p = load_params("lego")
    g = load_gains(DEFAULT)
    law = {e.speed_mps: e for e in g.schedule if e.latency_s == 0.002}

    def searched(params, tuning, d0, start, neighbour=None):
        return tune.as_written(d0, law[d0.speed_mps]), types.SimpleNamespace(cpu_s=0.0)
    monkeypatch.setattr(tune, "tune_one", searched)
    assert max(r[2] for r in tune.retuned(p, g)) < 1e-12
    b = max(g.schedule[0].Bd_prev, key=abs)     # the 2-ms sheet's 0.25 m/s entry, the first in the file
    edited = tmp_path / "edited.yaml"
    lines = open(DEFAULT).read().replace(repr(b), repr(b * (1 + 1e-5)), 1).splitlines(True)
    edited.write_text("".join(line for line in lines if not line.lstrip().startswith("model_sha256:")))
    g2 = load_gains(str(edited))
    assert max(g2.schedule[0].Bd_prev, key=abs) != b and g2.schedule[0].K == g.schedule[0].K
    assert any("model_sha256 is absent" in w for w in g2.warnings)
    worst = max(tune.retuned(p, g2), key=lambda r: r[2])
    assert worst[:2] == (0.002, 0.25) and worst[2] > 0.9e-5
