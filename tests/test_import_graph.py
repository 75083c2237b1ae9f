"""The layering, read from the source: what the brick runs imports nothing of the PC's, and no
module reaches into another's private names.

Static (``ast``) so that it checks every import, including the ones inside functions that a
ride would only reach on some path.
"""
import ast
import os
import sys

import pytest

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = os.path.join(REPO, "ev3bike")

#: what the brick's folders may import: each other, the error types, and the brick's libraries
BRICK_FOLDERS = ("ev3bike.onboard", "ev3bike.hal")
BRICK_ALLOWED = BRICK_FOLDERS + ("ev3bike.errors", "ev3dev2", "yaml", "evdev")


def _modules():
    for folder, _dirs, names in os.walk(PACKAGE):
        for name in names:
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                rel = os.path.relpath(path, REPO)[:-3].replace(os.sep, ".")
                yield rel.replace(".__init__", ""), path


def _imports(path):
    """(module imported, names imported from it, line) for every import statement in the file."""
    with open(path) as f:
        tree = ast.parse(f.read(), path)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, (), node.lineno
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module, tuple(a.name for a in node.names), node.lineno


def _is_within(name, roots):
    return any(name == r or name.startswith(r + ".") for r in roots)


BRICK_MODULES = [(m, p) for m, p in _modules() if _is_within(m, BRICK_FOLDERS)]


@pytest.mark.parametrize("module,path", BRICK_MODULES, ids=[m for m, _ in BRICK_MODULES])
def test_the_brick_imports_only_the_brick_and_its_libraries(module, path):
    stdlib = sys.stdlib_module_names
    bad = []
    for name, _names, line in _imports(path):
        top = name.split(".")[0]
        if top in stdlib or name == "ev3bike" or _is_within(name, BRICK_ALLOWED):
            continue
        bad.append("%s:%d imports %s" % (os.path.relpath(path, REPO), line, name))
    assert not bad, "\n".join(bad)


def test_no_module_imports_another_modules_private_name():
    bad = []
    for module, path in _modules():
        for name, names, line in _imports(path):
            if not name.startswith("ev3bike"):
                continue
            for n in names:
                if n.startswith("_") and not n.startswith("__"):
                    bad.append("%s:%d imports %s from %s" % (os.path.relpath(path, REPO), line, n, name))
    assert not bad, "\n".join(bad)


def test_the_check_sees_a_pc_import(tmp_path):
    """The rule would catch a brick module importing the simulator (a check that can fail)."""
    p = tmp_path / "m.py"
    p.write_text("def f():\n    from ev3bike.sim import World\n    import numpy\n")
    found = [n for n, _names, _ in _imports(str(p)) if not _is_within(n, BRICK_ALLOWED)]
    assert found == ["ev3bike.sim", "numpy"]
