"""The kernel behind a fake ev3dev sysfs tree: the simulated bike behind the files (PC only).

It lets the real python-ev3dev2 and the real :class:`ev3bike.hal.ev3.Ev3Hardware`
run on a PC, for tests and benchmarks:

    tree = build_tree(tmpdir, hardware)            # gyro(s), ultrasonic, 3 motors, battery
    world = SysfsWorld(tree, World(...), hardware)  # ev3bike.sim.World behind the files
    hw = Ev3Hardware(sysfs_root=tree.root, clock=world)

:func:`build_tree` writes ``<root>/class/{tacho-motor,lego-sensor,power_supply}``
with the attributes python-ev3dev2 2.1.0 reads or writes (names, values and
permissions from the ev3dev drivers and ``ddemidov/ev3dev-lang-fake-sys``, see
the ev3dev kernel drivers). ``<root>`` stands for
``/sys``.

:class:`SysfsWorld` is the clock of the :class:`Ev3Hardware` under test. Its
``sleep_until(t)`` plays the kernel: it reads the duty and command files,
hands the duties to the simulated bike (:class:`ev3bike.sim.World`, the same
world the fake backend drives), advances it to ``t``, and writes the encoder, gyro, ultrasonic and battery readings back
into the files. It talks to the files with ``preadv``/``pwritev``/``ftruncate``,
system calls the ev3 backend never makes, so an strace of a ride can tell the
two apart (``benchmarks/syscalls.py``).

Regular files are not sysfs; the protocol that keeps values unambiguous:

* Readings (``position``, ``value0``, ``voltage_now``, ...) are written whole
  by the world: new bytes, then ``ftruncate`` to their length, so a file holds
  exactly ``"<int>\\n"`` as sysfs would show it.
* Attributes the ev3 backend writes (``duty_cycle_sp``, ``command``) get
  ``pwrite(b"<value>\\n", 0)`` without truncation, so a short value over a long
  one leaves old bytes after the newline (``"5\\n0\\n"`` after ``"-50\\n"``): the
  world takes the first line.
* python-ev3dev2's own writes (``FileIO.seek(0)`` + ``write``, no newline, no
  truncate) are the accommodation: for enumerated attributes (``command``,
  ``mode``, ``stop_action``, ``polarity``) the world takes the one allowed value
  that the content starts with (no allowed value is a prefix of another), then
  rewrites the file to that value, as the kernel would read it back.
  ``command`` is emptied once acted on (it is write-only on sysfs: group write
  bit only, so ev3dev2 opens it ``w``, which truncates on its first open).
  A *number* written by ev3dev2 itself (``Motor.duty_cycle_sp = 5`` over
  ``-50``) reads back wrong (``"550"``); the ev3 backend writes every number
  through its own fds, so only the plain-ev3dev2 baseline of ``benchmarks/``
  makes such writes, and it only counts their cost. Several commands written
  between two steps collapse to the last one (a ``reset`` immediately followed
  by ``run-direct`` is seen as ``run-direct``); encoders start at 0 anyway.
* A removed device: on sysfs a kept-open fd then fails with ``ENODEV``; a
  regular file stays readable after unlink, so :meth:`SysfsWorld.unplug` first
  empties the device's files (an empty read is what the backend treats as a
  lost device) and then deletes the directory.
"""
import os

from ev3bike.testing.sysfs_tree import (GYRO_MODES, MOTOR_COMMANDS, MOTOR_ROLES, N_VALUE_FILES, POLARITIES,
                                        STOP_ACTIONS, US_MODES, bin_data_format, make_enxio, make_value,
                                        unplug_device)
from ev3bike.testing.sysfs_tree import build_tree  # noqa: F401  (a rig imports the tree and its kernel from here)


def _match_allowed(content, allowed):
    """The allowed value the raw content starts with (ev3dev2 writes without truncating), or None."""
    for value in allowed:
        if content.startswith(value):
            return value
    return None


def _read_first_line(fd):
    buf = bytearray(64)
    n = os.preadv(fd, [buf], 0)
    return bytes(buf[:n]).split(b"\n", 1)[0].decode("ascii", "replace").strip()


def _write_whole(fd, text):
    data = text.encode()
    os.pwritev(fd, [data], 0)
    os.ftruncate(fd, len(data))


class _MotorState(object):
    """What the fake kernel knows of one tacho motor."""

    def __init__(self, role, device, sign):
        self.role = role
        self.device = device
        self.sign = sign
        self.running = False        # after run-direct, until stop / reset
        #: The H-bridge as the driver sets it: "forward" / "reverse" while running (duty 0 is
        #: "reverse": legoev3_motor.c set_duty_cycle picks RUN_REVERSE for duty <= 0), else the
        #: stop action acted on: "coast", "brake" or "hold" (the driver's position loop).
        self.bridge = "coast"
        self.stop_action = "coast"
        self.offset_deg = 0         # world encoder value at the last reset
        self.duty_raw = 0           # duty_cycle_sp as the kernel parsed it
        self.fds = {}
        for name in ("command", "duty_cycle_sp", "position", "stop_action", "polarity", "duty_cycle", "state"):
            self.fds[name] = os.open(device.attr(name), os.O_RDWR)
        self.commands_seen = []

    def close(self):
        for fd in self.fds.values():
            try:
                os.close(fd)
            except OSError:
                pass
        self.fds = {}


class SysfsWorld(object):
    """A simulated bike behind a :class:`FakeSysfs` tree; the clock of the Ev3Hardware under test.

    ``bike`` is an :class:`ev3bike.sim.World` (the simulated
    bike: ``set_duties``, ``advance_to``, and device readings in the bike's
    signs). The world mounts each device with the sign of the tree's
    ``hardware`` section: a motor with sign -1 turns the bike's way for a
    negative raw duty and its raw encoder counts the other way, a gyro with
    sign -1 reads the lean rate negated. The ev3 backend's multiplication by the
    same sign undoes it, which is what "signs from the gains file" means on the
    brick.

    ``now()`` is simulated time. ``sleep_until(t)`` runs the fake kernel
    (duties and commands in), advances the bike to ``t`` and writes the
    readings. :meth:`unplug` (or :meth:`unplug_at`, at a simulated time) removes
    a device as a pulled cable would.
    """

    def __init__(self, tree, bike, hardware_config):
        self.tree = tree
        self.bike = bike
        self.hardware_config = hardware_config
        self.steps = 0
        self.unplugged = set()
        self._unplug_plan = []      # (t, port)
        self._t = float(bike.t)
        self._motors = {}
        for role in MOTOR_ROLES:
            self._motors[role] = _MotorState(role, tree[role], _sign_of(hardware_config[role]))
        self._gyros = []
        for i, cfg in enumerate(hardware_config["gyros"]):
            device = tree["gyro%d" % i]
            self._gyros.append((device, _sign_of(cfg), self._sensor_fds(device, 2)))
        if getattr(bike, "n_gyros", len(self._gyros)) != len(self._gyros):
            raise ValueError("the simulated bike has %d gyro(s), the hardware section %d"
                             % (bike.n_gyros, len(self._gyros)))
        us = tree["ultrasonic"]
        self._us = (us, self._sensor_fds(us, 1))
        battery = tree["battery"]
        self._battery = (battery, os.open(battery.attr("voltage_now"), os.O_RDWR))
        self._gyro_angle_deg = [0.0] * len(self._gyros)
        self._last_t = self._t
        self._write_readings()

    @staticmethod
    def _sensor_fds(device, values):
        """The kept-open fds of a sensor's mode files and of its ``value<N>`` files that exist (N < values)."""
        fds = {}
        for name in ["mode", "decimals", "num_values", "units", "bin_data_format"]:
            fds[name] = os.open(device.attr(name), os.O_RDWR)
        fds["_values"] = values
        SysfsWorld._set_num_values(device, fds, int(_read_first_line(fds["num_values"]) or 1))
        return fds

    @staticmethod
    def _set_num_values(device, fds, num_values):
        """``value<N>`` for N < num_values readable, the others ENXIO (lego_sensor_class.c value_show)."""
        fds["_num"] = num_values
        for n in range(N_VALUE_FILES):
            name = "value%d" % n
            path = device.attr(name)
            if n < num_values:
                make_value(path)
                if n < fds["_values"] and name not in fds:
                    fds[name] = os.open(path, os.O_RDWR)
            else:
                if name in fds:
                    _close(fds.pop(name))
                if os.path.isfile(path):
                    make_enxio(path)

    # -- the clock ---------------------------------------------------------------
    def now(self):
        return self._t

    def sleep_until(self, t):
        if t > self._t:
            self._t = t
        self._run_unplug_plan(self._t)
        self._read_commands()
        duties = {}
        for role, motor in self._motors.items():
            duties[role] = motor.sign * motor.duty_raw if motor.running else 0
        self.bike.set_duties(steer_pct=duties["steer"], drive_pct=duties["drive"], kick_pct=duties["kickstand"])
        self.bike.advance_to(self._t)
        self.steps += 1
        self._write_readings()

    # -- unplugging ------------------------------------------------------------------
    def unplug(self, port):
        """Pull the device at ``port`` (``"power_supply"`` for the battery): empty its files, delete its directory.

        A pulled motor stops (the bike sees duty 0 from it from now on).
        """
        device = self.tree.devices[port]
        unplug_device(device.path)
        self.unplugged.add(port)
        for motor in self._motors.values():
            if motor.device is device:
                motor.close()
                motor.running = False

    def unplug_at(self, t, port):
        """Unplug ``port`` at the first step that reaches simulated time ``t``."""
        if port not in self.tree.devices:
            raise KeyError("no device at port %r (ports: %s)" % (port, ", ".join(sorted(self.tree.devices))))
        self._unplug_plan.append((t, port))

    def _run_unplug_plan(self, t):
        for item in list(self._unplug_plan):
            if t >= item[0]:
                self._unplug_plan.remove(item)
                self.unplug(item[1])

    # -- the fake kernel ----------------------------------------------------------------
    def _present(self, device):
        return device.port not in self.unplugged

    def _read_commands(self):
        for motor in self._motors.values():
            if not self._present(motor.device):
                continue
            fds = motor.fds
            raw = _read_first_line(fds["command"])
            command = _match_allowed(raw, MOTOR_COMMANDS)
            if command is not None:
                motor.commands_seen.append(command)
                if command == "run-direct":
                    motor.running = True
                elif command == "stop":
                    motor.running = False
                    motor.bridge = _match_allowed(_read_first_line(fds["stop_action"]), STOP_ACTIONS) or "coast"
                elif command == "reset":
                    motor.running = False
                    motor.bridge = "coast"
                    motor.offset_deg = self._bike_motor_deg(motor.role)
                    motor.duty_raw = 0
                    _write_whole(fds["duty_cycle_sp"], "0\n")
                    _write_whole(fds["stop_action"], "coast\n")
                    _write_whole(fds["polarity"], "normal\n")
                # Write-only on sysfs: once acted on, nothing remains.
                os.ftruncate(fds["command"], 0)
            for name, allowed in (("stop_action", STOP_ACTIONS), ("polarity", POLARITIES)):
                raw = _read_first_line(fds[name])
                value = _match_allowed(raw, allowed)
                if value is not None and raw != value:
                    _write_whole(fds[name], value + "\n")
            text = _read_first_line(fds["duty_cycle_sp"])
            try:
                duty = int(text)
            except ValueError:
                duty = motor.duty_raw
            motor.duty_raw = max(-100, min(100, duty))
            if text != str(motor.duty_raw):
                _write_whole(fds["duty_cycle_sp"], "%d\n" % motor.duty_raw)
            if motor.running:
                motor.bridge = "forward" if motor.duty_raw > 0 else "reverse"
        for device, fds in [(g[0], g[2]) for g in self._gyros] + [self._us]:
            if not self._present(device):
                continue
            raw = _read_first_line(fds["mode"])
            modes = GYRO_MODES if device.kind == "gyro" else US_MODES
            mode = _match_allowed(raw, [m[0] for m in modes])
            if mode is not None and raw != mode:
                _write_whole(fds["mode"], mode + "\n")
            for name, decimals, num_values, units in modes:
                if name == mode:
                    _write_whole(fds["decimals"], "%d\n" % decimals)
                    _write_whole(fds["num_values"], "%d\n" % num_values)
                    _write_whole(fds["units"], units + "\n")
                    _write_whole(fds["bin_data_format"], bin_data_format(name) + "\n")
                    if num_values != fds["_num"]:
                        self._set_num_values(device, fds, num_values)

    def _bike_motor_deg(self, role):
        return {"steer": self.bike.steer_deg, "drive": self.bike.drive_deg,
                "kickstand": self.bike.kick_deg}[role]()

    def _write_readings(self):
        t = self._t
        dt = t - self._last_t
        self._last_t = t
        for motor in self._motors.values():
            if not self._present(motor.device):
                continue
            deg = self._bike_motor_deg(motor.role) - motor.offset_deg
            _write_whole(motor.fds["position"], "%d\n" % (motor.sign * deg))
            _write_whole(motor.fds["duty_cycle"], "%d\n" % (motor.duty_raw if motor.running else 0))
            _write_whole(motor.fds["state"], ("running\n" if motor.running else
                                              "holding\n" if motor.bridge == "hold" else "\n"))
        for i, (device, sign, fds) in enumerate(self._gyros):
            if not self._present(device):
                continue
            rate = sign * int(self.bike.gyro_dps(i))
            self._gyro_angle_deg[i] += rate * dt
            mode = _read_first_line(fds["mode"])
            if mode == "GYRO-ANG":
                _write_whole(fds["value0"], "%d\n" % int(round(self._gyro_angle_deg[i])))
            elif mode == "GYRO-G&A":
                _write_whole(fds["value0"], "%d\n" % int(round(self._gyro_angle_deg[i])))
                if "value1" in fds:
                    _write_whole(fds["value1"], "%d\n" % rate)
            else:
                _write_whole(fds["value0"], "%d\n" % rate)
        device, fds = self._us
        if self._present(device):
            mm = int(self.bike.dist_mm())
            mode = _read_first_line(fds["mode"])
            if mode.endswith("-IN"):
                mm = int(round(mm / 2.54))        # tenths of an inch
            _write_whole(fds["value0"], "%d\n" % mm)
        device, fd = self._battery
        if self._present(device):
            _write_whole(fd, "%d\n" % int(self.bike.battery_uv()))

    # -- for tests ------------------------------------------------------------------------
    def motor_files(self):
        """Each present motor's ``(duty_cycle_sp, last command acted on)`` after running the fake kernel."""
        self._read_commands()
        result = {}
        for role, motor in self._motors.items():
            if self._present(motor.device):
                result[role] = (motor.duty_raw, motor.commands_seen[-1] if motor.commands_seen else None)
        return result

    def bridge(self, role):
        """The motor's H-bridge state after running the fake kernel (:attr:`_MotorState.bridge`)."""
        self._read_commands()
        return self._motors[role].bridge

    def close(self):
        for motor in self._motors.values():
            motor.close()
        for _device, _sign, fds in self._gyros:
            for name, fd in fds.items():
                if not name.startswith("_"):
                    _close(fd)
        for name, fd in self._us[1].items():
            if not name.startswith("_"):
                _close(fd)
        _close(self._battery[1])


def _sign_of(entry):
    return int(entry.get("sign", 1)) if hasattr(entry, "get") else 1


def _close(fd):
    try:
        os.close(fd)
    except OSError:
        pass
