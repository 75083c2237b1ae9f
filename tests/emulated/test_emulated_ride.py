"""The onboard program on the emulated brick: Debian's armel CPython under qemu-arm -cpu arm926.

Runs where ``benchmarks/emulated_brick/setup.sh`` has put qemu-user, the armel
packages and the icount plugin in place (``.ci/run`` does); skipped with the
reason elsewhere. ``python3 -m ev3bike`` itself runs in the guest, unchanged,
over a fake sysfs tree whose simulated bike this process advances in lock
step with the guest's clock (``ev3bike.testing.emulated``).
"""
import os
import subprocess
import sys

import pytest

from ev3bike.hal.ev3 import Ev3Hardware
from ev3bike.onboard.gains import load_gains
from ev3bike.onboard.statemachine import Ride
from ev3bike.sim import World
from ev3bike.testing import emulated
from ev3bike.testing.sysfs_kernel import SysfsWorld, build_tree

REPO = emulated.REPO
GAINS = os.path.join(REPO, "gains", "default.yaml")
WHY = emulated.missing()
pytestmark = [pytest.mark.skipif(WHY is not None, reason="emulated brick: %s" % WHY), pytest.mark.slow]


def _world(root, gains, seed=0):
    tree = build_tree(root, gains.hardware)
    return tree, SysfsWorld(tree, World(seed=seed, n_gyros=len(gains.hardware["gyros"])), gains.hardware)


class _WorldAsMonotonic(object):
    """The world as the brick's clock: like MonotonicClock it sleeps only for a deadline in the future
    (SysfsWorld.sleep_until steps the bike even for the present; the guest's clock does not ask)."""

    def __init__(self, world):
        self.world = world
        self.now = world.now

    def sleep_until(self, t):
        if t > self.world.now():
            self.world.sleep_until(t)


def _rows(path):
    with open(path) as f:
        return [line.rstrip("\n").split(",") for line in f if not line.startswith("#")]


def _log(directory):
    names = [n for n in os.listdir(directory) if n.endswith(".csv")]
    assert len(names) == 1, names
    return os.path.join(directory, names[0])


@pytest.fixture(scope="module")
def emulated_ride(tmp_path_factory):
    """``cd ev3bike && python3 -m ev3bike`` in deploy/deploy.py's bundle, as on the brick (its default gains)."""
    tmp = tmp_path_factory.mktemp("emu")
    bundle = emulated.brick_bundle(str(tmp / "ev3bike"))
    assert not os.path.exists(os.path.join(bundle, "ev3bike", "sim"))
    gains = load_gains(os.path.join(bundle, "gains", "default.yaml"))
    tree, world = _world(str(tmp / "sys"), gains)
    logs = str(tmp / "logs")
    run = emulated.run_guest(["onboard", "--backend", "ev3", "--sysfs-root", tree.root, "--once",
                              "--log-dir", logs], world, timeout=600, code_dir=bundle)
    with open(_log(logs)) as f:
        # The bundle's own runtime found the bundle's gains file from its working directory.
        assert "# gains: %s\n" % os.path.join(bundle, "gains", "default.yaml") in f.read()
    return run, _log(logs), gains


def test_a_whole_ride_completes_on_the_emulated_brick(emulated_ride):
    run, log, _ = emulated_ride
    assert run.returncode == 0, run.stderr[-3000:]
    assert "stopped: obstacle" in run.stdout
    rows = _rows(log)
    header, rows = rows[0], rows[1:]
    phase = header.index("phase")
    phases = [r[phase] for r in rows]
    # calibrate -> run -> stop, each a block, in that order.
    order = [p for i, p in enumerate(phases) if i == 0 or phases[i - 1] != p]
    assert order == ["calibrate", "run", "stop"]
    with open(log) as f:
        text = f.read()
    assert text.startswith("#") and "# end:" in text
    # Lock step: every tick after the first waited for the host's world once.
    assert len(run.deadlines) == len(rows) - 1
    ticks = [int(r[header.index("t_us")]) for r in rows]
    assert all(b - a == 10000 for a, b in zip(ticks, ticks[1:]))


def test_the_emulated_ride_is_the_pc_ride_row_for_row(emulated_ride, tmp_path):
    """Same seed, same gains: the ARM soft-float guest and this PC ride the same bike to the same log."""
    _, log, gains = emulated_ride
    tree, world = _world(str(tmp_path / "sys"), gains)
    hw = Ev3Hardware(sysfs_root=tree.root, clock=_WorldAsMonotonic(world))
    hw.open(gains.hardware)
    try:
        Ride(hw, gains, str(tmp_path / "logs")).run()
    finally:
        hw.close()
    pc = _rows(_log(str(tmp_path / "logs")))
    arm = _rows(log)
    assert pc[0] == arm[0]
    assert len(pc) == len(arm)
    differ = [i for i, (a, b) in enumerate(zip(pc, arm)) if a != b]
    assert differ == [], "first differing row %d:\nPC  %s\nARM %s" % (differ[0], pc[differ[0]], arm[differ[0]])


def test_instructions_are_counted_per_tick_and_the_hot_path_is_pread_pwrite(emulated_ride):
    run, log, _ = emulated_ride
    fds = emulated.announced(run)
    marker = int(fds["marker"])
    segments = emulated.tick_segments(run.trace, marker)
    assert len(segments) == len(run.deadlines) - 1     # between two sleeps: ticks 1 .. N-2
    counts = [run.trace.syscalls[b].count - run.trace.syscalls[a].count for a, b in segments]
    assert min(counts) > 1000             # a tick is thousands of instructions, never nothing
    assert run.trace.total > sum(counts)
    sysfs = {fd for fd, path in run.fds.items() if path.startswith(os.path.dirname(os.path.dirname(log)))
             and "/sys/" in path}
    assert sysfs, run.fds
    calls = [s for a, b in segments for s in run.trace.syscalls[a:b] if s.a1 in sysfs]
    nums = {s.num for s in calls}
    assert nums <= {emulated.SYS_PREAD64, emulated.SYS_PWRITE64}, nums
    assert 2.5 < len(calls) / float(len(segments)) <= 4.0


def test_the_counter_is_exact_on_a_known_program():
    if not os.path.exists("/usr/bin/arm-linux-gnueabi-as"):
        pytest.skip("binutils-arm-linux-gnueabi is not installed (setup.sh installs it)")
    script = os.path.join(REPO, "benchmarks", "emulated_brick", "check_counter.py")
    out = subprocess.run([sys.executable, script, "--loops", "12345"], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "exact" in out.stdout
