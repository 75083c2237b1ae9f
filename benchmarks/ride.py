"""One ride over a fresh fake sysfs tree, with markers on stderr around the part to count.

    python benchmarks/ride.py --runtime onboard  --dir DIR
    python benchmarks/ride.py --runtime baseline --dir DIR --ticks 931

Run under strace by ``benchmarks/syscalls.py``. Before ``BENCH-START`` the tree
is built and the devices are found and configured (start-up, not ticks);
between ``BENCH-START`` and ``BENCH-END ticks=N`` is the ride. Prints the
number of ticks.
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _rig  # noqa: E402


def marker(text):
    os.write(2, (text + "\n").encode())


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runtime", choices=("onboard", "baseline"), required=True)
    parser.add_argument("--dir", required=True, help="an empty or missing directory for the tree and log")
    parser.add_argument("--ticks", type=int, default=931, help="baseline only: ticks to run")
    parser.add_argument("--telemetry", metavar="HOST:PORT", default=None,
                        help="onboard only: stream the ride's rows there (ev3bike.onboard.telemetry)")
    parser.add_argument("--telemetry-listen", action="store_true",
                        help="onboard only: listen for a watcher's request (on a free port; nobody asks)")
    parser.add_argument("--telemetry-asked", type=int, default=0, metavar="N",
                        help="onboard only: listen, with N requests of a watcher on loopback queued before the "
                             "ride (each poll reads one and renews the lease, as a watch's request once a second "
                             "would); the watcher reads the stream after the ride")
    args = parser.parse_args(argv)
    gains = _rig.load_gains()
    root = os.path.join(args.dir, "sys")
    log_dir = os.path.join(args.dir, "logs")
    os.makedirs(log_dir, exist_ok=True)
    _tree, world = _rig.make_world(root, gains.hardware)
    if args.runtime == "onboard":
        from ev3bike.hal.ev3 import Ev3Hardware
        from ev3bike.onboard.statemachine import Ride

        hw = Ev3Hardware(sysfs_root=root, clock=world)
        hw.open(gains.hardware)
        sender = _rig.telemetry_sender(args.telemetry, args.telemetry_listen or args.telemetry_asked > 0)
        watcher = None
        if args.telemetry_asked:
            import socket
            from ev3bike.onboard.telemetry import REQUEST
            watcher = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            watcher.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
            watcher.bind(("127.0.0.1", 0))
            for _ in range(args.telemetry_asked):
                watcher.sendto(REQUEST, ("127.0.0.1", sender.port))
        ride = Ride(hw, gains, log_dir, telemetry=sender)
        marker("BENCH-START")
        result = ride.run()
        ticks = result.loop["ticks"]
        marker("BENCH-END ticks=%d" % ticks)
        if watcher is not None:
            watcher.setblocking(False)
            received = 0
            try:
                while True:
                    watcher.recv(65536)
                    received += 1
            except BlockingIOError:
                pass
            watcher.close()
            print("telemetry: the watcher received %d datagrams" % received)
        hw.close()
        print("%d ticks, %s" % (ticks, result.reason))
        if sender is not None:
            print("telemetry: %d datagrams sent, %d dropped" % (sender.sent, sender.dropped))
            sender.close()
    else:
        baseline = _rig.Baseline(root, gains, world, os.path.join(log_dir, "baseline.csv"))
        marker("BENCH-START")
        baseline.run(args.ticks)
        marker("BENCH-END ticks=%d" % args.ticks)
        print("%d ticks" % args.ticks)
    world.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
