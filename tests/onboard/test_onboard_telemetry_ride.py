"""Whole rides with telemetry, real processes on loopback: ``python3 -m ev3bike --telemetry`` (the
simulated bike, and the ev3 backend over a fake sysfs tree in real time) streaming to
``ev3bike watch``; the watch killed or stopped mid-ride costs the ride and its log nothing."""
import os
import re
import signal
import sys

import pytest

from onboard_helpers import REPO, write_gains

TESTS = os.path.dirname(os.path.abspath(__file__))


def _env():
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    env["PYTHONPATH"] = os.pathsep.join([REPO, TESTS] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    return env


def _watch(spawn, tmp_path, *extra):
    """``ev3bike watch`` listening on a free loopback port; returns (child, port, copies dir)."""
    copies = tmp_path / "pc"
    child = spawn([sys.executable, "-m", "ev3bike.cli", "watch", "--brick", "none", "--listen-port", "0",
                   "--http-port", "0", "--no-browser", "--log-dir", str(copies)] + list(extra),
                  env=_env(), cwd=str(tmp_path))
    first = child.proc.stdout.readline()
    m = re.search(r"\(UDP (\d+)", first)
    assert m, first + child.proc.stderr.read()
    return child, int(m.group(1)), copies


def _lines(path):
    with open(str(path)) as f:
        return f.read().splitlines()


def _rows(path):
    lines = [l for l in _lines(path) if l and not l.startswith("#")]
    return lines[1:]


def _copy(copies):
    names = os.listdir(str(copies)) if copies.exists() else []
    return copies / names[0] if names else None


def _brick_log(log_dir):
    names = [n for n in os.listdir(str(log_dir)) if n.endswith(".csv")]
    assert len(names) == 1, names
    return log_dir / names[0]


RIDE = ["--once", "--backend", "fake", "--seed", "3"]


def test_a_simulated_ride_streams_and_the_copy_is_its_log_row_for_row(tmp_path, spawn):
    watch, port, copies = _watch(spawn, tmp_path, "--rides", "1", "--seconds", "120")
    ride = spawn([sys.executable, "-m", "ev3bike"] + RIDE + ["--telemetry", "127.0.0.1:%d" % port,
                                                              "--log-dir", str(tmp_path / "brick")],
                 env=_env(), cwd=str(tmp_path))
    status, out, err = ride.finish(timeout_s=180)
    assert status == 0, out + err
    sent = re.search(r"telemetry: (\d+) datagrams sent, (\d+) dropped; streaming to 127.0.0.1:%d" % port, out)
    assert sent, out
    wstatus, wout, werr = watch.finish(timeout_s=60)         # --rides 1: it ends with the ride's end line
    assert wstatus == 0, wout + werr
    brick = _brick_log(tmp_path / "brick")
    copy = _copy(copies)
    assert copy.name == brick.name[:-4] + ".telemetry.csv"
    lines = _lines(copy)
    summary = dict(re.findall(r"(\w+)=(\d+)", lines[-1]))
    assert lines[-1].startswith("# telemetry:") and int(summary["received"]) == int(sent.group(1)) - 1
    brick_rows = _rows(brick)
    copy_rows = _rows(copy)
    by_tick = dict((r.split(",", 1)[0], r) for r in brick_rows)
    assert all(by_tick[r.split(",", 1)[0]] == r for r in copy_rows)      # every row that came is the brick's
    gaps = [l for l in lines if l.startswith("# gap:")]
    if int(summary["lost"]) == 0:
        assert copy_rows == brick_rows and gaps == []
    else:                       # loopback under a heavy load may drop: then every hole is marked
        assert len(copy_rows) < len(brick_rows) and len(gaps) == int(summary["gaps"]) > 0
    # the brick's comment lines all came, in order
    brick_comments = [l for l in _lines(brick) if l.startswith("#")]
    assert [l for l in lines if l.startswith("#") and not l.startswith(("# telemetry", "# gap:"))] == brick_comments
    assert "ride %s ended: reason=obstacle" % brick.name in wout


@pytest.mark.parametrize("how", ["killed", "stopped"])
def test_the_watch_killed_or_stopped_mid_ride_costs_the_ride_nothing(tmp_path, spawn, how):
    """The same simulated ride (seed, world) without telemetry and with a watch that dies (SIGKILL) or
    hangs (SIGSTOP) once its copy holds 200 rows: the two logs have the same rows, every column."""
    args = RIDE + ["--time-limit", "25", "--obstacle-m", "none"]
    plain = spawn([sys.executable, "-m", "ev3bike"] + args + ["--log-dir", str(tmp_path / "plain")],
                  env=_env(), cwd=str(tmp_path))
    watch, port, copies = _watch(spawn, tmp_path)
    ride = spawn([sys.executable, "-m", "ev3bike"] + args + ["--telemetry", "127.0.0.1:%d" % port,
                                                              "--log-dir", str(tmp_path / "brick")],
                 env=_env(), cwd=str(tmp_path))

    def copy_rows():
        copy = _copy(copies)
        return len(_rows(copy)) if copy is not None else 0
    ride.wait_until(lambda: copy_rows() >= 200, timeout_s=120, what="200 rows in the watch's copy")
    watch.signal(signal.SIGKILL if how == "killed" else signal.SIGSTOP)
    status, out, err = ride.finish(timeout_s=240)
    assert status == 0, out + err
    if how == "stopped":
        watch.signal(signal.SIGKILL)
    plain_status, plain_out, plain_err = plain.finish(timeout_s=240)
    assert plain_status == 0, plain_out + plain_err
    brick = _brick_log(tmp_path / "brick")
    rows = _rows(brick)
    assert rows == _rows(_brick_log(tmp_path / "plain"))     # the ride did exactly what it did without
    assert len(rows) > 2400 and [int(r.split(",", 1)[0]) for r in rows] == list(range(len(rows)))
    assert _lines(brick)[-1].startswith("# end: reason=time_limit fault=0")
    # the watch really went mid-ride: its copy stops short, without the brick's end line
    copy = _copy(copies)
    assert 200 <= len(_rows(copy)) < len(rows)
    assert not any(l.startswith("# end:") for l in _lines(copy))
    assert re.search(r"telemetry: \d+ datagrams sent, \d+ dropped", out)


def test_in_real_time_on_the_ev3_backend_a_dead_watch_never_makes_a_tick_late(tmp_path, spawn, gains_doc):
    """The ev3 backend over a still fake sysfs tree, the real clock: the brick's code as on the brick.

    The watch is killed a second into the ride; the ride keeps its 10 ms grid, logs every tick
    and ends at its time limit, and its ticks start no later after the kill than before it
    (medians; a sendto to a dead port returns at once, and a datagram's cost would show in the
    next tick's lateness).
    """
    from ev3bike.testing.sysfs_kernel import build_tree
    gains_doc["machine"].update(calibrate_s=0.5, time_limit_s=3.0)
    gains = write_gains(tmp_path / "g.yaml", gains_doc)
    root = str(tmp_path / "sys")
    build_tree(root, gains_doc["hardware"])
    watch, port, copies = _watch(spawn, tmp_path)
    ride = spawn([sys.executable, "-m", "ev3bike", "--once", "--gains", gains, "--sysfs-root", root,
                  "--telemetry", "127.0.0.1:%d" % port, "--telemetry-port", "off",
                  "--log-dir", str(tmp_path / "brick")], env=_env(), cwd=str(tmp_path))

    def copy_rows():
        copy = _copy(copies)
        return len(_rows(copy)) if copy is not None else 0
    ride.wait_until(lambda: copy_rows() >= 100, timeout_s=120, what="100 rows in the watch's copy")
    watch.signal(signal.SIGKILL)
    killed_after = copy_rows()
    status, out, err = ride.finish(timeout_s=120)
    assert status == 0, out + err
    brick = _brick_log(tmp_path / "brick")
    lines = _lines(brick)
    end = dict(re.findall(r"(\w+)=(\S+)", lines[-1]))
    assert lines[-1].startswith("# end: reason=time_limit")
    rows = [r.split(",") for r in _rows(brick)]
    ticks = [int(r[0]) for r in rows]
    assert ticks == list(range(len(rows))) and len(rows) == int(end["ticks"])
    late = [int(r[22]) for r in rows]
    t_us = [int(r[1]) for r in rows]
    # the grid: every tick starts on a 10 ms deadline plus its own lateness (rounding: 1 us); a
    # deadline is skipped only by a stall of the machine (a shared PC), never by the watch
    due = [t - l for t, l in zip(t_us, late)]
    assert all(abs(d - 10000 * round(d / 10000.0)) <= 1 for d in due) and due == sorted(set(due))
    # the watch went at its row killed_after (it had 100 or more): its copy ends short, without the end line
    copy = _copy(copies)
    assert not any(l.startswith("# end:") for l in _lines(copy)) and len(_rows(copy)) < len(rows) - 100
    # A datagram is sent after a tick's row is made, so its cost would show in the next tick's
    # lateness. Before and after the kill the ticks start as late as each other (medians, and
    # no tick as late as a period: an overrun).
    cut = killed_after + 50
    before = sorted(late[:killed_after])
    after = sorted(late[cut:])
    assert len(after) > 100
    assert after[len(after) // 2] <= 2 * before[len(before) // 2] + 300, (before[len(before) // 2], after[len(after) // 2])
