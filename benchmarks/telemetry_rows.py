"""The stream's CPU per tick against the rows in a datagram: TUN rides at several ``ROWS_PER_PACKET``.

    sudo python benchmarks/telemetry_rows.py [--repeat 30] [--rows 12,24,36]

Runs itself again in a private network namespace (``unshare -n``, as ``cpu.py --netns``) and rides,
interleaved in a seeded shuffled order each repeat: telemetry off, the plain baseline, and a ride
streaming to a TUN device (``_netsink.TunReceiver``: the kernel's send path, no receive side) for
each row count (``ev3bike.onboard.telemetry.ROWS_PER_PACKET`` set between rides; the datagram is
``cpu.run_onboard``'s). For each it prints the run phase's envelope (each tick's smallest CPU over
the repeats, then the mean; docs/benchmarks.md "The envelope") against the baseline's, the
difference against off, and where that falls: per tick that sends a datagram, per other tick.
The datagram's size in IP fragments is the device's count of packets per datagram.
``--idle-read`` adds off rides whose receiver is read after every tick, as ``cpu.py`` read it before
2026-12-20 (session 6): what that untimed read costs the next tick. ``--beside-sweep-mb M`` runs a competing process for the whole measurement (it sweeps M MB of memory,
evicting the shared caches, and computes; killed by its pid at the end): a load of one's own.
"""
import argparse
import os
import random
import statistics
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _netsink  # noqa: E402
import _rig  # noqa: E402
import cpu  # noqa: E402
from ev3bike.testing.sweep import Sweep  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=30)
    parser.add_argument("--rows", default="12,24,36", help="row counts per datagram, comma-separated")
    parser.add_argument("--idle-read", action="store_true",
                        help="also off rides whose (idle) receiver is read after every tick")
    parser.add_argument("--beside-sweep-mb", type=int, default=0, metavar="M",
                        help="a competing process sweeping M MB and computing while the rides run")
    args = parser.parse_args(argv)
    sizes = [int(x) for x in args.rows.split(",")]
    status = _netsink.reexec_in_netns([os.path.abspath(__file__)] + list(sys.argv[1:] if argv is None else argv))
    if status is not None:
        return status
    competitor = None
    # the rides' trees and logs go whatever ends the benchmark, the competing process too; a signal ends it
    # (one line)
    with Sweep("ev3bike-rows-", 1, "telemetry_rows.py") as sweep:
        if args.beside_sweep_mb:
            competitor = subprocess.Popen([sys.executable, "-c", SWEEP % (args.beside_sweep_mb << 20)])
        try:
            return measure(args, sizes, sweep.directory)
        finally:
            if competitor is not None:
                competitor.kill()
                competitor.wait()


#: The competing process: sweeps a buffer one byte a cache line, then computes; at most 900 s, and not after
#: its benchmark is gone (killed by it; a terminal's Ctrl-C, which reaches the whole group, is the benchmark's).
SWEEP = """
import os, signal, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
parent = os.getppid()
buf = bytearray(%d)
end = time.monotonic() + 900
x = 0
while time.monotonic() < end and os.getppid() == parent:
    buf[::64] = bytes(len(buf) // 64)
    for i in range(20000):
        x += i * i
"""


def measure(args, sizes, scratch):
    """The rides (their trees and logs in ``scratch``) and the figures, printed."""
    from ev3bike.onboard import telemetry
    gains = _rig.load_gains()
    rx = _netsink.TunReceiver()
    kinds = ["off", "baseline"] + (["offread"] if args.idle_read else []) + ["rows%d" % n for n in sizes]
    rides = dict((k, []) for k in kinds)
    packets = {}
    ticks = [None]

    def one(kind):
        if kind == "off":
            r = cpu.run_onboard(gains, scratch=scratch)
            ticks[0] = r["ticks"]
            return r
        if kind == "baseline":
            return cpu.run_baseline(gains, ticks[0], scratch=scratch)
        if kind == "offread":
            return cpu.run_onboard(gains, between=rx.drain, read_every_tick=True, scratch=scratch)
        telemetry.ROWS_PER_PACKET = int(kind[4:])
        before = rx.received
        r = cpu.run_onboard(gains, telemetry=rx.address, between=rx.drain, scratch=scratch)
        packets[kind] = (rx.received - before) / float(max(r["sent"], 1))
        return r

    for kind in kinds:              # warm-up
        one(kind)
    for rep in range(args.repeat):
        for kind in random.Random(rep).sample(kinds, len(kinds)):
            rides[kind].append(one(kind))
    rx.close()
    base = cpu.phase_mean(cpu.envelope(rides["baseline"])[0], None) * 1e6
    off, phases, _same = cpu.envelope(rides["off"])
    off_run = cpu.phase_mean(off, phases, "run") * 1e6
    print("%d repeats; run phase, envelope: baseline %.1f us (whole ride), telemetry off %.2f us (1/%.2f)"
          % (args.repeat, base, off_run, base / off_run))
    if args.idle_read:
        env, ph, _same = cpu.envelope(rides["offread"])
        run = cpu.phase_mean(env, ph, "run") * 1e6
        print("  off, its idle receiver read after every tick: run %.2f us (1/%.2f), %+.2f us against off"
              % (run, base / run, run - off_run))
    for kind in [k for k in kinds[2:] if k != "offread"]:
        env, ph, same = cpu.envelope(rides[kind])
        run = cpu.phase_mean(env, ph, "run") * 1e6
        sending = set(rides[kind][0]["sending_ticks"])
        run_ix = [i for i in range(min(len(env), len(off))) if ph[i] == "run"]
        s_ix = [i for i in run_ix if i in sending]
        o_ix = [i for i in run_ix if i not in sending]
        print("  %2d rows a datagram (%.1f IP packets each, %d datagrams a ride): run %.2f us (1/%.2f), %+.2f us "
              "against off: %+.1f us on each of the %d ticks that send, %+.2f us on each other%s"
              % (int(kind[4:]), packets[kind], rides[kind][-1]["sent"], run, base / run, run - off_run,
                 statistics.mean(env[i] - off[i] for i in s_ix) * 1e6, len(s_ix),
                 statistics.mean(env[i] - off[i] for i in o_ix) * 1e6, "" if same else " (phases differ!)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
