"""The bounded YAML reader's libyaml path gives what its pure-Python path gives: the same values for
every text it accepts, and every refusal with today's message (the pure-Python loader's).

The reference is the same reader with libyaml taken away (``_BoundedCLoader = None``): PyYAML's
pure-Python scanner and parser, as every file was read before. The texts are the shipped files and
seeded mutations of them (``ev3bike.testing.fuzz.mutate_text``, the fuzz test's own mutations),
plus the places where libyaml and PyYAML are known to differ.
"""
import os
import random

import pytest

from ev3bike.errors import ConfigError
from ev3bike.onboard import safe_yaml
from ev3bike.testing.fuzz import mutate_text

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
FILES = ["gains/default.yaml", "gains/thesis.yaml", "ev3bike/physics/data/lego.yaml",
         "ev3bike/physics/data/benchmark.yaml"]
MUTATIONS = 40          # per file in the default run (each pure-Python parse is 10-50 ms)

pytestmark = pytest.mark.skipif(safe_yaml._BoundedCLoader is None, reason="PyYAML without libyaml here")


def verdict(raw):
    """``("value", repr of the document)`` or ``("refused", the one error line)``, the cache emptied."""
    safe_yaml.clear_cache()
    try:
        return "value", repr(safe_yaml.load_yaml(raw, "f.yaml"))
    except ConfigError as exc:
        return "refused", str(exc)


def both(raw, monkeypatch):
    fast = verdict(raw)
    with monkeypatch.context() as m:
        m.setattr(safe_yaml, "_BoundedCLoader", None)
        pure = verdict(raw)
    return fast, pure


def read(name):
    with open(os.path.join(REPO, name), "rb") as f:
        return f.read()


@pytest.mark.parametrize("name", FILES)
def test_the_shipped_files_take_libyaml_and_read_the_same(name, monkeypatch):
    raw = read(name)
    assert safe_yaml._compose_fast(raw.decode("utf-8")) is not None      # the fast path is the one taken
    fast, pure = both(raw, monkeypatch)
    assert fast == pure and fast[0] == "value"


@pytest.mark.parametrize("name", FILES)
def test_seeded_mutations_read_the_same_on_both_paths(name, monkeypatch):
    raw = read(name)
    rng = random.Random("safe_yaml_fast:" + name)
    kinds = set()
    for i in range(MUTATIONS):
        text = mutate_text(raw, rng)
        fast, pure = both(text, monkeypatch)
        assert fast == pure, "mutation %d of %s: %r" % (i, name, text[:200])
        kinds.add(fast[0])
    assert kinds == {"value", "refused"}          # both verdicts were compared


@pytest.mark.parametrize("text", [
    "a:\t1\n",                          # libyaml reads 1, PyYAML refuses the tab: the pure path decides
    "a: [1,\t2]\n",
    "a:\n\t- 1\n",
    "a: 1\t# comment\n",
    "a: 'x\ty'\n",
    "a: 1\nb: \x85\n",                  # NEL, a line break to both
    "a: 1\u2028b: 2\n",
    "a: \ufeff1\n",                     # a BOM inside the text
    "a: 1\r\nb: [1, 2]\r\n",
    "a: 1\nb: \x07\n",                  # a control character (PyYAML's reader refuses it)
    "a: &x [1, 2]\nb: *x\nc: {<<: {d: 1}, e: 2}\n",
    "a: 1\na: 2\n",                     # refused by the measure: the pure path's message
    "a: " + "[" * 50 + "]" * 50 + "\n",
    "a: " + "[" * 20000 + "]" * 20000 + "\n",
    "a: [1, 2\n",
    "a: !!python/object:os.system x\n",
    "a: !!timestamp 2026-13-45\n",
    "- 1e-3\n- 1_000\n- 0x10\n- .nan\n- ~\n- 2026-12-20\n- yes\n",
    "",
    "# only a comment\n",
    "a: 1\n---\nb: 2\n",
    "%YAML 1.1\n---\na: 1\n",
    "%YAML 1.3\n---\na: 1\n",
    "? [1, 2]\n: x\n",
    "a: |\n  text\n   more\nb: >-\n  folded\n  lines\n",
    "a: \"\\u00e9\\x41\\t\"\n",
    "key with spaces: value: with colon\n",
    "a: b: c\n",
    # the session-5 review's cases (libyaml read them otherwise, or accepted them): a BOM at a line's
    # start, tags, a block scalar's header then '#', a NEL in a flow mapping
    "a: 1\n\ufeffb: 2\n", "a: 1\n\ufeff# c\nb: 2\n", "\ufeff\ufeffa: 1\n", "a: !\n", "a: ! \nb: 1\n",
    "a: [!, 1]\n", "deadzone: !\n", "a: 1\r\ufeffb: 2\n", "a: |#\n", "a: >#\n", "{ \x851_0? }\n",
])
def test_where_the_parsers_differ_the_reader_does_not(text, monkeypatch):
    fast, pure = both(text, monkeypatch)
    assert fast == pure


#: pieces of YAML syntax: indicators, breaks, spaces, scalars (random sequences of them are mostly not YAML)
TOKENS = ["a", "1", "1_0", "-1e3", "x y", ": ", ":", "- ", "-", "? ", "?", ",", "[", "]", "{", "}", "#", " #c", "&a ",
          "*a", "!", "!!int ", "|", ">", "|-", ">+", "'", '"', "\\", "%YAML 1.1", "---", "...", "\n", "\n  ",
          "\n    ", " ", "  ", "\t", "\r", "\r\n", "\ufeff", "\x85", "\u2028", "\xe9", "~", "null", "<<: "]
TOKEN_TEXTS = 3000


def test_random_token_sequences_read_the_same_on_both_paths(monkeypatch):
    rng = random.Random("safe_yaml_fast:tokens")
    fast_taken = 0
    for i in range(TOKEN_TEXTS):
        text = "".join(rng.choice(TOKENS) for _ in range(rng.randrange(1, 25)))
        fast, pure = both(text, monkeypatch)
        assert fast == pure, "text %d: %r" % (i, text)
        fast_taken += safe_yaml._compose_fast(text) is not None
    assert fast_taken > TOKEN_TEXTS // 20          # libyaml's path read a good share of them


@pytest.mark.skipif(safe_yaml._ComposingCLoader is None, reason="libyaml older than 0.2.5 here: Python's composer")
def test_libyaml_composes_too_and_gives_the_python_composers_nodes(monkeypatch):
    """Where libyaml bounds the nesting (0.2.5+), its own composer makes the nodes: the same tree, tags,
    values and lines as PyYAML's composer on libyaml's events (the previous fast path); nesting past
    libyaml's bound goes to the pure loader, which names the depth."""
    def tree(node):
        if isinstance(node, safe_yaml.yaml.ScalarNode):
            return (node.tag, node.value, node.style, node.start_mark.line, node.start_mark.column)
        if isinstance(node, safe_yaml.yaml.SequenceNode):
            return (node.tag, node.start_mark.line, [tree(n) for n in node.value])
        return (node.tag, node.start_mark.line, [(tree(k), tree(v)) for k, v in node.value])
    for name in FILES:
        text = read(name).decode("utf-8")
        c = safe_yaml._compose_fast(text)
        with monkeypatch.context() as m:
            m.setattr(safe_yaml, "_ComposingCLoader", None)
            python = safe_yaml._compose_fast(text)
        assert c is not None and tree(c) == tree(python), name
    deep = "a: " + "[" * 1200 + "]" * 1200 + "\n"
    assert safe_yaml._compose_fast(deep) is None
    with pytest.raises(ConfigError, match="nested more than 40 deep"):
        safe_yaml.load_yaml(deep, "f.yaml")


def test_the_conservative_check_is_its_two_regexes(monkeypatch):
    """``_conservative`` finds what its two regexes find (the module's comment; session 5's form): a
    character that is not printable ASCII or a line break, a ``!``, a ``%`` at a line's start, a ``|``
    or ``>`` before a line's first ``#`` (lines end at ``\\n``), on the files, their mutations and
    random texts of the characters that decide."""
    import re
    plain = re.compile(r"[^\n\r\x20-\x7e]|!")
    header = re.compile(r"^%|^[^#\n]*[|>]", re.M)
    raws = [read(name) for name in FILES]
    rng = random.Random("conservative")
    texts = [raw.decode("utf-8") for raw in raws]
    texts += [mutate_text(raws[i % len(raws)], rng).decode("utf-8", "replace") for i in range(200)]
    alphabet = "%|>#!\n\r\t a:-\x00\x0b\x0c\x1f\x7f\x85\xa0\u00e9\u2028\ufeff"
    texts += ["".join(rng.choice(alphabet) for _ in range(rng.randint(0, 12))) for _ in range(4000)]
    verdicts = set()
    for text in texts:
        expected = not plain.search(text) and not header.search(text)
        assert safe_yaml._conservative(text) == expected, repr(text)
        verdicts.add(expected)
    assert verdicts == {True, False}
