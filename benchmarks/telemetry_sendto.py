"""One ``sendto`` of a telemetry datagram, cold and warm, by size and by socket kind, to a TUN device.

    sudo python benchmarks/telemetry_sendto.py [--n 400]

In a private network namespace (``unshare -n``, as ``cpu.py --netns``), to the far end of a TUN device
(``_netsink.TunReceiver``, a 1500-byte link: datagrams over 1472 bytes go as IP fragments). Each
measurement first sweeps 8 MB and computes a little (as the simulated bike does between two ticks:
the send path is then cold), times one send (process time: user and kernel), then times a second
one at once (warm). Sizes: one to four fragments' worth; kinds: ``sendto`` on an unconnected socket
(the brick's), the same with the host as bytes, and ``connect`` + ``send`` (no address per send; not
what the brick does: a connected UDP socket hears only its peer). Prints the median, the lower
quartile and the smallest of each, in microseconds.
"""
import argparse
import os
import socket
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _netsink  # noqa: E402

SIZES = (1090, 2170, 3250, 4330)


def sweep(junk):
    """What runs between two ticks, roughly: memory and Python work."""
    junk[::64] = bytes(len(junk) // 64)
    s = 0
    for i in range(3000):
        s += i * i
    return s


def measure(rx, size, kind, n, junk):
    host, port = rx.address.rsplit(":", 1)
    dest = (host.encode("ascii") if kind == "sendto, bytes host" else host, int(port))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setblocking(False)
    if kind == "connect + send":
        sock.connect(dest)
        send = sock.send
        args = ()
    else:
        send = sock.sendto
        args = (dest,)
    data = b"x" * size
    cold, warm = [], []
    clock = time.process_time
    try:
        for _ in range(n):
            sweep(junk)
            t0 = clock()
            send(data, *args)
            t1 = clock()
            send(data, *args)
            t2 = clock()
            cold.append(t1 - t0)
            warm.append(t2 - t1)
            rx.drain()
    finally:
        sock.close()
    cold.sort()
    warm.sort()
    return [(xs[len(xs) // 2] * 1e6, xs[len(xs) // 4] * 1e6, xs[0] * 1e6) for xs in (cold, warm)]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=400, help="sends of each size and kind (default 400)")
    args = parser.parse_args(argv)
    status = _netsink.reexec_in_netns([os.path.abspath(__file__)] + list(sys.argv[1:] if argv is None else argv))
    if status is not None:
        return status
    rx = _netsink.TunReceiver()
    junk = bytearray(8 << 20)
    print("%-20s %6s   cold: median / quartile / smallest   warm: median / quartile / smallest (us)" % ("", "bytes"))
    try:
        for size in SIZES:
            for kind in ("sendto", "sendto, bytes host", "connect + send"):
                (c, w) = measure(rx, size, kind, args.n, junk)
                print("%-20s %6d   %6.1f / %5.1f / %5.1f               %6.1f / %5.1f / %5.1f"
                      % (kind, size, c[0], c[1], c[2], w[0], w[1], w[2]), flush=True)
    finally:
        rx.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
