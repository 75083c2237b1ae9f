"""Load and validate a gains file (format ``ev3bike-gains/1``, see docs/gains.md).

Everything the brick needs comes from this file and nothing is computed from
the model on the brick. :func:`load_gains` reads it with :func:`ev3bike.onboard.safe_yaml.load_yaml`,
checks every key, type, shape and range against the one table of the file's keys
(:data:`ev3bike.onboard.schema.TABLE`), refuses unknown keys, and raises
:class:`ev3bike.errors.ConfigError` naming the key (``schedule[2].L: expected
4x2 numbers``) before any motor moves. The result is a plain object of Python
lists and numbers: the runtime never touches YAML again.

Each schedule entry's loops are checked here too, from the file's own
matrices rather than its stored ``closed_loop_max_abs_eig``: the controller
``Ad - Bd K`` and the predictor ``Ad - L C`` must have every eigenvalue inside
the unit circle (:mod:`.stability`: Schur-Cohn of the characteristic polynomial). A hand-edited K
that fails is refused unless ``provenance.forced`` is true (then a warning).

Python 3.5, standard library + yaml.
"""
try:
    # CPython's own SHA-256 (3.5-3.11; built into Debian's interpreter), as the standard library's
    # random.py takes _sha512: hashlib loads OpenSSL's _hashlib and _blake2 as well, three modules
    # at every start-up instead of one, for the two digests a ride makes (benchmarks/startup.py)
    from _sha256 import sha256
except ImportError:     # 3.12 and later name it _sha2
    from hashlib import sha256

from ev3bike.errors import ConfigError
from ev3bike.onboard import schema
from ev3bike.onboard.laws import DEFAULT_KIND, LAWS, law
from ev3bike.onboard.schedule import GainSchedule
from ev3bike.onboard.stability import FORCED_HINT, check_stability
from ev3bike.onboard.safe_yaml import load_yaml, read_bytes, remember


class Plain(object):
    """A bag of attributes, printable."""

    def __init__(self, **fields):
        self.__dict__.update(fields)

    def __repr__(self):
        return "%s(%s)" % (type(self).__name__, ", ".join(
            "%s=%r" % kv for kv in sorted(self.__dict__.items())))


class ScheduleEntry(Plain):
    """One design speed: ``speed_mps``, ``K`` (4), ``Ad`` (4x4), ``Bd`` (4), ``L`` (4x2)."""


class Machine(Plain):
    """The state machine's thresholds and timings (the ``machine`` section)."""


class Gains(Plain):
    """A validated gains file.

    Attributes: ``path``, ``sha256`` (hex of the file's bytes), ``sample_time_s``,
    ``output_matrix`` (2x4 lists), ``schedule`` (list of :class:`ScheduleEntry`
    sorted by speed), ``machine`` (:class:`Machine`), ``hardware`` (dict, handed
    to ``Hardware.open``), ``excitation`` (dict), ``provenance`` (dict),
    ``warnings`` (list of str the user should see).
    """


def _controller(value, source):
    """The ``controller`` section: ``{kind: NAME, ...}``; NAME must be one of :data:`ev3bike.onboard.laws.LAWS`."""
    if value is None:
        return {"kind": DEFAULT_KIND}
    return schema.section(value, "controller", "controller", source, laws=LAWS)


def _schedule(value, source, kind=DEFAULT_KIND):
    if not isinstance(value, list) or not value:
        raise ConfigError("schedule", "expected a non-empty list of entries", source)
    module = law(kind)
    check = getattr(module, "check_entry", None)      # the law's own checks across its keys
    # a law whose entries are a grid (one sheet per latency) checks their order itself, after the entries
    grid = getattr(module, "check_schedule", None)
    entries = []
    for i, raw in enumerate(value):
        key = "schedule[%d]" % i
        entry = ScheduleEntry(**schema.section(raw, key, "schedule[]", source, kind, keys=module.KEYS))
        if check is not None:
            check(entry, entries, key, source)
        if grid is None and entries and entry.speed_mps <= entries[-1].speed_mps:
            raise ConfigError(key + ".speed_mps", "entries must be sorted by increasing speed "
                              "(%g after %g)" % (entry.speed_mps, entries[-1].speed_mps), source)
        entries.append(entry)
    if grid is not None:
        grid(entries, source)
    return GainSchedule(entries, kind)


def _machine(value, source):
    fields = schema.section(value, "machine", "machine", source)
    if fields["kick_down_speed_mps"] >= fields["kick_up_speed_mps"]:
        raise ConfigError("machine.kick_down_speed_mps", "must be below kick_up_speed_mps "
                          "(%g >= %g): the hysteresis needs down < up" % (
                              fields["kick_down_speed_mps"], fields["kick_up_speed_mps"]), source)
    return Machine(**fields)


def _hardware(value, source):
    out = schema.section(value, "hardware", "hardware", source)
    seen = {}
    for row in schema.rows("hardware"):        # every device's port, in the table's order
        name = schema.name(row)
        if row[schema.TYPE] == "list":
            for i, item in enumerate(out[name]):
                _claim(seen, item["port"], "hardware.%s[%d].port" % (name, i), source)
        else:
            _claim(seen, out[name]["port"], "hardware.%s.port" % name, source)
    return out


def _claim(seen, port, key, source):
    if port in seen:
        raise ConfigError(key, "port %s is already used by %s" % (port, seen[port]), source)
    seen[port] = key


_EXCITATIONS = schema.choices("excitation")


def _excitation(value, sample_time_s, source):
    """The ``excitation`` section: its kind first (which keys it has), then the kind's keys."""
    if not isinstance(value, dict) or "kind" not in value:
        raise ConfigError("excitation", "expected a mapping with a kind (%s)" % ", ".join(_EXCITATIONS), source)
    kind = value["kind"]
    if not isinstance(kind, str) or kind not in _EXCITATIONS:
        raise ConfigError("excitation.kind", "expected %s, got %r" % (schema.either_or(_EXCITATIONS), kind), source)
    return schema.section(value, "excitation", "excitation", source, kind, {"nyquist": 0.5 / sample_time_s})


#: The matrices of the estimator's model, per schedule entry (with output_matrix), that
#: ``provenance.model_sha256`` covers. K and L are the controller's and the estimator's gains: a
#: hand edit of those is tuning, and the loop check sees what it does.
MODEL_KEYS = ("Ad", "Bd", "Bd_prev")


def _numbers(value, out):
    """``out`` with every number of ``value`` (a number or nested lists) appended as ``repr(float(x))``,
    in order (a loop per list rather than a generator per number: this runs on the brick)."""
    for v in (value if isinstance(value, (list, tuple)) else (value,)):
        if isinstance(v, (list, tuple)):
            _numbers(v, out)
        else:
            out.append(repr(float(v)))
    return out


def model_digest(output_matrix, entries):
    """SHA-256 (hex) of the estimator's model: ``output_matrix`` and each entry's speed, Ad, Bd
    (and Bd_prev where the law has it), every number as ``repr(float(x))``.

    ``entries``: mappings or :class:`ScheduleEntry` objects, in file order. The design tool
    writes it as ``provenance.model_sha256`` from the numbers it writes; the loader recomputes
    it from the numbers it read (``repr`` of a float round-trips exactly, on Python 3.5 too).
    """
    parts = ["C:" + ",".join(_numbers(output_matrix, []))]
    for e in entries:
        get = e.get if isinstance(e, dict) else lambda name, default=None, e=e: getattr(e, name, default)
        parts.append("v:" + repr(float(get("speed_mps"))))
        for name in MODEL_KEYS:
            value = get(name, None)
            if value is not None:
                parts.append(name + ":" + ",".join(_numbers(value, [])))
    return sha256(";".join(parts).encode("ascii")).hexdigest()


def _check_model(provenance, output_matrix, schedule, source):
    """Refuse a file whose estimator model was edited away from the design's (docs/gains.md).

    The loop check uses the file's own matrices, so an edited ``output_matrix`` (a sensor that
    is not the bike's) passes it and the bike falls: the design's hash says so first. A file
    without the hash (hand-made, or its hash deleted to ride an edit on purpose) gets a warning.
    """
    recorded = provenance.get("model_sha256")
    if recorded is None:
        return ["provenance.model_sha256 is absent: output_matrix, Ad and Bd are not checked "
                "against the design (regenerate with ev3bike design to check them)"]
    if model_digest(output_matrix, schedule) != recorded:
        raise ConfigError("provenance.model_sha256", "output_matrix or a schedule entry's Ad/Bd differs from "
                          "the design's: a hand edit changed the estimator's model away from the bike's; "
                          "regenerate with ev3bike design, or delete model_sha256 to ride it anyway", source)
    return []


def parse_gains(data, source=None):
    """Validate the already-parsed YAML document ``data``; return :class:`Gains`."""
    schema.a_mapping(data, "", source)
    required, optional, _ = schema.plan("")
    schema.mapping(data, "", source, required, optional)
    # the law first: a kind this brick does not know is refused before anything else is read
    controller = _controller(data.get("controller"), source)
    schema.value(schema.ROW["format"], data["format"], "format", source)
    provenance = schema.a_mapping(data["provenance"], "provenance", source)
    forced = provenance.get("forced", False)
    schema.value(schema.ROW["provenance.forced"], forced, "provenance.forced", source)
    if provenance.get("model_sha256") is not None:      # null: as absent (a warning, _check_model)
        schema.value(schema.ROW["provenance.model_sha256"], provenance["model_sha256"], "provenance.model_sha256", source)
    ts = schema.value(schema.ROW["sample_time_s"], data["sample_time_s"], "sample_time_s", source)
    output_matrix = schema.value(schema.ROW["output_matrix"], data["output_matrix"], "output_matrix", source)
    schedule = _schedule(data["schedule"], source, controller["kind"])
    warnings = []
    for i, e in enumerate(schedule):
        if e.closed_loop_max_abs_eig >= 1.0:
            key = "schedule[%d].closed_loop_max_abs_eig" % i
            if not forced:
                raise ConfigError(key, "%g >= 1: the closed loop is unstable at %g m/s; %s" % (
                                      e.closed_loop_max_abs_eig, e.speed_mps, FORCED_HINT), source)
            warnings.append("%s = %g: unstable closed loop (forced)" % (key, e.closed_loop_max_abs_eig))
    warnings += check_stability(schedule, output_matrix, forced, source)
    warnings += _check_model(provenance, output_matrix, schedule, source)
    return Gains(
        path=source,
        sha256=None,
        sample_time_s=ts,
        output_matrix=output_matrix,
        schedule=schedule,
        controller=controller,
        machine=_machine(data["machine"], source),
        hardware=_hardware(data["hardware"], source),
        excitation=_excitation(data["excitation"], ts, source),
        provenance=dict(provenance),
        warnings=warnings,
    )


def excitation_from_spec(spec, sample_time_s, option="--excitation"):
    """An ``excitation`` section from its command-line form, validated as the gains file's is.

    ``"prbs:amplitude=0.1"`` (period_ticks 5, seed 1 unless given), ``"chirp:amplitude=0.05,f0_hz=0.5,
    f1_hz=10,duration_s=8"``, ``"none"``; a ConfigError naming the option and the key otherwise.
    """
    kind, _, rest = str(spec).strip().partition(":")
    kind = kind.strip()
    section = {"kind": kind}
    # what the option leaves out: the table's defaults (a PRBS's bit period and seed)
    section.update((name, default) for name, default in schema.defaults("excitation", kind).items()
                   if name != "kind")
    for item in [x.strip() for x in rest.split(",") if x.strip()]:
        key, eq, text = item.partition("=")
        if not eq:
            raise ConfigError(option, "expected key=value after %s:, got %r" % (kind, item))
        try:
            row = schema.ROW.get("excitation." + key.strip())
            value = int(text) if row is not None and row[schema.TYPE] == "int" else float(text)
        except ValueError:
            raise ConfigError(option, "%s: not a number: %r" % (key.strip(), text))
        section[key.strip()] = value
    return _excitation(section, sample_time_s, option)


#: the types of a loaded file's values that need no copy
IMMUTABLE = frozenset([float, int, bool, str, type(None)])


def fresh(value):
    """A copy of ``value`` (a kept file's checked result, or any value in it) that shares no list, dict,
    tuple or object with it: a caller may change its copy, and the next load still gets the file's own
    values (:func:`load_gains` with ``keep``, :func:`ev3bike.physics.load_params`; ``copy.deepcopy``
    would do the same with a memo and the reduction of every object, at a higher cost).

    Numbers, strings and None are taken as they are; a list, a tuple and a dict item by item; an
    object with a ``__dict__`` (a record, a list subclass such as a gains schedule) as a new object
    of its type with copies of its attributes (no ``__init__`` run: the values are the checked
    ones); anything else (an array, a YAML timestamp or set, a dict, tuple, str or number subclass,
    whose items a bare ``__new__`` would drop) by ``copy.deepcopy``, imported only then (the
    brick's start-up does not import ``copy``). Objects met twice are copied twice.
    """
    kind = type(value)
    if kind in IMMUTABLE:
        return value
    if kind is list:
        return [v if type(v) in IMMUTABLE else fresh(v) for v in value]
    if kind is dict:
        return {k: v if type(v) in IMMUTABLE else fresh(v) for k, v in value.items()}
    if kind is tuple:
        return tuple([v if type(v) in IMMUTABLE else fresh(v) for v in value])
    attributes = getattr(value, "__dict__", None)
    if (attributes is None or kind.__new__ not in (object.__new__, list.__new__) or getattr(kind, "__slots__", ())
            or hasattr(value, "__deepcopy__")):
        import copy
        return copy.deepcopy(value)
    copied = kind.__new__(kind)
    if isinstance(value, list):
        copied.extend(fresh(v) for v in value)
    vars(copied).update((k, v if type(v) in IMMUTABLE else fresh(v)) for k, v in attributes.items())
    return copied


#: How many loaded files :func:`load_gains` keeps (path and bytes -> the file's checked result) when asked to.
GAINS_KEPT = 4
_KEPT = {}


def load_gains(path, keep=False):
    """Read, hash and validate the gains file at ``path``; return :class:`Gains`.

    Raises :class:`ConfigError` (a :class:`ev3bike.errors.UserError`) naming the key.

    ``keep``: the file is read on every call, but a file whose path and bytes are those of one of
    the files kept (up to :data:`GAINS_KEPT` loaded with ``keep``; one more distinct file clears
    them) has that file's outcome (every check is a function of the path and the bytes alone), so
    it is not parsed and checked again: the caller gets a copy of the kept result (:func:`fresh`).
    A file changed by one byte is read and checked in full; a refused file is never kept. For a process that loads the same file ride after ride
    (the simulated bike's: a sweep, a benchmark); the brick does not keep (a ride there loads its
    file once: the copy would be start-up work for nothing).
    """
    raw = read_bytes(path, path, "gains file")
    key = (path, raw)
    kept = _KEPT.get(key) if keep else None
    if kept is None:
        # Bounded YAML (sizes, depth, aliases, huge integers, repeated keys): refused before any motor moves.
        data = load_yaml(raw, path, "gains file")
        kept = parse_gains(data, path)
        kept.sha256 = sha256(raw).hexdigest()
        if not keep:
            return kept
        remember(_KEPT, GAINS_KEPT, key, kept)
    return fresh(kept)
