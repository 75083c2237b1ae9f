"""sysfs system calls per tick: the ev3 backend under the real runtime vs plain ev3dev2 properties.

    python benchmarks/syscalls.py [--json PATH]   # needs /usr/bin/strace (apt-get install strace)

Each runtime rides once over a fresh fake sysfs tree (``benchmarks/ride.py``)
under

    strace -f -qq -y -e trace=pread64,pwrite64,read,write,lseek,openat,close,fstat,newfstatat,ioctl -o TRACE

``-y`` prints the path behind every fd, so the count keeps only calls on files
of the tree (``<dir>/sys/...``), between the ``BENCH-START`` and ``BENCH-END``
markers the ride writes to stderr (start-up, device discovery and mode setting
come before). The fake kernel that plays the bike behind the files uses
``preadv``/``pwritev``/``ftruncate``, which are not traced: what is counted is
the runtime's own access to sysfs, as it would be on the brick.

The onboard runtime rides four times: telemetry off (the figure of the
README), listening for a watcher's request that never comes, streaming
every row to a loopback socket that reads them, and listening with a watcher's
requests waiting (the brick's case: it streams from the first poll that reads one,
each later poll reads and renews); socket calls (``sendto``,
``recvfrom``) count with the tree's (docs/telemetry.md: the goal is at most
0.1 more per tick than off).

Prints a table per runtime (calls per tick by syscall, and by attribute file)
and a JSON line with the figures.
"""
import collections
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import _rig  # noqa: E402
from ev3bike.testing.sweep import Sweep  # noqa: E402
TRACED = "pread64,pwrite64,read,write,lseek,openat,close,fstat,newfstatat,ioctl,sendto,recvfrom,sendmsg,recvmsg"
#: the telemetry socket, as strace -y names it
SOCKET = ("socket:", "UDP")
LINE = re.compile(r"^(?:\d+\s+)?(\w+)\((.*)$")
FD_PATH = re.compile(r"^-?\d+<([^>]*)>")
OPENAT_PATH = re.compile(r'^[^,]*,\s*"([^"]*)"')


def trace(sweep, runtime, ticks=None, extra=()):
    """One ride under strace, in ``sweep.directory`` (a child process of ``sweep.run``): (ticks, calls by
    syscall, calls by file); calls on the tree, and on sockets (the telemetry's sendto/recvfrom, counted as
    ``socket``)."""
    work = tempfile.mkdtemp(prefix="ride-", dir=sweep.directory)
    out = os.path.join(work, "trace.txt")
    cmd = ["strace", "-f", "-qq", "-y", "-e", "trace=" + TRACED, "-o", out,
           sys.executable, os.path.join(HERE, "ride.py"), "--runtime", runtime, "--dir", work] + list(extra)
    if ticks:
        cmd += ["--ticks", str(ticks)]
    sweep.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    tree = os.path.join(work, "sys") + "/"
    counting = False
    n_ticks = None
    by_call = collections.Counter()
    by_file = collections.Counter()
    with open(out) as f:
        for line in f:
            m = LINE.match(line)
            if not m:
                continue
            call, rest = m.group(1), m.group(2)
            if "BENCH-START" in rest and call == "write":
                counting = True
                continue
            if "BENCH-END" in rest and call == "write":
                n_ticks = int(re.search(r"ticks=(\d+)", rest).group(1))
                counting = False
                continue
            if not counting:
                continue
            if call in ("openat", "newfstatat"):
                pm = OPENAT_PATH.match(rest)
            else:
                pm = FD_PATH.match(rest)
            if pm and pm.group(1).startswith(SOCKET):
                by_call[call] += 1
                by_file["socket (telemetry)"] += 1
                continue
            if not pm or not pm.group(1).startswith(tree):
                continue
            by_call[call] += 1
            by_file[pm.group(1)[len(tree):].split("/", 3)[-1] if "/" in pm.group(1)[len(tree):] else
                    pm.group(1)[len(tree):]] += 1
    shutil.rmtree(work)
    return n_ticks, by_call, by_file


def table(title, ticks, counter):
    total = sum(counter.values())
    lines = ["%s: %d ticks, %d calls on the tree, %.2f per tick" % (title, ticks, total, total / ticks)]
    for key, n in counter.most_common():
        lines.append("    %-28s %8d  %6.3f/tick" % (key, n, n / ticks))
    return "\n".join(lines)


def main(argv=None):
    import argparse
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", metavar="PATH", help="also write the figures to this file")
    args = parser.parse_args(argv)
    if not shutil.which("strace"):
        print("strace not found: apt-get install strace", file=sys.stderr)
        return 2
    # the rides' trees, logs and traces go whatever ends the benchmark; a signal ends it (one line)
    with Sweep("ev3bike-syscalls-", 1, "syscalls.py") as sweep:
        return measure(args, sweep)


def measure(args, sweep):
    """The rides (:func:`trace`) and their figures, printed."""
    figures = {}
    ticks_onboard, calls, files = trace(sweep, "onboard")
    print(table("onboard (ev3 backend, kept-open fds) by syscall", ticks_onboard, calls))
    print(table("onboard by attribute", ticks_onboard, files))
    figures["onboard"] = {"ticks": ticks_onboard, "per_tick": sum(calls.values()) / ticks_onboard,
                          "by_call": dict(calls)}
    base_per_tick = figures["onboard"]["per_tick"]
    sink = _rig.TelemetrySink()
    try:
        for key, title, extra in (
                ("onboard_telemetry_listening", "onboard, telemetry listening (nobody asks)", ["--telemetry-listen"]),
                ("onboard_telemetry_streaming", "onboard, telemetry streaming to a loopback watcher",
                 ["--telemetry", sink.address]),
                ("onboard_telemetry_asked", "onboard, telemetry listening and a watcher asking (the brick's case: "
                 "12 requests queued before the ride, one read per poll)", ["--telemetry-asked", "12"])):
            ticks, calls, files = trace(sweep, "onboard", extra=extra)
            print(table(title + " by attribute", ticks, files))
            per_tick = sum(calls.values()) / ticks
            figures[key] = {"ticks": ticks, "per_tick": per_tick, "by_call": dict(calls),
                            "more_than_off_per_tick": per_tick - base_per_tick}
            print("    %.3f more per tick than with telemetry off (goal <= 0.1)" % (per_tick - base_per_tick))
    finally:
        received = sink.close()
    figures["onboard_telemetry_streaming"]["datagrams_received"] = received
    ticks_base, calls, files = trace(sweep, "baseline", ticks_onboard)
    print(table("baseline (plain ev3dev2 properties) by syscall", ticks_base, calls))
    print(table("baseline by attribute", ticks_base, files))
    figures["baseline"] = {"ticks": ticks_base, "per_tick": sum(calls.values()) / ticks_base,
                           "by_call": dict(calls)}
    figures["python"] = sys.version.split()[0]
    if args.json:
        with open(args.json, "w") as f:
            json.dump(figures, f, sort_keys=True, indent=1)
    print(json.dumps(figures, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
