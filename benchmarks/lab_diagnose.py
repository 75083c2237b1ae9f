"""Benchmark: diagnose a 10-minute 100 Hz ride log with the whole effects library and the bike file's parameters.

    /usr/bin/time -v python benchmarks/lab_diagnose.py [LOG]

Without LOG it first rides 600 s through the real runtime on the fake backend
(PRBS dither, a hidden dead zone, the simulated bike's 2-ms steer latency) into a fresh
directory in /tmp, removed at the end (a ride kept there would be handed back by
``runtime_ride`` to a later run, whatever the code that rode it). Prints the
diagnosis time (goal: < 30 s), its CPU time (the wall time on a machine that
is not shared) and the verdict; /usr/bin/time gives the peak memory (goal: < 1 GB).
"""
import os
import sys
import time

from ev3bike.errors import UserError
from ev3bike.testing.sweep import Sweep

HERE = os.path.dirname(os.path.abspath(__file__))


def make_log(sweep, work):
    from ev3bike.testing import rides as ridegen
    t = time.time()
    path = ridegen.runtime_ride(work, ("deadzone:width=0.08",), seed=7, duration_s=600.0)
    sweep.check()
    print("ride: 600 s simulated in %.1f s wall (%.1fx real time)" % (time.time() - t, 600.0 / (time.time() - t)))
    return path


def main():
    # a signal stops it: one line, exit status 128 + its number
    # (a log given: nothing to ride, no scratch directory; else the sweep's, removed on every exit)
    with Sweep(None if len(sys.argv) > 1 else "ev3bike-lab-bench-", 1, "lab_diagnose.py") as sweep:
        try:
            if len(sys.argv) > 1:
                return _report(sys.argv[1])
            return _report(make_log(sweep, sweep.directory))
        except UserError as e:      # a log that cannot be read or replayed (its gains file gone): one line
            print("lab_diagnose.py: %s" % e, file=sys.stderr)
            return 2


def _report(path):
    """Read and diagnose the log ``path``, printing the times and the verdict."""
    from ev3bike.lab.closedloop import brick_gains
    from ev3bike.lab.diagnose import diagnose
    from ev3bike.logs import read_log
    from ev3bike.physics.model import nominal_model
    t0 = time.time()
    log = read_log(path)
    if log.meta.get("gains"):       # its replays need the gains file the brick ran: refused before the work
        brick_gains(log)
    t1, c1 = time.time(), time.process_time()
    d = diagnose(log, nominal_model())
    t2, c2 = time.time(), time.process_time()
    print("log: %s, %d ticks (%.0f s)" % (path, len(log), len(log) * log.dt_s))
    print("read: %.2f s; diagnose (%d candidates: effects and parameters): %.2f s wall, %.2f s CPU"
          % (t1 - t0, len(d.ranking), t2 - t1, c2 - c1))
    print("verdict: " + d.verdict)


if __name__ == "__main__":
    sys.exit(main())
