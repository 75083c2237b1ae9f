"""Seeded random mutations of ev3bike's input files, run against the commands that read them.

One implementation for the fuzz test (``tests/fuzz/``, a few hundred mutations per
file type and command in the default run) and the on-demand benchmark
(``benchmarks/fuzz.py``, thousands). Each case is run in-process and sorted into:

* ``clean error``: exit status 2 (or 1 for a ride's fault) with exactly one
  ``ev3bike: error:`` line that names where (the file, a key, a column, a line or
  an option), and nothing else on stderr but notes and warnings of ev3bike's own;
* ``ran``: exit status 0;
* ``traceback``: an exception escaped the command;
* ``wrong``: anything else: an input file changed, a refusal of several lines or
  naming nothing, a Python warning printed (numpy's RuntimeWarning...), an
  unexpected exit status.

The mutations are what users and crashes produce: a digit changed, a number made
huge, negative, ``nan`` or 400 digits long, a value turned into a list, a key
misspelt or repeated, lines dropped, swapped or cut, bytes flipped, a BOM, CRLF,
gzip, deep brackets, an alias bomb; for logs also a cell made ``nan`` or text, a
column dropped or named twice, a stray ``\\r``, time running backwards.
"""
import contextlib
import gzip
import hashlib
import io
import os
import random
import re
import warnings

_NUMBER = re.compile(rb"-?\d+(\.\d+)?([eE][-+]?\d+)?")

NUMBERS = [b"0", b"-1", b"1e308", b"-1.0e+300", b".nan", b"nan", b".inf", b"-.inf", b"inf", b"9" * 400,
           b"1.0e-300", b"abc", b"[1, 2]", b"{a: 1}", b"true", b"null", b"''", b"0x10", b"1_000", b"1e-3"]
WORDS = [b"\xef\xbb\xbf", b"\r", b"\t", b"\x00", b"\xe9", b"&a [*a]", b"[[[[[[[[[[", b"]]", b"{", b"- ", b": ", b"#", b",",
         b"\"", b"'", b"\\", b"!!python/object:os.system", b"*nothing"]


class Outcome(object):
    """One case: ``kind`` (clean error / ran / traceback / wrong), ``why``, the argv and stderr."""

    def __init__(self, kind, why, argv, status, err):
        self.kind = kind
        self.why = why
        self.argv = argv
        self.status = status
        self.err = err

    def __repr__(self):
        return "Outcome(%s: %s; argv=%r; status=%r; stderr=%r)" % (self.kind, self.why, self.argv, self.status,
                                                                  self.err[-600:])


# ------------------------------------------------------------------------- mutations
def _lines(data):
    return data.split(b"\n")


def mutate_text(data, rng):
    """One random mutation of a YAML file's bytes (gains, parameters, lab model)."""
    lines = _lines(data)
    op = rng.randrange(16)
    if op == 0:                       # a number replaced
        spots = [(i, m) for i, line in enumerate(lines) for m in _NUMBER.finditer(line)
                 if not line.lstrip().startswith(b"#")]
        if spots:
            i, m = rng.choice(spots)
            lines[i] = lines[i][:m.start()] + rng.choice(NUMBERS) + lines[i][m.end():]
            return b"\n".join(lines)
        op = 1
    if op == 1:                       # one digit changed
        digits = [k for k, c in enumerate(data) if 48 <= c <= 57]
        if digits:
            k = rng.choice(digits)
            return data[:k] + bytes([48 + rng.randrange(10)]) + data[k + 1:]
    if op == 2:                       # a value after a colon replaced
        spots = [i for i, line in enumerate(lines) if b": " in line and not line.lstrip().startswith(b"#")]
        if spots:
            i = rng.choice(spots)
            head = lines[i].split(b": ", 1)[0]
            lines[i] = head + b": " + rng.choice(NUMBERS + WORDS)
            return b"\n".join(lines)
    if op == 3:                       # a key misspelt
        spots = [i for i, line in enumerate(lines) if b":" in line and not line.lstrip().startswith(b"#")]
        if spots:
            i = rng.choice(spots)
            k = lines[i].index(b":")
            if k > 0:
                j = rng.randrange(k)
                lines[i] = lines[i][:j] + lines[i][j + 1:]
                return b"\n".join(lines)
    if op == 4 and len(lines) > 1:    # a line dropped
        del lines[rng.randrange(len(lines))]
        return b"\n".join(lines)
    if op == 5:                       # a line repeated (a key twice)
        i = rng.randrange(len(lines))
        lines.insert(i, lines[i])
        return b"\n".join(lines)
    if op == 6 and len(lines) > 2:    # two lines swapped
        i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
        lines[i], lines[j] = lines[j], lines[i]
        return b"\n".join(lines)
    if op == 7:                       # cut off
        return data[:rng.randrange(len(data) + 1)]
    if op == 8 and data:              # bytes flipped
        out = bytearray(data)
        for _ in range(rng.randrange(1, 4)):
            k = rng.randrange(len(out))
            out[k] = rng.randrange(256)
        return bytes(out)
    if op == 9:                       # something inserted
        k = rng.randrange(len(data) + 1)
        return data[:k] + rng.choice(WORDS + NUMBERS) + data[k:]
    if op == 10:                      # deep brackets
        depth = rng.choice((50, 2000, 20000))
        return data + b"\nextra: " + b"[" * depth + b"]" * depth + b"\n"
    if op == 11:                      # an alias bomb
        bomb = b"a: &a [x, x, x, x, x, x, x, x, x, x]\n" + b"".join(
            ("%s: &%s [%s]\n" % (c, c, ", ".join(["*" + p] * 10))).encode() for p, c in zip("abcdef", "bcdefg"))
        return bomb if rng.random() < 0.5 else data + b"\n" + bomb.replace(b"a:", b"z_a:")
    if op == 12:                      # CRLF, BOM, indentation with tabs
        choice = rng.randrange(3)
        if choice == 0:
            return data.replace(b"\n", b"\r\n")
        if choice == 1:
            return b"\xef\xbb\xbf" + data
        return data.replace(b"  ", b"\t", 1)
    if op == 13:                      # gzip, binary, empty
        choice = rng.randrange(3)
        if choice == 0:
            return gzip.compress(data)
        if choice == 1:
            return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 400)))
        return b""
    if op == 14:                      # a scalar turned into a list or mapping
        spots = [i for i, line in enumerate(lines) if b": " in line and not line.lstrip().startswith(b"#")]
        if spots:
            i = rng.choice(spots)
            head, value = lines[i].split(b": ", 1)
            value = value.split(b"#")[0].strip() or b"1"
            lines[i] = head + b": " + rng.choice((b"[" + value + b", " + value + b"]", b"{x: " + value + b"}",
                                                 b"[" + value + b"]"))
            return b"\n".join(lines)
    # op 15 and fall-through: two mutations
    return mutate_text(mutate_text(data, rng), rng)


def mutate_log(data, rng):
    """One random mutation of a ride log's bytes."""
    lines = _lines(data)
    h = next((i for i, line in enumerate(lines) if line and not line.startswith(b"#")), None)
    op = rng.randrange(12)
    if h is None or h + 2 >= len(lines):
        return mutate_text(data, rng)
    names = lines[h].split(b",")
    row = rng.randrange(h + 1, len(lines) - 1)
    if op == 0:                       # a cell replaced
        cells = lines[row].split(b",")
        j = rng.randrange(len(cells))
        cells[j] = rng.choice([b"nan", b"inf", b"-inf", b"abc", b"", b"1e308", b"9" * 400, b"1.5", b"-0",
                               b"\"1\"", b"1,2", b"run", b"\xe9"])
        lines[row] = b",".join(cells)
    elif op == 1:                     # a column dropped from the header
        j = rng.randrange(len(names))
        lines[h] = b",".join(names[:j] + names[j + 1:])
    elif op == 2:                     # a column named twice
        j, k = rng.randrange(len(names)), rng.randrange(len(names))
        names = list(names)
        names[j] = names[k]
        lines[h] = b",".join(names)
    elif op == 3:                     # a stray carriage return
        k = rng.randrange(len(lines[row]) + 1)
        lines[row] = lines[row][:k] + b"\r" + lines[row][k:]
    elif op == 4:                     # time runs backwards
        j = names.index(b"t_us") if b"t_us" in names else 1
        cells = lines[row].split(b",")
        if j < len(cells):
            cells[j] = b"0"
            lines[row] = b",".join(cells)
    elif op == 5:                     # the format line changed
        return b"# ev3bike-log/" + rng.choice([b"2", b"0", b"x", b"1.1"]) + b"\n" + data
    elif op == 6:                     # the last line cut
        cut = data.rstrip(b"\n")
        return cut[:len(cut) - rng.randrange(1, 30)]
    elif op == 7:                     # rows dropped from the middle
        a = rng.randrange(h + 1, len(lines) - 1)
        del lines[a:a + rng.randrange(1, 200)]
    elif op == 8:                     # a comment line with a header key in the body
        lines.insert(row, rng.choice([b"# end: reason=fall", b"# gains_provenance: params=my bike.yaml",
                                      b"# calibration: gyro_offset_dps=nan", b"#"]))
    elif op == 9:                     # the header line removed or duplicated
        if rng.random() < 0.5:
            del lines[h]
        else:
            lines.insert(row, lines[h])
    elif op == 10:                    # the phase column's word changed
        j = names.index(b"phase") if b"phase" in names else 2
        cells = lines[row].split(b",")
        if j < len(cells):
            cells[j] = rng.choice([b"ride", b"RUN", b" run", b"", b"1"])
            lines[row] = b",".join(cells)
    else:                             # byte-level damage
        return mutate_text(data, rng)
    return b"\n".join(lines)


# ------------------------------------------------------------------------- running
def _digest(path):
    try:
        with open(path, "rb") as f:
            return hashlib.sha256(f.read()).hexdigest()
    except OSError:
        return None


class _WouldRide(Exception):
    """Raised by the ride's hardware factory: the gains file was accepted (the ride would start)."""


def run_ride(argv):
    """``python3 -m ev3bike ARGV`` in-process up to the point where the hardware would be made."""
    from ev3bike.onboard.main import main

    def factory(args, backend):
        raise _WouldRide()
    out, err = io.StringIO(), io.StringIO()
    try:
        status = main(argv, hardware_factory=factory, out=out, err=err, stdin=io.StringIO(""))
    except _WouldRide:
        status = 0
    return status, err.getvalue()


def run_cli(argv):
    """``ev3bike ARGV`` in-process; (status, stderr)."""
    from ev3bike.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            status = main(argv)
        except SystemExit as exc:           # argparse: a usage error
            status = exc.code
    return status, err.getvalue()


def judge(run, argv, inputs, names):
    """Run ``run(argv)`` and sort the case (see the module docstring).

    ``inputs``: files that must not change; ``names``: words one of which the
    error line must contain (the mutated file's name, and what else may be named).
    """
    before = [_digest(p) for p in inputs]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            status, err = run(argv)
        except Exception as exc:          # noqa: BLE001 -- the point: nothing may escape
            import traceback
            return Outcome("traceback", "%s: %s" % (type(exc).__name__, exc), argv, None,
                           "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))[-2000:])
    changed = [p for p, d in zip(inputs, before) if _digest(p) != d]
    if changed:
        return Outcome("wrong", "an input changed: %s" % changed[0], argv, status, err)
    shown = [w for w in caught if not issubclass(w.category, (DeprecationWarning, PendingDeprecationWarning,
                                                              ResourceWarning))]
    if shown:
        return Outcome("wrong", "a Python warning: %s" % shown[0].message, argv, status, err)
    if "Traceback" in err:
        return Outcome("traceback", "a traceback on stderr", argv, status, err)
    if status == 0:
        return Outcome("ran", "", argv, status, err)
    errors = [line for line in err.splitlines() if line.startswith(("ev3bike: error:", "python3 -m ev3bike: error:"))]
    others = [line for line in err.splitlines() if line not in errors and not line.startswith(("usage:", " "))]
    if status not in (1, 2):
        return Outcome("wrong", "exit status %r" % (status,), argv, status, err)
    if len(errors) != 1:
        return Outcome("wrong", "%d error lines" % len(errors), argv, status, err)
    stray = [line for line in others if not re.match(r"^(ev3bike: )?(note|warning)\b|^ev3bike: (no ev3dev|warning)",
                                                     line)]
    if stray:
        return Outcome("wrong", "stray stderr line: %r" % stray[0][:200], argv, status, err)
    if not names_where(errors[0], names):
        return Outcome("wrong", "the error names no key, column, line or option", argv, status, err)
    return Outcome("clean error", "", argv, status, err)


#: Refusals about a whole file, which have no key to name.
WHOLE_FILE = ("too little free riding", "no free-riding segment", "no such", "is a directory", "no ride log")


def names_where(line, names):
    """True if the error ``line`` names where: ``FILE: KEY: problem`` (a key path, a column, ``line N``,
    ``(yaml)``, the file's kind), a whole-file refusal of :data:`WHOLE_FILE`, or an option."""
    path = names[0]
    if path in line:
        rest = line.split(path, 1)[1]
        return bool(re.match(r"^: \S.*?: \S", rest)) or any(w in rest for w in WHOLE_FILE)
    return any(n in line for n in names[1:])


# ------------------------------------------------------------------------- the targets
def targets(workdir, base):
    """``[(file type, command, base bytes, make(path) -> (run, argv, inputs, names))]``.

    ``base``: paths of the good files: ``gains``, ``params``, ``model``, ``log``.
    Outputs go to ``workdir`` (fresh names each case).
    """
    out = lambda name: os.path.join(workdir, name)      # noqa: E731
    counter = [0]

    def fresh(suffix):
        counter[0] += 1
        return out("o%d%s" % (counter[0], suffix))

    def read(path):
        with open(path, "rb") as f:
            return f.read()

    log = base["log"]
    names = lambda path: [path, "--"]     # noqa: E731
    return [
        ("gains", "python3 -m ev3bike", read(base["gains"]),
         lambda p: (run_ride, ["--once", "--backend", "fake", "--gains", p, "--log-dir", out("logs")], [p],
                    names(p))),
        ("params", "ev3bike model", read(base["params"]),
         lambda p: (run_cli, ["model", p], [p], names(p))),
        ("params", "ev3bike design", read(base["params"]),
         lambda p: (run_cli, ["design", p, "--speed", "0.531", "--out", fresh(".yaml")], [p], names(p))),
        ("model", "ev3bike lab compare --model", read(base["model"]),
         lambda p: (run_cli, ["lab", "compare", log, "--model", p], [p, log], names(p) + ["params"])),
        ("log", "ev3bike lab compare", read(log),
         lambda p: (run_cli, ["lab", "compare", p], [p], names(p))),
        ("log", "ev3bike lab diagnose", read(log),
         lambda p: (run_cli, ["lab", "diagnose", p, "--effect", "gain"], [p], names(p))),
        ("log", "ev3bike view", read(log),
         lambda p: (run_cli, ["view", p, "--out", fresh(".html")], [p], names(p))),
    ]


def run_target(target, workdir, n, seed):
    """``n`` seeded mutations of one target; a list of Outcomes."""
    kind, _command, data, make = target
    rng = random.Random("%s|%s|%d" % (kind, _command, seed))
    mutate = mutate_log if kind == "log" else mutate_text
    suffix = ".csv" if kind == "log" else ".yaml"
    outcomes = []
    for i in range(n):
        path = os.path.join(workdir, "case-%s-%d%s" % (kind, i, suffix))
        with open(path, "wb") as f:
            f.write(mutate(data, rng))
        run, argv, inputs, names = make(path)
        outcomes.append(judge(run, argv, inputs, names))
        os.unlink(path)
    return outcomes
