"""A lost IP fragment loses its datagram, and the PC marks the gap: a ride's stream through the kernel's
fragmentation and reassembly, with fragments dropped on the way.

    sudo python benchmarks/telemetry_fragments.py [--drop-every 5]

In a private network namespace (``unshare -n``, as ``cpu.py --netns``) a simulated ride streams its
datagrams (``ROWS_PER_PACKET`` rows: three IP fragments at 36 rows on the TUN device's 1500-byte link) to
the far end of a TUN device (``_netsink.TunReceiver``). Between ticks this script reads each IP packet
the device queued, drops the last fragment of every ``--drop-every``-th fragmented datagram, and writes
the others back into the device with source and destination swapped (the IP and UDP checksums are sums
over both addresses: unchanged), so that the kernel reassembles them and delivers whole datagrams to a
UDP socket on the device's own address. Those go to the PC's receiver (``ev3bike.telemetry.receiver``),
as ``ev3bike watch`` would take them. Printed: datagrams sent, fragments, fragments dropped, datagrams
delivered and lost, the copy's ``# gap:`` lines, and whether every row that arrived is the brick's row
of that tick and every row of a lost datagram is missing (nothing filled in).
"""
import argparse
import os
import socket
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _netsink  # noqa: E402
import _rig  # noqa: E402
from ev3bike.testing.sweep import Sweep  # noqa: E402


def swap_addresses(packet):
    """An IPv4 packet with its source and destination exchanged (bytes 12-15 and 16-19)."""
    return packet[:12] + packet[16:20] + packet[12:16] + packet[20:]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drop-every", type=int, default=5, metavar="K",
                        help="drop the last fragment of every K-th fragmented datagram (default 5)")
    args = parser.parse_args(argv)
    if args.drop_every < 1:
        parser.error("--drop-every: a whole number >= 1")
    status = _netsink.reexec_in_netns([os.path.abspath(__file__)] + list(sys.argv[1:] if argv is None else argv))
    if status is not None:
        return status
    # the ride's tree, log and the PC's copy go whatever ends the benchmark; a signal ends it (one line)
    with Sweep("ev3bike-fragments-", 1, "telemetry_fragments.py") as sweep:
        return fragments(args, sweep.directory)


def fragments(args, work):
    """The ride through the fragmenting TUN device (module docstring), its files in ``work``; printed."""
    from ev3bike.onboard.log import COLUMNS
    from ev3bike.telemetry.receiver import Receiver
    tun = _netsink.TunReceiver()
    pc = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    pc.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    pc.bind((_netsink.TUN_LOCAL, int(tun.address.rsplit(":", 1)[1])))
    pc.setblocking(False)
    receiver = Receiver(os.path.join(work, "pc"))
    counts = {"packets": 0, "fragments": 0, "fragmented": 0, "dropped_fragments": 0, "delivered": 0}
    lost_ids = set()

    def relay():
        moved = 0
        while True:
            try:
                packet = os.read(tun.fd, 65536)
            except BlockingIOError:
                break
            moved += 1
            counts["packets"] += 1
            if packet[0] >> 4 != 4:
                continue
            ident = packet[4:6]
            more = packet[6] & 0x20
            offset = ((packet[6] & 0x1F) << 8) | packet[7]
            if more or offset:
                counts["fragments"] += 1
                if offset == 0:
                    counts["fragmented"] += 1
                    if counts["fragmented"] % args.drop_every == 0:
                        lost_ids.add(ident)
                if not more and ident in lost_ids:      # the datagram's last fragment
                    counts["dropped_fragments"] += 1
                    continue
            os.write(tun.fd, swap_addresses(packet))
        while True:
            try:
                data, source = pc.recvfrom(65536)
            except BlockingIOError:
                break
            counts["delivered"] += 1
            receiver.datagram(data, source)
        return moved

    gains = _rig.load_gains()
    root = os.path.join(work, "sys")
    _tree, world = _rig.make_world(root, gains.hardware)
    clock = _rig.TimedClock(world, between=relay)
    sender = _rig.telemetry_sender(tun.address)
    result, _hw = _rig.onboard_ride(root, gains, clock, os.path.join(work, "logs"), telemetry=sender)
    world.close()
    relay()
    receiver.close()
    sender.close()
    tun.close()
    pc.close()
    copy = receiver.finished[0]
    tick = COLUMNS.index("tick")

    def rows(path):
        with open(path) as f:
            lines = [l for l in f.read().splitlines() if l and not l.startswith("#")][1:]
        return dict((int(l.split(",")[tick]), l) for l in lines)

    brick, got = rows(result.log_path), rows(copy.path)
    with open(copy.path) as f:
        gaps = [l for l in f.read().splitlines() if l.startswith("# gap:")]
    same = all(brick[k] == line for k, line in got.items())
    print("datagrams sent %d (%d of them in fragments), IP packets %d, fragments %d; dropped: %d fragments "
          "(the last one of one fragmented datagram in %d)"
          % (sender.sent, counts["fragmented"], counts["packets"], counts["fragments"], counts["dropped_fragments"],
             args.drop_every))
    print("delivered by the kernel %d datagrams: %d lost, each for one lost fragment"
          % (counts["delivered"], sender.sent - counts["delivered"]))
    print("the copy: %d of the brick's %d rows, %d missing; %d '# gap:' lines, %d datagrams lost in them (%s)"
          % (len(got), len(brick), len(brick) - len(got), len(gaps), copy.lost,
             "every row that came is the brick's row of that tick" if same else "ROWS DIFFER"))
    for line in gaps[:5]:
        print("  " + line)
    return 0 if same and copy.lost == sender.sent - counts["delivered"] == counts["dropped_fragments"] else 1


if __name__ == "__main__":
    sys.exit(main())
