"""The brick's buttons: one press is one go, presses during a ride are dropped, Back stops, the grab.

The buttons device is :class:`ev3bike.testing.evdev.FakeButtons` (a FIFO of real
``struct input_event`` records); stdin is a real terminal (a pty), as brickrun's
console is (``doc/brickrun.rst``: stdin is the brick's console unless ``-r``).
"""
import io
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from prompts import OnPrompt
from onboard_helpers import REPO, write_gains
from onboard_scripted import ScriptedHardware
from ev3bike.onboard.buttons import EVIOCGRAB
from ev3bike.onboard.main import main
from ev3bike.testing.evdev import BACK, CENTRE, FakeButtons

TESTS = os.path.dirname(os.path.abspath(__file__))


class _During(ScriptedHardware):
    """A scripted bike that runs ``action`` once, at simulated time ``at_s`` of each ride's ticks."""

    def __init__(self, at_s, action, **kw):
        ScriptedHardware.__init__(self, obstacle_m=None, **kw)
        self.at_s = at_s
        self.action = action
        self.ride_start = None
        self.done = 0

    def new_ride(self):
        ScriptedHardware.new_ride(self)
        self.ride_start = None

    def sleep_until(self, t):
        if self.ride_start is None:
            self.ride_start = t
        if self.done == 0 and t - self.ride_start >= self.at_s:
            self.done = 1
            self.action()
            time.sleep(0.3)         # real time for the button thread to see the press
        ScriptedHardware.sleep_until(self, t)


@pytest.fixture
def terminal():
    """``(stdin for the program, master fd a test types into)``: a real pty."""
    master, slave = os.openpty()
    stdin = os.fdopen(slave, "r")
    yield stdin, master
    stdin.close()
    os.close(master)


@pytest.fixture
def buttons(tmp_path):
    fake = FakeButtons(str(tmp_path / "platform-gpio_keys-event"))
    yield fake
    fake.close()


def _run(tmp_path, gains_doc, hw, stdin, out, extra=()):
    gains_doc["machine"]["calibrate_s"] = 1.0
    path = write_gains(tmp_path / "g.yaml", gains_doc)
    logs = tmp_path / "logs"
    err = io.StringIO()
    status = main(["--gains", path, "--log-dir", str(logs), "--time-limit", "1",
                   "--buttons", str(tmp_path / "platform-gpio_keys-event")] + list(extra),
                  hardware_factory=lambda args, backend: hw, out=out, err=err, stdin=stdin)
    return status, (sorted(os.listdir(str(logs))) if logs.is_dir() else []), err.getvalue()


def test_one_centre_press_is_one_go_though_it_also_arrives_on_the_console(tmp_path, gains_doc, terminal, buttons):
    # brickrun: the press comes on the input device and as a key on stdin. Without draining both
    # after a go, the second wait returns at once and the bike rides off unbidden.
    stdin, master = terminal

    def at_prompt(n):
        if n == 1:
            buttons.press(CENTRE)
            os.write(master, b"\n")
        else:
            os.write(master, b"q\n")
    out = OnPrompt(at_prompt)
    status, logs, err = _run(tmp_path, gains_doc, _During(99, lambda: None), stdin, out)
    assert status == 0, (out.getvalue(), err)
    assert out.asked == 2 and len(logs) == 2        # the first ride and the one press's ride, no third


def test_presses_and_keys_during_a_ride_are_not_a_go(tmp_path, gains_doc, terminal, buttons):
    stdin, master = terminal

    def mid_ride():
        os.write(master, b"\n")
        buttons.press(CENTRE)

    def at_prompt(n):
        os.write(master, b"q\n")
    out = OnPrompt(at_prompt)
    status, logs, err = _run(tmp_path, gains_doc, _During(1.3, mid_ride), stdin, out)
    assert status == 0, (out.getvalue(), err)
    assert len(logs) == 1 and out.asked == 1


def test_back_between_rides_quits(tmp_path, gains_doc, terminal, buttons):
    stdin, _master = terminal
    out = OnPrompt(lambda n: buttons.press(BACK))
    status, logs, err = _run(tmp_path, gains_doc, _During(99, lambda: None), stdin, out)
    assert status == 0 and len(logs) == 1 and out.asked == 1, (out.getvalue(), err)


def test_back_during_a_ride_stops_it(tmp_path, gains_doc, terminal, buttons):
    stdin, _master = terminal
    out = OnPrompt(lambda n: None)
    status, logs, err = _run(tmp_path, gains_doc, _During(1.3, lambda: buttons.press(BACK)), stdin, out,
                             extra=["--once", "--time-limit", "none"])
    assert "stopped: back" in out.getvalue(), (out.getvalue(), err)
    assert status == 0          # the user's own stop, not a fault
    with open(str(tmp_path / "logs" / logs[0])) as f:
        assert "# end: reason=back fault=0" in f.read()


# -- the grab: a real process under strace ----------------------------------------------
GRAB_CHILD = r"""
import os, sys
with open({pidfile!r}, "w") as f:
    f.write(str(os.getpid()))
from onboard_scripted import ScriptedHardware
from ev3bike.onboard.main import main
hw = ScriptedHardware(obstacle_m=None, realtime={realtime!r})
sys.exit(main({argv!r}, hardware_factory=lambda args, backend: hw))
"""


def _grabs(trace, path):
    """The EVIOCGRAB arguments the traced process passed on the buttons device, in order."""
    with open(trace) as f:
        lines = f.read().splitlines()
    fds = set()
    grabs = []
    for line in lines:
        if path in line and "openat(" in line and "= " in line:
            fds.add(line.rsplit("= ", 1)[1].split()[0])
        for fd in fds:
            for name in ("EVIOCGRAB", "%#x" % EVIOCGRAB):
                head = "ioctl(%s, %s, " % (fd, name)
                if head in line:
                    grabs.append(line.split(head, 1)[1].split(")", 1)[0])
    return grabs


@pytest.mark.skipif(shutil.which("strace") is None, reason="needs strace to see the ioctl")
@pytest.mark.parametrize("path", ["ride_ends", "bad_log_dir", "sigterm_between_rides"])
def test_the_buttons_are_grabbed_and_released_on_every_exit_path(tmp_path, gains_doc, buttons, path):
    gains_doc["machine"]["calibrate_s"] = 1.0
    gains = write_gains(tmp_path / "g.yaml", gains_doc)
    logs = str(tmp_path / "logs")
    if path == "bad_log_dir":
        with open(logs, "w") as f:
            f.write("a file, not a directory")
    argv = ["--gains", gains, "--log-dir", logs, "--time-limit", "0.2", "--buttons", buttons.path]
    if path != "sigterm_between_rides":
        argv.append("--once")
    trace = str(tmp_path / "trace")
    pidfile = str(tmp_path / "pid")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([REPO, TESTS]))
    proc = subprocess.Popen(["strace", "-f", "-e", "trace=openat,ioctl", "-o", trace, sys.executable, "-c",
                             GRAB_CHILD.format(argv=argv, realtime=False, pidfile=pidfile)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=str(tmp_path))
    try:
        if path == "sigterm_between_rides":
            line = ""
            while not line.startswith("Press Enter"):
                line = proc.stdout.readline()
                assert line, proc.stderr.read()
            with open(pidfile) as f:
                os.kill(int(f.read()), signal.SIGTERM)      # to the traced program, not to strace
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "Traceback" not in err
    assert {"ride_ends": 0, "bad_log_dir": 2, "sigterm_between_rides": 143}[path] == proc.returncode, err
    assert _grabs(trace, buttons.path) == ["1", "0"]      # taken at the start, released before the exit
