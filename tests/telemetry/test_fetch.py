"""``ev3bike fetch`` through a local stand-in for ssh (as tests/onboard/test_onboard_deploy.py does):
the brick's new logs arrive byte for byte, nothing on the PC is ever replaced."""
import os
import pytest

from ev3bike.cli import main
from ev3bike.onboard.log import COLUMNS, LogWriter
from ev3bike.telemetry import fetch

#: runs the command here instead of on a brick: drops the options and the host
FAKE_SSH = """#!/bin/sh
while [ "${1#-}" != "$1" ]; do shift; done
shift
exec sh -c "$1"
"""


@pytest.fixture
def brick(tmp_path):
    ssh = tmp_path / "ssh"
    ssh.write_text(FAKE_SSH)
    ssh.chmod(0o755)
    dest = tmp_path / "brick" / "ev3bike"
    return str(ssh), dest


def _log(log_dir, rows, when):
    log = LogWriter.create(str(log_dir), [("backend", "ev3")], when=when)
    for k in range(rows):
        log.row(tuple([k, k * 10000, "run"] + [k % 7] * (len(COLUMNS) - 3)))
    log.close("end", "reason=obstacle fault=0")
    return log.path


class _Done(object):
    def __init__(self, returncode, out):
        self.returncode = returncode
        self.stdout = out.out
        self.stderr = out.err


@pytest.fixture
def run_fetch(capsys):
    """``ev3bike fetch`` as the command runs it (in this process; the ssh stand-in is a real process)."""
    def run(ssh, dest, pc_logs):
        code = main(["fetch", "--ssh", ssh, "--host", "robot@x", "--dest", str(dest), "--log-dir", str(pc_logs)])
        return _Done(code, capsys.readouterr())
    return run


def _read(path):
    with open(str(path), "rb") as f:
        return f.read()


def test_new_logs_arrive_and_nothing_is_replaced(brick, tmp_path, run_fetch):
    ssh, dest = brick
    pc = tmp_path / "pc" / "logs"
    first = run_fetch(ssh, dest, pc)
    assert first.returncode == 0 and "no logs on robot@x" in first.stdout, first.stderr
    a = _log(dest / "logs", 50, 1000000000)
    b = _log(dest / "logs", 80, 1000000100)
    done = run_fetch(ssh, dest, pc)
    assert done.returncode == 0, done.stderr
    assert sorted(os.listdir(str(pc))) == sorted([os.path.basename(a), os.path.basename(b)])
    for path in (a, b):
        assert _read(pc / os.path.basename(path)) == _read(path)
    assert "2 new logs in" in done.stdout
    # again: nothing new
    again = run_fetch(ssh, dest, pc)
    assert again.returncode == 0 and "2 logs on the brick, all already in" in again.stdout
    # a telemetry copy beside them is not in the way, and a third ride comes
    (pc / (os.path.basename(a)[:-4] + ".telemetry.csv")).write_text("# a telemetry copy\n")
    c = _log(dest / "logs", 20, 1000000200)
    more = run_fetch(ssh, dest, pc)
    assert more.returncode == 0 and "1 new log in" in more.stdout
    assert _read(pc / os.path.basename(c)) == _read(c)
    assert _read(pc / (os.path.basename(a)[:-4] + ".telemetry.csv")) == b"# a telemetry copy\n"


def test_a_name_taken_by_another_file_is_kept_and_the_brick_log_saved_beside_it(brick, tmp_path, run_fetch):
    ssh, dest = brick
    pc = tmp_path / "pc"
    a = _log(dest / "logs", 30, 1000000000)
    name = os.path.basename(a)
    pc.mkdir()
    (pc / name).write_bytes(b"# my own file of that name\n")
    done = run_fetch(ssh, dest, pc)
    assert done.returncode == 0, done.stderr
    assert _read(pc / name) == b"# my own file of that name\n"
    saved = pc / (name[:-4] + ".fetched-2.csv")
    assert _read(saved) == _read(a)
    assert "kept, the brick's saved as %s" % saved.name in done.stdout
    # fetched beside it once: a second fetch finds nothing new
    again = run_fetch(ssh, dest, pc)
    assert again.returncode == 0 and "all already in" in again.stdout
    assert sorted(os.listdir(str(pc))) == [name, saved.name]
    # the brick's log grew (it was still being written): saved again, beside both
    with open(a, "a") as f:
        f.write("# more\n")
    grown = run_fetch(ssh, dest, pc)
    assert _read(pc / (name[:-4] + ".fetched-3.csv")) == _read(a)
    assert _read(saved) != _read(a) and _read(pc / name) == b"# my own file of that name\n"
    assert grown.returncode == 0


def test_a_broken_link_or_a_missing_ssh_is_one_line(brick, tmp_path, run_fetch):
    ssh, dest = brick
    _log(dest / "logs", 10, 1000000000)
    missing = run_fetch(str(tmp_path / "no-ssh"), dest, tmp_path / "pc")
    assert missing.returncode == 2
    assert missing.stderr.strip().splitlines() == ["ev3bike: error: --ssh %s: no such program" % (tmp_path / "no-ssh")]
    failing = tmp_path / "failing-ssh"
    failing.write_text("#!/bin/sh\nexit 255\n")
    failing.chmod(0o755)
    broken = run_fetch(str(failing), dest, tmp_path / "pc")
    assert broken.returncode == 2 and "listing" in broken.stderr and "Traceback" not in broken.stderr
    assert not (tmp_path / "pc").exists() or not os.listdir(str(tmp_path / "pc"))


def test_the_listing_is_read_strictly():
    text = "12 ride-1.csv\nnone\n7 ../etc.csv\nx ride-2.csv\n 99 ride-3.csv \n5 a b.csv\n"
    assert fetch.parse_listing(text) == {"ride-1.csv": 12, "ride-3.csv": 99}
