"""Started from Brickman, stdout is the brick's screen and stderr a ``.err.log`` file: errors go to both.

brickman ``src/controller/FileBrowserController.vala`` runs the program through
``brickrun`` with stderr piped into ``<program>.err.log``; brickrun attaches
stdout to the brick's console (``doc/brickrun.rst``). A real process here gets
two different files, as there; over ssh both are one terminal and the line
appears once.
"""
import os
import subprocess
import sys

from onboard_helpers import REPO


def _run(tmp_path, args, same_file=False):
    out_path, err_path = str(tmp_path / "screen"), str(tmp_path / "prog.err.log")
    with open(out_path, "w") as out, open(err_path, "w") as err:
        proc = subprocess.run([sys.executable, "-m", "ev3bike"] + args, stdin=subprocess.DEVNULL,
                              stdout=out, stderr=out if same_file else err, cwd=str(tmp_path), timeout=120,
                              env=dict(os.environ, PYTHONPATH=REPO, OPENBLAS_NUM_THREADS="1"))
    with open(out_path) as f, open(err_path) as g:
        return proc.returncode, f.read(), g.read()


def test_a_bad_gains_file_is_on_the_screen_and_in_the_err_log(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: [unclosed\n")
    status, screen, err_log = _run(tmp_path, ["--once", "--backend", "fake", "--gains", str(bad)])
    assert status == 2
    (line,) = [l for l in err_log.splitlines() if l.startswith("ev3bike: error:")]
    assert str(bad) in line and line in screen.splitlines()


def test_a_missing_device_is_on_the_screen(tmp_path):
    from ev3bike.onboard.gains import load_gains
    from ev3bike.testing.sysfs_tree import build_tree
    gains = load_gains(os.path.join(REPO, "gains", "default.yaml"))
    tree = build_tree(str(tmp_path / "sys"), gains.hardware)
    import shutil
    shutil.rmtree(tree["ultrasonic"].path)
    status, screen, err_log = _run(tmp_path, ["--once", "--backend", "ev3", "--sysfs-root", tree.root,
                                              "--log-dir", str(tmp_path / "logs")])
    assert status == 1, (screen, err_log)
    assert "Traceback" not in err_log
    (line,) = [l for l in screen.splitlines() if l.startswith("ev3bike: device lost:")]
    assert "ultrasonic" in line and "in4" in line and line in err_log.splitlines()


def test_over_ssh_one_terminal_gets_the_line_once(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: [unclosed\n")
    status, screen, _ = _run(tmp_path, ["--once", "--backend", "fake", "--gains", str(bad)], same_file=True)
    assert status == 2 and screen.count("ev3bike: error:") == 1


def test_a_failed_program_keeps_its_message_on_the_brick_screen_until_a_press(tmp_path, monkeypatch):
    # Under brickrun stdout is the brick's console (a /dev/ttyN, which a test cannot open), and
    # brickrun gives the screen back to Brickman the moment the program exits.
    import io
    import threading
    import time

    from ev3bike.onboard import main as ride_main
    from ev3bike.testing.evdev import BACK, FakeButtons

    monkeypatch.setattr(ride_main, "on_brick_console", lambda stream: True)
    buttons = FakeButtons(str(tmp_path / "buttons"))
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: [unclosed\n")
    out, err = io.StringIO(), io.StringIO()
    done = []
    runner = threading.Thread(target=lambda: done.append(ride_main.main(
        ["--once", "--backend", "fake", "--gains", str(bad), "--buttons", buttons.path],
        out=out, err=err, stdin=io.StringIO(""))))
    runner.start()
    time.sleep(1.0)
    try:
        assert runner.is_alive() and not done            # still showing the error
        assert "ev3bike: error:" in out.getvalue() and "press a button to close" in out.getvalue()
        buttons.press(BACK)
        runner.join(10)
    finally:
        buttons.close()
    assert done == [2]


def test_a_normal_end_does_not_wait(tmp_path, monkeypatch):
    import io

    from ev3bike.onboard import main as ride_main
    monkeypatch.setattr(ride_main, "on_brick_console", lambda stream: True)
    out = io.StringIO()
    assert ride_main.main(["--version"], out=out, err=io.StringIO()) == 0
    assert "press a button" not in out.getvalue()
