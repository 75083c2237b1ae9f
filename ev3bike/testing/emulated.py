"""The emulated brick: ev3bike's onboard program on Debian's armel CPython under qemu-arm (PC only).

``benchmarks/emulated_brick/setup.sh`` (as root, Debian 12) puts into a cache
folder (:func:`default_cache`): the armel interpreter and libraries unpacked
from Debian's packages (``root/``), python-ev3dev2 and filterpy as pure Python
(``site/``), and ``libicount.so``, our qemu TCG plugin
(``benchmarks/emulated_brick/icount.c``) that counts guest instructions and logs
every system call with the count at that moment.

:func:`run_guest` starts ``qemu-arm -cpu arm926 -L ROOT ROOT/usr/bin/python3.11``
on :mod:`ev3bike.testing.emulated_guest` with the plugin, and plays the guest's
clock from this process, in lock step: the guest's ``time.monotonic`` returns
the simulated time and its ``time.sleep`` (the only way the runtime's
:class:`ev3bike.hal.ev3.MonotonicClock` waits) sends the deadline down a pipe;
here :meth:`SysfsWorld.sleep_until` advances the simulated bike behind the fake
sysfs tree to it and answers, and only then does the guest read its sensors.
The guest reads and writes the tree's files itself (qemu-user passes file
system calls through), so the ride is the real one: python-ev3dev2 finds the
devices, the ev3 backend's kept-open fds do the ticks, the log is the usual one.

:func:`read_trace` reads the plugin's log; :func:`analyse` cuts it into ticks at
the clock's markers and into parts of a tick at the guest's part markers
(:mod:`ev3bike.testing.emulated_guest` says which syscalls those are).
"""
import collections
import os
import shutil
import subprocess
import sys
import tempfile
import threading

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
QEMU = shutil.which("qemu-arm") or "/usr/bin/qemu-arm"
GUEST = os.path.join(os.path.dirname(os.path.abspath(__file__)), "emulated_guest.py")
SETUP = os.path.join(REPO, "benchmarks", "emulated_brick", "setup.sh")
#: The guest's interpreter, inside the unpacked armel tree.
GUEST_PYTHON = os.path.join("usr", "bin", "python3.11")

class Abi(collections.namedtuple("Abi", "name read write lseek pread64 pwrite64 code_arg")):
    """System call numbers the analysis looks at; ``code_arg``: which argument of ``lseek`` holds a marker's code.

    On 32-bit ARM Python's ``os.lseek`` is ``_llseek(fd, offset_high, offset_low, ...)``,
    on x86-64 ``lseek(fd, offset, whence)``.
    """

    def marker_code(self, s, marker_fd):
        """The code of the marker ``s`` on ``marker_fd``, or None when ``s`` is no marker."""
        if s.num != self.lseek or s.a1 != marker_fd:
            return None
        return s.a3 if self.code_arg == 3 else s.a2


ARM = Abi("arm", read=3, write=4, lseek=140, pread64=180, pwrite64=181, code_arg=3)
X86_64 = Abi("x86_64", read=0, write=1, lseek=8, pread64=17, pwrite64=18, code_arg=2)
#: The ARM numbers, for the tests.
SYS_READ, SYS_WRITE, SYS_LLSEEK, SYS_PREAD64, SYS_PWRITE64 = 3, 4, 140, 180, 181

#: Marker codes (the offset of an ``lseek`` on the guest's /dev/null fd; see emulated_guest).
CLOCK_ENTER, CLOCK_LEAVE = 1, 2
CAL_MARK = 3
CAL_START, CAL_END = 900, 999
CAL_LOOPS = 200    # emulated_guest.CAL_LOOPS
PART_BASE = 10


def default_cache():
    """``$EV3BIKE_EMU_CACHE``, else ``~/.cache/ev3bike/emulated-brick`` (where setup.sh puts everything)."""
    return os.environ.get("EV3BIKE_EMU_CACHE") or os.path.join(
        os.path.expanduser("~"), ".cache", "ev3bike", "emulated-brick")


def plugin_path(cache):
    return os.path.join(cache, "libicount.so")


def missing(cache=None):
    """Why the emulated brick cannot run here (one line), or None when it can."""
    cache = cache or default_cache()
    if not os.path.exists(QEMU):
        return "qemu-arm is not installed (apt-get install qemu-user; see %s)" % SETUP
    for what, path in (("the armel CPython", os.path.join(cache, "root", GUEST_PYTHON)),
                       ("the icount plugin", plugin_path(cache)),
                       ("python-ev3dev2 for the guest", os.path.join(cache, "site", "ev3dev2"))):
        if not os.path.exists(path):
            return "%s is missing from %s (run: bash %s)" % (what, cache, SETUP)
    return None


# -- the plugin's log ---------------------------------------------------------------
Syscall = collections.namedtuple("Syscall", "count num a1 a2 a3 blocks mem")


class Trace(object):
    """The icount plugin's log: ``syscalls`` in order; at exit ``total`` instructions,
    ``blocks`` (translation blocks executed: one per branch) and ``mem`` (memory accesses)."""

    def __init__(self, syscalls, total, blocks=None, mem=None):
        self.syscalls = syscalls
        self.total = total
        self.blocks = blocks
        self.mem = mem


def read_trace(path):
    syscalls = []
    total = blocks = mem = None
    with open(path) as f:
        for line in f:
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "S":
                syscalls.append(Syscall(*(int(p) for p in parts[1:8])))
            elif parts[0] == "E":
                # The last one wins (exit_group, then atexit).
                total, blocks, mem = (int(p) for p in parts[1:4])
    return Trace(syscalls, total, blocks, mem)


# -- the lock-step clock ----------------------------------------------------------------
class _ClockServer(object):
    """Plays the guest's clock: each request is a deadline; the world advances to it, then answers.

    ``deadlines`` are the requests in order; ``fds`` maps the guest's file
    descriptors to their paths, read from /proc when the first request comes
    (the hardware is open by then, the log too).
    """

    def __init__(self, world, req_r, rep_w):
        self.world = world
        self.req = os.fdopen(req_r, "rb", buffering=0)
        self.rep = rep_w
        self.deadlines = []
        self.fds = {}
        self.error = None
        self.pid = None

    def _snapshot_fds(self):
        base = "/proc/%d/fd" % self.pid
        try:
            for name in os.listdir(base):
                try:
                    self.fds[int(name)] = os.readlink(os.path.join(base, name))
                except OSError:
                    pass
        except OSError:
            pass

    def serve(self):
        try:
            os.write(self.rep, b"%r\n" % self.world.now())
            buf = b""
            while True:
                chunk = self.req.read(4096)
                if not chunk:
                    return
                buf += chunk
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    t = float(line)
                    if not self.deadlines:
                        self._snapshot_fds()
                    self.deadlines.append(t)
                    self.world.sleep_until(t)
                    os.write(self.rep, b"k\n")
        except BrokenPipeError:
            return
        except Exception as exc:       # reported by run_guest: the guest would only see a closed pipe
            self.error = exc
        finally:
            try:
                os.close(self.rep)
            except OSError:
                pass


class GuestRun(object):
    """What :func:`run_guest` returns: exit status, output, the trace, the clock's deadlines and fds."""

    def __init__(self, returncode, stdout, stderr, trace, deadlines, fds, abi=None):
        self.returncode = returncode
        self.stdout = stdout
        self.stderr = stderr
        self.trace = trace
        self.deadlines = deadlines
        self.fds = fds
        self.abi = abi or ARM


def brick_bundle(out_dir):
    """Build deploy/deploy.py's bundle (the files the brick gets) into ``out_dir``; return ``out_dir``."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("_ev3bike_deploy", os.path.join(REPO, "deploy", "deploy.py"))
    deploy = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(deploy)
    deploy.build_bundle(out_dir)
    return out_dir


def run_guest(args, world, cache=None, trace_path=None, parts=False, timeout=1800, cwd=None, python=None,
              code_dir=None):
    """Run ``emulated_guest.py ARGS`` on the emulated brick with ``world`` as its clock.

    ``args`` start with the guest's mode (``onboard`` and ``python3 -m ev3bike``'s
    arguments, or ``baseline``); ``parts`` wraps the tick's parts in markers.
    ``code_dir``: the folder the guest imports ``ev3bike`` from (default: this
    checkout; :func:`brick_bundle` makes the brick's bundle); it is also the
    guest's working directory unless ``cwd`` says otherwise, as ``cd ~/ev3bike``
    on the brick. ``python``: instead of the brick, run this host (x86-64) interpreter under
    ``qemu-x86_64`` with the same plugin (to compare interpreter versions);
    :attr:`GuestRun.abi` says which.
    """
    cache = cache or default_cache()
    why = missing(cache)
    if why:
        raise RuntimeError(why)
    root = os.path.join(cache, "root")
    own_trace = trace_path is None
    if own_trace:
        fd, trace_path = tempfile.mkstemp(suffix=".icount")
        os.close(fd)
    req_r, req_w = os.pipe()
    rep_r, rep_w = os.pipe()
    # The checkout stays on the path after code_dir: the baseline's benchmarks/_rig.py is there.
    site = [code_dir or REPO, os.path.join(cache, "site")]
    if python:
        # yaml for a host interpreter: the tree's PyYAML on its own (pure Python; its C part is ARM).
        site.append(os.path.join(cache, "site-yaml"))
    env = {"PATH": "/usr/bin:/bin", "LANG": "C.UTF-8", "HOME": os.environ.get("HOME", "/root"),
           "EV3BIKE_EMU_CLOCK": "%d,%d" % (req_w, rep_r),
           "EV3BIKE_EMU_PATH": os.pathsep.join(site),
           "EV3BIKE_EMU_PARTS": "1" if parts else "0",
           "OPENBLAS_NUM_THREADS": "1"}
    plugin = ["-plugin", "%s,out=%s" % (plugin_path(cache), trace_path)]
    if python:
        cmd = [shutil.which("qemu-x86_64") or "/usr/bin/qemu-x86_64"] + plugin + [python, "-I", "-S", GUEST]
    else:
        cmd = [QEMU, "-cpu", "arm926", "-L", root] + plugin + [os.path.join(root, GUEST_PYTHON), "-I", "-S", GUEST]
    cmd += list(args)
    server = _ClockServer(world, req_r, rep_w)
    proc = subprocess.Popen(cmd, env=env, pass_fds=(req_w, rep_r), cwd=cwd or code_dir or REPO,
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    server.pid = proc.pid
    os.close(req_w)
    os.close(rep_r)
    thread = threading.Thread(target=server.serve, daemon=True)
    thread.start()
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        raise RuntimeError("the emulated brick took more than %d s:\n%s" % (timeout, err.decode(errors="replace")))
    except BaseException:
        # a signal's exception (a benchmark's sweep stopping): the emulated brick goes with it, not on riding
        # in lock-step with a clock thread that is about to go, and its trace file with it
        proc.kill()
        proc.communicate()
        if own_trace:
            os.unlink(trace_path)
        raise
    thread.join(timeout=10)
    if server.error is not None:
        raise RuntimeError("the lock-step clock failed: %r" % (server.error,))
    trace = read_trace(trace_path)
    if own_trace:
        os.unlink(trace_path)
    return GuestRun(proc.returncode, out.decode(errors="replace"), err.decode(errors="replace"),
                    trace, server.deadlines, server.fds, X86_64 if python else ARM)


# -- analysis ------------------------------------------------------------------------------
def markers(trace, marker_fd, abi=ARM):
    """``[(count, code)]``: the guest's marker lseeks on ``marker_fd`` (offset = code)."""
    out = []
    for s in trace.syscalls:
        code = abi.marker_code(s, marker_fd)
        if code is not None:
            out.append((s.count, code))
    return out


def calibration(trace, marker_fd, abi=ARM):
    """What a marker and a part wrapper cost the guest, from its calibration block (emulated_guest.calibrate).

    Returns instructions per call: ``marker`` (one ``os.lseek`` from Python),
    ``call`` (a plain method call), ``wrapped`` (the same method wrapped in
    markers) and ``inside`` (median instructions between a wrapper's two
    markers). A wrapped part's own instructions are its count less
    ``inside - call`` per call; the instructions outside parts carry
    ``wrapped - inside`` per wrapped call.
    """
    first = {}
    inside = []
    opened = None
    for count, code in markers(trace, marker_fd, abi):
        if CAL_START <= code <= CAL_END:
            first.setdefault(code, count)
        if code == 990:
            opened = count
        elif code == 991 and opened is not None:
            inside.append(count - opened)
            opened = None
    need = list(range(900, 908))
    if any(c not in first for c in need) or not inside:
        raise RuntimeError("the guest's calibration block is incomplete")
    n = float(CAL_LOOPS)
    empty = first[901] - first[900]

    def per(a, b):
        return (first[b] - first[a] - empty) / n

    inside.sort()
    return {"marker": per(902, 903), "call": per(904, 905), "wrapped": per(906, 907),
            "inside": float(inside[len(inside) // 2])}


def tick_segments(trace, marker_fd, abi=ARM):
    """``[(start_index, end_index)]`` into ``trace.syscalls``: from each clock leave to the next clock enter.

    A tick's work is what the guest runs between the moment its clock returns
    from a sleep and the moment it asks for the next one.
    """
    segs = []
    leave = None
    for i, s in enumerate(trace.syscalls):
        code = abi.marker_code(s, marker_fd)
        if code == CLOCK_LEAVE:
            leave = i
        elif code == CLOCK_ENTER and leave is not None:
            segs.append((leave, i))
            leave = None
    return segs


def split_parts(trace, start, end, marker_fd, names, abi=ARM):
    """Instructions of ``trace.syscalls[start..end]`` by part (innermost marked part, else ``"other"``),
    and the number of wrapped calls of each part."""
    out = collections.Counter()
    stack = []
    calls = collections.Counter()
    prev = trace.syscalls[start].count
    for s in trace.syscalls[start + 1:end + 1]:
        out[stack[-1] if stack else "other"] += s.count - prev
        prev = s.count
        code = abi.marker_code(s, marker_fd)
        if code is not None and PART_BASE <= code < CAL_START:
            if (code - PART_BASE) % 2 == 0:
                part = names[(code - PART_BASE) // 2]
                stack.append(part)
                calls[part] += 1
            elif stack:
                stack.pop()
    return out, calls


def announced(run):
    """What the guest announced on its ``EMU key=value ...`` lines: ``marker`` (its marker fd), ``parts``."""
    found = {}
    for line in run.stdout.splitlines():
        if line.startswith("EMU "):
            found.update(kv.split("=", 1) for kv in line.split()[1:])
    if "marker" not in found:
        raise RuntimeError("the guest did not announce its marker fd:\n" + run.stderr[-2000:])
    return found


if __name__ == "__main__":     # pragma: no cover - a quick check of the set-up
    print(missing() or "the emulated brick is ready in %s" % default_cache())
    sys.exit(0)
