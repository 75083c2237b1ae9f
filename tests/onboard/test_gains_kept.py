"""The gains loader keeps the files it checked when asked to (the simulated bike's rides): the same path
and bytes give the same result as a load that keeps nothing (the file parsed and checked afresh), as new
objects; one byte changed is read and checked again; a refused file is never kept; the brick's loads
(the default) keep nothing."""
import io
import os

import pytest

from kept_files import copied, gains_afresh
from onboard_helpers import DEFAULT_GAINS, DELAY_GAINS, REPO, write_gains
from onboard_scripted import ScriptedHardware
from ev3bike.errors import ConfigError
from ev3bike.onboard import gains as gains_module
from ev3bike.onboard.gains import GAINS_KEPT, load_gains
from ev3bike.onboard.main import main
from ev3bike.onboard.schedule import sheets

SHIPPED = [DEFAULT_GAINS, DELAY_GAINS, os.path.join(REPO, "gains", "thesis.yaml")]


def _first_load(path):
    gains_module._KEPT.clear()
    return load_gains(path, keep=True)


def _objects(value, found):
    """Every list, dict and object in ``value`` (a loaded file), by id."""
    if isinstance(value, (list, dict)) or hasattr(value, "__dict__"):
        found[id(value)] = value
        items = value.values() if isinstance(value, dict) else value if isinstance(value, list) else ()
        for v in items:
            _objects(v, found)
        if hasattr(value, "__dict__"):
            for v in vars(value).values():
                _objects(v, found)
    return found


def test_a_load_without_keep_keeps_nothing_and_finds_nothing(monkeypatch):
    checked = []
    parse = gains_module.parse_gains
    monkeypatch.setattr(gains_module, "parse_gains", lambda data, source: checked.append(source) or parse(data, source))
    gains_module._KEPT.clear()
    first = load_gains(DEFAULT_GAINS)             # the brick's load
    assert gains_module._KEPT == {} and len(checked) == 1
    kept = load_gains(DEFAULT_GAINS, keep=True)
    assert len(gains_module._KEPT) == 1 and len(checked) == 2
    assert repr(load_gains(DEFAULT_GAINS, keep=True)) == repr(kept) and len(checked) == 2     # found
    assert repr(load_gains(DEFAULT_GAINS)) == repr(first) == repr(kept) and len(checked) == 3  # checked again


@pytest.mark.parametrize("path", SHIPPED, ids=os.path.basename)
def test_a_file_loaded_again_is_the_first_load_as_new_objects(path):
    first = _first_load(path)
    assert len(gains_module._KEPT) == 1
    again = load_gains(path, keep=True)
    # Plain's repr shows every attribute, sorted, floats by repr: the same values bit for bit as the
    # file checked afresh (a kept result that differed would differ in both copies of it)
    assert repr(again) == repr(first) == repr(gains_afresh(path))
    assert type(again.schedule) is type(first.schedule) and again.schedule.kind == first.schedule.kind
    assert again.schedule.grid is None       # worked out on first use, as on a first load
    shared = set(_objects(first, {})) & set(_objects(again, {}))
    assert not shared, [type(v).__name__ for k, v in _objects(first, {}).items() if k in shared][:5]


def test_what_a_ride_changes_in_its_gains_does_not_reach_the_next_load():
    expected = repr(gains_afresh(DEFAULT_GAINS))
    first = _first_load(DEFAULT_GAINS)
    first.schedule[0].K[0] = 123.0                # what a caller may do with its result
    first.schedule[0].Ad[1][2] = 4.0
    first.excitation = {"kind": "prbs"}           # main's --excitation does this
    first.warnings.append("x")
    first.provenance["Q"][0][0] = 0.0
    sheets(first.schedule)                         # the law's grid, worked out on first use
    assert first.schedule.grid is not None
    again = load_gains(DEFAULT_GAINS, keep=True)
    assert repr(again) == expected and again.schedule.grid is None


def test_one_byte_changed_is_read_and_checked_again(tmp_path):
    path, text = copied(DEFAULT_GAINS, tmp_path)
    before = _first_load(path)
    assert "time_limit_s: 10" in text
    with open(path, "w") as f:
        f.write(text.replace("time_limit_s: 10", "time_limit_s: 11", 1))     # one byte
    assert load_gains(path, keep=True).machine.time_limit_s == 11 != before.machine.time_limit_s
    # broken by one byte: refused in one line, every time, and never kept
    with open(path, "w") as f:
        f.write(text.replace("kick_down_pct: 20", "kick_down_pct: 2x", 1))
    kept = dict(gains_module._KEPT)
    for _ in range(2):
        with pytest.raises(ConfigError) as info:
            load_gains(path, keep=True)
        assert "machine.kick_down_pct" in str(info.value) and "\n" not in str(info.value)
    assert gains_module._KEPT == kept
    with open(path, "w") as f:                     # the file as it was: its first outcome again
        f.write(text)
    assert repr(load_gains(path, keep=True)) == repr(before) == repr(gains_afresh(path))


def test_an_unstable_edit_of_a_kept_file_is_refused_by_the_stability_check(tmp_path):
    path, text = copied(DEFAULT_GAINS, tmp_path)
    _first_load(path)
    # the first entry's lean gain with its sign turned: the loop the file's own matrices make is unstable
    start = text.index("    K: [") + len("    K: [")
    assert text[start] == "-"
    with open(path, "w") as f:
        f.write(text[:start] + text[start + 1:])
    with pytest.raises(ConfigError) as info:
        load_gains(path, keep=True)
    assert "schedule[0].K" in str(info.value) and "does not stabilise" in str(info.value)


def test_the_same_bytes_at_another_path_are_that_path_s_file(tmp_path):
    other, _ = copied(DEFAULT_GAINS, tmp_path)
    first = _first_load(DEFAULT_GAINS)
    assert load_gains(other, keep=True).path == other and first.path == DEFAULT_GAINS
    with open(other, "a") as f:
        f.write("comment: x\n")                    # refused, naming this path, not the kept one's
    with pytest.raises(ConfigError) as info:
        load_gains(other, keep=True)
    assert str(info.value).startswith(other + ": comment")


def test_only_the_last_few_files_are_kept(tmp_path, gains_doc):
    gains_module._KEPT.clear()
    for i in range(3 * GAINS_KEPT):
        gains_doc["machine"]["time_limit_s"] = 5.0 + i
        path = write_gains(tmp_path / ("g%d.yaml" % i), gains_doc)
        assert load_gains(path, keep=True).machine.time_limit_s == 5.0 + i
        assert len(gains_module._KEPT) <= GAINS_KEPT


def test_rides_of_one_process_take_each_ride_s_file_and_refuse_a_broken_one_before_any_motor(tmp_path, gains_doc):
    # a sweep's rides: --once rides through main in one process, the file edited between them
    gains_doc["machine"]["calibrate_s"] = 1.0
    path = write_gains(tmp_path / "g.yaml", gains_doc)
    gains_module._KEPT.clear()

    def ride():
        made = []
        out, err = io.StringIO(), io.StringIO()
        status = main(["--once", "--gains", path, "--log-dir", str(tmp_path / "logs"), "--time-limit", "1.5"],
                      hardware_factory=lambda a, b: made.append(ScriptedHardware(obstacle_m=None)) or made[-1],
                      out=out, err=err, stdin=io.StringIO(""))
        return status, err.getvalue(), made

    def drive(hw):
        return max(pct for _, motor, pct in hw.writes if motor == "drive")

    status, _, made = ride()
    assert status == 0 and drive(made[0]) == 90
    assert [p for p, _ in gains_module._KEPT] == [path]       # the simulated bike's process keeps it
    gains_doc["machine"]["drive_pct"] = 70
    write_gains(path, gains_doc)
    status, _, made = ride()
    assert status == 0 and drive(made[0]) == 70
    gains_doc["machine"]["drive_pct"] = 250
    write_gains(path, gains_doc)
    status, err, made = ride()
    assert status == 2 and made == []               # refused before the hardware was made
    (line,) = err.splitlines()
    assert line.startswith("ev3bike: error: %s: machine.drive_pct" % path)


def test_fresh_copies_every_kind_of_value_a_kept_result_may_hold():
    import datetime
    from ev3bike.onboard.gains import Plain, fresh
    from ev3bike.onboard.schedule import GainSchedule

    class Slotted(object):
        __slots__ = ("x",)

        def __init__(self, x):
            self.x = x

        def __eq__(self, other):
            return type(other) is Slotted and other.x == self.x

    entry = Plain(K=[1.0, 2.0], name="a")
    schedule = GainSchedule([entry], "lqr")
    value = {"list": [[1.5, -0.0], 3, None, True], "tuple": (1.0, [2.0]), "set": {1, 2},
             "date": datetime.date(2026, 12, 21), "schedule": schedule, "slotted": Slotted([4.0])}
    copied = fresh(value)
    assert copied["list"] == value["list"] and repr(copied["list"][0][1]) == "-0.0"
    assert copied["tuple"] == value["tuple"] and copied["set"] == value["set"] and copied["date"] == value["date"]
    assert copied["slotted"] == value["slotted"] and copied["slotted"] is not value["slotted"]
    out = copied["schedule"]
    assert type(out) is GainSchedule and out.kind == "lqr" and out.grid is None
    assert repr(list(out)) == repr(list(schedule)) and out[0] is not entry and out[0].K is not entry.K
    shared = set(_objects(value, {})) & set(_objects(copied, {}))
    assert not shared
    for name in ("tuple", "set", "slotted"):
        assert copied[name] is not value[name]
    assert copied["tuple"][1] is not value["tuple"][1]


def test_fresh_copies_a_dict_tuple_or_str_subclass_with_its_items_and_attributes():
    """A bare ``__new__`` of such a type is empty (``{}``, ``()``, ``""``): its items must come along."""
    from ev3bike.onboard.gains import fresh

    class Table(dict):
        pass

    class Row(tuple):
        pass

    class Name(str):
        pass

    table, row, name = Table(a=[1.0]), Row(([2.0], 3)), Name("lean")
    for value in (table, row, name):
        value.note = [5.0]
    for value in (table, row, name):
        copied = fresh(value)
        assert type(copied) is type(value) and copied == value and copied.note == [5.0]
        assert copied.note is not value.note
    assert fresh(table)["a"] is not table["a"] and fresh(row)[0] is not row[0]
