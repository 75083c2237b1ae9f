"""``controller.kind: lqr_current_by_latency``: lqr_current scheduled on the brick's measured steer latency.

The file here is built from the design tool's own functions (``onboard_helpers.sheet_document``:
``design_schedule`` + ``render_gains``, the current-estimate law at 2 ms and at 9 ms), each sheet
labelled with its latency. The rides go through the real runtime on the fake backend, whose
``--world steer_latency_s=D`` makes the runtime measure (and log) exactly D. The blend's reference
is numpy's own interpolation of the two sheets, not the brick's ``at_latency``.
"""
import copy
import glob
import io
import os

import numpy as np
import pytest

from ev3bike.errors import ConfigError, UserError
from ev3bike.lab.closedloop import brick_laws, schedule_latency_s, schedule_speed_mps
from ev3bike.logs import read_log
from ev3bike.onboard.controller import SteerController
from ev3bike.onboard.estimator import KalmanPredictor
from ev3bike.onboard.gains import parse_gains
from ev3bike.onboard.laws import lqr_current_by_latency as by_latency
from ev3bike.onboard.loop import SLOT_DRIVE
from ev3bike.onboard.main import main
from ev3bike.onboard.schedule import at_latency
from onboard_helpers import by_latency_document, sheet_document, write_gains

SPEEDS = [0.25, 0.4, 0.531, 0.65]
LATENCIES = (0.002, 0.009)


@pytest.fixture(scope="module")
def sheets():
    """The design tool's lqr_current at 2 ms and at 9 ms, over the same speeds."""
    return {lat: sheet_document(lat, SPEEDS) for lat in LATENCIES}


@pytest.fixture(scope="module")
def grid_doc(sheets):
    return by_latency_document(sheets)


def _ride(tmp_path, name, doc, latency_s, seed):
    """A whole ride of ``doc`` on the fake backend at the world's steer latency: the log's header and rows."""
    gains = write_gains(tmp_path / (name + ".yaml"), doc)
    log_dir = str(tmp_path / name)
    status = main(["--once", "--backend", "fake", "--gains", gains, "--seed", str(seed), "--log-dir", log_dir,
                   "--world", "steer_latency_s=%r" % latency_s], stdin=io.StringIO(), out=io.StringIO(),
                  err=io.StringIO())
    assert status == 0
    path = glob.glob(os.path.join(log_dir, "*.csv"))[0]
    with open(path) as f:
        lines = [line for line in f if not line.startswith("#")]
    header = lines[0].strip().split(",")
    return header, lines[1:], path


def _column(header, rows, name):
    i = header.index(name)
    return [int(r.split(",")[i]) for r in rows]


def test_at_the_lowest_latency_the_ride_is_that_sheet_s_alone(tmp_path, sheets, grid_doc):
    """The grid ridden at the world's 2 ms, its lowest sheet's latency (the law's default before any sample,
    then the measured one), gives row for row the rows of that sheet alone as an lqr_current file (in speed
    the law interpolates as lqr_current does; the latency clamps exactly); the runtime measured 2 ms at every
    write."""
    header, grid_rows, _ = _ride(tmp_path, "grid", grid_doc, 0.002, seed=0)
    _, sheet_rows, _ = _ride(tmp_path, "sheet", sheets[0.002], 0.002, seed=0)
    assert grid_rows == sheet_rows
    assert set(us for us in _column(header, grid_rows, "steer_latency_us") if us >= 0) == {2000}


@pytest.mark.parametrize("seed", [0, 3])
def test_the_logged_latency_moves_the_law_at_the_next_drive_slot(tmp_path, sheets, grid_doc, seed):
    """At the world's 9 ms the law starts on its default, the lowest latency's sheet: the rows are the 2-ms
    sheet's alone (as an lqr_current file, ridden at the world's 9 ms) up to the third drive slot with a write,
    whose median (9 ms) moves the law, and from the next tick they part: the 9-ms sheet's duty. The lab's
    replay of the log's latency column (used_latencies_s, closedloop.schedule_latency_s) says the same tick,
    and the lab's brick_laws at the ticks either side have the two sheets' constants."""
    header, grid_rows, log_path = _ride(tmp_path, "grid", grid_doc, 0.009, seed=seed)
    _, robust_rows, _ = _ride(tmp_path, "sheet2", sheets[0.002], 0.009, seed=seed)
    ticks = _column(header, grid_rows, "tick")
    measured = _column(header, grid_rows, "steer_latency_us")
    g = parse_gains(grid_doc, "grid")
    n = g.machine.slow_read_every
    used = by_latency.used_latencies_s(g.schedule, measured, ticks, n, SLOT_DRIVE)
    slots = [i for i, (k, us) in enumerate(zip(ticks, measured)) if k % n == SLOT_DRIVE and us >= 0]
    switch = slots[by_latency.FIRST_SAMPLES - 1]      # the median of the first three drive slots' writes
    assert measured[switch] == 9000
    assert used[:switch + 1] == [0.002] * (switch + 1) and set(used[switch + 1:]) == {0.009}
    assert grid_rows[:switch + 1] == robust_rows[:switch + 1]
    parted = next(i for i, (a, b) in enumerate(zip(grid_rows, robust_rows)) if a != b)
    assert parted == switch + 1           # the 9-ms sheet's duty from the tick after the switch
    # the lab's closed-loop predictor gives the brick's law the latency the brick had, from the log alone
    log = read_log(log_path)
    assert schedule_latency_s(log, g).tolist() == used
    # a log without the column (an older runtime's) is refused in one line naming it, not a KeyError
    lacking = read_log(log_path)
    del lacking.columns["steer_latency_us"]
    with pytest.raises(UserError, match="no steer_latency_us column") as err:
        schedule_latency_s(lacking, g)
    assert "\n" not in str(err.value)
    starts = np.array([switch, switch + 1])
    pairs = brick_laws(g, schedule_speed_mps(log)[starts], np.zeros((2, 4)), np.zeros((2, 1)),
                       latencies_s=schedule_latency_s(log, g)[starts])
    for (ctl, est), want in zip(pairs, (0.002, 0.009)):
        ctl_sheet = SteerController(parse_gains(sheets[want], "s").schedule, 200, 1.0, speed_mps=ctl.speed_mps,
                                    output_matrix=g.output_matrix)
        assert ctl.latency_s == est.latency_s == want and ctl.neg_k == ctl_sheet.neg_k


def _blend(sheets, name, speed_mps, latency_s):
    """numpy's reference: each sheet's ``name`` interpolated in speed (np.interp, element by element; ``KM``:
    numpy's K @ M of that sheet's interpolated K and M), then linearly in latency between the two sheets,
    clamped."""
    def at(doc, name=name):
        if name == "KM":
            return at(doc, "K").ravel() @ at(doc, "M")
        values = np.array([np.asarray(e[name], dtype=float) for e in doc["schedule"]])
        flat = values.reshape(len(SPEEDS), -1)
        return np.array([np.interp(speed_mps, SPEEDS, flat[:, j]) for j in range(flat.shape[1])]).reshape(
            values.shape[1:])
    lo, hi = LATENCIES
    c = min(1.0, max(0.0, (latency_s - lo) / (hi - lo)))
    return (1 - c) * at(sheets[lo]) + c * at(sheets[hi])


def _controller(g, speed_mps, latency_s=None):
    return SteerController(g.schedule, 200, 1.0, speed_mps=speed_mps, output_matrix=g.output_matrix,
                           latency_s=latency_s)


def _predictor(g, speed_mps, latency_s=None, schedule=None):
    est = KalmanPredictor(schedule or g.schedule, g.output_matrix, speed_mps=speed_mps, latency_s=latency_s)
    return [x for row in est.rows for x in row] + list(est.bp)


def _command(ctl):
    return list(ctl.neg_k) + list(ctl.neg_ky) + [ctl.neg_ku]


@pytest.mark.parametrize("speed_mps, latency_s", [(0.45, 0.0055), (0.3, 0.003), (0.531, 0.0085), (0.7, 0.006),
                                                  (0.45, 0.002)])
def test_the_law_blends_each_entry_s_formed_command_and_its_predictor(sheets, grid_doc, speed_mps, latency_s):
    """The command's constants are numpy's: in each sheet K, M, K_u at the speed (as lqr_current has them) and
    K M formed from them, then K, K M and K_u linear in latency, formed as u = -(K - (K M) C) x - (K M) y -
    K_u u_prev (between latencies the formed constants are blended, not K and M apart); the predictor's are
    lqr_current's own from the same blend of Ad, Bd, L, Bd_prev (speed 0.7: clamped in speed)."""
    g = parse_gains(grid_doc, "grid")
    C = np.asarray(g.output_matrix, dtype=float)
    K, KM, Ku = (_blend(sheets, n, speed_mps, latency_s) for n in ("K", "KM", "K_u"))
    want = np.concatenate([KM @ C - K.ravel(), -KM, [-float(Ku)]])
    got = _command(_controller(g, speed_mps, latency_s))
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)
    entry = parse_gains(sheets[0.002], "s").schedule[0]
    for name in ("Ad", "Bd", "L", "Bd_prev"):
        setattr(entry, name, _blend(sheets, name, speed_mps, latency_s).tolist())
    np.testing.assert_allclose(_predictor(g, speed_mps, latency_s),
                               _predictor(parse_gains(sheets[0.002], "s"), speed_mps, schedule=[entry]),
                               rtol=1e-12, atol=1e-15)


def test_between_latencies_k_m_is_blended_not_k_and_m_apart(sheets):
    """With a 9-ms sheet whose filter gain differs (M scaled by 1.2: the two designs above share one M), the
    duty's gain on this tick's readings between the sheets is the blend of each sheet's K M, and not the
    product of the blended K and the blended M."""
    doc9 = copy.deepcopy(sheets[0.009])
    for e in doc9["schedule"]:
        e["M"] = (1.2 * np.asarray(e["M"])).tolist()
    g = parse_gains(by_latency_document({0.002: sheets[0.002], 0.009: doc9}), "grid")
    s2 = parse_gains(sheets[0.002], "a").schedule
    s9 = parse_gains(doc9, "b").schedule
    c = 0.5
    km = [(1 - c) * a + c * b for a, b in zip(by_latency.formed_km(s2[1].K, s2[1].M),
                                              by_latency.formed_km(s9[1].K, s9[1].M))]
    ctl = _controller(g, SPEEDS[1], 0.0055)
    np.testing.assert_allclose([-v for v in ctl.neg_ky], km, rtol=1e-12)
    apart = np.asarray([(1 - c) * a + c * b for a, b in zip(s2[1].K, s9[1].K)]) @ (
        (1 - c) * np.asarray(s2[1].M) + c * np.asarray(s9[1].M))
    assert not np.allclose(apart, km, rtol=1e-4)


@pytest.mark.parametrize("latency_s, sheet", [(0.002, 0.002), (0.0, 0.002), (0.009, 0.009), (0.0099, 0.009),
                                              (None, 0.002)])
def test_at_a_sheet_s_latency_the_constants_are_its_lqr_current_s_bit_for_bit(sheets, grid_doc, latency_s, sheet):
    """At a sheet's latency, or clamped beyond it, the law's constants are that sheet's lqr_current's at every
    speed, on and between entries, bit for bit (None: not measured yet, the lowest latency's sheet)."""
    g = parse_gains(grid_doc, "grid")
    alone = parse_gains(sheets[sheet], "s")
    for v in (0.2, 0.25, 0.3, 0.4, 0.45, 0.531, 0.6, 0.65, 0.8):
        assert _command(_controller(g, v, latency_s)) == _command(_controller(alone, v))
        assert _predictor(g, v, latency_s) == _predictor(alone, v)


def test_law_at_is_the_brick_s_blend_for_the_design_tool_s_numpy_entries(sheets, grid_doc):
    """law_at on numpy entries (as the design tool's check holds them) gives the numbers the brick's
    controller formed its constants from."""
    g = parse_gains(grid_doc, "grid")

    class Entry(object):
        def __init__(self, e):
            for name in ("latency_s", "speed_mps", "K_u"):
                setattr(self, name, getattr(e, name))
            for name in ("K", "M", "Ad", "Bd", "L", "Bd_prev"):
                setattr(self, name, np.asarray(getattr(e, name), dtype=float))
    entries = [Entry(e) for e in g.schedule]
    k, km, ku, ad, bd, l, bp = by_latency.law_at(entries, 0.0055, 0.45)
    C = np.asarray(g.output_matrix, dtype=float)
    np.testing.assert_allclose(np.concatenate([np.asarray(km) @ C - k, -np.asarray(km), [-ku]]),
                               _command(_controller(g, 0.45, 0.0055)), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(ad, _blend(sheets, "Ad", 0.45, 0.0055), rtol=1e-12, atol=1e-15)


def test_at_latency_is_the_one_interpolation_of_the_grid(grid_doc, sheets):
    """The 2-D function itself on the loader's grid: on an entry its own objects, between its blend."""
    g = parse_gains(grid_doc, "grid")
    e = g.schedule[len(SPEEDS)]            # 9 ms, 0.25 m/s (clamped in speed and in latency: its own objects)
    assert at_latency(g.schedule, 0.0095, 0.2, ("K", "M"))[0] is e.K
    assert at_latency(g.schedule, 0.0055, 0.531, ("K",)) != at_latency(g.schedule, 0.009, 0.531, ("K",))
    k, = at_latency(g.schedule, 0.0055, 0.45, ("K",))
    np.testing.assert_allclose(k, _blend(sheets, "K", 0.45, 0.0055), rtol=1e-13)
    k_list, = at_latency(list(g.schedule), 0.0055, 0.45, ("K",))    # a plain list: grouped again, same numbers
    assert k_list == k


def test_the_measured_latency_is_a_median_that_moves_in_steps(grid_doc):
    """The first move once three samples are in (one slow write at lift-off decides nothing); slow writes among
    the samples move nothing; a move smaller than STEP_US keeps the latency in use; -1 (no write) is no sample;
    before the first move, the lowest latency."""
    g = parse_gains(grid_doc, "grid")
    m = by_latency.MeasuredLatency(g.schedule)
    assert m.latency_s == 0.002 == by_latency.default_latency_s(g.schedule) and m.due(-1) == 0.002
    assert [m.due(us) for us in (30000, 9000, 9000)] == [0.002, 0.002, 0.009]     # a slow first write
    m = by_latency.MeasuredLatency(g.schedule)
    assert [m.due(us) for us in (2500, 2500, -1, 2500)] == [0.002, 0.002, 0.002, 0.0025]
    for us in [2000] * 12:
        m.due(us)
    assert m.latency_s == 0.002                         # the median moved by 500 us
    for us in [30000, 30000, 2000, 30000, 2000, -1, -1]:
        assert m.due(us) == 0.002                       # slow writes, a minority: nothing
    for us in [2000 + by_latency.STEP_US - 1] * by_latency.SAMPLES:
        assert m.due(us) == 0.002                       # within a step of the one in use
    answers = [m.due(9000) for _ in range(by_latency.SAMPLES)]
    # the window full of 2249-us samples: 9000 is its lower median at the 13th (of 25) 9-ms sample, not later
    half = by_latency.SAMPLES // 2
    assert answers.index(0.009) == half and set(answers[:half]) == {0.002} and set(answers[half:]) == {0.009}


def test_the_replay_takes_the_drive_slots_latency_after_its_write(grid_doc):
    """used_latencies_s: the latency in use at each row; a drive slot's row (tick % 10 == 0 here) counts from the
    next row on, the third sample moving it (-1: no write, no sample)."""
    g = parse_gains(grid_doc, "grid")
    ticks = list(range(60))
    measured = [-1] * 15 + [9000] * 45
    used = by_latency.used_latencies_s(g.schedule, measured, ticks, 10, 0)
    assert used[:41] == [0.002] * 41 and used[41:] == [0.009] * 19


def _edited(doc, edit):
    doc = copy.deepcopy(doc)
    edit(doc["schedule"])
    return doc


def _set(i, name, value):
    def edit(entries):
        entries[i][name] = value
    return edit


def _swap_sheets(entries):
    n = len(SPEEDS)
    entries[:] = entries[n:] + entries[:n]


REFUSALS = [
    ("no latency_s", lambda s: s[5].pop("latency_s"), r"schedule\[5\]\.latency_s"),
    ("latencies unsorted", _swap_sheets, r"schedule\[4\]\.latency_s: .*sorted by latency_s"),
    ("other speeds", _set(5, "speed_mps", 0.41), r"schedule\[5\]\.speed_mps: .*same speeds"),
    ("a speed fewer", lambda s: s.pop(), r"schedule\[6\]\.speed_mps: .*3 speeds.*has 4"),
    ("unsorted speeds", _set(1, "speed_mps", 0.2), r"schedule\[1\]\.speed_mps: .*increasing speed"),
    ("latency 0.01", lambda s: [e.update(latency_s=0.01) for e in s[4:]], r"schedule\[4\]\.latency_s"),
    ("latency < 0", lambda s: [e.update(latency_s=-0.001) for e in s[:4]], r"schedule\[0\]\.latency_s"),
    ("unstable K_u", _set(6, "K_u", 3.0), r"schedule\[6\]\.K: .*K_u"),
    ("no predictor", _set(6, "L", [[0.0, 0.0]] * 4), r"schedule\[6\]\.L: .*Ad - L C"),
    ("two past duties", _set(6, "K_u", [0.1, 0.1]), r"schedule\[6\]\.(K_u|Bd_prev)"),
]


@pytest.mark.parametrize("what, edit, key", REFUSALS, ids=[r[0] for r in REFUSALS])
def test_a_bad_grid_is_refused_in_one_line_before_any_motor_moves(tmp_path, grid_doc, what, edit, key):
    doc = _edited(grid_doc, edit)
    with pytest.raises(ConfigError, match=key):
        parse_gains(doc, "grid.yaml")
    path = write_gains(tmp_path / "bad.yaml", doc)
    opened = []

    def factory(args, backend):
        opened.append(backend)
        raise AssertionError("hardware opened")

    err = io.StringIO()
    status = main(["--once", "--backend", "fake", "--gains", path], hardware_factory=factory,
                  stdin=io.StringIO(), out=io.StringIO(), err=err)
    lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
    assert status != 0 and opened == [] and len(lines) == 1, lines
