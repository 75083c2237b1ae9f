"""The gains file's one table (``ev3bike.onboard.schema``): the writer writes from it, the loader checks
against it, and docs/gains.md has a row for every key that agrees with it."""
import copy
import json
import os
import re

import pytest
import yaml

from ev3bike.design.gainsfile import render_gains
from ev3bike.design.schedule import design_schedule
from ev3bike.errors import ConfigError
from ev3bike.onboard import schema
from ev3bike.onboard.gains import excitation_from_spec, parse_gains
from ev3bike.onboard.laws import COMPENSATIONS, LAWS, law
from ev3bike.physics import load_params

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
DOCS = os.path.join(REPO, "docs", "gains.md")
S = schema


@pytest.fixture(scope="module")
def doc():
    """A file as the writer writes it (lqr_delay: the law's entry keys too), parsed."""
    s = design_schedule(load_params("lego"), [0.4, 0.6])
    return yaml.safe_load(render_gains(s, date="2000-01-01T00:00:00Z"))


# -- the docs -------------------------------------------------------------------------------------
def _doc_tables():
    """docs/gains.md's key tables: {section: {key cell: [cells]}}, a section being the heading's path."""
    with open(DOCS) as f:
        page = f.read()
    tables, section = {}, None
    for line in page.splitlines():
        heading = re.match(r"^## (?:`([^`]+)`|(Top level))", line)
        if heading:
            section = heading.group(1) or ""
            tables.setdefault(section, {})
        elif section is not None and line.startswith("| `"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            tables[section][cells[0].strip("`")] = cells
    return tables


def _where(path):
    """(section heading, key cell) of a row: ``hardware.gyros[].port`` is ``gyros[].port`` under ``hardware``,
    a choice ``controller.kind=lqr`` is ``kind: lqr`` under ``controller``."""
    top, _, rest = path.partition(".")
    if not rest:
        return "", top
    return top, rest.replace("kind=", "kind: ")


_NEED = {"required": "required", "optional": "optional", "info": "not read by the brick", "-": "-"}


def _cells(row):
    """The type, need, default, range and unit cells the docs must give for ``row`` (from the table)."""
    need = row[S.NEED]
    need = "kind %s" % need[5:].replace(",", ", ") if need.startswith("kind:") else _NEED[need]
    default = "-" if row[S.DEFAULT] is None else "`%s`" % json.dumps(row[S.DEFAULT]).replace('"', "")
    if row[S.LOW] is None:
        limits = "-"
    else:
        def text(v):
            return "0.5/sample_time_s" if v == "nyquist" else str(v) if isinstance(v, int) else "%g" % v
        limits = "%s%s, %s%s" % (row[S.BOUNDS][0], text(row[S.LOW]), text(row[S.HIGH]), row[S.BOUNDS][1])
    return ["`%s`" % row[S.TYPE], need, default, limits, row[S.UNIT]]


def test_docs_have_a_row_for_every_key_that_agrees_with_the_table():
    tables = _doc_tables()
    wrong = []
    for row in schema.TABLE:
        section, key = _where(row[S.PATH])
        found = tables.get(section, {}).get(key)
        expected = _cells(row)
        if found is None:
            wrong.append("no row for %s under ## `%s`" % (key, section))
        elif found[-5:] != expected:      # the meaning (a "|" in its code is allowed) before them
            wrong.append("%s: | `%s` | ... | %s |  (docs: %s)" % (
                row[S.PATH], key, " | ".join(expected), " | ".join(found[-5:])))
    assert not wrong, "docs/gains.md disagrees with ev3bike/onboard/schema.py:\n" + "\n".join(wrong)


def test_docs_rows_are_all_keys_of_the_table():
    """A key documented but not in the table (renamed or removed) is found too."""
    known = set(_where(row[S.PATH]) for row in schema.TABLE)
    extra = ["%s under `%s`" % (key, section) for section, rows in _doc_tables().items()
             for key in rows if (section, key) not in known]
    assert not extra, extra


def test_docs_explain_every_type_token():
    with open(DOCS) as f:
        page = f.read()
    legend = page.split("## Top level")[0]
    missing = sorted(set(row[S.TYPE] for row in schema.TABLE) - set(re.findall(r"`([^`]+)`", legend)))
    assert not missing, "the legend of docs/gains.md does not explain: %s" % ", ".join(missing)


# -- the table against the law registry --------------------------------------------------------------
def test_every_law_and_its_keys_are_rows_of_the_table():
    """The laws' registry (ev3bike.onboard.laws) and the table name the same kinds, keys and shapes."""
    assert set(schema.choices("controller")) == set(LAWS)
    for kind in LAWS:
        law_rows = [r for r in schema.rows("schedule[]", kind) if r[S.NEED].startswith("kind:")]
        assert [(S.name(r), r[S.TYPE]) for r in law_rows] == list(law(kind).KEYS), kind
    assert tuple(S.name(r) for r in schema.rows("controller") if r[S.NEED] == "optional") == COMPENSATIONS


# -- the writer and the loader read the same rows ----------------------------------------------------
def test_writer_writes_every_section_at_the_table_s_defaults(doc):
    for section in ("machine", "hardware", "excitation"):
        expected = {}
        for row in schema.rows(section, "none"):
            t = row[S.TYPE]
            if t == "map":
                expected[S.name(row)] = schema.defaults(row[S.PATH])
            elif t == "list":
                expected[S.name(row)] = [schema.defaults(row[S.PATH] + "[]")]
            else:
                expected[S.name(row)] = row[S.DEFAULT]
        assert doc[section] == expected, section
    keys = [S.name(r) for r in schema.rows("")]
    assert list(doc) == keys
    assert set(doc["schedule"][0]) == set(S.name(r) for r in schema.rows("schedule[]", "lqr_delay"))
    assert set(doc["provenance"]) <= set(S.name(r) for r in schema.rows("provenance"))


def _commented_rows(kind):
    """The rows whose comment the file carries: not a key written inside a flow mapping (a device's
    port, an excitation's amplitude, a compensation: their section's comment stands for them), the
    law's choice instead of ``controller``'s own; ``lab_model`` only for a design from a lab model."""
    for row in schema.rows("", kind) + schema.rows("provenance") + schema.rows("schedule[]", kind) + \
            schema.rows("machine") + schema.rows("hardware"):
        if row[S.PATH] == "controller":
            row = schema.ROW["controller.kind=" + kind]
        if row[S.PATH] != "provenance.lab_model":
            yield row


def test_writer_comments_are_the_table_s():
    s = design_schedule(load_params("lego"), [0.4, 0.6])
    text = render_gains(s, date="2000-01-01T00:00:00Z")
    comments = [line.split("# ", 1)[1].strip() for line in text.splitlines() if "# " in line]
    for row in _commented_rows("lqr_delay"):
        for line in row[S.COMMENT].split("\n"):
            assert any(c.endswith(line) for c in comments), (row[S.PATH], line)


def test_loader_reads_what_the_writer_wrote_at_the_defaults(doc):
    g = parse_gains(doc, "t.yaml")
    for row in schema.rows("machine"):
        assert getattr(g.machine, S.name(row)) == row[S.DEFAULT]
    assert g.hardware["gyros"] == [schema.defaults("hardware.gyros[]")]
    assert g.excitation == {"kind": "none"}


@pytest.mark.parametrize("row", [r for r in schema.TABLE if r[S.LOW] is not None and r[S.TYPE] in ("num", "num?", "int")
                                 and r[S.PATH].startswith(("machine.", "hardware.", "sample_time_s"))
                                 # the kickstand's speeds are bound by each other too: test_onboard_gains
                                 and "_speed_mps" not in r[S.PATH]],
                         ids=lambda r: r[S.PATH])
def test_loader_refuses_just_outside_the_table_s_range_and_accepts_its_ends(doc, row):
    """Every ranged key of the hand-edited sections: its ends accepted unless open, just beyond them refused."""
    parts = row[S.PATH].replace("[]", ".0").split(".")

    def load(v):
        d = copy.deepcopy(doc)
        node = d
        for p in parts[:-1]:
            node = node[int(p)] if p.isdigit() else node[p]
        node[parts[-1]] = v
        return parse_gains(d, "t.yaml")
    key = row[S.PATH].replace("[]", "[0]")
    step = 1 if row[S.TYPE] == "int" else 1e-9 * max(1.0, abs(row[S.HIGH]))
    for end, beyond, is_open in ((row[S.LOW], row[S.LOW] - step, row[S.BOUNDS][0] == "("),
                                 (row[S.HIGH], row[S.HIGH] + step, row[S.BOUNDS][1] == ")")):
        with pytest.raises(ConfigError) as info:
            load(beyond)
        assert info.value.key == key and "out of range" in info.value.problem
        if is_open:
            with pytest.raises(ConfigError):
                load(end)
        else:
            load(end)


def test_excitation_option_takes_the_table_s_defaults():
    assert excitation_from_spec("prbs:amplitude=0.1", 0.01) == dict(
        schema.defaults("excitation", "prbs"), kind="prbs", amplitude=0.1)
    with pytest.raises(ConfigError) as info:
        excitation_from_spec("chirp:amplitude=0.1", 0.01)
    assert info.value.key == "excitation.f0_hz" and info.value.problem == "missing"


def test_excitation_examples_in_the_comment_load():
    """The examples the writer puts in the file's excitation comment are files the loader accepts."""
    examples = schema.ROW["excitation"][S.COMMENT].split("\n")[1:]
    assert examples
    for text in examples:
        section = yaml.safe_load(text)
        assert excitation_from_spec(section["kind"] + ":" + ",".join(
            "%s=%s" % kv for kv in section.items() if kv[0] != "kind"), 0.01) == section


def test_architecture_outline_names_only_keys_of_the_table():
    """docs/architecture.md's outline of the file is not a second schema: every key in it is a row."""
    with open(os.path.join(REPO, "docs", "architecture.md")) as f:
        page = f.read()
    block = page.split("## Gains file")[1].split("```yaml\n")[1].split("```")[0]

    def paths(node, prefix):
        if isinstance(node, dict):
            for k, v in node.items():
                yield prefix + k
                for p in paths(v, prefix + k + "."):
                    yield p
        elif isinstance(node, list):
            for v in node:
                for p in paths(v, prefix[:-1] + "[]."):
                    yield p
    found = list(paths(yaml.safe_load(block), ""))
    assert len(found) > 20
    assert [p for p in found if p not in schema.ROW] == []


def test_a_law_s_key_without_a_row_yet_is_read_by_its_registered_type(doc, monkeypatch):
    """A law being written (its module and LAWS entry, no table row yet) still loads: the loader
    reads its keys by the types in its KEYS; the table test above then asks for the rows."""
    import types
    from ev3bike.onboard.laws import lqr
    toy = types.SimpleNamespace(KEYS=(("K_toy", "column4"),), controller_loop=lqr.controller_loop,
                                past_duties=lambda entry: 0)
    monkeypatch.setitem(LAWS, "toy", toy)
    d = copy.deepcopy(doc)
    d["controller"] = {"kind": "toy"}
    del d["provenance"]["model_sha256"]
    for e in d["schedule"]:
        del e["K_u"], e["Bd_prev"]
        e["K_toy"] = [[1], [2], [3], [4]]
        e["closed_loop_max_abs_eig"] = 0.5
    g = parse_gains(d, "t.yaml")
    assert g.schedule[0].K_toy == [1.0, 2.0, 3.0, 4.0]
    d["schedule"][1]["K_toy"] = [1, 2]
    with pytest.raises(ConfigError) as info:
        parse_gains(d, "t.yaml")
    assert info.value.key == "schedule[1].K_toy" and "4 numbers" in info.value.problem
    del d["schedule"][1]["K_toy"]
    with pytest.raises(ConfigError) as info:
        parse_gains(d, "t.yaml")
    assert info.value.key == "schedule[1].K_toy" and info.value.problem == "missing"


def test_a_law_whose_keys_change_in_a_process_is_read_by_its_keys_of_now(doc, monkeypatch):
    """The loader's plan of a section is remembered per kind and per the law's keys: the same kind
    loaded again with other KEYS (a law module edited, a test registering its own) asks for the new key."""
    import types
    from ev3bike.onboard.laws import lqr
    d = copy.deepcopy(doc)
    d["controller"] = {"kind": "toy2"}
    del d["provenance"]["model_sha256"]
    for e in d["schedule"]:
        del e["K_u"], e["Bd_prev"]
        e["closed_loop_max_abs_eig"] = 0.5
    for name in ("K_one", "K_two"):
        toy = types.SimpleNamespace(KEYS=((name, "column4"),), controller_loop=lqr.controller_loop,
                                    past_duties=lambda entry: 0)
        monkeypatch.setitem(LAWS, "toy2", toy)
        with pytest.raises(ConfigError) as info:
            parse_gains(d, "t.yaml")
        assert info.value.key == "schedule[0].%s" % name and info.value.problem == "missing"


def test_matrix_rows_give_the_limit_the_checks_use():
    """A matrix's numbers are checked against MATRIX_LIMIT; its row's range says the same (docs show it)."""
    shaped = [r for r in schema.TABLE if r[S.TYPE] in ("row4", "column4", "history", "history_columns")
              or re.match(r"^\d+x\d+$", r[S.TYPE]) and r[S.NEED] != "info"]
    assert len(shaped) == 8          # output_matrix, K, Ad, Bd, L, K_u, Bd_prev, M
    for row in shaped:
        assert (row[S.LOW], row[S.HIGH]) == (-schema.MATRIX_LIMIT, schema.MATRIX_LIMIT), row[S.PATH]
    d = yaml.safe_load(open(os.path.join(REPO, "gains", "thesis.yaml")))
    d["schedule"][0]["Ad"][0][0] = schema.MATRIX_LIMIT * 1.5
    with pytest.raises(ConfigError) as info:
        parse_gains(d, "t.yaml")
    assert info.value.key == "schedule[0].Ad[0][0]" and "out of range [-1e+06, 1e+06]" in info.value.problem


def _checked(fn, *args):
    try:
        return "value", repr(fn(*args))
    except ConfigError as exc:
        return "refused", str(exc)


@pytest.mark.parametrize("v", [0.0, -0.0, 1.5, -S.MATRIX_LIMIT, S.MATRIX_LIMIT, S.MATRIX_LIMIT * (1 + 1e-16),
                               -S.MATRIX_LIMIT * 1.0000001, 1e300, float("nan"), float("inf"), -float("inf"),
                               0, 3, -7, 10 ** 7, True, False, None, "1.0", [1.0]])
def test_vector_and_matrix_give_number_s_answer_for_every_entry(v):
    """Each entry's value (type and sign of zero: repr) or refusal (the whole line, its key named) is
    number()'s with the entry's key and the matrix limits, wherever it stands."""
    limits = (-S.MATRIX_LIMIT, S.MATRIX_LIMIT)
    for at in range(3):
        row = [0.25, -0.5, 2.0]
        row[at] = v
        expected = _checked(lambda: [S.number(x, "K[%d]" % i, "f.yaml", *limits) for i, x in enumerate(row)])
        assert _checked(S.vector, row, "K", "f.yaml", 3) == expected
        rows = [[1.0, 2.0, 3.0], row]
        expected = _checked(lambda: [[S.number(x, "Ad[%d][%d]" % (i, j), "f.yaml", *limits)
                                      for j, x in enumerate(r)] for i, r in enumerate(rows)])
        assert _checked(S.matrix, rows, "Ad", "f.yaml", 2, 3) == expected
