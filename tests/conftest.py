"""Shared test fixtures: the thesis's reference numbers at each speed; real processes to signal."""
import os
import subprocess
import sys
import time

# Small (4x4) matrix work is many times slower with OpenBLAS threads fighting over
# two cores; one thread per process (subprocesses inherit it).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


# Before numpy is imported anywhere in the test process (tests/kernels.py says why).
from kernels import pin_kernels  # noqa: E402

pin_kernels()

import pytest

from benchmark_modules import strays
from thesis_reference import reference

REFERENCE_SPEEDS = [0.531, 0.3, 0.4, 0.6]


@pytest.fixture(params=REFERENCE_SPEEDS, ids=["V=%g" % v for v in REFERENCE_SPEEDS])
def thesis_reference(request):
    return reference(request.param)


class Child(object):
    """A real process under test: started, waited on until something is true, signalled, finished.

    The signal tests all do the same four things with it: start the program, wait until it is
    where the signal should hit (``wait_until``), send the signal, and collect its exit status
    and output (``finish``). Whatever happens, the fixture kills it at teardown.
    """

    def __init__(self, argv, **popen):
        popen.setdefault("stdout", subprocess.PIPE)
        popen.setdefault("stderr", subprocess.PIPE)
        popen.setdefault("text", True)
        popen.setdefault("env", dict(os.environ, OPENBLAS_NUM_THREADS="1"))
        self.proc = subprocess.Popen(argv, **popen)
        self.out = self.err = None

    def wait_until(self, condition, timeout_s=60, what="the condition"):
        """Poll ``condition()`` until true; fail (with the child's output) if it exits or time runs out."""
        deadline = time.time() + timeout_s
        while not condition():
            if self.proc.poll() is not None:
                out, err = self.proc.communicate()
                pytest.fail("the process ended (status %s) before %s:\n%s%s" % (self.proc.returncode, what, out, err))
            if time.time() > deadline:
                pytest.fail("%s not reached in %s s" % (what, timeout_s))
            time.sleep(0.02)

    def signal(self, sig):
        self.proc.send_signal(sig)

    def finish(self, timeout_s=60):
        """Wait for the exit: ``(status, stdout, stderr)``."""
        self.out, self.err = self.proc.communicate(timeout=timeout_s)
        return self.proc.returncode, self.out, self.err

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()


@pytest.fixture
def spawn():
    """``spawn(argv, **popen)`` -> a started :class:`Child`; every child is killed at teardown."""
    children = []

    def start(argv, **popen):
        child = Child(argv, **popen)
        children.append(child)
        return child

    yield start
    for child in children:
        child.kill()


@pytest.fixture
def schedule_speeds(monkeypatch):
    """Every speed the runtime hands its estimator (``KalmanPredictor.set_speed``), in order, for the
    rest of the test (or until ``monkeypatch.undo()``): the schedule steps a ride really took."""
    from ev3bike.onboard.estimator import KalmanPredictor
    taken = []
    original = KalmanPredictor.set_speed

    def recording(self, speed_mps, latency_s=None):
        taken.append(speed_mps)
        original(self, speed_mps, latency_s)

    monkeypatch.setattr(KalmanPredictor, "set_speed", recording)
    return taken


_SEEN_MODULES = set()


@pytest.fixture(autouse=True)
def no_benchmark_on_the_import_path():
    """After each test: it left no benchmark script where ``import`` finds it (benchmark_modules.strays).
    Only the modules new since the last test are looked at, so the check costs nothing to speak of."""
    yield
    found = strays(sys.modules, sys.path, _SEEN_MODULES)
    _SEEN_MODULES.update(sys.modules)
    if found:
        pytest.fail("a benchmark importable by name: " + "; ".join(found), pytrace=False)
