"""Write a gain schedule as the gains file the brick reads (format ``ev3bike-gains/1``).

Every key's default and comment comes from the one table of the file's keys,
``ev3bike.onboard.schema.TABLE``, which the brick's loader (``ev3bike.onboard.gains``)
checks the file against and ``docs/gains.md`` lists. The writer emits YAML text by hand rather than through
``yaml.dump`` so that the file keeps a comment on every key and unit, stays in
the documented key order, and writes every float with ``repr`` (17 significant
digits at most, the shortest string that reads back to the same double), so
the file round-trips exactly.
"""
import datetime
import json
import math
import os
import re
import tempfile

import numpy as np

from ev3bike import __version__
from ev3bike.design.schedule import require_stable
from ev3bike.errors import UserError
from ev3bike.onboard import schema   # the one table of the gains file: every key's default and comment
from ev3bike.onboard.schema import FORMAT


def yaml_float(x):
    """A float as YAML 1.1 text that ``yaml.safe_load`` reads back bit for bit.

    ``repr`` gives the shortest exact decimal, but YAML 1.1 (PyYAML) reads
    ``1e-07`` as a *string*: a float needs a dot, so ``1e-07`` becomes ``1.0e-07``.
    """
    x = float(x)
    if not math.isfinite(x):
        raise UserError("cannot write a non-finite number (%r) to a gains file" % x)
    if x == 0.0:
        return "0.0"  # also for -0.0: a negative zero is noise from the solver
    text = repr(x)
    if "e" in text and "." not in text.split("e")[0]:
        mantissa, exponent = text.split("e")
        text = mantissa + ".0e" + exponent
    return text


def _vector(values):
    return "[" + ", ".join(yaml_float(v) for v in np.ravel(values)) + "]"


def _matrix_block(M, indent):
    pad = " " * indent
    return "".join("%s- %s\n" % (pad, _vector(row)) for row in np.atleast_2d(M))


def _scalar(value):
    if value is None:
        return "null"
    if isinstance(value, str):
        return value if re.match(r"^[A-Za-z][A-Za-z0-9_]*$", value) else _quoted(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    return yaml_float(value)


def _quoted(text):
    """A YAML double-quoted string (JSON string syntax is a subset of it)."""
    return json.dumps(str(text))


COMMENT_COLUMN = 34


def _line(text, comment=None, column=COMMENT_COLUMN, gap=1):
    """One YAML line with its comment aligned at ``column`` (the file is read by people too), at least
    ``gap`` spaces after the text; a comment of several lines goes on below, aligned."""
    if comment is None:
        return text + "\n"
    first, _, rest = comment.partition("\n")
    out = "%s%s# %s\n" % (text, " " * max(gap, column - len(text)), first)
    return out + "".join("%s# %s\n" % (" " * column, line) for line in rest.split("\n") if rest)


def _comment(path):
    """The table's comment of the key at ``path`` (``ev3bike.onboard.schema``)."""
    return schema.ROW[path][schema.COMMENT]


def _flow(path, kind=None):
    """The section at ``path`` at the table's defaults, as a YAML flow mapping (a list: of one item)."""
    if schema.ROW[path][schema.TYPE] == "list":
        return "[%s]" % _flow_items(path + "[]")
    return _flow_items(path, kind)


def _flow_items(path, kind=None):
    return "{%s}" % ", ".join("%s: %s" % (schema.name(r), _scalar(r[schema.DEFAULT]))
                              for r in schema.rows(path, kind))


def _entry_comments(rows, width):
    """The schedule's comment block naming ``rows``' keys, their names padded to ``width``."""
    out = []
    for r in rows:
        label = (schema.name(r) + ":").ljust(width) + " "
        lines = r[schema.COMMENT].split("\n")
        out.append("  # %s%s\n" % (label, lines[0]))
        out.extend("  #%s%s\n" % (" " * (len(label) + 1), line) for line in lines[1:])
    return "".join(out)


def utc_now():
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def render_gains(schedule, command=None, forced=False, date=None):
    """The gains file's text for a :class:`~ev3bike.design.schedule.Schedule`.

    ``command`` (the ``ev3bike design ...`` line that regenerates it) goes in the
    header comment; ``forced`` is recorded in ``provenance.forced`` and, with the
    failing places, in a comment.
    """
    p = schedule.params
    s = schedule.settings
    design_speed = getattr(p.design, "design_speed", None)
    out = []
    w = out.append
    w("# ev3bike gains file: everything the brick needs to balance the bike, designed\n"
      "# offline from a bike model (LQR via lqrd + Kalman predictor, docs/design.md).\n"
      "# Every key, its unit and its range: docs/gains.md. Hand-editable; the brick's\n"
      "# loader checks every key, shape and range before any motor moves.\n")
    if command:
        w("# Regenerate with:  %s\n" % command)
        w("# (this overwrites the file, hand edits included)\n")
    if forced:
        w("#\n# FORCED (--force): this design does NOT stabilise the model at:\n")
        for c in schedule.failures:
            w("#   %s\n" % c.describe())
        if not schedule.failures:
            w("#   (no place: the check passed)\n")
    w(_line("format: %s" % FORMAT, _comment("format")))
    w(_line("provenance:", _comment("provenance")))
    w(_line("  tool: %s" % _quoted("ev3bike " + __version__), _comment("provenance.tool")))
    w(_line("  params: %s" % _quoted(p.source), _comment("provenance.params")))
    w(_line("  params_sha256: %s" % _quoted(p.sha256), _comment("provenance.params_sha256")))
    w(_line("  date: %s" % _quoted(date or utc_now()), _comment("provenance.date")))
    lab = getattr(schedule, "lab_model", None)
    if lab:
        w(_line("  lab_model: %s" % _quoted(lab[0]), _comment("provenance.lab_model")))
        for note in lab[1]:
            w("  #   %s\n" % note)
    if design_speed is not None:
        w(_line("  design_speed_mps: %s" % yaml_float(design_speed),
                _comment("provenance.design_speed_mps")))
    w(_line("  Q:", _comment("provenance.Q")))
    w(_matrix_block(s.Q, 4))
    w(_line("  R: %s" % yaml_float(s.R[0, 0]), _comment("provenance.R")))
    w(_line("  Qn:", _comment("provenance.Qn")))
    w(_matrix_block(s.Qn, 4))
    w(_line("  Rn:", _comment("provenance.Rn")))
    w(_matrix_block(s.Rn, 4))
    if s.latency_s or s.duty_change_weight:     # beyond the thesis's design (what makes its kind not lqr)
        w(_line("  latency_s: %s" % yaml_float(s.latency_s),
                _comment("provenance.latency_s")))
        w(_line("  duty_change_weight: %s" % yaml_float(s.duty_change_weight),
                _comment("provenance.duty_change_weight")))
    w(_line("  forced: %s" % ("true" if forced else "false"),
            _comment("provenance.forced")))
    w(_line("  model_sha256: %s" % _quoted(design_model_digest(schedule)),
            _comment("provenance.model_sha256")))
    w(_line("sample_time_s: %s" % yaml_float(s.sample_time_s), _comment("sample_time_s")))
    comp = getattr(schedule, "compensation", None) or {}
    w(_line("controller: {kind: %s%s}" % (s.kind, "".join(", %s: %s" % (k, yaml_float(comp[k]))
                                                          for k in sorted(comp))),
            _comment("controller.kind=" + s.kind)))
    C = schedule.designs[0].C
    w(_line("output_matrix:", _comment("output_matrix")))
    w(_matrix_block(C, 2))
    w(_line("schedule:", _comment("schedule")))
    base = [r for r in schema.rows("schedule[]") if r[schema.NEED] == "required"]
    # the law's own keys (controller.kind); a latency-scheduled entry's latency_s is written first, on its own
    named = [r for r in schema.rows("schedule[]", s.kind) if r not in base]
    law = [r for r in named if schema.name(r) != "latency_s"]
    latencies = schedule.latencies
    w(_entry_comments(base, 4))    # the short matrix names aligned
    if law:                        # the law's own keys (controller.kind), latency_s among them for its comment
        w(_entry_comments(named, max(len(schema.name(r)) for r in named) + 2))
    w("  # margins (comments only): the loop broken at the duty, latency included (docs/design.md):\n"
      "  #   actuator gains it stays stable for, phase margin, delay margin, max |eig| of the whole loop\n")
    brick_s = getattr(p.design, "latency_s", None)
    if latencies is not None:
        w("  #   each entry's on the bike at its sheet's measured latency (docs/design.md, \"Tuning\")\n")
    elif brick_s is not None and s.latency_s != brick_s and getattr(schedule, "sweeps", None) is not None:
        # a tuned file (ev3bike design --tune): its model is the bike at the design's latency, not the brick's
        w("  #   at the design's latency %g ms, not the brick's %g ms (the tool also checked the whole loop at the\n"
          "  #   brick's: docs/design.md, \"Tuning\")\n" % (1000.0 * s.latency_s, 1000.0 * brick_s))
    sheet = None
    for i, (d, m) in enumerate(zip(schedule.designs, schedule.margins)):
        if latencies is None:
            w("  - speed_mps: %s\n" % yaml_float(d.speed_mps))
        else:
            if latencies[i] != sheet:
                sheet = latencies[i]
                w("  # the sheet %s\n" % dict(schedule.sheets)[sheet])
            w("  - latency_s: %s\n" % yaml_float(latencies[i]))
            w("    speed_mps: %s\n" % yaml_float(d.speed_mps))
        w("    # %s\n" % m.describe().split("m/s", 1)[1].strip())
        w("    K: %s\n" % _vector(d.K))
        w("    Ad:\n")
        w(_matrix_block(d.Ad, 6))
        w("    Bd: %s\n" % _vector(d.Bd))
        for row in law:            # the law's own keys, each in the form its type in the table reads
            w(_law_key(schema.name(row), row[schema.TYPE], getattr(d, schema.name(row))))
        w("    L:\n")
        w(_matrix_block(d.L, 6))
        w("    closed_loop_max_abs_eig: %s\n" % yaml_float(d.closed_loop_max_abs_eig))
    # machine, hardware and excitation: the table's defaults, for the user to edit
    w(_line("machine:", _comment("machine")))
    for row in schema.rows("machine"):
        w(_line("  %s: %s" % (schema.name(row), _scalar(row[schema.DEFAULT])), row[schema.COMMENT]))
    w(_line("hardware:", _comment("hardware")))
    for row in schema.rows("hardware"):
        # the devices' flow mappings have their comments further right
        w(_line("  %s %s" % ((schema.name(row) + ":").ljust(10), _flow(row[schema.PATH])), row[schema.COMMENT], 49, 3))
    w(_line("excitation: %s" % _flow("excitation", "none"), _comment("excitation")))
    return "".join(out)


def _law_key(name, kind, value):
    """A law's entry key (a ``schedule[].NAME`` row of the table), written as its type reads it:
    ``history``, one gain per past duty (a number for one); ``history_columns``, one 4-column per
    past duty, u[k-1] first (4 numbers for one, else a row of 4 per duty); ``num``/``number``."""
    value = np.asarray(value, dtype=float)
    if kind in ("num", "number"):
        return "    %s: %s\n" % (name, yaml_float(value))
    if kind == "history":
        return "    %s: %s\n" % (name, yaml_float(value.ravel()[0]) if value.size == 1 else _vector(value))
    if kind == "history_columns":
        if value.size == 4:
            return "    %s: %s\n" % (name, _vector(value))
        return "    %s:\n" % name + _matrix_block(value.reshape(4, -1).T, 6)     # 4 x h -> h rows of 4
    rows, x, cols = kind.partition("x")
    if x and rows.isdigit() and cols.isdigit():          # a matrix, one row per line (as L)
        return "    %s:\n" % name + _matrix_block(value.reshape(int(rows), int(cols)), 6)
    raise ValueError("the gains writer has no form for the table type %r (schedule[].%s)" % (kind, name))


def design_model_digest(schedule):
    """``provenance.model_sha256`` of the numbers this writer writes (ev3bike.onboard.gains.model_digest):
    the model's keys the file has, by the law's rows of the table (``Bd_prev`` for a law with past duties)."""
    from ev3bike.onboard.gains import model_digest
    written = set(schema.name(r) for r in schema.rows("schedule[]", schedule.settings.kind))
    entries = [dict(speed_mps=d.speed_mps, Ad=d.Ad.tolist(), Bd=d.Bd.ravel().tolist(),
                    # as written: one 4-column per past duty, u[k-1] first
                    Bd_prev=np.asarray(d.Bd_prev).T.ravel().tolist() if "Bd_prev" in written else None)
               for d in schedule.designs]
    return model_digest(schedule.designs[0].C.tolist(), entries)


def _as_the_brick_reads_it(text, path):
    """Refuse a file the brick's own loader would refuse: one validation, the brick's, for what is written.

    (A design whose numbers fall outside the loader's ranges, say a friction feed-forward over 0.5
    of the duty, would otherwise be found only on the brick, before its ride.)
    """
    import yaml
    from ev3bike.errors import ConfigError
    from ev3bike.onboard.gains import parse_gains
    try:
        parse_gains(yaml.safe_load(text), path)
    except ConfigError as exc:
        raise UserError("the design makes a gains file the brick would refuse: %s" % exc)


def write_gains(path, schedule, command=None, force=False, date=None):
    """Check the schedule's stability and write it to ``path``; returns the text.

    Refuses (:class:`UserError` naming the speed and its max |eig|) when the
    design does not stabilise the model somewhere, unless ``force``; a forced
    file says so in ``provenance.forced`` and a comment. Written to a temporary
    file and renamed, so a failed write never leaves half a gains file.
    """
    forced = False
    if not schedule.stable:
        if not force:
            require_stable(schedule)
        forced = True
    text = render_gains(schedule, command=command, forced=forced, date=date)
    if not forced:
        _as_the_brick_reads_it(text, path)
    directory = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(directory, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".gains-", suffix=".yaml", dir=directory)
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it 0600; a gains file is not secret
        os.replace(tmp, path)
    except OSError as exc:
        raise UserError("cannot write the gains file %s: %s" % (path, exc.strerror or exc))
    return text
