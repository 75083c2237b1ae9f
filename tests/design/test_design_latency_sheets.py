"""``ev3bike design --tune`` with ``design.tuned_design.sheets``: the latency-scheduled law (``lqr_current_by_latency``).

The tool writes one sheet of ``lqr_current`` entries per measured latency (:func:`ev3bike.design.tune.sheets_schedule`),
checks every entry as the brick does and the whole loop on the bike at every measured latency 0-9.5 ms (each 0.5 ms)
with the law the brick blends there (``ev3bike.onboard.schedule.at_latency``, the brick's own), refuses what fails
naming the latency and the speed, writes each entry's margins on the bike at its sheet's latency, and its drift check
makes a Riccati sheet again. Here every sheet is a Riccati one (no search: fast); the tuned sheet's search is
tests/design/test_design_tuning.py's, the committed file's drift check tests/design/test_design_default_gains.py's.
"""
import copy
import os
from dataclasses import replace

import numpy as np
import pytest
import yaml

from ev3bike.cli import main
from ev3bike.design import tune
from ev3bike.design.gainsfile import render_gains, write_gains
from ev3bike.design.margins import margins
from ev3bike.design.schedule import LAW_FIELDS, DesignSettings, Schedule, bike_plant, design_schedule, observer_loop
from ev3bike.errors import ConfigError, UserError
from ev3bike.physics import load_params, parse_params
from ev3bike.physics.params import DATA_DIR

#: two Riccati sheets: at a measured 2 ms the default design (made for 2 ms), at 6 ms the design made for 6 ms
SHEETS = ((0.002, 0.002), (0.006, 0.006))


def _doc():
    with open(os.path.join(DATA_DIR, "lego.yaml")) as handle:
        return yaml.safe_load(handle)


def _params(sheets, tmp_path=None):
    """lego with ``design.tuned_design.sheets`` = ``sheets`` (written to a file when ``tmp_path`` is given)."""
    doc = _doc()
    doc["design"]["tuned_design"]["sheets"] = [list(s) for s in sheets]
    if tmp_path is None:
        return parse_params(doc, source="sheets.yaml")
    path = tmp_path / "bike.yaml"
    path.write_text(yaml.safe_dump(doc))
    return str(path)


@pytest.fixture(scope="module")
def two():
    p = _params(SHEETS)
    return p, tune.tuned_schedule(p)


def test_lego_schedules_the_tuned_law_at_2_ms_and_the_default_at_9_ms():
    assert load_params("lego").design.tuned_design["sheets"] == ((0.002, "tuned"), (0.009, 0.002))


def test_a_riccati_sheet_is_the_default_design_made_for_its_latency(two):
    """The 2-ms sheet is `ev3bike design lego`'s (lqr_current, the default before session 10) design, the 6-ms one the same weights'
    made for 6 ms; the file is sorted by (latency, speed) with every speed in each sheet."""
    p, schedule = two
    assert schedule.settings.kind == "lqr_current_by_latency"
    speeds = [0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.531, 0.6, 0.65]
    assert schedule.latencies == [0.002] * 9 + [0.006] * 9
    assert schedule.speeds == speeds * 2
    for i, t in enumerate((0.002, 0.006)):
        ref = design_schedule(p, settings=DesignSettings.from_params(p, current=True, latency_s=t))
        for d, r in zip(schedule.designs[9 * i:9 * i + 9], ref.designs):
            for name in LAW_FIELDS + ("M",):
                np.testing.assert_array_equal(getattr(d, name), getattr(r, name))
    assert schedule.stable and schedule.sweeps is None


def _plant(p, v, t):
    return bike_plant(p, v, 0.01, t)


def test_the_whole_loop_is_checked_at_every_measured_latency_with_the_law_blended_there(two):
    """Every 0.5 ms from 0 to 9.5 ms, at each of the 9 speeds and the 8 half-way: the checks' largest |eig| is that
    of the bike at that latency closed by the two sheets' numbers mixed by hand (in speed, then in latency:
    docs/design.md, "Tuning"; the brick's at_latency does it in the tool)."""
    p, schedule = two
    grid = [c.latency_s for c in schedule.checks if c.kind == "whole" and c.speed_mps == 0.25]
    assert grid == [round(0.0005 * i, 9) for i in range(20)]
    assert len([c for c in schedule.checks if c.latency_s is not None]) == 20 * 17
    assert len([c for c in schedule.checks if c.kind == "scheduled"]) == 18
    d = schedule.designs
    # at 4.5 ms, half-way between 0.4 and 0.45 m/s: within each sheet the two entries half and half (K and M apart,
    # as lqr_current), the duty's gain on this tick's readings K M formed there; then 3/8 of the 2-ms sheet and 5/8
    # of the 6-ms one, K M blended as formed (the lead's decision, 09:45)
    w = 0.625

    def half(a, b, n):
        return 0.5 * (np.asarray(getattr(a, n), dtype=float) + np.asarray(getattr(b, n), dtype=float))
    sheet2 = dict((n, half(d[3], d[4], n)) for n in LAW_FIELDS + ("M",))
    sheet6 = dict((n, half(d[12], d[13], n)) for n in LAW_FIELDS + ("M",))
    law = [(1 - w) * sheet2[n] + w * sheet6[n] for n in LAW_FIELDS]
    KM = (1 - w) * sheet2["K"] @ sheet2["M"] + w * sheet6["K"] @ sheet6["M"]
    formed = np.linalg.eigvals(observer_loop(_plant(p, 0.425, 0.0045), law, d[0].C, KM=KM))
    want = np.max(np.abs(formed))
    # each entry's K M blended in speed too would be another loop (the tuned sheet's half-way loops were searched
    # with lqr_current's blend in speed); across latency these two Riccati sheets have the same M (the filter
    # does not see the latency), so there the cross terms vanish: law's tests check that part of the rule
    per_entry = 0.5 * ((1 - w) * (d[3].K @ d[3].M + d[4].K @ d[4].M) + w * (d[12].K @ d[12].M + d[13].K @ d[13].M))
    other = np.linalg.eigvals(observer_loop(_plant(p, 0.425, 0.0045), law, d[0].C, KM=per_entry))
    assert np.max(np.abs(np.sort_complex(other) - np.sort_complex(formed))) > 1e-9
    got = [c for c in schedule.checks if c.latency_s == 0.0045 and abs(c.speed_mps - 0.425) < 1e-12]
    assert len(got) == 1 and got[0].kind == "between"
    assert abs(got[0].max_abs_eig - want) < 1e-12
    # beyond the last sheet the law is that sheet's (clamped): at 9.5 ms, 0.531 m/s the 6-ms sheet's own numbers
    clamped = [c for c in schedule.checks if c.latency_s == 0.0095 and c.speed_mps == 0.531][0]
    e = d[15]
    own = observer_loop(_plant(p, 0.531, 0.0095), tuple(getattr(e, n) for n in LAW_FIELDS), e.C, e.M)
    assert abs(clamped.max_abs_eig - np.max(np.abs(np.linalg.eigvals(own)))) < 1e-12


def test_a_law_unstable_at_a_measured_latency_is_refused_naming_it_and_the_speed(two, tmp_path):
    """A 6-ms sheet with 8 times its gains (beyond its gain margin, 4-5): the loop falls at the measured latencies
    that use enough of it, and only there; the tool refuses to write, naming the latency and the speed."""
    p, schedule = two
    bad = [replace(d, K=8.0 * d.K) if t == 0.006 else d for d, t in zip(schedule.designs, schedule.latencies)]
    entries = [tune.SheetEntry(d, t) for d, t in zip(bad, schedule.latencies)]
    checks = tune.latency_checks(entries, lambda v, t: _plant(p, v, t), tune.latency_grid([0.002, 0.006], 0.01),
                                 bad[0].C)
    failed = [c for c in checks if not c.stable]
    assert failed and all(c.latency_s > 0.002 for c in failed)
    broken = Schedule(p, schedule.settings, bad, checks, latencies=schedule.latencies, sheets=schedule.sheets)
    path = tmp_path / "g.yaml"
    with pytest.raises(UserError) as err:
        write_gains(str(path), broken)
    first = failed[0]
    assert "a measured latency of %g ms" % (1000 * first.latency_s) in str(err.value)
    assert "speed %g m/s" % first.speed_mps in str(err.value) and "\n" not in str(err.value)
    assert not path.exists()


def test_each_entrys_margins_are_on_the_bike_at_its_sheets_latency(two):
    """The 6-ms sheet's margins are the loop closed on the bike at 6 ms (here its own model: the same figures as
    the design's own margins); the 2-ms design ridden as the 6-ms sheet would have others."""
    p, schedule = two
    m = schedule.margins
    d2, d6 = schedule.designs[6], schedule.designs[15]
    assert m[15].describe() == margins(d6).describe()
    at6 = margins(d2, plant=_plant(p, 0.531, 0.006))
    assert at6.describe() != margins(d2).describe()
    assert at6.delay_margin_s < margins(d2).delay_margin_s       # 4 ms later, 4 ms less to spare (about)
    assert abs(margins(d2).delay_margin_s - at6.delay_margin_s - 0.004) < 0.002
    text = render_gains(schedule)
    assert "    # " + m[15].describe().split("m/s", 1)[1].strip() + "\n" in text


@pytest.mark.parametrize("sheets, where, words", [
    ([[0.003, 0.002], [0.002, 0.002]], "design.tuned_design.sheets[1][0]", "increase strictly"),
    ([[0.004, "tuned"]], "design.tuned_design.sheets[0][0]", "brick's design.latency_s"),
    ([[0.002, "tuned"], [0.002, "tuned"]], "design.tuned_design.sheets[1][0]", "increase strictly"),
    ([[0.01, 0.002]], "design.tuned_design.sheets[0][0]", "below sample_time_s"),
    ([[0.002, 0.012]], "design.tuned_design.sheets[0][1]", "below sample_time_s"),
    ([[0.002]], "design.tuned_design.sheets[0]", "measured latency s"),
    ([], "design.tuned_design.sheets", "non-empty"),
    ([[0.002, "riccati"]], "design.tuned_design.sheets[0][1]", "riccati"),
    ([[0.002, 0.002]], "design.tuned_design.sheets", "a Riccati design alone"),
])
def test_a_bad_sheets_key_is_refused_in_one_line_naming_it(sheets, where, words):
    doc = copy.deepcopy(_doc())
    doc["design"]["tuned_design"]["sheets"] = sheets
    with pytest.raises(ConfigError) as err:
        parse_params(doc, source="test.yaml")
    assert err.value.key == where, err.value
    assert words in str(err.value) and "\n" not in str(err.value)


def test_without_sheets_the_tool_writes_one_tuned_sheet_as_lqr_current():
    doc = _doc()
    del doc["design"]["tuned_design"]["sheets"]
    p = parse_params(doc, source="test.yaml")
    assert tune.TuneSettings.from_params(p).sheets == ((0.002, "tuned"),)


def test_the_summary_and_json_name_each_entrys_and_checks_measured_latency(two):
    """Per entry its sheet's measured latency (the rows, the margins, ``entry_latencies_s``); the half-way line
    names the latency of its worst check; the first line says whose settings the provenance is."""
    from ev3bike.design.cli import design_json, summary
    _, schedule = two
    lines = summary(schedule, None, False).splitlines()
    assert "controller lqr_current_by_latency; its provenance, the tuned sheet's start (else the first sheet's)" \
        in lines[0]
    rows = lines[2:20]
    assert [r.split()[:3] for r in rows] == [["%g" % t, "ms", "%g" % v]
                                             for t in (2, 6) for v in [e.speed_mps for e in schedule.designs[:9]]]
    between = [c for c in schedule.checks if c.kind == "between"]
    worst = max(between, key=lambda c: c.max_abs_eig)
    half = [line for line in lines if line.startswith("half-way between entries")]
    assert half == ["half-way between entries, with the interpolated gains: worst max |eig| %.6f at %g m/s, a "
                    "measured %g ms" % (worst.max_abs_eig, worst.speed_mps, 1000 * worst.latency_s)]
    got = design_json(schedule, None, False)
    assert got["entry_latencies_s"] == [0.002] * 9 + [0.006] * 9
    assert [m["latency_s"] for m in got["margins"]] == got["entry_latencies_s"]
    assert {c["latency_s"] for c in got["checks"] if c["kind"] != "scheduled"} == set(
        tune.latency_grid([0.002, 0.006], 0.01))


def test_the_cli_writes_a_file_the_brick_loads_and_the_drift_check_makes_it_again(tmp_path, capsys):
    """`ev3bike design BIKE --tune` with two Riccati sheets: the brick's loader reads the kind and each entry's
    latency; tune.retuned makes every entry again to rounding, and sees a changed number."""
    from ev3bike.onboard.gains import load_gains
    bike = _params(SHEETS, tmp_path)
    out = tmp_path / "g.yaml"
    assert main(["design", bike, "--tune", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "20 measured latencies 0-9.5 ms" in printed and "2 sheets of 9 speeds" in printed
    g = load_gains(str(out))
    assert g.controller["kind"] == "lqr_current_by_latency" and g.provenance["forced"] is False
    assert [(e.latency_s, e.speed_mps) for e in g.schedule][8:10] == [(0.002, 0.65), (0.006, 0.25)]
    p = load_params(bike)
    rows = tune.retuned(p, g)
    assert len(rows) == 18 and max(r[2] for r in rows) < 1e-12
    text = out.read_text()
    k = g.schedule[12].K[0]
    edited = tmp_path / "edited.yaml"
    edited.write_text(text.replace(repr(k), repr(k * (1 + 1e-5)), 1))
    worst = max(tune.retuned(p, load_gains(str(edited))), key=lambda r: r[2])
    assert worst[:2] == (0.006, 0.4) and worst[2] > 0.9e-5
