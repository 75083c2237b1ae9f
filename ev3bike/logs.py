"""Read a ride log (format ``ev3bike-log/1``, see ``docs/architecture.md``): the PC's one reader.

The lab, the replay (``ev3bike.view``), the simulated bike's ``--latency-log`` and the tests
read logs here; the brick writes them (``ev3bike.onboard.log``). Not part of the lab: the
simulator, below the runtime, must not import the lab, which reads what the runtime wrote.

Handles what users really produce:

* a run that ended in a fall (the ``stop`` phase comes early; the lab uses the
  ticks with the bike free: ``phase == run`` and the kickstand up);
* a last line cut off by a crash or a pulled battery (dropped, with a warning);
* a missing column: :class:`ev3bike.errors.ConfigError` naming it;
* time that is not monotonic (a tick whose ``t_us`` goes backwards ends a
  segment: the lab never predicts across it; a warning says where);
* missing rows (a telemetry copy's ``# gap:`` lines, docs/telemetry.md): a
  jump in ``tick`` ends a segment too.

The result, :class:`RideLog`, keeps every column as a numpy array and offers
the signals the lab needs in SI units (``u``, ``y``, ``speed_mps``, ...).
"""
import csv
import math
import os
import warnings as warnings_module

import numpy as np

from ev3bike.errors import ConfigError, UserError

#: Columns the lab needs; the others of the format are read when present.
REQUIRED = ("tick", "t_us", "phase", "gyro_dps", "steer_deg", "steer_pct",
            "u_ppm", "speed_mmps", "battery_mv", "kick_up")
PHASES = ("calibrate", "run", "stop")


class RideLog(object):
    """One ride: ``columns`` (name -> array), ``meta`` (header ``# key: value``), ``warnings``."""

    def __init__(self, columns, meta, comments, warnings, source="<log>"):
        self.columns = columns
        self.meta = meta
        self.comments = comments
        self.warnings = warnings
        self.source = source
        self.n = len(columns["tick"])
        self._cache = {}

    def derived(self, key, make):
        """``make()``, computed once per log and kept under ``key``: the log's columns never change
        after reading, so an array (or any object) derived from them is too, and a fit that
        evaluates hundreds of models on one log derives it once. The other lab modules keep
        their own derived data here (the measured readings, the replays of a model); ``key``
        names what is kept (a string, or a tuple naming it and its arguments)."""
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]

    def __len__(self):
        return self.n

    def __getitem__(self, name):
        return self.columns[name]

    # -- the signals in SI units -------------------------------------------
    @property
    def t_s(self):
        return self.derived("t_s", lambda: self.columns["t_us"] * 1e-6)

    @property
    def dt_s(self):
        """The sample time: the median tick spacing (0.01 s for the 100 Hz loop)."""
        d = np.diff(self.columns["t_us"])
        d = d[d > 0]
        return float(np.median(d)) * 1e-6 if len(d) else 0.01

    @property
    def u(self):
        """Duty fraction the steer motor got this tick (``steer_pct / 100``: rounded and cut)."""
        return self.derived("u", lambda: self.columns["steer_pct"] / 100.0)

    @property
    def u_cmd(self):
        """Controller output before rounding (``u_ppm``, excitation included)."""
        return self.columns["u_ppm"] * 1e-6

    @property
    def steer_rad(self):
        return self.derived("steer_rad", lambda: np.radians(self.columns["steer_deg"]))

    @property
    def gyro_raw_rps(self):
        return self.derived("gyro_raw_rps", lambda: np.radians(self.columns["gyro_dps"]))

    @property
    def speed_mps(self):
        return self.derived("speed_mps", lambda: self.columns["speed_mmps"] / 1000.0)

    @property
    def battery_v(self):
        return self.derived("battery_v", lambda: self.columns["battery_mv"] / 1000.0)

    @property
    def phase(self):
        return self.columns["phase"]

    def calibrate_mask(self):
        """Ticks of the calibrate phase."""
        return self.phase == "calibrate"

    def free_mask(self):
        """Ticks where the bike balances on its own: running, kickstand up, steer motor on."""
        return self.derived("free", self._free_mask)

    def _free_mask(self):
        m = (self.phase == "run") & (self.columns["kick_up"] > 0)
        if "steer_cut" in self.columns:
            m &= self.columns["steer_cut"] == 0
        return m

    def segments(self, mask=None, min_len=50):
        """``[(start, stop), ...]`` runs of consecutive free ticks with monotonic time."""
        if mask is None:
            return list(self.derived(("segments", min_len), lambda: self._segments(self.free_mask(), min_len)))
        return self._segments(mask, min_len)

    def _segments(self, mask, min_len):
        breaks = np.zeros(self.n, dtype=bool)
        breaks[1:] = np.diff(self.columns["t_us"]) <= 0
        # rows missing (a telemetry copy's '# gap:'): the brick numbers every tick it runs
        breaks[1:] |= np.diff(self.columns["tick"]) != 1
        out = []
        start = None
        for i in range(self.n):
            if not mask[i] or breaks[i]:
                if start is not None and i - start >= min_len:
                    out.append((start, i))
                start = i if mask[i] else None
            elif start is None:
                start = i
        if start is not None and self.n - start >= min_len:
            out.append((start, self.n))
        return out

    def ended_in_fall(self):
        """True when the log's comment lines (its ``# end:`` reason) mention a fall."""
        text = " ".join(self.comments).lower()
        return "fall" in text


def _meta_line(line, meta):
    body = line.lstrip("#").strip()
    key, sep, value = body.partition(":")
    if sep and key and " " not in key.strip():
        meta.setdefault(key.strip(), value.strip())


def read_log(path, fast=True):
    """Read a ride log; see the module docstring for what it tolerates.

    ``fast`` first tries :func:`_parse_fast` (numpy parses the whole body at
    once, about ten times faster on a 10-minute log); whenever its checks do
    not hold the row-by-row :func:`_parse_rows` decides, so both give the same
    columns, warnings and errors. ``fast=False`` forces the row loop (tests).
    """
    lines = read_lines(path)
    _check_format(lines, path)
    # A file not ending in a newline was cut off mid-line by a crash.
    cut_last = bool(lines) and lines[-1] != ""
    if not cut_last:
        lines = lines[:-1]
    parsed = _parse_fast(lines, cut_last) if fast else None
    if parsed is None:
        parsed = _parse_rows(lines, cut_last, path)
    meta, comments, warnings, columns = parsed
    t = columns["t_us"]
    back = np.nonzero(np.diff(t) <= 0)[0]
    if len(back):
        warnings.append("t_us is not monotonic at %d place(s), first at tick %d "
                        "(%d us after %d us): segments are split there"
                        % (len(back), int(columns["tick"][back[0] + 1]), int(t[back[0] + 1]), int(t[back[0]])))
    log = RideLog(columns, meta, comments, warnings, source=path)
    if not np.any(log.free_mask()):
        warnings.append("no tick with phase=run and the kickstand up: nothing to compare")
    return log


#: The largest magnitude of a log cell: the integers a float holds exactly (2**53).
MAX_CELL = float(2 ** 53)
#: The format line a log starts with (ev3bike/onboard/log.py); other versions are refused.
FORMAT_LINE = "# ev3bike-log/1"


def read_lines(path):
    """The log's text split at ``\n``; UserError in one line for what is not a readable text file
    (a directory, unreadable, gzip, binary, not UTF-8; a UTF-8 BOM is dropped). Ride and motor-step logs."""
    if not os.path.exists(path):
        raise UserError("%s: no such log file" % path)
    if os.path.isdir(path):
        raise UserError("%s: is a directory, not a log file" % path)
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as exc:
        raise UserError("%s: cannot read the log: %s" % (path, exc.strerror or exc))
    if raw[:2] == b"\x1f\x8b":
        raise ConfigError("file", "gzip-compressed: decompress it first (gunzip)", source=path)
    nul = raw.find(b"\0")
    if nul >= 0:
        raise ConfigError("line %d" % (raw.count(b"\n", 0, nul) + 1),
                          "binary (a NUL byte), not a ride log", source=path)
    try:
        text = raw.decode("utf-8-sig")      # a BOM (some editors add one) is not part of the first line
    except UnicodeDecodeError as exc:
        raise ConfigError("line %d" % (raw.count(b"\n", 0, exc.start) + 1),
                          "not UTF-8 text (byte 0x%02x), not a ride log" % raw[exc.start], source=path)
    return text.split("\n")


def _check_format(lines, path):
    """A ``# ev3bike-log/N`` first line must be version 1 (older logs without the line are read)."""
    first = next((line.strip() for line in lines if line.strip()), "")
    if first.startswith("# ev3bike-log/") and first != FORMAT_LINE:
        raise ConfigError("format", "%s: this ev3bike reads %s (a newer ev3bike wrote it?)"
                          % (first[2:], FORMAT_LINE[2:]), source=path)


def _csv_fields(line, lineno, path):
    try:
        return next(csv.reader([line]))
    except csv.Error as exc:
        # e.g. a stray carriage return inside a row
        raise ConfigError("line %d" % lineno, "not a CSV row: %s" % exc, source=path)


def _parse_rows(lines, cut_last, path):
    """The reference reader: every line through ``csv``, every cell through ``float``."""
    meta, comments, warnings = {}, [], []
    header = None
    rows = []
    for lineno, line in enumerate(lines, 1):
        if not line.strip():
            continue
        if line.startswith("#"):
            comments.append(line)
            _meta_line(line, meta)
            continue
        fields = _csv_fields(line, lineno, path)
        if header is None:
            header = [h.strip() for h in fields]
            twice = [h for i, h in enumerate(header) if h in header[:i]]
            if twice:
                raise ConfigError(twice[0], "column appears twice in the header (line %d)" % lineno, source=path)
            missing = [c for c in REQUIRED if c not in header]
            if missing:
                raise ConfigError(missing[0], "column missing from the log (header has: %s)"
                                  % ", ".join(header), source=path)
            continue
        is_last = lineno == len(lines)
        if len(fields) != len(header):
            if is_last:
                warnings.append("line %d: last line cut off (%d of %d fields), dropped"
                                % (lineno, len(fields), len(header)))
                continue
            raise ConfigError("line %d" % lineno, "%d fields, the header has %d"
                              % (len(fields), len(header)), source=path)
        if is_last and cut_last and not _all_numbers(fields, header):
            warnings.append("line %d: last line cut off, dropped" % lineno)
            continue
        rows.append(fields)
    if header is None:
        raise ConfigError("header", "no column header line in the log", source=path)
    if not rows:
        raise ConfigError("rows", "the log has no data rows", source=path)
    columns = {}
    for j, name in enumerate(header):
        col = [r[j] for r in rows]
        if name == "phase":
            columns[name] = np.array([c.strip() for c in col])
            continue
        try:
            values = np.array([float(c) for c in col])
        except ValueError as exc:
            raise ConfigError(name, "not a number in the column: %s" % exc, source=path)
        bad = np.flatnonzero(~(np.abs(values) <= MAX_CELL))
        if len(bad):
            # float() reads nan, inf and 1e308; a logged quantity is none of them (the writer logs integers)
            raise ConfigError(name, "not a number in the column: %r in data row %d (finite, |x| <= 2**53)"
                              % (col[bad[0]], bad[0] + 1), source=path)
        columns[name] = values
    return meta, comments, warnings, columns


_INT64_LIMITS = (np.iinfo(np.int64).min, np.iinfo(np.int64).max)
# Phase words, and the end of each row, become codes no logged integer takes
# (checked, not assumed).
_PHASE_CODES = (-900000001, -900000002, -900000003)
_ROW_END = -900000009
_INT64_LIMITS = (np.iinfo(np.int64).min, np.iinfo(np.int64).max)


def _parse_fast(lines, cut_last):
    """The body parsed by numpy in one call, or ``None`` when a check fails.

    Data rows are integers except ``phase``; the phase words (``,run,`` ...)
    are replaced by codes, the rows joined with a row-end code between them and
    read by ``np.fromstring(sep=",")``. The result is used only if the body
    holds nothing but integers, every row ends after the header's field count
    (the row-end codes fill exactly the last column), and the phase codes sit
    exactly once per row, in the phase column. Otherwise (quoted fields,
    missing values, decimals, an error to report) the caller uses the row loop.
    A cut last line is judged as the row loop judges it.
    """
    meta, comments, warnings = {}, [], []
    comments = [line for line in lines if line[:1] == "#"]
    for line in comments:
        _meta_line(line, meta)
    h = next((i for i, line in enumerate(lines) if line[:1] != "#" and line.strip()), None)
    if h is None:
        return None
    try:
        header = [c.strip() for c in next(csv.reader([lines[h]]))]
    except csv.Error:
        return None         # the row loop names the line
    data = [line for line in lines[h + 1:] if line and line[0] != "#"]
    if not data or any(c not in header for c in REQUIRED):
        return None
    ncol = len(header)
    j = header.index("phase")
    if not 0 < j < ncol - 1 or len(set(header)) != ncol:
        return None
    last = data[-1]
    if not last.strip():
        return None
    if last is lines[-1] and (last.count(",") != ncol - 1 or cut_last):
        try:
            fields = next(csv.reader([last]))
        except csv.Error:
            return None
        if len(fields) != ncol:
            warnings.append("line %d: last line cut off (%d of %d fields), dropped"
                            % (len(lines), len(fields), ncol))
            data.pop()
        elif cut_last and not _all_numbers(fields, header):
            warnings.append("line %d: last line cut off, dropped" % len(lines))
            data.pop()
    if not data:
        return None
    end = ",%d," % _ROW_END
    body = end.join(data) + end[:-1]
    replaced = 0
    for word, code in zip(PHASES, _PHASE_CODES):
        key, value = ",%s," % word, ",%d," % code
        size = len(body)
        body = body.replace(key, value)
        replaced += (len(body) - size) // (len(value) - len(key))
    if replaced != len(data) or not _plain_integers(body):
        return None
    with warnings_module.catch_warnings():
        warnings_module.simplefilter("ignore", DeprecationWarning)
        try:
            values = np.fromstring(body, dtype=np.int64, sep=",")
        except ValueError:
            return None
    n = len(data)
    # int64 saturates on overflow: such a number goes to the row loop's float()
    if values.size != n * (ncol + 1) or np.isin(values, _INT64_LIMITS).any() or \
            np.abs(values).max() > MAX_CELL:
        return None
    table = values.reshape(n, ncol + 1)
    if np.count_nonzero(values == _ROW_END) != n or not np.all(table[:, ncol] == _ROW_END):
        return None
    codes = table[:, j]
    is_code = np.isin(table, _PHASE_CODES)
    if np.count_nonzero(is_code) != n or not np.all(is_code[:, j]):
        return None
    index = (_PHASE_CODES[0] - codes).astype(np.intp)
    width = max(len(PHASES[i]) for i in np.unique(index))
    columns = {}
    for k, name in enumerate(header):
        if name == "phase":
            columns[name] = np.array(PHASES)[index].astype("<U%d" % width)
        else:
            columns[name] = table[:, k].astype(np.float64)
    return meta, comments, warnings, columns


def _plain_integers(body):
    """True if ``body`` is comma-separated integers only.

    ``np.fromstring`` stops at most malformed text (``1,,2``, ``1-2``, ``+``
    and spaces are kept out here) but reads a lone ``-`` as 0. String methods,
    not a regular expression, which takes a second on 6 MB.
    """
    if not body or body[0] == "," or body[-1] in ",-" or "-," in body:
        return False
    return not body.encode("ascii", "replace").translate(None, b"0123456789,-")


def _all_numbers(fields, header):
    for name, value in zip(header, fields):
        if name == "phase":
            if value.strip() not in PHASES:
                return False
            continue
        try:
            float(value)
        except ValueError:
            return False
    return True


def gyro_offset_rps(log, readings_rps=None):
    """The calibration offset: mean gyro reading over the ``calibrate`` phase.

    ``readings_rps`` lets the lab pass readings a candidate gyro effect has
    already corrected. Falls back to a ``gyro_offset_dps`` header key, else 0.
    """
    r = log.gyro_raw_rps if readings_rps is None else readings_rps
    cal = log.calibrate_mask()
    if np.count_nonzero(cal) >= 10:
        return float(np.mean(r[cal]))
    for key in ("gyro_offset_dps", "gyro_offset"):
        if key in log.meta:
            try:
                return math.radians(float(log.meta[key].split()[0]))
            except ValueError:
                pass
    return 0.0


def write_log(path, columns, comments=()):
    """Write columns (name -> array) as an ``ev3bike-log/1`` CSV (used by tests and tools)."""
    names = list(columns)
    n = len(columns[names[0]])
    with open(path, "w") as f:
        for c in comments:
            f.write("# %s\n" % c)
        f.write(",".join(names) + "\n")
        for i in range(n):
            vals = []
            for name in names:
                v = columns[name][i]
                vals.append(v if isinstance(v, str) else "%d" % int(round(float(v))))
            f.write(",".join(vals) + "\n")
