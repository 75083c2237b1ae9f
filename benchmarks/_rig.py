"""Shared by the benchmarks: a fake sysfs tree with the simulated bike behind it, and two ways to ride it.

* :func:`onboard_ride` is the product: :class:`ev3bike.hal.ev3.Ev3Hardware` (ev3dev2
  finds the devices, kept-open fds do the ticks) under the real runtime
  (:class:`ev3bike.onboard.statemachine.Ride`), calibrate -> run -> stop.
* :func:`baseline_ride` is the plain way to write the same tick with the usual
  libraries: ev3dev2 properties (``GyroSensor.rate``, ``Motor.position``,
  ``Motor.speed``, ``UltrasonicSensor.distance_centimeters``, the
  ``duty_cycle_sp`` setter), filterpy ``KalmanFilter.predict``/``update``, a
  numpy LQR ``-K @ x`` and a ``csv.writer`` row of floats, every tick.

Both ride the same simulated bike through the same fake kernel
(:class:`ev3bike.testing.sysfs_kernel.SysfsWorld`), which is also their clock.
:class:`TimedClock` measures the CPU time spent inside the world (the
simulated bike and the fake kernel: not the tick's work) so it can be taken
out. Not a test; run by the scripts of this folder.
"""
import functools
import math
import os
import resource
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
if REPO not in sys.path:
    sys.path.insert(0, REPO)

GAINS = os.path.join(REPO, "gains", "default.yaml")
SEED = 0
START_PYTHON = "/usr/bin/python3" if os.path.exists("/usr/bin/python3") else sys.executable


def start_cpu_s(python=START_PYTHON, repeat=3):
    """Smallest CPU time (user + sys) of ``python -c pass`` over ``repeat`` runs: the brick
    estimate's anchor (``benchmarks/estimate.py``); ``cpu.py`` takes it between its rides so
    that it sees the same machine load."""
    best = None
    for _ in range(repeat):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run([python, "-c", "pass"], check=True)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        best = t if best is None or t < best else best
    return best


def load_gains(path=None):
    """The benchmarks' gains file: ``path`` (a benchmark's ``--gains``), else :data:`GAINS`, the default."""
    from ev3bike.onboard.gains import load_gains as load
    return load(path or GAINS)


def make_world(root, hardware, seed=SEED, config=None):
    """Build a fake tree at ``root`` and put the simulated bike behind it; returns (tree, world).
    ``config``: a :class:`ev3bike.sim.WorldConfig` (None: the default world, an obstacle at 3 m)."""
    from ev3bike.testing.sysfs_kernel import SysfsWorld, build_tree
    from ev3bike.sim import World

    tree = build_tree(root, hardware)
    world = SysfsWorld(tree, World(seed=seed, config=config, n_gyros=len(hardware["gyros"])), hardware)
    return tree, world


class TimedClock(object):
    """The world as a clock that measures the CPU time between its steps.

    ``tick_cpu_s[i]`` is the process time from the end of step ``i`` to the
    start of step ``i + 1``: the work of one tick, without the simulated bike
    and the fake kernel (the bike, not the brick's work). ``world_cpu_s`` adds
    up the time inside the steps. ``on_enter``/``on_exit`` run around each step
    (a call counter pauses there); ``between`` too, inside the untimed part: a
    benchmark's own work between ticks (a telemetry receiver drained there, as the
    PC would read it, is no part of the tick).
    """

    def __init__(self, world, on_enter=None, on_exit=None, between=None):
        self.world = world
        # A C-level callable, as time.monotonic is on the brick, so that the
        # call counts do not gain a Python call per now().
        self.now = functools.partial(getattr, world, "_t") if hasattr(world, "_t") else world.now
        self.world_cpu_s = 0.0
        self.tick_cpu_s = []
        self.on_enter = on_enter
        self.on_exit = on_exit
        self.between = between
        self._left = None

    def sleep_until(self, t):
        start = time.process_time()
        if self._left is not None:
            self.tick_cpu_s.append(start - self._left)
        if self.on_enter:
            self.on_enter()
        if self.between:
            self.between()
        self.world.sleep_until(t)
        if self.on_exit:
            self.on_exit()
        self._left = time.process_time()
        self.world_cpu_s += self._left - start


def telemetry_sender(address=None, listen=False):
    """The brick's telemetry sender streaming to ``address`` (``HOST:PORT``) and/or listening for a
    request on a free loopback port (nobody asks); None for neither (telemetry off)."""
    if not address and not listen:
        return None
    from ev3bike.onboard.telemetry import Sender
    sender = Sender.open(fixed=address)
    if listen:
        # as --telemetry-port does, on a free port so that the benchmark never meets a running ev3bike
        sender.sock.bind(("127.0.0.1", 0))
        sender.listening = True
    return sender


_SINK = r"""
import os, signal, socket, sys, time
# Ended by its benchmark ("quit", or the benchmark gone), not by a terminal's Ctrl-C, which reaches the whole
# process group: the benchmark stops with one line and then tells this one.
signal.signal(signal.SIGINT, signal.SIG_IGN)
parent = os.getppid()
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
s.bind(("127.0.0.1", 0))
s.setblocking(False)
print(s.getsockname()[1], flush=True)
n = 0
while True:
    time.sleep(0.05)
    if os.getppid() != parent:
        sys.exit(0)
    try:
        while True:
            data = s.recv(65536)
            if data == b"quit":
                print(n, flush=True)
                sys.exit(0)
            n += 1
    except BlockingIOError:
        pass
"""


class TelemetrySink(object):
    """A watcher that reads every datagram, in its own process (its CPU is not the ride's).

    It drains its socket every 50 ms instead of waiting in ``recv``: on loopback the
    sender's own system call runs the receiving side too (the kernel delivers the datagram
    in the sender's context), and waking a waiting receiver for each datagram would charge
    the PC's work to the brick. The brick's datagrams leave by a network device; the PC
    wakes its own watch.
    """

    def __init__(self):
        self.proc = subprocess.Popen([sys.executable, "-c", _SINK], stdout=subprocess.PIPE, text=True)
        self.port = int(self.proc.stdout.readline())
        self.address = "127.0.0.1:%d" % self.port
        self.datagrams = None

    def close(self):
        """Stop it (once; again, a no-op); returns the number of datagrams it read, None if it had ended
        before (a terminal's Ctrl-C reaches it too: then it prints nothing)."""
        import socket
        if self.proc.returncode is None:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                s.sendto(b"quit", ("127.0.0.1", self.port))
            line = self.proc.stdout.readline()
            self.proc.wait(10)
            self.proc.stdout.close()
            self.datagrams = int(line) if line.strip() else None
        return self.datagrams


def onboard_ride(root, gains, clock, log_dir, time_limit_s="gains", before_ride=None, telemetry=None):
    """Open the ev3 backend on the tree at ``root`` and ride once; returns (result, hardware).

    ``telemetry``: a sender (:func:`telemetry_sender`) the ride streams to."""
    from ev3bike.hal.ev3 import Ev3Hardware
    from ev3bike.onboard.statemachine import Ride

    hw = Ev3Hardware(sysfs_root=root, clock=clock)
    hw.open(gains.hardware)
    ride = Ride(hw, gains, log_dir, time_limit_s=time_limit_s, telemetry=telemetry)
    if before_ride:
        before_ride(ride)
    try:
        result = ride.run()
    finally:
        hw.close()
    return result, hw


class Baseline(object):
    """The same tick written the plain way; see the module docstring."""

    def __init__(self, root, gains, clock, log_path):
        os.environ["FAKE_SYS"] = "1"
        import csv

        import ev3dev2
        import numpy as np
        from ev3dev2.motor import LargeMotor, MediumMotor
        from ev3dev2.sensor.lego import GyroSensor, UltrasonicSensor
        from filterpy.kalman import KalmanFilter

        ev3dev2.Device.DEVICE_ROOT_PATH = os.path.join(root, "class")
        hwc = gains.hardware
        self.np = np
        self.clock = clock
        self.ts = gains.sample_time_s
        self.steer = MediumMotor(hwc["steer"]["port"])
        self.drive = LargeMotor(hwc["drive"]["port"])
        self.kick = LargeMotor(hwc["kickstand"]["port"])
        self.gyro = GyroSensor(hwc["gyros"][0]["port"])
        self.us = UltrasonicSensor(hwc["ultrasonic"]["port"])
        for motor in (self.steer, self.drive, self.kick):
            motor.reset()
            motor.stop_action = "coast"
            motor.run_direct()
        entry = min(gains.schedule, key=lambda e: abs(e.speed_mps - 0.531))
        kf = KalmanFilter(dim_x=4, dim_z=2, dim_u=1)
        kf.F = np.array(entry.Ad, float)
        kf.B = np.array(entry.Bd, float).reshape(4, 1)
        kf.H = np.array(gains.output_matrix, float)
        kf.Q = np.eye(4) * 1e-5          # thesis 3.1.2: Qn = 1e-5, Rn = diag(1e-7, 5e-5)
        kf.R = np.diag([1e-7, 5e-5])
        self.kf = kf
        self.K = np.array(entry.K, float)
        self.deg = math.pi / 180.0
        self.log_file = open(log_path, "w", newline="")
        self.writer = csv.writer(self.log_file)
        self.writer.writerow(["t", "gyro_dps", "steer_deg", "drive_dps", "dist_cm", "u",
                              "theta", "delta", "theta_dot", "delta_dot"])
        self.u = 0.0
        self.floats_per_row = None

    def run(self, ticks):
        np = self.np
        clock = self.clock
        kf = self.kf
        deg = self.deg
        t0 = clock.now()
        self.drive.duty_cycle_sp = 90
        for k in range(ticks):
            clock.sleep_until(t0 + k * self.ts)
            rate = self.gyro.rate
            steer = self.steer.position
            speed = self.drive.speed
            dist = self.us.distance_centimeters
            kf.predict(u=np.array([[self.u]]))
            kf.update(np.array([[steer * deg], [rate * deg]]))
            u = float(-self.K @ kf.x[:, 0])
            u = max(-1.0, min(1.0, u))
            self.steer.duty_cycle_sp = int(round(100 * u))
            self.u = u
            row = [clock.now(), float(rate), float(steer), float(speed), dist, u] + [float(v) for v in kf.x[:, 0]]
            self.writer.writerow(row)
            if self.floats_per_row is None:
                self.floats_per_row = sum(1 for v in row if isinstance(v, float))
        for motor in (self.steer, self.drive, self.kick):
            motor.duty_cycle_sp = 0
            motor.stop()
        self.log_file.close()
