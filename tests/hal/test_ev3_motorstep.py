"""``motor-step`` on the ev3 backend over a fake sysfs tree: it opens the steer motor alone, and a lost
device is the one-line error every other path gives (a real process, the real python-ev3dev2)."""
import os
import shutil
import subprocess
import sys

from ev3bike.onboard.gains import load_gains
from ev3bike.testing.sysfs_tree import build_tree

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
GAINS = os.path.join(REPO, "gains", "default.yaml")


def _motor_step(tmp_path, tree):
    return subprocess.run([sys.executable, "-m", "ev3bike", "motor-step", "--duty", "40", "--step-s", "0.05",
                           "--rest-s", "0.01", "--backend", "ev3", "--sysfs-root", tree.root, "--gains", GAINS,
                           "--log-dir", str(tmp_path / "logs")], capture_output=True, text=True, timeout=120,
                          cwd=str(tmp_path), env=dict(os.environ, PYTHONPATH=REPO))


def test_motor_step_needs_only_the_steer_motor(tmp_path):
    tree = build_tree(str(tmp_path / "sys"), load_gains(GAINS).hardware)
    for role in ("drive", "kickstand", "gyro0", "ultrasonic"):
        shutil.rmtree(tree[role].path)          # unplugged: the experiment never touches them
    done = _motor_step(tmp_path, tree)
    assert done.returncode == 0, done.stderr
    assert "motor-step: 1 steps" in done.stdout
    assert tree["steer"].read("command") == "stop" and tree["steer"].read("duty_cycle_sp") == "0"


def test_a_missing_steer_motor_is_one_line(tmp_path):
    tree = build_tree(str(tmp_path / "sys"), load_gains(GAINS).hardware)
    shutil.rmtree(tree["steer"].path)
    done = _motor_step(tmp_path, tree)
    assert done.returncode == 1
    assert "Traceback" not in done.stderr
    (line,) = done.stderr.strip().splitlines()[-1:]
    assert line.startswith("ev3bike: device lost: steer motor") and "outA" in line, done.stderr
