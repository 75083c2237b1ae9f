"""A sweep of rides that stops when asked: SIGINT (Ctrl-C), SIGTERM, SIGHUP or SIGQUIT ends it, its scratch
directory removed, with one line and exit status 128 + the signal's number (as the runtime's own).

The benchmarks' sweeps ride the simulated bike through the real runtime in-process
(``ev3bike.onboard.main.main``), ride after ride. For the ride it runs, the runtime takes those four
signals (the bike's graceful stop: motors off, kickstand down, the log closed) and gives the previous
handlers back after it, so a signal that comes during a ride is spent there and a sweep that only had
handlers would ride on. :class:`Sweep` also sets a pipe as the process's signal wakeup fd
(``signal.set_wakeup_fd``: the interpreter writes the signal's number there for every signal that has a
Python handler, whichever handler that is): :meth:`Sweep.check`, after each ride, stops the sweep when a
ride took a signal; a signal between rides stops it at once (the sweep's own handler).

With ``jobs > 1`` :meth:`Sweep.imap` runs the tasks in forked worker processes
(``multiprocessing.Pool``). A worker ignores SIGINT between rides (Ctrl-C reaches the whole process group;
the sweep's process stops the workers) and dies on the others; a signal one of its rides took ends the
worker after that task and is passed on to the sweep's process, so a worker signalled alone stops the
sweep too rather than leave it waiting for a task that never comes back. To stop, the sweep terminates the
pool (SIGTERM: a worker's ride stops at its next tick, its log closed, then the worker ends).

A sweep whose rides are child processes (``startup.py``'s ``python -m ev3bike``, ``syscalls.py``'s strace and
the ride it traces) runs them with :meth:`Sweep.run`: on a stop it sends SIGTERM (the runtime's graceful
stop) to the child and every process the child had started, and waits until they are gone, so that none is
left writing into the scratch directory as it is removed.
"""
import functools
import multiprocessing
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

# The signals that stop a sweep are the ones the runtime takes during a ride: its own list.
from ev3bike.onboard.main import STOP_SIGNALS


class Stopped(BaseException):
    """A stopping signal came (raised inside the sweep; :class:`Sweep` turns it into its exit). Not an
    ``Exception``, as KeyboardInterrupt is not: a ride the benchmark runs itself (``statemachine.Ride``, no
    runtime's handlers) takes an ``Exception`` out of its tick for a fault and ends as if whole; this goes
    through it (its ``finally`` stops the motors and closes the log) to the sweep."""

    def __init__(self, signum):
        BaseException.__init__(self, signum)
        self.signum = signum


class SignalPipe(object):
    """A non-blocking pipe set as this process's signal wakeup fd; :meth:`taken` reads what came."""

    def __init__(self):
        self.read_fd, self.write_fd = os.pipe()
        os.set_blocking(self.read_fd, False)
        os.set_blocking(self.write_fd, False)       # the interpreter requires it
        self.previous = signal.set_wakeup_fd(self.write_fd)

    def taken(self):
        """The first stopping signal written since the last call, or None."""
        found = None
        while True:
            try:
                data = os.read(self.read_fd, 512)
            except BlockingIOError:
                return found
            if not data:
                return found
            for signum in data:
                if found is None and signum in STOP_SIGNALS:
                    found = signum

    def close(self):
        signal.set_wakeup_fd(self.previous)
        os.close(self.read_fd)
        os.close(self.write_fd)


#: How long a child process stopped by :meth:`Sweep.run` (and what it started) has to end before SIGKILL.
STOP_WAIT_S = 10.0


def descendants(pid):
    """The processes ``pid`` started, and theirs, now (``/proc/PID/task/TID/children``; Linux)."""
    found = []
    todo = [pid]
    while todo:
        parent = todo.pop()
        try:
            tasks = os.listdir("/proc/%d/task" % parent)
        except OSError:
            continue                                # gone meanwhile
        for tid in tasks:
            try:
                with open("/proc/%d/task/%s/children" % (parent, tid)) as f:
                    children = [int(c) for c in f.read().split()]
            except OSError:
                continue
            found.extend(children)
            todo.extend(children)
    return found


def _running(pid):
    """Whether ``pid`` still runs (not a zombie: a zombie has closed its files and will write nothing)."""
    try:
        with open("/proc/%d/stat" % pid) as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def stop_process(proc, wait_s=STOP_WAIT_S):
    """SIGTERM to the child ``proc`` (a :class:`subprocess.Popen`) and to every process it had started (strace
    with ``-o FILE`` blocks the signal itself and ends when the command it traces does); wait until they have
    ended, SIGKILL to any still there after ``wait_s``."""
    started = descendants(proc.pid)
    for pid in started:
        try:
            os.kill(pid, signal.SIGTERM)
        except OSError:
            pass                                    # ended meanwhile
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    end = time.monotonic() + wait_s
    try:
        proc.wait(wait_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    for pid in started:
        while _running(pid):
            if time.monotonic() > end:
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass
                break
            time.sleep(0.01)


def remove_tree(directory, wait_s=2.0):
    """Remove ``directory``, again while something (a process a terminal's Ctrl-C is still ending) adds to it
    during the removal, for ``wait_s`` at most."""
    end = time.monotonic() + wait_s
    while True:
        shutil.rmtree(directory, ignore_errors=True)
        if not os.path.lexists(directory) or time.monotonic() > end:
            return
        time.sleep(0.02)


#: A worker's pipe (set by :func:`_worker_start` in each worker process).
_WORKER_PIPE = []


def _worker_start():
    """A pool worker's start: its own wakeup pipe (the inherited one is the sweep's), SIGINT ignored between
    rides, the other stopping signals' default action (the end of the process)."""
    signal.set_wakeup_fd(-1)
    for signum in STOP_SIGNALS:
        signal.signal(signum, signal.SIG_IGN if signum == signal.SIGINT else signal.SIG_DFL)
    _WORKER_PIPE[:] = [SignalPipe()]


def _in_worker(fn, task):
    """``fn(task)`` in a pool worker; if one of its rides took a stopping signal, pass the signal to the sweep's
    process and end this one (its result, likely of a ride cut short, is not wanted)."""
    try:
        result = fn(task)
    except Exception:
        signum = _WORKER_PIPE[0].taken()
        if signum is None:
            raise
    else:
        signum = _WORKER_PIPE[0].taken()
    if signum is not None:
        os.kill(os.getppid(), signum)
        os._exit(128 + signum)
    return result


class Sweep(object):
    """A sweep's scratch directory (``directory``, made on entry, removed on exit whatever happens; none for a
    ``prefix`` of None) and its signal watch (module docstring).

    ``imap(fn, tasks)`` yields ``fn(task)`` in the tasks' order, in this process (``jobs`` 1) or in ``jobs``
    forked workers (made at the first ``imap``, so that what the caller reads before it is inherited);
    ``ridden`` is for the caller to add up the simulated seconds. On a stopping signal the ``with`` block
    ends with one line on stderr and ``SystemExit(128 + signal number)``, the stopping signals then ignored
    (:meth:`restore_signals` gives the previous handlers back).
    """

    def __init__(self, prefix, jobs=1, name=None):
        self.prefix = prefix
        self.jobs = max(1, int(jobs))
        self.name = name or os.path.basename(sys.argv[0] or "sweep")
        self.directory = None
        self.ridden = 0.0
        self.signum = None
        self._closing = False
        self._terminating = False
        self._pool = None
        self._saved = {}
        self._pipe = None

    def _handler(self, signum, frame):
        if self._terminating:
            return      # a worker's ride took the pool's SIGTERM and passes it on: not the user's
        if self.signum is None:
            self.signum = signum
        if not self._closing:
            self._closing = True            # a second signal does not cut the cleanup short
            raise Stopped(signum)

    def __enter__(self):
        try:
            for signum in STOP_SIGNALS:
                self._saved[signum] = signal.signal(signum, self._handler)
            self._pipe = SignalPipe()
            if self.prefix is not None:
                self.directory = tempfile.mkdtemp(prefix=self.prefix)
        except BaseException:
            self.__exit__(*sys.exc_info())
            raise
        return self

    def check(self):
        """Raise :class:`Stopped` if a ride took a stopping signal since the last check."""
        signum = self._pipe.taken()
        if signum is not None:
            self._handler(signum, None)

    def imap(self, fn, tasks):
        if self.jobs == 1:
            return self._here(fn, tasks)
        if self._pool is None:
            self._pool = multiprocessing.get_context("fork").Pool(self.jobs, initializer=_worker_start)
        # submitted at once (the pool's imap), so that two maps asked for in a row share the workers
        return self._pool.imap(functools.partial(_in_worker, fn), tasks)

    def run(self, cmd, check=False, capture_output=False, **popen):
        """``subprocess.run(cmd, check=..., capture_output=...)`` with the child stopped as the sweep stops
        (module docstring: :func:`stop_process`). ``popen``: more of :class:`subprocess.Popen`'s arguments."""
        if capture_output:
            popen.update(stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        proc = subprocess.Popen(cmd, **popen)
        try:
            out, err = proc.communicate()
        except BaseException:
            stop_process(proc)
            raise
        if check and proc.returncode:
            raise subprocess.CalledProcessError(proc.returncode, cmd, out, err)
        return subprocess.CompletedProcess(cmd, proc.returncode, out, err)

    def _here(self, fn, tasks):
        for task in tasks:
            result = fn(task)
            self.check()
            yield result

    def __exit__(self, exc_type, exc, tb):
        self._closing = True
        if self._pipe is not None and self.signum is None:
            self.signum = self._pipe.taken()        # a ride took one and an error, not a check, ended the block
        try:
            if self._pool is not None:
                if self.signum is None and exc_type is None:
                    self._pool.close()
                else:
                    self._terminating = True
                    self._pool.terminate()
                self._pool.join()                   # the workers reaped: their CPU time is in RUSAGE_CHILDREN
        finally:
            if self.directory is not None:
                remove_tree(self.directory)
            if self._pipe is not None:
                self._pipe.close()
            if self.signum is None:
                self.restore_signals()
            else:
                # The process ends with 128 + this signal: from here on the stopping signals are ignored, so
                # that a second one (during the interpreter's exit, long under load) cannot end it by the
                # default action with another status. A caller that catches the SystemExit and goes on gives
                # them back with restore_signals().
                for signum in self._saved:
                    signal.signal(signum, signal.SIG_IGN)
                sys.stderr.write("%s: stopped by %s%s\n" % (
                    self.name, signal.Signals(self.signum).name,
                    ", %s removed" % self.directory if self.directory else ""))
                sys.stderr.flush()
        if self.signum is None:
            return False
        raise SystemExit(128 + self.signum)

    def restore_signals(self):
        """Give back the handlers the sweep found (on leaving a sweep that was not stopped; after a stop, for a
        caller that catches its SystemExit and goes on)."""
        for signum, old in self._saved.items():
            signal.signal(signum, old)
