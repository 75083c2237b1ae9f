"""No dead code in the package: every module-level function and class of ev3bike/ is named somewhere
else in the repository (called, imported, registered, or documented in docs/ for users).

A name's only occurrence being its own ``def`` is a function nothing runs (``loop.slow_slot``,
``effects.with_values``, ``controller.gain_at`` were such). Textual, so a name used through a string
(a law's ``command`` looked up on its module) counts as used wherever it is written.
"""
import ast
import os
import re

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SEARCHED = ("ev3bike", "tests", "benchmarks", "deploy", "docs")
TEXT_ENDINGS = (".py", ".md", ".html", ".js", ".sh", ".yaml")


def _texts():
    for root in SEARCHED:
        for folder, _dirs, names in os.walk(os.path.join(REPO, root)):
            for name in names:
                if name.endswith(TEXT_ENDINGS):
                    with open(os.path.join(folder, name), errors="replace") as f:
                        yield f.read()


def definitions(package):
    """``(name, path)`` of every module-level function and class under ``package``."""
    for folder, _dirs, names in os.walk(package):
        for name in names:
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                with open(path) as f:
                    tree = ast.parse(f.read(), path)
                for node in tree.body:
                    if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and not node.name.startswith("__"):
                        yield node.name, os.path.relpath(path, REPO)


def unused(defined, texts):
    """The definitions whose name occurs once in all ``texts`` together: at their own ``def``."""
    counts = {}
    for name, _ in defined:
        counts[name] = 0
    words = re.compile(r"\b(%s)\b" % "|".join(sorted(map(re.escape, counts), key=len, reverse=True)))
    for text in texts:
        for m in words.finditer(text):
            counts[m.group(1)] += 1
    return ["%s (%s)" % (name, path) for name, path in defined if counts[name] <= 1]


def test_every_function_and_class_of_the_package_is_used_or_documented():
    defined = list(definitions(os.path.join(REPO, "ev3bike")))
    assert len(defined) > 300
    dead = unused(defined, _texts())
    assert not dead, "defined and never named elsewhere: " + ", ".join(dead)


def test_the_check_sees_a_function_nothing_names():
    defined = [("used_one", "a.py"), ("dead_one", "a.py")]
    texts = ["def used_one():\n    pass\ndef dead_one():\n    pass\n", "from a import used_one\n"]
    assert unused(defined, texts) == ["dead_one (a.py)"]
