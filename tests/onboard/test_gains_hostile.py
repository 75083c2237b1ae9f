"""Hostile and broken gains files: one line naming the key or line, before any motor moves.

The YAML-level bounds live in ev3bike/onboard/safe_yaml.py (the parameters and lab
model loaders use them too); before them each case below was a traceback
(OverflowError, RecursionError, MemoryError after printing 4 GB) or two lines.
"""
import gzip
import io
import os
import time

import pytest

from onboard_helpers import DEFAULT_GAINS, EditingKeyboard, write_gains
from onboard_scripted import ScriptedHardware
from ev3bike.errors import ConfigError
from ev3bike.onboard.gains import load_gains
from ev3bike.onboard.main import main

GOOD = open(DEFAULT_GAINS).read()
# Billion laughs: 10^7 values once expanded, a few hundred bytes written.
BOMB = "a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
    "%s: &%s [%s]\n" % (c, c, ", ".join(["*" + p] * 10)) for p, c in zip("abcdef", "bcdefg"))

HOSTILE = [
    ("400-digit number", GOOD.replace("sample_time_s: 0.01", "sample_time_s: " + "9" * 400),
     "sample_time_s", "400 digits"),
    ("20,000-deep nesting", GOOD + "extra: " + "[" * 20000 + "]" * 20000 + "\n", "line", "nested more than"),
    ("alias bomb", BOMB, "", "expands to more than"),
    ("alias that contains itself", "format: &a [*a]\n", "format[0]", "contains itself"),
    ("deep through aliases", "a: &a [[[[[[[[[[1]]]]]]]]]]\nb: &b [[[[[[[[[[*a]]]]]]]]]]\n"
     "c: &c [[[[[[[[[[*b]]]]]]]]]]\nd: &d [[[[[[[[[[*c]]]]]]]]]]\n", "d", "deep"),
    ("repeated key", GOOD.replace("sample_time_s: 0.01", "sample_time_s: 0.01\nsample_time_s: 0.02"),
     "sample_time_s", "given twice"),
]
# A value its explicit YAML tag does not fit: PyYAML's safe constructors raise IndexError, KeyError and
# AttributeError for these, not a YAMLError (each was a traceback, and ended the resident loop).
LINE = GOOD[:GOOD.index("sample_time_s: 0.01")].count("\n") + 1
HOSTILE += [
    ("%s on a value" % tag, GOOD.replace("sample_time_s: 0.01", "sample_time_s: %s" % tag), "(yaml)",
     "unreadable value: line %d: %r is not a %s" % (LINE, value, tag.split()[0]))
    for tag, value in (("!!int", ""), ("!!float", ""), ("!!bool x", "x"), ("!!timestamp x", "x"))]


def refusal(path):
    with pytest.raises(ConfigError) as info:
        load_gains(path)
    text = str(info.value)
    assert "\n" not in text and len(text) <= 400, text
    return info.value


@pytest.mark.parametrize("name,text,key,words", HOSTILE, ids=[h[0] for h in HOSTILE])
def test_hostile_yaml_is_one_line_naming_where(tmp_path, name, text, key, words):
    path = tmp_path / "g.yaml"
    path.write_text(text)
    start = time.perf_counter()
    exc = refusal(str(path))
    assert time.perf_counter() - start < 5.0          # measured, never expanded
    assert exc.key.startswith(key) and words in exc.problem, str(exc)


@pytest.mark.parametrize("content,words", [
    (os.urandom(4000) + b"\0", "binary"),
    (gzip.compress(GOOD.encode()), "gzip"),
    (GOOD.encode().replace(b"# ev3bike gains file", b"# ev3bike gains f\xe9le"), "not UTF-8"),
    (b"x" * (2 << 20), "larger than"),
])
def test_a_file_that_is_not_text_is_one_line(tmp_path, content, words):
    path = tmp_path / "g.yaml"
    path.write_bytes(content)
    exc = refusal(str(path))
    assert words in exc.problem


def test_a_utf8_bom_is_read(tmp_path):
    path = tmp_path / "g.yaml"
    path.write_bytes(b"\xef\xbb\xbf" + GOOD.encode())
    assert load_gains(str(path)).sample_time_s == 0.01


def test_a_bad_byte_after_a_bom_is_named_at_its_offset_in_the_file(tmp_path):
    raw = b"\xef\xbb\xbf" + GOOD.encode().replace(b"# ev3bike gains file", b"# ev3bike gains f\xe9le")
    path = tmp_path / "g.yaml"
    path.write_bytes(raw)
    exc = refusal(str(path))
    assert "byte 0xe9 at offset %d" % raw.index(b"\xe9") in exc.problem, str(exc)


def test_plain_aliases_are_accepted(tmp_path):
    text = GOOD.replace("steer:     {port: outA, sign: 1,", "steer:     {port: outA, sign: &plus 1,")
    text = text.replace("drive:     {port: outB, sign: 1,", "drive:     {port: outB, sign: *plus,")
    assert "*plus" in text
    path = tmp_path / "g.yaml"
    path.write_text(text)
    assert load_gains(str(path)).hardware["drive"]["sign"] == 1


@pytest.mark.parametrize("name,text,key,words", HOSTILE[:3], ids=[h[0] for h in HOSTILE[:3]])
def test_the_ride_refuses_before_any_hardware(tmp_path, name, text, key, words):
    path = tmp_path / "g.yaml"
    path.write_text(text)
    made = []
    out, err = io.StringIO(), io.StringIO()
    status = main(["--once", "--backend", "fake", "--gains", str(path), "--log-dir", str(tmp_path / "logs")],
                  hardware_factory=lambda a, b: made.append(1), out=out, err=err, stdin=io.StringIO(""))
    assert status == 2 and made == []
    assert len(err.getvalue().strip().splitlines()) == 1 and words in err.getvalue()
    assert not os.path.exists(str(tmp_path / "logs"))


def test_resident_mode_survives_reloading_an_alias_bomb(tmp_path, gains_doc):
    gains_doc["machine"]["calibrate_s"] = 1.0
    path = write_gains(tmp_path / "g.yaml", gains_doc)
    good = open(path).read()
    keyboard = EditingKeyboard(path, [BOMB, good])      # the first Enter swaps in the bomb, the second the fix
    out, err = io.StringIO(), io.StringIO()
    status = main(["--gains", path, "--log-dir", str(tmp_path / "logs")],
                  hardware_factory=lambda a, b: ScriptedHardware(), out=out, err=err, stdin=keyboard)
    assert status == 0
    assert out.getvalue().count("stopped: obstacle") == 2
    lines = [line for line in err.getvalue().strip().splitlines() if "error" in line]
    assert len(lines) == 1 and "expands to more than" in lines[0] and "fix it and press Enter again" in lines[0]


def test_resident_mode_survives_reloading_a_value_its_tag_does_not_fit(tmp_path, gains_doc):
    gains_doc["machine"]["calibrate_s"] = 1.0
    path = write_gains(tmp_path / "g.yaml", gains_doc)
    good = open(path).read()
    keyboard = EditingKeyboard(path, [good.replace("sample_time_s: 0.01", "sample_time_s: !!bool x"), good])
    out, err = io.StringIO(), io.StringIO()
    status = main(["--gains", path, "--log-dir", str(tmp_path / "logs")],
                  hardware_factory=lambda a, b: ScriptedHardware(), out=out, err=err, stdin=keyboard)
    assert status == 0 and "Traceback" not in err.getvalue()
    assert out.getvalue().count("stopped: obstacle") == 2
    lines = [line for line in err.getvalue().strip().splitlines() if "error" in line]
    assert len(lines) == 1 and "'x' is not a !!bool" in lines[0] and "fix it and press Enter again" in lines[0]


def test_an_edited_output_matrix_is_refused_and_a_deleted_hash_warns(tmp_path):
    """Row 0 of output_matrix edited to [0, 0.1, 0, 0] passed the loop check (the file's own
    matrices) of the default, and the bike fell at 4 s; the design's model_sha256 catches it (docs/gains.md).
    The tuned design (gains/default.yaml's 2-ms sheet, `ev3bike design --tune`) refuses that edit in its loop check already, so
    the edit here is a doubled steer reading, [0, 2.0, 0, 0], which both files' loop checks pass (the unhashed file
    below loads): the hash, not the loop check, is what refuses it."""
    assert "model_sha256:" in GOOD and "\n  - [0.0, 1.0, 0.0, 0.0]" in GOOD
    edited = GOOD.replace("\n  - [0.0, 1.0, 0.0, 0.0]", "\n  - [0.0, 2.0, 0.0, 0.0]", 1)
    path = tmp_path / "g.yaml"
    path.write_text(edited)
    exc = refusal(str(path))
    assert exc.key == "provenance.model_sha256" and "output_matrix" in exc.problem
    unhashed = "\n".join(line for line in edited.splitlines() if "model_sha256:" not in line) + "\n"
    path.write_text(unhashed)
    g = load_gains(str(path))
    assert g.output_matrix[0] == [0.0, 2.0, 0.0, 0.0]
    assert any("model_sha256 is absent" in w for w in g.warnings)
    assert load_gains(DEFAULT_GAINS).warnings == []          # the shipped file carries its hash
