"""The ev3 backend: python-ev3dev2 finds the devices, kept-open sysfs fds do the hot path.

Python 3.5, standard library + ``ev3dev2`` only. ``import ev3dev2`` costs more
than 20 s on the brick, so it happens inside :meth:`Ev3Hardware.open`, never at
import time of this module.

What :meth:`Ev3Hardware.open` does, once per program (the runtime opens the
hardware once and calls :meth:`Ev3Hardware.new_ride` before each later ride, so
the steer encoder's zero, the fork straight ahead when the program started,
survives between rides):

1. python-ev3dev2 finds each device by port (``LargeMotor``, ``MediumMotor``,
   ``PowerSupply``, and a ``Sensor`` restricted to the gyro's or the ultrasonic
   sensor's drivers, see below) under ``<sysfs_root>/class``;
2. sensor modes are set once, only if they differ (a UART sensor's ``mode``
   write costs ~100 ms): ``GYRO-RATE`` and ``US-DIST-CM``;
3. each motor gets ``reset`` (position 0, stopped), its ``stop_action``,
   ``duty_cycle_sp`` 0 and ``run-direct``, after which only ``duty_cycle_sp``
   moves it;
4. the attributes the runtime reads or writes are opened once with
   :func:`os.open` and kept open.

After that every call is one :func:`os.pread` or :func:`os.pwrite` at offset 0
on a kept-open fd: one system call, no ``lseek``, no Python file object. What a
sysfs access costs on the brick says why (~0.9 ms per access against
~3.6 ms through a file object, ~1 ms for an ev3dev2 property, and
``GyroSensor.rate`` reads ``mode`` before ``value0`` every time).

The gyro is found with ``ev3dev2.sensor.Sensor(driver_name='lego-ev3-gyro')``
rather than ``GyroSensor`` because in python-ev3dev2 2.1.0 (ev3dev-stretch's)
``GyroSensor.__init__`` reads ``.angle`` (``self._init_angle = self.angle``),
which switches the sensor to ``GYRO-ANG``; setting ``GYRO-RATE`` afterwards
would cost two mode writes (~200 ms) per program and resets older gyros.
(2.0.0 and 2.0.0-beta5 do not read it; ``Sensor`` is the same in all three.)
The ultrasonic sensor is a ``Sensor`` restricted to :data:`US_DRIVERS` as well: that is
all ``UltrasonicSensor.__init__`` adds, and ``ev3dev2.sensor.lego`` (where the class
lives) imports ``ev3dev2.button``, which imports ``evdev`` and ``array``: four modules
a ride never uses (it reads the brick's buttons itself, :mod:`ev3bike.onboard.buttons`).

Writes end in ``\\n`` (sysfs ignores one trailing newline: ``kstrtoint`` and
``sysfs_streq``), which also keeps values unambiguous on a fake sysfs tree of
regular files, where a short write does not truncate a longer old value
(:mod:`ev3bike.testing.sysfs_kernel`).

A device that vanishes mid-run shows up as ``OSError`` (``ENODEV`` on real
sysfs) or as an empty read (a removed file of a fake tree); both raise
:class:`~ev3bike.hal.interface.DeviceLost` naming the device and port.

Signs come from the gains file's ``hardware`` section and are applied here;
the steer gear is the runtime's (``fork angle = sign * motor_deg / gear``).
"""
import os
import time

from ev3bike.errors import ConfigError, UserError
from ev3bike.hal.interface import ROLES, DeviceLost, Hardware

_pread = os.pread
_pwrite = os.pwrite


def _write_each(writes):
    """``(fd, bytes)`` pairs written at offset 0, each whatever became of the others: on the way out
    a motor that has vanished must not keep the next one from stopping (fd None: never opened)."""
    for fd, data in writes:
        if fd is None:
            continue
        try:
            _pwrite(fd, data, 0)
        except Exception:
            pass

GYRO_MODE = "GYRO-RATE"
US_MODE = "US-DIST-CM"
#: The drivers python-ev3dev2's ``UltrasonicSensor`` accepts (``ev3dev2/sensor/lego.py``, 2.1.0):
#: the EV3 sensor and the NXT one.
US_DRIVERS = ["lego-ev3-us", "lego-nxt-us"]

#: The ``stop_action`` each motor gets (what ``stop`` does to it). Steer coasts (a cut steer motor must not fight the fork), the drive brakes
#: (the bike stops rolling), the kickstand holds where it was put.
STOP_ACTIONS = {"steer": "coast", "drive": "brake", "kickstand": "hold"}

#: What :meth:`Ev3Hardware.close` leaves every motor in when the program ends: coast, as brickrun's
#: ``reset`` of every tacho motor does after a program started from Brickman (``src/brickrun.vala``,
#: ``stop_motors``). A ``hold`` would keep the kernel's position loop on after the program is gone.
END_ACTION = "coast"

#: Bytes read per pread: every attribute read here is one short integer.
_READ_SIZE = 32


class MonotonicClock(object):
    """Real time: :func:`time.monotonic` and :func:`time.sleep` to an absolute deadline."""

    def __init__(self):
        self.now = time.monotonic

    def sleep_until(self, t):
        delay = t - time.monotonic()
        if delay > 0:
            time.sleep(delay)


def _duty_bytes(pct):
    """``b"-37\\n"`` for -37, clamped to -100..100 (the kernel refuses more with EINVAL)."""
    if pct > 100:
        pct = 100
    elif pct < -100:
        pct = -100
    return b"%d\n" % pct


def _section(config, key):
    try:
        value = config[key]
    except (KeyError, TypeError):
        raise ConfigError("hardware." + key, "missing")
    return value


def _port(entry, where):
    try:
        port = entry["port"]
    except (KeyError, TypeError):
        raise ConfigError(where + ".port", "missing")
    if not isinstance(port, str) or not port:
        raise ConfigError(where + ".port", "must be a port name such as outA or in2, got %r" % (port,))
    return port


def _sign(entry, where):
    sign = entry.get("sign", 1) if hasattr(entry, "get") else 1
    if sign not in (1, -1) or isinstance(sign, bool):
        raise ConfigError(where + ".sign", "must be 1 or -1, got %r" % (sign,))
    return int(sign)


class _Motor(object):
    """One tacho motor's kept-open fds: ``position`` (read), ``duty_cycle_sp`` and ``command`` (write)."""

    __slots__ = ("role", "port", "path", "sign", "position_fd", "duty_fd", "command_fd", "last_pct",
                 "stop_action_fd", "stop_action", "stopped")

    def __init__(self, role, port, path, sign):
        self.role = role
        self.port = port
        self.path = path
        self.sign = sign
        self.position_fd = None
        self.duty_fd = None
        self.command_fd = None
        self.last_pct = None
        self.stop_action_fd = None
        self.stop_action = None     # as last written to the kernel
        self.stopped = False        # after stop_motor(): the next duty writes run-direct too


class Ev3Hardware(Hardware):
    """The real bike through ev3dev's sysfs.

    ``sysfs_root`` is the directory that stands for ``/sys`` (default ``/sys``):
    devices are looked up under ``<sysfs_root>/class``. Pointing it at a fake
    tree (:func:`ev3bike.testing.sysfs_kernel.build_tree`) runs the real python-ev3dev2
    and the same fd code on a PC; it then also sets ``FAKE_SYS=1`` before
    ev3dev2 is imported, so ev3dev2 does not look for the brick's board.

    ``clock`` is any object with ``now()`` (seconds) and ``sleep_until(t)``;
    the default is :class:`MonotonicClock`. A fake tree's world driver is such a
    clock: its ``sleep_until`` advances the simulated bike behind the files.
    """

    name = "ev3"

    def __init__(self, sysfs_root=None, clock=None):
        self.sysfs_root = sysfs_root or "/sys"
        self.clock = clock if clock is not None else MonotonicClock()
        # Bound once: the runtime calls these every tick.
        self.now = self.clock.now
        self.sleep_until = self.clock.sleep_until
        self._motors = {}
        self._gyros = []
        self._gyro_fds = ()
        self._gyro_signs = ()
        self._us_fd = None
        self._us_port = None
        self._us_scale = 1
        self._battery_fd = None
        self._info = {}
        self._ev3dev2_version = None
        # Hot-path fields, filled by open().
        self._steer = None
        self._steer_pos_fd = None
        self._steer_duty_fd = None
        self._steer_sign = 1
        self._steer_last = None
        self._steer_stopped = False

    # -- set-up -------------------------------------------------------------
    def open(self, hardware_config, roles=None):
        """Find and configure the devices of the ``hardware`` section (slow: imports ev3dev2).

        ``roles`` (a subset of :data:`~ev3bike.hal.interface.ROLES`) opens only
        those: ``motor-step`` needs the steer motor alone, and a sensor it never
        reads must not stop it. The whole section is validated either way.
        """
        wanted = ROLES if roles is None else tuple(roles)
        self.close()
        steer_cfg = _section(hardware_config, "steer")
        drive_cfg = _section(hardware_config, "drive")
        kick_cfg = _section(hardware_config, "kickstand")
        gyro_cfgs = _section(hardware_config, "gyros")
        us_cfg = _section(hardware_config, "ultrasonic")
        if not isinstance(gyro_cfgs, (list, tuple)) or len(gyro_cfgs) not in (1, 2):
            raise ConfigError("hardware.gyros", "must list one or two gyros")
        plan = [
            ("steer", _port(steer_cfg, "hardware.steer"), _sign(steer_cfg, "hardware.steer")),
            ("drive", _port(drive_cfg, "hardware.drive"), _sign(drive_cfg, "hardware.drive")),
            ("kickstand", _port(kick_cfg, "hardware.kickstand"), _sign(kick_cfg, "hardware.kickstand")),
        ]
        gyros = [(_port(g, "hardware.gyros[%d]" % i), _sign(g, "hardware.gyros[%d]" % i))
                 for i, g in enumerate(gyro_cfgs)]
        us_port = _port(us_cfg, "hardware.ultrasonic")
        ports = [p[1] for p in plan] + [g[0] for g in gyros] + [us_port]
        if len(set(ports)) != len(ports):
            raise ConfigError("hardware", "a port is used twice: %s" % ", ".join(ports))

        ev3dev2 = self._import_ev3dev2()
        try:
            for role, port, sign in plan:
                if role in wanted:
                    self._open_motor(ev3dev2, role, port, sign)
            if "gyros" in wanted:
                for port, sign in gyros:
                    self._open_gyro(ev3dev2, port, sign)
            if "ultrasonic" in wanted:
                self._open_ultrasonic(ev3dev2, us_port)
            if "battery" in wanted:
                self._open_battery(ev3dev2)
        except BaseException:
            self.close()
            raise
        self._bind_hot_path()

    def _import_ev3dev2(self):
        if os.path.abspath(self.sysfs_root) != "/sys":
            # ev3dev2 decides its platform when ev3dev2.motor is first imported.
            os.environ["FAKE_SYS"] = "1"
        try:
            import ev3dev2
            import ev3dev2.motor
            import ev3dev2.power
            import ev3dev2.sensor
        except ImportError as exc:
            raise UserError("the ev3 backend needs python-ev3dev2 (on the brick: apt-get install "
                            "python3-ev3dev2; on a PC: pip install python-ev3dev2): %s" % exc)
        ev3dev2.Device.DEVICE_ROOT_PATH = os.path.join(self.sysfs_root, "class")
        self._ev3dev2_version = getattr(ev3dev2, "__version__", "unknown")
        return ev3dev2

    def _find(self, ev3dev2, what, port, make):
        try:
            return make()
        except ConfigError:
            raise
        except ev3dev2.DeviceNotFound as exc:
            raise DeviceLost("%s on port %s not found under %s (%s)"
                             % (what, port, ev3dev2.Device.DEVICE_ROOT_PATH, exc))
        except (OSError, ValueError) as exc:
            raise DeviceLost("%s on port %s could not be configured: %s" % (what, port, exc))

    def _open_fd(self, what, port, path, flags):
        try:
            return os.open(path, flags)
        except OSError as exc:
            raise DeviceLost("%s on port %s: cannot open %s: %s" % (what, port, path, exc.strerror))

    def _open_motor(self, ev3dev2, role, port, sign):
        motor_class = ev3dev2.motor.MediumMotor if role == "steer" else ev3dev2.motor.LargeMotor
        what = "%s motor (%s)" % (role, motor_class.__name__)
        stop_action = STOP_ACTIONS[role]

        def configure():
            device = motor_class(port)
            device.reset()
            device.stop_action = stop_action
            return device

        device = self._find(ev3dev2, what, port, configure)
        path = device._path
        motor = _Motor(role, port, path, sign)
        self._motors[role] = motor
        motor.position_fd = self._open_fd(what, port, os.path.join(path, "position"), os.O_RDONLY)
        motor.duty_fd = self._open_fd(what, port, os.path.join(path, "duty_cycle_sp"), os.O_WRONLY)
        motor.command_fd = self._open_fd(what, port, os.path.join(path, "command"), os.O_WRONLY)
        motor.stop_action_fd = self._open_fd(what, port, os.path.join(path, "stop_action"), os.O_WRONLY)
        motor.stop_action = stop_action
        self._write(motor, motor.duty_fd, b"0\n")
        motor.last_pct = 0
        self._write(motor, motor.command_fd, b"run-direct\n")
        self._info[role] = "%s %s sign %+d stop_action %s" % (port, path, sign, stop_action)

    def _open_gyro(self, ev3dev2, port, sign):
        what = "gyro (lego-ev3-gyro)"

        def configure():
            device = ev3dev2.sensor.Sensor(port, driver_name="lego-ev3-gyro")
            if device.mode != GYRO_MODE:
                device.mode = GYRO_MODE
            return device

        device = self._find(ev3dev2, what, port, configure)
        fd = self._open_fd(what, port, os.path.join(device._path, "value0"), os.O_RDONLY)
        self._gyros.append((port, fd, sign))
        self._info["gyro%d" % len(self._gyros)] = "%s %s sign %+d mode %s" % (port, device._path, sign, GYRO_MODE)

    def _open_ultrasonic(self, ev3dev2, port):
        what = "ultrasonic sensor"

        def configure():
            device = ev3dev2.sensor.Sensor(port, driver_name=US_DRIVERS)
            if device.mode != US_MODE:
                device.mode = US_MODE
            return device, device.decimals

        device, decimals = self._find(ev3dev2, what, port, configure)
        if decimals not in (0, 1):
            raise DeviceLost("%s on port %s: unexpected decimals %r in %s" % (what, port, decimals, US_MODE))
        # EV3 sensor: value0 in mm (decimals 1); an NXT one reports whole cm.
        self._us_scale = 10 if decimals == 0 else 1
        self._us_port = port
        self._us_fd = self._open_fd(what, port, os.path.join(device._path, "value0"), os.O_RDONLY)
        self._info["ultrasonic"] = "%s %s %s" % (port, device._path, device.driver_name)

    def _open_battery(self, ev3dev2):
        what = "battery"
        device = self._find(ev3dev2, what, "power_supply/lego-ev3-battery",
                            lambda: ev3dev2.power.PowerSupply(name_pattern="lego-ev3-battery"))
        self._battery_fd = self._open_fd(what, "power_supply", os.path.join(device._path, "voltage_now"),
                                         os.O_RDONLY)
        self._info["battery"] = device._path

    def _bind_hot_path(self):
        if "steer" not in self._motors:
            return
        steer = self._motors["steer"]
        self._steer = steer
        self._steer_pos_fd = steer.position_fd
        self._steer_duty_fd = steer.duty_fd
        self._steer_sign = steer.sign
        self._steer_last = 0
        self._gyro_fds = tuple(g[1] for g in self._gyros)
        self._gyro_signs = tuple(g[2] for g in self._gyros)
        # One gyro: an int reading; two: their float mean (thesis 3.3).
        if self._gyros:
            self.gyro_dps = self._one_gyro_dps if len(self._gyros) == 1 else self._two_gyros_dps
            if len(self._gyros) == 1:
                self.gyro_steer = self._one_gyro_steer     # two gyros: Hardware's, through gyro_dps

    # -- errors ---------------------------------------------------------------
    def _lost(self, what, port, exc):
        if isinstance(exc, OSError):
            why = "%s (errno %s)" % (exc.strerror, exc.errno)
        else:
            why = "empty or unreadable value (device directory removed?)"
        return DeviceLost("%s on port %s lost: %s" % (what, port, why))

    def _write(self, motor, fd, data):
        try:
            _pwrite(fd, data, 0)
        except OSError as exc:
            raise self._lost(motor.role + " motor", motor.port, exc)

    def _read_motor(self, motor):
        try:
            return motor.sign * int(_pread(motor.position_fd, _READ_SIZE, 0))
        except (OSError, ValueError) as exc:
            raise self._lost(motor.role + " motor", motor.port, exc)

    def _set_motor(self, motor, pct):
        pct = motor.sign * pct
        if pct != motor.last_pct:
            self._write(motor, motor.duty_fd, _duty_bytes(pct))
            motor.last_pct = pct
            if motor.stopped:
                self._write(motor, motor.command_fd, b"run-direct\n")
                motor.stopped = False

    # -- the hot path -----------------------------------------------------------
    def gyro_dps(self):
        """Replaced in :meth:`open` by the one- or two-gyro reader."""
        raise DeviceLost("gyro: the hardware is not open")

    def _one_gyro_dps(self):
        try:
            return self._gyro_signs[0] * int(_pread(self._gyro_fds[0], _READ_SIZE, 0))
        except (OSError, ValueError) as exc:
            raise self._lost("gyro", self._gyros[0][0], exc)

    def _two_gyros_dps(self):
        fds = self._gyro_fds
        signs = self._gyro_signs
        try:
            first = signs[0] * int(_pread(fds[0], _READ_SIZE, 0))
        except (OSError, ValueError) as exc:
            raise self._lost("gyro", self._gyros[0][0], exc)
        try:
            second = signs[1] * int(_pread(fds[1], _READ_SIZE, 0))
        except (OSError, ValueError) as exc:
            raise self._lost("gyro", self._gyros[1][0], exc)
        return (first + second) * 0.5

    def steer_deg(self):
        try:
            return self._steer_sign * int(_pread(self._steer_pos_fd, _READ_SIZE, 0))
        except (OSError, ValueError) as exc:
            raise self._lost("steer motor", self._steer.port if self._steer else "?", exc)

    def _one_gyro_steer(self):
        """:meth:`_one_gyro_dps` then :meth:`steer_deg` in one call (the tick's first two reads)."""
        try:
            g = self._gyro_signs[0] * int(_pread(self._gyro_fds[0], _READ_SIZE, 0))
        except (OSError, ValueError) as exc:
            raise self._lost("gyro", self._gyros[0][0], exc)
        try:
            return g, self._steer_sign * int(_pread(self._steer_pos_fd, _READ_SIZE, 0))
        except (OSError, ValueError) as exc:
            raise self._lost("steer motor", self._steer.port if self._steer else "?", exc)

    def set_steer_pct(self, pct):
        pct = self._steer_sign * pct
        if pct != self._steer_last:
            # _duty_bytes inlined: this runs every tick.
            if pct > 100:
                pct = 100
            elif pct < -100:
                pct = -100
            try:
                _pwrite(self._steer_duty_fd, b"%d\n" % pct, 0)
            except OSError as exc:
                raise self._lost("steer motor", self._steer.port, exc)
            self._steer_last = pct
            if self._steer_stopped:
                # only the first duty after a stop_motor(): the motor back to run-direct
                self._write(self._steer, self._steer.command_fd, b"run-direct\n")
                self._steer_stopped = False

    # -- slower signals -------------------------------------------------------
    def drive_deg(self):
        return self._read_motor(self._motors["drive"])

    def set_drive_pct(self, pct):
        self._set_motor(self._motors["drive"], pct)

    def kick_deg(self):
        return self._read_motor(self._motors["kickstand"])

    def set_kick_pct(self, pct):
        self._set_motor(self._motors["kickstand"], pct)

    def dist_mm(self):
        try:
            return self._us_scale * int(_pread(self._us_fd, _READ_SIZE, 0))
        except (OSError, ValueError, TypeError) as exc:
            raise self._lost("ultrasonic sensor", self._us_port, exc)

    def battery_uv(self):
        try:
            return int(_pread(self._battery_fd, _READ_SIZE, 0))
        except (OSError, ValueError, TypeError) as exc:
            raise self._lost("battery", "power_supply", exc)

    def stop_motor(self, role, action):
        """``stop`` with ``stop_action`` ``action`` (coast, brake, hold); the motor stays so until its next duty.

        Duty 0 in run-direct is not any of these: the driver selects reverse at
        PWM 0 (``ev3/legoev3_motor.c`` ``set_duty_cycle``; ``ev3/ev3_ports_out.c``
        ``ev3_output_port_set_direction_gpios``: pin1 input, pin2 high), while
        coast drives both pins low and brake both high. Two writes (``stop_action``
        only when it changes), made when the state begins, never per tick.
        """
        if action not in ("coast", "brake", "hold"):
            raise ValueError("stop action must be coast, brake or hold, got %r" % (action,))
        motor = self._motors[role]
        if motor.stop_action != action:
            self._write(motor, motor.stop_action_fd, action.encode() + b"\n")
            motor.stop_action = action
        self._write(motor, motor.command_fd, b"stop\n")
        motor.last_pct = None           # whatever duty comes next is written, with run-direct
        motor.stopped = True
        if motor is self._steer:
            self._steer_last = None
            self._steer_stopped = True

    # -- ending -----------------------------------------------------------------
    def stop_all(self):
        """Duty 0 and ``stop`` (each motor's :data:`STOP_ACTIONS` or its last :meth:`stop_motor` action) to
        every motor that still answers; never raises."""
        for motor in self._motors.values():
            _write_each(((motor.duty_fd, b"0\n"), (motor.command_fd, b"stop\n")))
            motor.last_pct = 0
            motor.stopped = True        # a later non-zero duty restarts run-direct
        self._steer_last = 0
        self._steer_stopped = bool(self._motors)

    def close(self):
        """Every motor stopped and coasting (:data:`END_ACTION`), then every fd closed (open() may be called again)."""
        self.stop_all()
        for motor in self._motors.values():
            _write_each(((motor.stop_action_fd, END_ACTION.encode() + b"\n"), (motor.command_fd, b"stop\n")))
        fds = []
        for motor in self._motors.values():
            fds.extend((motor.position_fd, motor.duty_fd, motor.command_fd, motor.stop_action_fd))
        fds.extend(g[1] for g in self._gyros)
        fds.extend((self._us_fd, self._battery_fd))
        for fd in fds:
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._motors = {}
        self._gyros = []
        self._gyro_fds = ()
        self._us_fd = None
        self._battery_fd = None
        self._steer = None
        self._info = {}
        for bound in ("gyro_dps", "gyro_steer"):
            if bound in self.__dict__:
                delattr(self, bound)

    def new_ride(self):
        """Every motor back to ``run-direct`` at duty 0 after :meth:`stop_all`; encoders are NOT reset.

        Three writes per motor on the kept-open fds, no ev3dev2 call.
        """
        if not self._motors:
            raise DeviceLost("new_ride: the hardware is not open")
        for motor in self._motors.values():
            self._write(motor, motor.duty_fd, b"0\n")
            motor.last_pct = 0
            self._write(motor, motor.command_fd, b"run-direct\n")
            motor.stopped = False
        self._steer_last = 0
        self._steer_stopped = False

    def describe(self):
        info = {"backend": self.name, "sysfs_root": self.sysfs_root,
                "ev3dev2": str(self._ev3dev2_version)}
        for key, value in self._info.items():
            info["hw_" + key] = value
        return info
