"""A fake ev3dev sysfs tree of regular files, with a simulated bike behind it (PC only).

It lets the real python-ev3dev2 and the real :class:`ev3bike.hal.ev3.Ev3Hardware`
run on a PC, for tests and benchmarks:

    tree = build_tree(tmpdir, hardware)            # gyro(s), ultrasonic, 3 motors, battery
    world = SysfsWorld(tree, World(...), hardware)  # ev3bike.sim.World behind the files
    hw = Ev3Hardware(sysfs_root=tree.root, clock=world)

:func:`build_tree` writes ``<root>/class/{tacho-motor,lego-sensor,power_supply}``
with the attributes python-ev3dev2 2.1.0 reads or writes (names, values and
permissions from the ev3dev drivers and ``ddemidov/ev3dev-lang-fake-sys``, see
``shared/research/ev3dev-runtime.md`` sections 4 and 5). ``<root>`` stands for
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
import shutil

#: driver_name of each device kind, as ev3dev names them.
L_MOTOR = "lego-ev3-l-motor"
M_MOTOR = "lego-ev3-m-motor"
GYRO = "lego-ev3-gyro"
ULTRASONIC = "lego-ev3-us"
BATTERY = "lego-ev3-battery"

MOTOR_COMMANDS = ("run-forever", "run-to-abs-pos", "run-to-rel-pos", "run-timed", "run-direct", "stop", "reset")
STOP_ACTIONS = ("coast", "brake", "hold")
POLARITIES = ("normal", "inversed")

#: mode -> (decimals, num_values, units); lego-linux-drivers sensors/ev3_uart_sensor_defs.c
GYRO_MODES = (
    ("GYRO-ANG", 0, 1, "deg"),
    ("GYRO-RATE", 0, 1, "d/s"),
    ("GYRO-FAS", 0, 1, "none"),
    ("GYRO-G&A", 0, 2, "none"),
    ("GYRO-CAL", 0, 4, "none"),
    ("TILT-RATE", 0, 1, "d/s"),
    ("TILT-ANG", 0, 1, "deg"),
)
US_MODES = (
    ("US-DIST-CM", 1, 1, "cm"),
    ("US-DIST-IN", 1, 1, "in"),
    ("US-LISTEN", 0, 1, "none"),
    ("US-SI-CM", 1, 1, "cm"),
    ("US-SI-IN", 1, 1, "in"),
    ("US-DC-CM", 1, 1, "cm"),
    ("US-DC-IN", 1, 1, "in"),
)

# Permission bits as ev3dev sets them; python-ev3dev2 picks its open mode from the group bits.
RO = 0o644      # group read: ev3dev2 opens "r"
RW = 0o664      # group read + write: ev3dev2 opens "r+"
WO = 0o620      # group write only: ev3dev2 opens "w" (truncating), as for sysfs write-only files

MOTOR_ROLES = ("steer", "drive", "kickstand")


def _write_file(path, text, mode):
    with open(path, "w") as f:
        f.write(text)
    os.chmod(path, mode)


def _mode_list(modes):
    return " ".join(m[0] for m in modes)


class Device(object):
    """One device directory of the tree: its kind, port and attribute paths."""

    def __init__(self, kind, port, path, driver_name):
        self.kind = kind            # "motor", "gyro", "ultrasonic", "battery"
        self.port = port
        self.path = path
        self.driver_name = driver_name

    def attr(self, name):
        return os.path.join(self.path, name)

    def read(self, name):
        """The attribute's first line (the value, under this module's file protocol)."""
        with open(self.attr(name), "rb") as f:
            return f.read().split(b"\n", 1)[0].decode()

    def __repr__(self):
        return "Device(%s %s at %s)" % (self.kind, self.port, self.path)


class FakeSysfs(object):
    """A built tree: ``root`` (stands for ``/sys``), and its devices by port and role."""

    def __init__(self, root):
        self.root = root
        self.class_dir = os.path.join(root, "class")
        self.devices = {}       # port -> Device ("power_supply" for the battery)
        self.roles = {}         # "steer"/"drive"/"kickstand"/"gyro0"/"gyro1"/"ultrasonic"/"battery" -> Device

    def __getitem__(self, role):
        return self.roles[role]


def _add_motor(tree, index, port, driver_name):
    path = os.path.join(tree.class_dir, "tacho-motor", "motor%d" % index)
    os.makedirs(os.path.join(path, "hold_pid"))
    os.makedirs(os.path.join(path, "speed_pid"))
    large = driver_name == L_MOTOR
    files = [
        ("address", "ev3-ports:%s\n" % port, RO),
        ("command", "", WO),
        ("commands", " ".join(MOTOR_COMMANDS) + "\n", RO),
        ("count_per_rot", "360\n", RO),
        ("driver_name", driver_name + "\n", RO),
        ("duty_cycle", "0\n", RO),
        ("duty_cycle_sp", "0\n", RW),
        ("max_speed", ("1050\n" if large else "1560\n"), RO),
        ("polarity", "normal\n", RW),
        ("position", "0\n", RW),
        ("position_sp", "0\n", RW),
        ("ramp_down_sp", "0\n", RW),
        ("ramp_up_sp", "0\n", RW),
        ("speed", "0\n", RO),
        ("speed_sp", "0\n", RW),
        ("state", "\n", RO),
        ("stop_action", "coast\n", RW),
        ("stop_actions", " ".join(STOP_ACTIONS) + "\n", RO),
        ("time_sp", "0\n", RW),
        ("uevent", "LEGO_DRIVER_NAME=%s\nLEGO_ADDRESS=ev3-ports:%s\n" % (driver_name, port), RO),
        ("hold_pid/Kp", "80000\n", RW), ("hold_pid/Ki", "0\n", RW), ("hold_pid/Kd", "0\n", RW),
        ("speed_pid/Kp", "1000\n", RW), ("speed_pid/Ki", "60\n", RW), ("speed_pid/Kd", "0\n", RW),
    ]
    for name, text, mode in files:
        _write_file(os.path.join(path, name), text, mode)
    return Device("motor", port, path, driver_name)


def _add_sensor(tree, index, port, driver_name, modes):
    path = os.path.join(tree.class_dir, "lego-sensor", "sensor%d" % index)
    os.makedirs(path)
    first, decimals, num_values, units = modes[0]
    files = [
        ("address", "ev3-ports:%s\n" % port, RO),
        ("bin_data_format", ("s16\n" if driver_name == GYRO else "u16\n"), RO),
        ("decimals", "%d\n" % decimals, RO),
        ("driver_name", driver_name + "\n", RO),
        ("fw_version", "\n", RO),
        ("mode", first + "\n", RW),
        ("modes", _mode_list(modes) + "\n", RO),
        ("num_values", "%d\n" % num_values, RO),
        ("poll_ms", "0\n", RO),
        ("units", units + "\n", RO),
        ("uevent", "LEGO_DRIVER_NAME=%s\nLEGO_ADDRESS=ev3-ports:%s\n" % (driver_name, port), RO),
    ]
    for n in range(8):
        # A still tree reads: no rotation, nothing in range of the ultrasonic sensor.
        idle = "2550" if (n == 0 and driver_name == ULTRASONIC) else "0"
        files.append(("value%d" % n, idle + "\n", RO))
    for name, text, mode in files:
        _write_file(os.path.join(path, name), text, mode)
    with open(os.path.join(path, "bin_data"), "wb") as f:
        f.write(b"\x00" * 32)
    os.chmod(os.path.join(path, "bin_data"), RO)
    _write_file(os.path.join(path, "direct"), "", WO)
    kind = "gyro" if driver_name == GYRO else "ultrasonic"
    return Device(kind, port, path, driver_name)


def _add_battery(tree, voltage_uv):
    path = os.path.join(tree.class_dir, "power_supply", BATTERY)
    os.makedirs(path)
    files = [
        ("current_now", "180000\n", RO),
        ("scope", "System\n", RO),
        ("technology", "Unknown\n", RW),
        ("type", "Battery\n", RO),
        # Design limits: plausible figures for six AA cells, not read by ev3bike.
        ("voltage_max_design", "9000000\n", RO),
        ("voltage_min_design", "6000000\n", RO),
        ("voltage_now", "%d\n" % voltage_uv, RO),
        ("uevent", "POWER_SUPPLY_NAME=%s\n" % BATTERY, RO),
    ]
    for name, text, mode in files:
        _write_file(os.path.join(path, name), text, mode)
    return Device("battery", "power_supply", path, BATTERY)


def build_tree(root, hardware_config, battery_uv=8000000):
    """Write a fake ev3dev sysfs under ``root`` for the devices of a gains file's ``hardware`` section.

    The steer motor is a medium motor, drive and kickstand large ones (issue 3),
    each at the port the section names; gyros and the ultrasonic sensor are
    ``lego-sensor`` devices at their ports; the battery is
    ``power_supply/lego-ev3-battery``. Device numbers follow the order ev3dev
    would give them on a fresh boot in that order. Returns a :class:`FakeSysfs`.
    ``root`` must not exist yet or be empty.
    """
    if os.path.isdir(root) and os.listdir(root):
        raise ValueError("fake sysfs root %s is not empty" % root)
    tree = FakeSysfs(root)
    for sub in ("tacho-motor", "lego-sensor", "power_supply"):
        os.makedirs(os.path.join(tree.class_dir, sub))
    for index, role in enumerate(MOTOR_ROLES):
        port = hardware_config[role]["port"]
        device = _add_motor(tree, index, port, M_MOTOR if role == "steer" else L_MOTOR)
        tree.devices[port] = device
        tree.roles[role] = device
    sensors = [("gyro%d" % i, g["port"], GYRO, GYRO_MODES) for i, g in enumerate(hardware_config["gyros"])]
    sensors.append(("ultrasonic", hardware_config["ultrasonic"]["port"], ULTRASONIC, US_MODES))
    for index, (role, port, driver_name, modes) in enumerate(sensors):
        device = _add_sensor(tree, index, port, driver_name, modes)
        tree.devices[port] = device
        tree.roles[role] = device
    battery = _add_battery(tree, battery_uv)
    tree.devices[battery.port] = battery
    tree.roles["battery"] = battery
    return tree


def unplug_device(path):
    """Remove a device directory as a pulled cable would: empty every file (kept-open fds then read
    nothing, the fake tree's ENODEV), then delete the directory."""
    for dirpath, _dirs, files in os.walk(path):
        for name in files:
            with open(os.path.join(dirpath, name), "r+b") as f:
                f.truncate(0)
    shutil.rmtree(path)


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

    ``bike`` is an :class:`ev3bike.sim.World` (the sim engineer's simulated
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
        fds = {}
        for name in ["mode", "decimals", "num_values", "units"] + ["value%d" % n for n in range(values)]:
            fds[name] = os.open(device.attr(name), os.O_RDWR)
        return fds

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
                elif command == "reset":
                    motor.running = False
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
            _write_whole(motor.fds["state"], ("running\n" if motor.running else "\n"))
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

    def close(self):
        for motor in self._motors.values():
            motor.close()
        for _device, _sign, fds in self._gyros:
            for fd in fds.values():
                _close(fd)
        for fd in self._us[1].values():
            _close(fd)
        _close(self._battery[1])


def _sign_of(entry):
    return int(entry.get("sign", 1)) if hasattr(entry, "get") else 1


def _close(fd):
    try:
        os.close(fd)
    except OSError:
        pass
