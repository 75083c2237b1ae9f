"""Where a benchmarked telemetry stream goes: receivers that cost the sender nothing but the kernel's own path.

Two destinations for the ride's datagrams, each drained by the benchmark between ticks
(inside the world's step, which no tick's CPU includes; see ``_rig.TimedClock``'s ``between``),
so that no second process shares the cores and nobody is woken per datagram:

* :class:`LoopbackReceiver`, a UDP socket on 127.0.0.1. On loopback the kernel delivers each
  datagram inside the sender's ``sendto`` (``loopback_xmit`` -> ``netif_rx`` -> the receive
  softirq, run when the sender's system call re-enables bottom halves): the IP and UDP receive
  path and the queueing into the receiver's buffer are charged to the sender. On the brick that
  work is the PC's.
* :class:`TunReceiver`, a TUN device in a private network namespace (``unshare -n``, root):
  the datagram goes down the same send path (UDP, IP, routing, the queueing discipline, the
  device's transmit) and the device queues it for its reader, this benchmark, which drains it
  between ticks. No receive path runs in the sender. That is the generic part of the brick's
  cost of a datagram; the brick's own link driver (USB gadget Ethernet, a Wi-Fi dongle) adds
  its transmit on top, which nothing here measures. The namespace has no link to anything:
  nothing leaves the process's private network (``ip netns`` is not used; it vanishes with
  the process).
"""
import fcntl
import os
import signal
import socket
import struct
import subprocess
import sys

#: ``linux/if_tun.h``: ``TUNSETIFF`` = ``_IOW('T', 202, int)``; a TUN (IP) device without the packet-info header.
TUNSETIFF = 0x400454CA
IFF_TUN = 0x0001
IFF_NO_PI = 0x1000
TUN_NAME = "ev3tm0"
#: The device's address and the stream's destination behind it (a /30 of its own: nothing else routes there).
TUN_LOCAL, TUN_PEER = "10.99.0.1", "10.99.0.2"
#: Set in the re-executed child: it runs inside its own network namespace.
IN_NETNS = "EV3BIKE_BENCH_IN_NETNS"


class LoopbackReceiver(object):
    """A UDP socket on loopback with a 4 MB buffer, read to empty by :meth:`drain`."""

    name = "loopback"

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.address = "127.0.0.1:%d" % self.sock.getsockname()[1]
        self.received = 0

    def drain(self):
        """Read every datagram waiting; returns how many."""
        recv = self.sock.recv
        before = self.received
        try:
            while True:
                recv(65536)
                self.received += 1
        except BlockingIOError:
            pass
        return self.received - before

    def close(self):
        self.sock.close()


class TunReceiver(object):
    """A TUN device (this process holds its file) with a route to :data:`TUN_PEER`; :meth:`drain` reads
    the queued packets. Only inside a private network namespace (:func:`reexec_in_netns`)."""

    name = "tun"

    def __init__(self, port=48111):
        if not os.environ.get(IN_NETNS):
            raise RuntimeError("TunReceiver outside a private network namespace")
        self.fd = os.open("/dev/net/tun", os.O_RDWR | os.O_NONBLOCK)
        fcntl.ioctl(self.fd, TUNSETIFF, struct.pack("16sH", TUN_NAME.encode(), IFF_TUN | IFF_NO_PI))
        try:    # no IPv6 router solicitations of the new device's own in the queue
            with open("/proc/sys/net/ipv6/conf/%s/disable_ipv6" % TUN_NAME, "w") as f:
                f.write("1")
        except OSError:
            pass
        for cmd in (["ip", "link", "set", "lo", "up"],
                    ["ip", "addr", "add", TUN_LOCAL + "/30", "dev", TUN_NAME],
                    ["ip", "link", "set", TUN_NAME, "up"]):
            subprocess.run(cmd, check=True)
        self.address = "%s:%d" % (TUN_PEER, port)
        self.received = 0

    def drain(self):
        """Read every packet queued; returns how many."""
        read = os.read
        before = self.received
        try:
            while True:
                read(self.fd, 65536)
                self.received += 1
        except BlockingIOError:
            pass
        return self.received - before

    def close(self):
        os.close(self.fd)


def reexec_in_netns(argv):
    """Run this script again as ``unshare -n`` (a private network namespace, root only) and return its
    exit status; None if we are in it already. Raises SystemExit with one line if that cannot be."""
    if os.environ.get(IN_NETNS):
        return None
    if os.geteuid() != 0:
        raise SystemExit("--netns needs root (unshare -n makes a private network namespace)")
    env = dict(os.environ)
    env[IN_NETNS] = "1"
    try:
        # unshare execs the script: the child is the script itself
        proc = subprocess.Popen(["unshare", "-n", sys.executable] + list(argv), env=env)
    except FileNotFoundError:
        raise SystemExit("--netns needs unshare (util-linux)")
    # A stopping signal to this process is the script's (its sweep stops: one line, its directory removed):
    # passed on, and this one waits for it, instead of ending at once and leaving it riding.
    from ev3bike.testing.sweep import STOP_SIGNALS
    passed = []

    def pass_on(signum, frame):
        passed.append(signum)
        proc.send_signal(signum)
    saved = dict((signum, signal.signal(signum, pass_on)) for signum in STOP_SIGNALS)
    try:
        status = proc.wait()
    finally:
        for signum, old in saved.items():
            # after one was passed on this process ends with the script's status, which a late one must not change
            signal.signal(signum, signal.SIG_IGN if passed else old)
    return 128 - status if status < 0 else status
