"""A sweep of in-process rides stops when asked (``ev3bike.testing.sweep``): a signal during a ride (which the
runtime takes for that ride's graceful stop) or between rides ends the sweep within seconds, with one line,
exit status 128 + the signal's number, its scratch directory removed and its workers gone.

The sweeps are the real benchmarks in real processes, sent real signals while a ride is running (its log
is there); rides of 600 s that the sweep would take minutes over, so a sweep that rides on is seen.
"""
import glob
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from ev3bike.testing.sweep import Sweep

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _start(tmp_path, script, *args):
    """The benchmark ``script`` in its own session (a terminal's Ctrl-C reaches its whole group), its
    scratch directories in ``tmp_path``."""
    env = dict(os.environ, TMPDIR=str(tmp_path), OPENBLAS_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, os.path.join(REPO, "benchmarks", script)] + list(args), env=env,
                            start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            universal_newlines=True)


def _when_riding(proc, pattern, timeout_s=120):
    """Wait until a ride's log exists (``pattern``, a glob): the sweep is in a ride."""
    end = time.monotonic() + timeout_s
    while not glob.glob(pattern):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < end, "no ride started in %g s" % timeout_s
        time.sleep(0.05)


def _children(pid):
    with open("/proc/%d/task/%d/children" % (pid, pid)) as f:
        return [int(c) for c in f.read().split()]


def _ended(proc, timeout_s=20):
    """``(exit status, stderr, seconds it took)`` of a process asked to stop; killed if it rides on."""
    t0 = time.monotonic()
    try:
        _, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail("still running %g s after the signal" % timeout_s)
    return proc.returncode, err, time.monotonic() - t0


@pytest.fixture
def signals_back():
    """The stopping signals' handlers given back after the test, whatever a sweep left (a stopped sweep
    leaves them ignored: the process is ending)."""
    from ev3bike.testing.sweep import STOP_SIGNALS
    saved = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    yield saved
    for s, handler in saved.items():
        signal.signal(s, handler)


@pytest.fixture
def scratch(tmp_path, monkeypatch):
    """``tmp_path`` as this process's temporary directory (tempfile.mkdtemp's)."""
    import tempfile
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr(tempfile, "tempdir", None)
    return tmp_path


def _gone(pid):
    try:
        with open("/proc/%d/stat" % pid) as f:
            return f.read().split()[2] == "Z"
    except FileNotFoundError:
        return True


@pytest.mark.parametrize("jobs", [1, 2])
def test_ctrl_c_then_sigterm_stops_a_control_sweep_mid_ride(tmp_path, jobs):
    """SIGINT to the process group (a terminal's Ctrl-C: the workers too), then SIGTERM to the sweep."""
    proc = _start(tmp_path, "control.py", "--seeds", "1", "--duration", "600", "--latencies-ms", "0,3,6,9",
                  "--hidden", "", "--jobs", str(jobs))
    _when_riding(proc, str(tmp_path / "ev3bike-control-*" / "*" / "*.csv"))
    workers = _children(proc.pid)
    assert len(workers) == (jobs if jobs > 1 else 0)
    os.killpg(proc.pid, signal.SIGINT)
    time.sleep(0.2)
    second = proc.poll() is None
    if second:
        proc.send_signal(signal.SIGTERM)
    status, err, took = _ended(proc)
    assert took < 10
    # the SIGTERM, during the cleanup or during the interpreter's exit after it (long under load), changes
    # nothing: the status is the first signal's
    assert status == 128 + signal.SIGINT, (status, second, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("control.py: stopped by SIGINT, "), err
    assert lines[0].endswith(" removed") and "ev3bike-control-" in lines[0]
    assert os.listdir(str(tmp_path)) == []
    assert all(_gone(w) for w in workers)


def test_sigterm_stops_the_lab_worlds_sweep_mid_ride(tmp_path):
    proc = _start(tmp_path, "lab_worlds.py", "--seconds", "600", "--only", "ours")
    _when_riding(proc, str(tmp_path / "ev3bike-worlds-*" / "logs-*" / "*.csv"))
    proc.send_signal(signal.SIGTERM)
    status, err, took = _ended(proc)
    assert took < 10
    assert status == 128 + signal.SIGTERM
    assert err.strip().startswith("lab_worlds.py: stopped by SIGTERM, ") and len(err.strip().splitlines()) == 1
    assert os.listdir(str(tmp_path)) == []


#: Benchmarks of one ride at a time, with their arguments, and where a ride's log shows that the script is
#: riding: the tick's (COMMON figures), whose rides are in-process (cpu.py) or child processes that must be
#: gone with the script (strace and the ride it traces; ``python -m ev3bike``; qemu-arm and the emulated
#: brick's ride), and lab_playfilter.py's one long ride (in-process, through the runtime: the ride takes the
#: signal).
ONE_RIDE_BENCHMARKS = {
    "cpu.py": ("cpu.py", (), "ev3bike-cpu-*/ev3bike-cpu-*/logs/*.csv"),
    # with a watcher process (_rig.TelemetrySink): a Ctrl-C reaches it too
    "cpu.py-telemetry": ("cpu.py", ("--telemetry",), "ev3bike-cpu-*/ev3bike-cpu-*/logs/*.csv"),
    # run again in a private network namespace (root): the first process passes the signal on and waits
    "cpu.py-netns": ("cpu.py", ("--telemetry", "--netns"), "ev3bike-cpu-*/ev3bike-cpu-*/logs/*.csv"),
    "syscalls.py": ("syscalls.py", (), "ev3bike-syscalls-*/ride-*/logs/*.csv"),
    # always in the namespace
    "telemetry_fragments.py": ("telemetry_fragments.py", (), "ev3bike-fragments-*/logs/*.csv"),
    # always in the namespace, with a competing process of its own
    "telemetry_rows.py": ("telemetry_rows.py", ("--repeat", "1", "--beside-sweep-mb", "8"),
                          "ev3bike-rows-*/ev3bike-cpu-*/logs/*.csv"),
    "startup.py": ("startup.py", (), "ev3bike-startup-*/logs/*.csv"),
    "emulated.py": ("emulated.py", ("--no-parts", "--interpreters", ""), "ev3bike-emulated-*/*/logs/*.csv"),
    "lab_playfilter.py": ("lab_playfilter.py", ("--duration", "600"), "ev3bike-play-*/logs-*/*.csv"),
}


def _netns():
    """Why ``--netns`` cannot run here, or None (root, ``unshare -n``, a TUN device)."""
    if os.geteuid() != 0:
        return "not root"
    if not os.path.exists("/dev/net/tun"):
        return "no /dev/net/tun"
    if not shutil.which("unshare") or subprocess.call(["unshare", "-n", "true"]) != 0:
        return "unshare -n does not work here"
    return None


def _one_ride_benchmark(key):
    """The case as a test parameter: skipped without its tool; the emulated brick's (a ride under qemu, ~10 s
    before its log starts) is a ride-level test."""
    from ev3bike.testing import emulated
    marks = []
    if key == "syscalls.py":
        marks.append(pytest.mark.skipif(not shutil.which("strace"), reason="syscalls.py needs strace"))
    if key == "emulated.py":
        marks += [pytest.mark.skipif(bool(emulated.missing()), reason="no emulated brick (emulated.missing())"),
                  pytest.mark.slow]
    if key in ("cpu.py-netns", "telemetry_rows.py", "telemetry_fragments.py"):
        why = _netns()
        marks.append(pytest.mark.skipif(bool(why), reason="--netns: %s" % why))
    return pytest.param(key, marks=marks, id=key)


@pytest.mark.parametrize("key", [_one_ride_benchmark(k) for k in sorted(ONE_RIDE_BENCHMARKS)])
@pytest.mark.parametrize("how", ["sigterm", "ctrl-c"])
def test_a_signal_stops_the_one_ride_benchmarks_mid_ride(tmp_path, key, how):
    """SIGTERM to the script alone (its child rides are not sent it: the script stops them), or SIGINT to
    its process group (a terminal's Ctrl-C: the children too): one line, 128 + the signal, no directory and
    no process left."""
    script, args, riding = ONE_RIDE_BENCHMARKS[key]
    proc = _start(tmp_path, script, *args)
    _when_riding(proc, str(tmp_path / riding))
    started = _tree(proc.pid)
    if how == "sigterm":
        signum = signal.SIGTERM
        proc.send_signal(signum)
    else:
        signum = signal.SIGINT
        os.killpg(proc.pid, signum)
    status, err, took = _ended(proc)
    assert took < 10
    assert status == 128 + signum, err
    lines = err.strip().splitlines()
    name = signal.Signals(signum).name
    assert len(lines) == 1 and lines[0].startswith("%s: stopped by %s, " % (script, name)), err
    assert lines[0].endswith(" removed")
    assert os.listdir(str(tmp_path)) == []
    assert [p for p in started if not _gone(p)] == []


def _tree(pid):
    """Every process ``pid`` has started, and theirs."""
    found = []
    todo = [pid]
    while todo:
        for child in _children(todo.pop()):
            found.append(child)
            todo.append(child)
    return found


def test_a_signal_a_ride_took_stops_the_sweep_after_that_ride(scratch, signals_back):
    """As the runtime does for a ride: its own handler for the ride takes the signal, then the sweep's is back."""
    done = []

    def ride(task):
        saved = signal.signal(signal.SIGTERM, lambda signum, frame: done.append("taken"))
        try:
            os.kill(os.getpid(), signal.SIGTERM)
        finally:
            signal.signal(signal.SIGTERM, saved)
        done.append(task)
        return task

    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(SystemExit) as stop:
        with Sweep("ev3bike-test-", 1, "test") as sweep:
            assert os.path.dirname(sweep.directory) == str(scratch)
            list(sweep.imap(ride, [1, 2, 3]))
    assert stop.value.code == 128 + signal.SIGTERM
    assert done == ["taken", 1]                      # the ride ended; the next did not start
    assert os.listdir(str(scratch)) == []
    # the process is ending: a second signal cannot change its status; a caller that goes on gets them back
    assert all(signal.getsignal(s) == signal.SIG_IGN for s in signals_back)
    sweep.restore_signals()
    assert signal.getsignal(signal.SIGTERM) is before


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_ride_a_signal_cuts_short_is_not_handed_back_as_whole(tmp_path, signum):
    """``rides.runtime_ride``: the runtime takes the signal for its ride (the caller's handlers never see
    it) and ends at the next tick; the caller gets :class:`RideCut`, the log moved out of the directory's
    rides (a later call with the same arguments would have handed it back), the process's handler as it was.
    The signal is a real one, to this process, while the ride runs (its log is there)."""
    import threading

    from ev3bike.testing.rides import RideCut, runtime_ride

    def send_when_riding():
        end = time.monotonic() + 60
        while not glob.glob(str(tmp_path / "logs-*" / "*.csv")) and time.monotonic() < end:
            time.sleep(0.02)
        os.kill(os.getpid(), signum)
    before = signal.getsignal(signum)
    sender = threading.Thread(target=send_when_riding)
    sender.start()
    t0 = time.monotonic()
    try:
        with pytest.raises(RideCut) as cut:
            runtime_ride(str(tmp_path), (), seed=3, duration_s=600.0)
    finally:
        sender.join()
    assert time.monotonic() - t0 < 60                       # not the 600 s asked for
    assert cut.value.signal_name == signal.Signals(signum).name
    assert signal.getsignal(signum) is before
    assert glob.glob(str(tmp_path / "logs-*" / "*.csv")) == []
    assert os.path.dirname(os.path.dirname(cut.value.log_path)) == str(tmp_path)
    with open(cut.value.log_path) as f:
        end = [line for line in f if line.startswith("# end: ")]
    assert end and end[0].startswith("# end: reason=%s " % signal.Signals(signum).name), end


def test_a_signal_between_rides_stops_the_sweep_at_once(scratch, capsys, signals_back):
    reached = []
    with pytest.raises(SystemExit) as stop:
        with Sweep("ev3bike-test-", 1, "test"):
            os.kill(os.getpid(), signal.SIGINT)
            reached.append("after the signal")
    assert stop.value.code == 128 + signal.SIGINT
    assert reached == []
    assert os.listdir(str(scratch)) == []
    err = capsys.readouterr().err
    assert err.startswith("test: stopped by SIGINT, %s" % os.path.join(str(scratch), "ev3bike-test-"))


def test_a_sweep_that_ends_leaves_no_directory_and_the_handlers_as_they_were(scratch):
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    wakeup = _wakeup_fd()
    with Sweep("ev3bike-test-", 1, "test") as sweep:
        assert list(sweep.imap(lambda t: 2 * t, [1, 2, 3])) == [2, 4, 6]
        assert os.path.isdir(sweep.directory)
    assert os.listdir(str(scratch)) == []
    assert {s: signal.getsignal(s) for s in before} == before
    assert _wakeup_fd() == wakeup                     # the sweep's pipe is no longer the wakeup fd


def _ride_or_fail(task):
    """In a worker: task 0 fails (a bug in a ride) while task 1 rides as the runtime does, its own SIGTERM
    handler up until the pool's SIGTERM comes (10 s at most)."""
    if task == 0:
        time.sleep(0.3)
        raise ValueError("a bug in the ride")
    got = []
    saved = signal.signal(signal.SIGTERM, lambda signum, frame: got.append(signum))
    try:
        end = time.monotonic() + 10
        while not got and time.monotonic() < end:
            time.sleep(0.01)
    finally:
        signal.signal(signal.SIGTERM, saved)
    return task


def test_an_error_in_a_worker_is_raised_not_taken_for_a_signal(scratch):
    """The pool's SIGTERM, which a worker's ride takes and passes on, is not the user's: the error stands."""
    t0 = time.monotonic()
    with pytest.raises(ValueError, match="a bug in the ride"):
        with Sweep("ev3bike-test-", 2, "test") as sweep:
            list(sweep.imap(_ride_or_fail, [0, 1]))
    assert time.monotonic() - t0 < 8
    assert os.listdir(str(scratch)) == []


def _wakeup_fd():
    fd = signal.set_wakeup_fd(-1)
    signal.set_wakeup_fd(fd)
    return fd
