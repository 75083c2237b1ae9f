"""Write a gain schedule as the gains file the brick reads (format ``ev3bike-gains/1``).

The schema is fixed by ``docs/architecture.md`` and every key is documented in
``docs/gains.md``; the brick's loader (``ev3bike.onboard.gains``) reads the file
with ``yaml.safe_load``. The writer emits YAML text by hand rather than through
``yaml.dump`` so that the file keeps a comment on every key and unit, stays in
the documented key order, and writes every float with ``repr`` (17 significant
digits at most, the shortest string that reads back to the same double), so
the file round-trips exactly.
"""
import datetime
import json
import math
import os
import tempfile

import numpy as np

from ev3bike import __version__
from ev3bike.design.schedule import require_stable
from ev3bike.errors import UserError
from ev3bike.onboard.schema import FORMAT, MACHINE   # the one table of the gains file


# The state machine's and the hardware's defaults, as in docs/architecture.md.
# The design does not compute these: they are written so the file is complete
# and the user edits them here (ports, signs) rather than in code.
MACHINE_DEFAULTS = [(row[0], row[1], "%s: %s" % (row[7], row[8])) for row in MACHINE]   # key, default, comment

HARDWARE_DEFAULTS = """\
hardware:                         # ports, signs and gearing: configuration, not code
  steer:     {port: outA, sign: 1, gear: 1.0}    # fork angle = sign * motor_deg / gear
  drive:     {port: outB, sign: 1, wheel_radius_m: 0.041}   # speed = sign * deg/s * pi/180 * radius
  kickstand: {port: outD, sign: 1}               # sign: +duty lifts the kickstand
  gyros:     [{port: in2, sign: 1}]              # two entries: their mean is used (thesis 3.3)
  ultrasonic: {port: in4}                        # obstacle sensor (US-DIST-CM)
"""

EXCITATION_DEFAULT = """\
excitation: {kind: none}          # added to u for identification runs (the lab):
                                  # {kind: prbs, amplitude: 0.05, period_ticks: 5, seed: 1}
                                  # {kind: chirp, amplitude: 0.05, f0_hz: 0.5, f1_hz: 10, duration_s: 8}
"""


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
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    return yaml_float(value)


def _quoted(text):
    """A YAML double-quoted string (JSON string syntax is a subset of it)."""
    return json.dumps(str(text))


COMMENT_COLUMN = 34


def _line(text, comment=None):
    """One YAML line with its comment aligned (the file is read by people too)."""
    if comment is None:
        return text + "\n"
    return "%s # %s\n" % (text.ljust(COMMENT_COLUMN - 1), comment)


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
    w(_line("format: %s" % FORMAT, "schema of this file (docs/gains.md); the loader refuses others"))
    w(_line("provenance:", "where these numbers came from (the brick does not use them)"))
    w(_line("  tool: %s" % _quoted("ev3bike " + __version__), "the design tool and its version"))
    w(_line("  params: %s" % _quoted(p.source), "bike parameters: built-in name or file path"))
    w(_line("  params_sha256: %s" % _quoted(p.sha256), "SHA-256 of the parameters file's bytes"))
    w(_line("  date: %s" % _quoted(date or utc_now()), "UTC, when this file was written"))
    lab = getattr(schedule, "lab_model", None)
    if lab:
        w(_line("  lab_model: %s" % _quoted(lab[0]), "the lab model (ev3bike lab add) this design is from"))
        for note in lab[1]:
            w("  #   %s\n" % note)
    if design_speed is not None:
        w(_line("  design_speed_mps: %s" % yaml_float(design_speed),
                "m/s, the parameters' design speed (thesis: 0.9 * 0.59)"))
    w(_line("  Q:", "LQR state weight, x = [theta, delta, theta_dot, delta_dot]"))
    w(_matrix_block(s.Q, 4))
    w(_line("  R: %s" % yaml_float(s.R[0, 0]), "LQR input weight (u = steer duty fraction)"))
    w(_line("  Qn:", "torque-noise covariance [T_theta, T_delta], (N m)^2"))
    w(_matrix_block(s.Qn, 4))
    w(_line("  Rn:", "sensor-noise covariance [steer rad^2, gyro (rad/s)^2]"))
    w(_matrix_block(s.Rn, 4))
    if s.kind != "lqr":
        w(_line("  latency_s: %s" % yaml_float(s.latency_s),
                "s, sensor read -> duty write the design assumes (docs/design.md)"))
        w(_line("  duty_change_weight: %s" % yaml_float(s.duty_change_weight),
                "per-tick weight on (u[k] - u[k-1])^2"))
    w(_line("  forced: %s" % ("true" if forced else "false"),
            "true: written with --force despite a failed stability check"))
    w(_line("  model_sha256: %s" % _quoted(design_model_digest(schedule)),
            "of output_matrix and each Ad, Bd: the brick refuses a hand edit of them"))
    w(_line("sample_time_s: %s" % yaml_float(s.sample_time_s), "s, the control period the gains are designed for"))
    comp = getattr(schedule, "compensation", None) or {}
    w(_line("controller: {kind: %s%s}" % (s.kind, "".join(", %s: %s" % (k, yaml_float(comp[k]))
                                                          for k in sorted(comp))), {
        "lqr": "the law: u = -K x (thesis 3.1; docs/gains.md)",
        "lqr_delay": "the law: u = -K x - K_u u_prev (latency-augmented; docs/gains.md)"}[s.kind]))
    C = schedule.designs[0].C
    w(_line("output_matrix:", "y = C x, y = [steer rad, gyro rad/s] (gyro gain 0.985)"))
    w(_matrix_block(C, 2))
    w(_line("schedule:", "sorted by speed; the brick interpolates between entries"))
    w("  # speed_mps: forward speed (m/s) this entry was designed at\n"
      "  # K:   1x4 lqrd gain, u = -K x, u in duty fraction [-1, 1] per SI state unit\n"
      "  # Ad:  4x4 zero-order-hold plant, rows of x[k+1] = Ad x[k] + Bd u[k]\n"
      "  # Bd:  4 zero-order-hold input column for u\n"
      "  # L:   4x2 Kalman predictor gain, columns for y = [steer rad, gyro rad/s]:\n"
      "  #      x[k+1|k] = Ad x[k|k-1] + Bd u[k] + L (y[k] - C x[k|k-1])\n"
      "  # closed_loop_max_abs_eig: max |eig(Ad - Bd K)|, < 1 when the loop is stable\n")
    if s.kind == "lqr_delay":
        w("  # K_u:      gain on the previous tick's duty u_prev, u = -K x - K_u u_prev\n"
          "  # Bd_prev:  4 the previous duty's share of the sample (it drives the motor until the write):\n"
          "  #           x[k+1|k] = Ad x + Bd u[k] + Bd_prev u[k-1] + L (y[k] - C x[k|k-1])\n"
          "  #           closed_loop_max_abs_eig is then that of the loop over [x; u_prev]\n")
    w("  # margins (comments only): the loop broken at the duty, latency included (docs/design.md):\n"
      "  #   actuator gains it stays stable for, phase margin, delay margin, max |eig| of the whole loop\n")
    for d, m in zip(schedule.designs, schedule.margins):
        w("  - speed_mps: %s\n" % yaml_float(d.speed_mps))
        w("    # %s\n" % m.describe().split("m/s", 1)[1].strip())
        w("    K: %s\n" % _vector(d.K))
        w("    Ad:\n")
        w(_matrix_block(d.Ad, 6))
        w("    Bd: %s\n" % _vector(d.Bd))
        if s.kind == "lqr_delay":
            if len(d.K_u) == 1:
                w("    K_u: %s\n" % yaml_float(d.K_u[0]))
                w("    Bd_prev: %s\n" % _vector(d.Bd_prev))
            else:   # a delay of a tick or more: one gain and one column per past duty, u[k-1] first
                w("    K_u: %s\n" % _vector(d.K_u))
                w("    Bd_prev:\n")
                w(_matrix_block(np.asarray(d.Bd_prev).T, 6))
        w("    L:\n")
        w(_matrix_block(d.L, 6))
        w("    closed_loop_max_abs_eig: %s\n" % yaml_float(d.closed_loop_max_abs_eig))
    w(_line("machine:", "the state machine: calibrate -> run -> stop (thesis 3.2)"))
    for key, value, comment in MACHINE_DEFAULTS:
        w(_line("  %s: %s" % (key, _scalar(value)), comment))
    w(HARDWARE_DEFAULTS)
    w(EXCITATION_DEFAULT)
    return "".join(out)


def design_model_digest(schedule):
    """``provenance.model_sha256`` of the numbers this writer writes (ev3bike.onboard.gains.model_digest)."""
    from ev3bike.onboard.gains import model_digest
    lqr_delay = schedule.settings.kind == "lqr_delay"
    entries = [dict(speed_mps=d.speed_mps, Ad=d.Ad.tolist(), Bd=d.Bd.ravel().tolist(),
                    # as written: one 4-column per past duty, u[k-1] first
                    Bd_prev=np.asarray(d.Bd_prev).T.ravel().tolist() if lqr_delay else None) for d in schedule.designs]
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
