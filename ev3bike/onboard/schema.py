"""The gains file's keys as one table, and the checks that read a value against its row.

:data:`TABLE` has one row per key of the file (and one per choice of a ``kind``): the
writer (``ev3bike.design.gainsfile``) takes its defaults and comments from it, the
loader (:mod:`ev3bike.onboard.gains`) its shapes, ranges and which keys are required,
and a test checks docs/gains.md against every row. The parameters loader
(``ev3bike.physics.params``) shares the checks and their wording (:func:`number` and its ranges,
:func:`vector`, :func:`matrix`, :func:`a_mapping`, :func:`no_unknown`, :func:`missing`, :func:`file_format`).

A row is a plain tuple (a constant of the module, nothing built at import), its columns
named by the indices :data:`PATH` .. :data:`COMMENT`:

- ``path``: dotted, ``[]`` for the items of a list (``hardware.gyros[].port``,
  ``schedule[].K``); ``section.kind=NAME`` is a choice of that section's ``kind`` (its
  comment says what the choice means);
- ``type``: ``num`` (a finite number), ``num?`` (or null), ``int``, ``bool``, ``str``,
  ``format`` (exactly :data:`FORMAT`), ``sign`` (1 or -1), ``motor port`` (outA..outD),
  ``sensor port`` (in1..in4), ``law`` (a kind of :data:`ev3bike.onboard.laws.LAWS`),
  ``kind`` (one of the section's ``kind=`` rows), ``RxC`` (a matrix of rows), ``row4``
  (4 numbers, or one row of them), ``column4`` (4 numbers, or a 4x1 column), ``history`` /
  ``history_columns`` (a law's past duties: one number / 4-column, or a list of them),
  ``map`` (a mapping of the rows below it), ``map+`` (and keys the table does not list),
  ``list`` (``low``..``high`` mappings of the rows below it), ``entries`` (a non-empty
  list of them), ``choice`` (a ``kind=`` row);
- ``default``: what the writer writes where the design does not compute the value
  (``None``: no default);
- ``low``, ``high``, ``bounds``: the range, ``"[]"`` closed, ``"(]"`` etc. open at an end;
  ``high`` ``"nyquist"`` is ``0.5 / sample_time_s``; matrices' numbers in +-:data:`MATRIX_LIMIT`;
- ``need``: ``required``, ``optional``, ``info`` (written for people: the brick does not read
  it), or ``kind:A,B`` (required when the section's kind, or for a schedule entry the
  controller's, is one of them);
- ``unit`` and ``comment``: the comment is the writer's, verbatim (a ``\\n`` continues it on
  the next line); docs/gains.md says more.

Ranges are what the bike can sensibly do (docs/runtime.md explains the ``machine`` keys);
defaults are the thesis's (3.2).

Python 3.5, standard library only.
"""
import math
import re

from ev3bike.errors import ConfigError

#: The gains matrices are SI with duty fractions; anything this large is a typo (the rows of the
#: matrices give it as their range: the table is one constant of the module, built at compile time).
MATRIX_LIMIT = 1e6
#: the most past duties a law may carry (a delay of up to ten ticks)
MAX_HISTORY = 10

PATH, TYPE, DEFAULT, LOW, HIGH, BOUNDS, NEED, UNIT, COMMENT = range(9)

TABLE = (
    # path, type, default, low, high, bounds, need, unit, comment
    ("format", "format", "ev3bike-gains/1", None, None, None, "required", "-",
     "schema of this file (docs/gains.md); the loader refuses others"),
    ("provenance", "map+", None, None, None, None, "required", "-",
     "where these numbers came from (the brick does not use them)"),
    ("provenance.tool", "str", None, None, None, None, "info", "-", "the design tool and its version"),
    ("provenance.params", "str", None, None, None, None, "info", "-", "bike parameters: built-in name or file path"),
    ("provenance.params_sha256", "str", None, None, None, None, "info", "hex", "SHA-256 of the parameters file's bytes"),
    ("provenance.date", "str", None, None, None, None, "info", "UTC", "UTC, when this file was written"),
    ("provenance.lab_model", "str", None, None, None, None, "info", "-",
     "the lab model (ev3bike lab add) this design is from"),
    ("provenance.design_speed_mps", "num", None, None, None, None, "info", "m/s",
     "m/s, the parameters' design speed (thesis: 0.9 * 0.59)"),
    ("provenance.Q", "4x4", None, None, None, None, "info", "SI^-2",
     "LQR state weight, x = [theta, delta, theta_dot, delta_dot]"),
    ("provenance.R", "num", None, None, None, None, "info", "per duty fraction^2",
     "LQR input weight (u = steer duty fraction)"),
    ("provenance.Qn", "2x2", None, None, None, None, "info", "(N m)^2",
     "torque-noise covariance [T_theta, T_delta], (N m)^2"),
    ("provenance.Rn", "2x2", None, None, None, None, "info", "rad^2, (rad/s)^2",
     "sensor-noise covariance [steer rad^2, gyro (rad/s)^2]"),
    ("provenance.latency_s", "num", None, None, None, None, "info", "s",
     "s, sensor read -> duty write the design assumes (docs/design.md)"),
    ("provenance.duty_change_weight", "num", None, None, None, None, "info", "per duty fraction^2",
     "per-tick weight on (u[k] - u[k-1])^2"),
    ("provenance.forced", "bool", False, None, None, None, "optional", "-",
     "true: written with --force despite a failed stability check"),
    ("provenance.model_sha256", "str", None, None, None, None, "optional", "hex",
     "of output_matrix and each Ad, Bd: the brick refuses a hand edit of them"),
    ("sample_time_s", "num", 0.01, 0.001, 0.1, "[]", "required", "s",
     "s, the control period the gains are designed for"),
    ("controller", "map", None, None, None, None, "optional", "-", "the control law (absent: lqr)"),
    ("controller.kind", "law", "lqr", None, None, None, "required", "-", "the law the brick runs"),
    ("controller.kind=lqr", "choice", None, None, None, None, "-", "-",
     "the law: u = -K x (thesis 3.1; docs/gains.md)"),
    ("controller.kind=lqr_delay", "choice", None, None, None, None, "-", "-",
     "the law: u = -K x - K_u u_prev (latency-augmented; docs/gains.md)"),
    ("controller.kind=lqr_current", "choice", None, None, None, None, "-", "-",
     "the law: u = -K (x + M (y - C x)) - K_u u_prev (this tick's readings; docs/gains.md)"),
    ("controller.kind=lqr_current_by_latency", "choice", None, None, None, None, "-", "-",
     "the law: lqr_current, its matrices scheduled on the measured steer latency too (docs/gains.md)"),
    ("controller.deadzone", "num", None, 0.0, 0.5, "[]", "optional", "duty fraction",
     "the motor's dead zone, added in the direction of the law's duty"),
    ("controller.friction_duty", "num", None, 0.0, 0.5, "[]", "optional", "duty fraction",
     "dry friction at the steer, added in the direction of the estimated steer rate"),
    ("output_matrix", "2x4", ((0, 1, 0, 0), (0, 0, 0.985, 0)), -1e6, 1e6, "[]", "required", "-",
     "y = C x, y = [steer rad, gyro rad/s] (gyro gain 0.985)"),
    ("schedule", "entries", None, None, None, None, "required", "-",
     "sorted by speed; the brick interpolates between entries"),
    ("schedule[].speed_mps", "num", None, 0.0, 10.0, "[]", "required", "m/s",
     "forward speed (m/s) this entry was designed at"),
    ("schedule[].K", "row4", None, -1e6, 1e6, "[]", "required", "duty fraction per SI state unit",
     "1x4 lqrd gain, u = -K x, u in duty fraction [-1, 1] per SI state unit"),
    ("schedule[].Ad", "4x4", None, -1e6, 1e6, "[]", "required", "-",
     "4x4 zero-order-hold plant, rows of x[k+1] = Ad x[k] + Bd u[k]"),
    ("schedule[].Bd", "column4", None, -1e6, 1e6, "[]", "required", "-", "4 zero-order-hold input column for u"),
    ("schedule[].L", "4x2", None, -1e6, 1e6, "[]", "required", "-",
     "4x2 Kalman predictor gain, columns for y = [steer rad, gyro rad/s]:\n"
     "x[k+1|k] = Ad x[k|k-1] + Bd u[k] + L (y[k] - C x[k|k-1])"),
    ("schedule[].closed_loop_max_abs_eig", "num", None, 0.0, 1e3, "[]", "required", "-",
     "max |eig(Ad - Bd K)|, < 1 when the loop is stable"),
    ("schedule[].K_u", "history", None, -1e6, 1e6, "[]", "kind:lqr_delay,lqr_current,lqr_current_by_latency",
     "duty fraction per duty fraction",
     "gain on the previous tick's duty u_prev, u = -K x - K_u u_prev"),
    ("schedule[].Bd_prev", "history_columns", None, -1e6, 1e6, "[]", "kind:lqr_delay,lqr_current,lqr_current_by_latency",
     "-",
     "4 the previous duty's share of the sample (it drives the motor until the write):\n"
     "x[k+1|k] = Ad x + Bd u[k] + Bd_prev u[k-1] + L (y[k] - C x[k|k-1])\n"
     "closed_loop_max_abs_eig is then that of the loop over [x; u_prev]"),
    ("schedule[].M", "4x2", None, -1e6, 1e6, "[]", "kind:lqr_current,lqr_current_by_latency", "-",
     "4x2 filter gain, columns for y = [steer rad, gyro rad/s]: the estimate the duty uses,\n"
     "x[k|k] = x[k|k-1] + M (y[k] - C x[k|k-1]), u = -K x[k|k] - K_u u_prev (L = Ad M)"),
    ("schedule[].latency_s", "num", None, 0.0, 0.01, "[)", "kind:lqr_current_by_latency", "s",
     "the measured steer latency (read -> write, as the log's steer_latency_us) this entry is for;\n"
     "the brick interpolates in speed, then in its measured latency (sorted by latency_s, then speed)"),
    ("machine", "map", None, None, None, None, "required", "-",
     "the state machine: calibrate -> run -> stop (thesis 3.2)"),
    ("machine.calibrate_s", "num", 3.0, 0.5, 60.0, "[]", "required", "s",
     "s: kickstand down, bike still; gyro offset = mean reading (thesis 3.2)"),
    ("machine.kick_down_pct", "int", 20, 1, 100, "[]", "required", "%",
     "%: duty pressing the kickstand down (sign from hardware.kickstand.sign)"),
    ("machine.kick_stall_ticks", "int", 20, 1, 1000, "[]", "required", "ticks",
     "ticks: kickstand position unchanged this long = on the ground"),
    ("machine.kick_up_deg", "num", 30, 0.0, 180.0, "(]", "required", "deg",
     "deg: kickstand motor travel to lift it (thesis 3.2)"),
    ("machine.kick_up_speed_mps", "num", 0.30, 0.0, 10.0, "[]", "required", "m/s",
     "m/s: kickstand up above this speed ..."),
    ("machine.kick_down_speed_mps", "num", 0.22, 0.0, 10.0, "[]", "required", "m/s",
     "m/s: ... and down again below this one (hysteresis)"),
    ("machine.drive_pct", "int", 90, -100, 100, "[]", "required", "%",
     "%: drive duty while riding (thesis: 90 % -> 0.525 m/s)"),
    ("machine.steer_cutoff_deg", "num", 200, 0.0, 3600.0, "(]", "required", "deg",
     "deg: steer motor cut if |delta| exceeds it (thesis 3.2)"),
    ("machine.obstacle_cm", "num", 40, 0.0, 255.0, "[]", "required", "cm",
     "cm: ultrasonic distance below which the bike stops (thesis 3.2)"),
    ("machine.time_limit_s", "num?", 10.0, 0.0, 86400.0, "(]", "required", "s",
     "s: ride length; null = run until an obstacle is seen"),
    ("machine.stop_ramp_s", "num", 1.0, 0.0, 60.0, "[]", "required", "s",
     "s: drive duty ramped to 0 over this time when stopping"),
    ("machine.fall_lean_deg", "num", 45, 0.0, 90.0, "(]", "required", "deg",
     "deg: estimated |lean| beyond this = fallen: stop"),
    ("machine.overrun_limit", "int", 10, 1, 100000, "[]", "required", "ticks",
     "ticks: this many overruns in a row: stop"),
    # Four slots at least: drive position, ultrasonic, battery, kickstand.
    ("machine.slow_read_every", "int", 10, 4, 1000, "[]", "required", "ticks",
     "ticks: ultrasonic / battery / drive speed read every N ticks, staggered"),
    ("hardware", "map", None, None, None, None, "required", "-", "ports, signs and gearing: configuration, not code"),
    ("hardware.steer", "map", None, None, None, None, "required", "-", "fork angle = sign * motor_deg / gear"),
    ("hardware.steer.port", "motor port", "outA", None, None, None, "required", "-", "the steer motor's port"),
    ("hardware.steer.sign", "sign", 1, None, None, None, "required", "-", "the backend multiplies its duty and encoder by it"),
    ("hardware.steer.gear", "num", 1.0, 0.0, 100.0, "(]", "required", "-",
     "motor degrees per fork degree"),
    ("hardware.drive", "map", None, None, None, None, "required", "-",
     "speed = sign * deg/s * pi/180 * radius"),
    ("hardware.drive.port", "motor port", "outB", None, None, None, "required", "-", "the drive motor's port"),
    ("hardware.drive.sign", "sign", 1, None, None, None, "required", "-", "the backend multiplies its duty and encoder by it"),
    ("hardware.drive.wheel_radius_m", "num", 0.041, 0.005, 0.5, "[]", "required", "m",
     "the rear wheel's radius: speed from the encoder"),
    ("hardware.kickstand", "map", None, None, None, None, "required", "-", "sign: +duty lifts the kickstand"),
    ("hardware.kickstand.port", "motor port", "outD", None, None, None, "required", "-", "the kickstand motor's port"),
    ("hardware.kickstand.sign", "sign", 1, None, None, None, "required", "-", "+1: +duty lifts the kickstand"),
    ("hardware.gyros", "list", None, 1, 2, "[]", "required", "-", "two entries: their mean is used (thesis 3.3)"),
    ("hardware.gyros[].port", "sensor port", "in2", None, None, None, "required", "-", "the gyro's port"),
    ("hardware.gyros[].sign", "sign", 1, None, None, None, "required", "-", "the backend multiplies its rate by it"),
    ("hardware.ultrasonic", "map", None, None, None, None, "required", "-", "obstacle sensor (US-DIST-CM)"),
    ("hardware.ultrasonic.port", "sensor port", "in4", None, None, None, "required", "-",
     "the ultrasonic sensor's port"),
    ("excitation", "map", None, None, None, None, "required", "-",
     "added to u for identification runs (the lab):\n"
     "{kind: prbs, amplitude: 0.05, period_ticks: 5, seed: 1}\n"
     "{kind: chirp, amplitude: 0.05, f0_hz: 0.5, f1_hz: 10, duration_s: 8}"),
    ("excitation.kind", "kind", "none", None, None, None, "required", "-", "the signal"),
    ("excitation.kind=none", "choice", None, None, None, None, "-", "-", "nothing added"),
    ("excitation.kind=prbs", "choice", None, None, None, None, "-", "-",
     "a pseudo-random binary sequence of +-amplitude, a new bit every period_ticks"),
    ("excitation.kind=chirp", "choice", None, None, None, None, "-", "-",
     "a linear chirp from f0_hz to f1_hz over duration_s"),
    ("excitation.amplitude", "num", None, 0.0, 1.0, "(]", "kind:prbs,chirp", "duty fraction", "the signal's size"),
    ("excitation.period_ticks", "int", 5, 1, 100000, "[]", "kind:prbs", "ticks", "ticks per bit"),
    ("excitation.seed", "int", 1, 1, 2 ** 31 - 1, "[]", "kind:prbs", "-", "the 31-bit LFSR's seed"),
    ("excitation.f0_hz", "num", None, 0.0, "nyquist", "(]", "kind:chirp", "Hz", "the start frequency"),
    ("excitation.f1_hz", "num", None, 0.0, "nyquist", "(]", "kind:chirp", "Hz", "the end frequency"),
    ("excitation.duration_s", "num", None, 0.0, 86400.0, "(]", "kind:chirp", "s", "the sweep's length"),
)

FORMAT = TABLE[0][DEFAULT]

#: path -> its row
ROW = dict((row[PATH], row) for row in TABLE)

#: section path ("" the top level, "schedule[]" an entry) -> its rows, in table order (choices left out)
SECTION = {}
for _row in TABLE:
    if _row[TYPE] != "choice":
        SECTION.setdefault(_row[PATH].rpartition(".")[0], []).append(_row)
del _row


def name(row):
    """The key's own name (``port`` of ``hardware.gyros[].port``)."""
    return row[PATH].rpartition(".")[2]


def choices(section):
    """The names of a section's ``kind`` choices (``excitation``: none, prbs, chirp)."""
    prefix = section + ".kind="
    return tuple(row[PATH][len(prefix):] for row in TABLE if row[PATH].startswith(prefix))


def needed(row, kind):
    """Whether ``row`` belongs in its section when the section's (or the law's) kind is ``kind``:
    ``"required"``, ``"optional"``, or ``None`` (the key must be absent)."""
    need = row[NEED]
    if need.startswith("kind:"):
        return "required" if kind in need[5:].split(",") else None
    return need


def rows(section, kind=None):
    """The rows of ``section`` that a file of ``kind`` has (info rows included)."""
    return [row for row in SECTION.get(section, ()) if needed(row, kind) is not None]


def defaults(section, kind=None):
    """``{name: default}`` of the section's rows that have a default."""
    return dict((name(row), row[DEFAULT]) for row in rows(section, kind) if row[DEFAULT] is not None)


# --------------------------------------------------------------------------------------------
# the checks, each raising ConfigError naming the key (the gains and the parameters loaders)

def is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def join(key, name):
    """``key.name`` (``name`` alone at the top level)."""
    return "%s.%s" % (key, name) if key else str(name)


def number(value, key, source, low=None, high=None, low_open=False, high_open=False):
    """``value`` as a float: a number, not NaN or infinite, within ``[low, high]`` when they are given
    (an end left out with ``low_open`` / ``high_open``)."""
    if not is_number(value):
        raise ConfigError(key, "expected a number, got %r" % (value,), source)
    value = float(value)
    if math.isnan(value) or math.isinf(value):
        raise ConfigError(key, "expected a finite number, got %r" % (value,), source)
    if low is not None and (value < low or (low_open and value == low)) or \
            high is not None and (value > high or (high_open and value == high)):
        raise ConfigError(key, "%r is out of range %s%g, %g%s" % (
            value, "(" if low_open else "[", low, high, ")" if high_open else "]"), source)
    return value


def integer(value, key, source, low, high):
    """An integer (a float with no fraction counts) within ``[low, high]``."""
    if is_number(value) and isinstance(value, float) and value == value and \
            not math.isinf(value) and value == int(value):
        value = int(value)
    if not isinstance(value, int) or isinstance(value, bool):
        raise ConfigError(key, "expected an integer, got %r" % (value,), source)
    if value < low or value > high:
        raise ConfigError(key, "%r is out of range [%d, %d]" % (value, low, high), source)
    return value


def a_mapping(value, key, source):
    """``value`` if it is a mapping (``key`` ``""``: the file's top level)."""
    if not isinstance(value, dict):
        raise ConfigError(key or "(top level)", "expected a mapping, got %s" % (
            "nothing" if value is None else type(value).__name__), source)
    return value


def no_unknown(value, key, source, known):
    """Refuse the first name of the mapping ``value`` that is not in ``known`` (listed in the message)."""
    for key_name in value:
        if key_name not in known:
            raise ConfigError(join(key, key_name), "unknown key (expected one of: %s)" % ", ".join(known), source)


def missing(key, source):
    """The error for a required key that is not there."""
    return ConfigError(key, "missing", source)


def mapping(value, key, source, required, optional=()):
    """``value`` if it is a mapping with every ``required`` name and no name beyond ``optional``."""
    a_mapping(value, key, source)
    no_unknown(value, key, source, tuple(required) + tuple(optional))
    for key_name in required:
        if key_name not in value:
            raise missing(join(key, key_name), source)
    return value


def vector(value, key, source, n, element=None, sequences=list):
    """A list of ``n`` numbers, each checked by ``element(v, key)`` (default: within +-MATRIX_LIMIT)."""
    if not isinstance(value, sequences) or len(value) != n:
        raise ConfigError(key, "expected a list of %d numbers" % n, source)
    if element is None:
        # a float within the limits is number()'s answer for it, itself (a NaN compares false): the key's
        # text is made for the others only (a text per number was most of a gains file's checks)
        return [v if type(v) is float and -MATRIX_LIMIT <= v <= MATRIX_LIMIT else
                number(v, "%s[%d]" % (key, i), source, -MATRIX_LIMIT, MATRIX_LIMIT) for i, v in enumerate(value)]
    return [element(v, "%s[%d]" % (key, i)) for i, v in enumerate(value)]


def matrix(value, key, source, rows, cols):
    """``rows`` lists of ``cols`` numbers within +-MATRIX_LIMIT; a row of the wrong shape is named
    (``Ad[2]``)."""
    if not isinstance(value, list) or len(value) != rows:
        raise ConfigError(key, "expected %dx%d numbers" % (rows, cols), source)
    for i, r in enumerate(value):
        if not isinstance(r, list) or len(r) != cols:
            raise ConfigError("%s[%d]" % (key, i), "expected %dx%d numbers (a row of %d)" % (rows, cols, cols), source)
    return [[v if type(v) is float and -MATRIX_LIMIT <= v <= MATRIX_LIMIT else     # as in vector()
             number(v, "%s[%d][%d]" % (key, i, j), source, -MATRIX_LIMIT, MATRIX_LIMIT)
             for j, v in enumerate(row)] for i, row in enumerate(value)]


def column(value, key, source, n=4):
    """A vector written flat ``[a, b, c, d]`` or as a column ``[[a], [b], ...]``."""
    if isinstance(value, list) and len(value) == n and all(
            isinstance(v, list) and len(v) == 1 for v in value):
        value = [v[0] for v in value]
    return vector(value, key, source, n)


def row4(value, key, source, n=4):
    """A gain written flat ``[k1..k4]`` or as one row ``[[k1..k4]]``."""
    if isinstance(value, list) and len(value) == 1 and isinstance(value[0], list):
        value = value[0]
    return vector(value, key, source, n)


def sign(value, key, source):
    if value not in (1, -1) or isinstance(value, bool):
        raise ConfigError(key, "expected 1 or -1, got %r" % (value,), source)
    return int(value)


_PORTS = {"motor port": (re.compile(r"^out[A-D]$"), "motor (outA..outD)"),
          "sensor port": (re.compile(r"^in[1-4]$"), "sensor (in1..in4)")}


def port(value, key, source, pattern, what):
    if not isinstance(value, str) or not pattern.match(value):
        raise ConfigError(key, "expected a %s port, got %r" % (what, value), source)
    return value


def history(value, key, source):
    """One gain per past duty: a number (one) or a list of 1..MAX_HISTORY."""
    if isinstance(value, list):
        if not 1 <= len(value) <= MAX_HISTORY:
            raise ConfigError(key, "expected a number or a list of 1..%d numbers" % MAX_HISTORY, source)
        out = vector(value, key, source, len(value))
        return out[0] if len(out) == 1 else out
    return number(value, key, source, -MATRIX_LIMIT, MATRIX_LIMIT)


def history_columns(value, key, source):
    """One 4-column per past duty: 4 numbers (one) or h rows of 4."""
    if isinstance(value, list) and value and all(isinstance(r, list) and len(r) == 4 for r in value):
        if len(value) > MAX_HISTORY:
            raise ConfigError(key, "at most %d rows of 4 numbers" % MAX_HISTORY, source)
        out = matrix(value, key, source, len(value), 4)
        return out[0] if len(out) == 1 else out
    return column(value, key, source, 4)


def boolean(value, key, source):
    if not isinstance(value, bool):
        raise ConfigError(key, "expected true or false, got %r" % (value,), source)
    return value


def string(value, key, source):
    if not isinstance(value, str):
        raise ConfigError(key, "expected a string, got %r" % (value,), source)
    return value


def file_format(value, key, source, expected=FORMAT):
    """``value`` if it is the format ``expected`` (this file's, or another file's: ``ev3bike-params/1``)."""
    if value != expected:
        raise ConfigError(key, "expected %r, got %r" % (expected, value), source)
    return value


def _nullable(value, key, source, *limits):
    return None if value is None else number(value, key, source, *limits)


def either_or(words):
    """``"a, b or c"``."""
    return words[0] if len(words) == 1 else "%s or %s" % (", ".join(words[:-1]), words[-1])


_SIMPLE = {"row4": row4, "column4": column, "history": history, "history_columns": history_columns,
           "sign": sign, "bool": boolean, "str": string, "format": file_format}


def checker(row):
    """``(check, extra)`` of a leaf row: ``check(value, key, source, *extra)`` returns the value read.
    ``extra`` may hold a symbolic ``high`` (``"nyquist"``) for :func:`section` to resolve."""
    kind = row[TYPE]
    bounds = row[BOUNDS] or "[]"
    if kind in ("num", "num?", "number"):     # "number": a law's KEYS word for a num
        return (_nullable if kind == "num?" else number), (row[LOW], row[HIGH], bounds[0] == "(", bounds[1] == ")")
    if kind == "int":
        return integer, (row[LOW], row[HIGH])
    if kind in _PORTS:
        return port, _PORTS[kind]
    if kind in _SIMPLE:
        return _SIMPLE[kind], ()
    n_rows, x, n_cols = kind.partition("x")
    if x and n_rows.isdigit() and n_cols.isdigit():
        return matrix, (int(n_rows), int(n_cols))
    raise ValueError("the schema has no check for the type %r (%s)" % (kind, row[PATH]))


def value(row, raw, key, source):
    """``raw`` checked against the leaf ``row``."""
    check, extra = checker(row)
    return check(raw, key, source, *extra)


_COUNTS = ("no", "one", "two", "three", "four")
_NOT_LEAVES = ("map", "list", "law", "kind", "map+", "entries")
_PLANS = {}


def plan(path, kind=None, keys=()):
    """What :func:`section` does for the section at ``path`` of ``kind``, worked out once per load:
    ``(required names, optional names, [(name, row, type, check, extra, symbolic high)])``.
    ``keys``: ``(name, type)`` of a law's entry keys (``law.KEYS``) the table has no row for yet
    (a law being written), read as required keys of that type.
    (Written out rather than through :func:`rows` and :func:`needed`: it runs on the brick.)"""
    memo = (path, kind, tuple(keys))      # the keys too: a law's KEYS may change within a process
    plan_ = _PLANS.get(memo)
    if plan_ is None:
        required, optional, steps = [], [], []
        table = list(SECTION.get(path, ()))
        table += [(join(path, n), t, None, -MATRIX_LIMIT, MATRIX_LIMIT, "[]", "kind:%s" % kind, "-", "")
                  for n, t in keys if join(path, n) not in ROW]
        for row in table:
            need = row[NEED]
            if need.startswith("kind:"):
                if kind not in need[5:].split(","):
                    continue
                need = "required"
            if need == "info":
                continue
            n = row[PATH].rpartition(".")[2]
            (required if need == "required" else optional).append(n)
            check, extra = (None, ()) if row[TYPE] in _NOT_LEAVES else checker(row)
            steps.append((n, row, row[TYPE], check, extra, isinstance(row[HIGH], str)))
        plan_ = _PLANS[memo] = (required, optional, steps)
    return plan_


def section(raw, key, path, source, kind=None, limits=None, laws=(), keys=()):
    """A mapping checked against the rows of ``path`` for ``kind``: unknown and missing keys refused,
    then every key below it in table order (a ``law`` must be one of ``laws``; ``limits`` resolves
    a symbolic ``high``, ``{"nyquist": 50.0}``); a ``kind``, ``map+`` and ``entries`` value is the
    caller's to check, info rows are not read; ``keys`` as :func:`plan`'s. Returns ``{name: value}``
    of the keys present."""
    required, optional, steps = plan(path, kind, keys)
    mapping(raw, key, source, required, optional)
    out = {}
    for n, row, t, check, extra, symbolic in steps:
        if n not in raw:
            continue
        if check is not None:
            if symbolic:
                extra = (extra[0], limits[extra[1]]) + extra[2:]
            out[n] = check(raw[n], key + "." + n, source, *extra)
        elif t == "map":
            out[n] = section(raw[n], key + "." + n, row[PATH], source, None, limits)
        elif t == "list":
            items = raw[n]
            if not isinstance(items, list) or not row[LOW] <= len(items) <= row[HIGH]:
                raise ConfigError(key + "." + n, "expected a list of %s or %s %s" % (
                    _COUNTS[row[LOW]], _COUNTS[row[HIGH]], n), source)
            out[n] = [section(item, "%s.%s[%d]" % (key, n, i), row[PATH] + "[]", source, None, limits)
                      for i, item in enumerate(items)]
        elif t == "law":
            if not isinstance(raw[n], str) or raw[n] not in laws:
                raise ConfigError(key + "." + n, "unknown control law %r (this brick knows: %s)" % (
                    raw[n], ", ".join(sorted(laws))), source)
            out[n] = raw[n]
        else:
            out[n] = raw[n]
    return out
