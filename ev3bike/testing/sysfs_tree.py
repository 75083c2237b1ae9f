"""A fake ev3dev sysfs tree of regular files (PC only, for tests and benchmarks).

:func:`build_tree` writes ``<root>/class/{tacho-motor,lego-sensor,power_supply}``
with the attributes python-ev3dev2 2.1.0 reads or writes: names, values and
permissions as the ev3dev drivers (``ev3dev/lego-linux-drivers``) create them.
``<root>`` stands for ``/sys``. :mod:`ev3bike.testing.sysfs_kernel` plays the
kernel behind the files.

    tree = build_tree(tmpdir, hardware)            # gyro(s), ultrasonic, 3 motors, battery
    world = SysfsWorld(tree, World(...), hardware)  # ev3bike.sim.World behind the files
    hw = Ev3Hardware(sysfs_root=tree.root, clock=world)
"""
import os
import shutil
import socket
import tempfile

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

#: bin_data_format per mode where it is not s16 (every gyro and ultrasonic mode is s16 but US-LISTEN, s8:
#: the ``data_type`` of each mode in lego-linux-drivers sensors/ev3_uart_sensor_defs.c).
BIN_DATA_FORMATS = {"US-LISTEN": "s8"}

#: ``value0``..``value7``: every lego-sensor has the eight files (sensors/lego_sensor_class.c,
#: lego_sensor_class_attrs), and ``value_show`` returns -ENXIO for an index >= the mode's num_values.
N_VALUE_FILES = 8


def bin_data_format(mode):
    """The ``bin_data_format`` the drivers give ``mode``."""
    return BIN_DATA_FORMATS.get(mode, "s16")


def make_enxio(path):
    """Make ``path`` a file whose open fails with ENXIO, as a sysfs ``value<N>`` beyond num_values reads.

    A UNIX socket in the file system is such a file (open(2): "ENXIO ... the file is a UNIX domain
    socket"). On sysfs the open succeeds and the read fails; both reach a reader as ``OSError(ENXIO)``.
    Sockets are bound under a short temporary path (a socket's path is at most 107 bytes) and moved.
    """
    if os.path.lexists(path):
        os.unlink(path)
    short = tempfile.mkdtemp(prefix="ev3s")
    try:
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            sock.bind(os.path.join(short, "s"))
        finally:
            sock.close()
        os.rename(os.path.join(short, "s"), path)
    finally:
        shutil.rmtree(short, ignore_errors=True)


def make_value(path, text="0\n"):
    """Make ``path`` a readable value file again (the mode's num_values grew to include it)."""
    if os.path.lexists(path) and not os.path.isfile(path):
        os.unlink(path)
    if not os.path.isfile(path):
        _write_file(path, text, RO)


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
        ("bin_data_format", bin_data_format(first) + "\n", RO),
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
    for n in range(num_values):
        # A still tree reads: no rotation, nothing in range of the ultrasonic sensor.
        idle = "2550" if (n == 0 and driver_name == ULTRASONIC) else "0"
        files.append(("value%d" % n, idle + "\n", RO))
    for name, text, mode in files:
        _write_file(os.path.join(path, name), text, mode)
    for n in range(num_values, N_VALUE_FILES):
        make_enxio(os.path.join(path, "value%d" % n))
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

    The steer motor is a medium motor, drive and kickstand large ones (the thesis's bike),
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
            if not os.path.isfile(os.path.join(dirpath, name)):
                continue        # a value<N> beyond num_values (a socket: it has no content)
            with open(os.path.join(dirpath, name), "r+b") as f:
                f.truncate(0)
    shutil.rmtree(path)
