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


def _imports(path, module=None):
    """(module imported, names imported from it, line) for every import statement in the file.

    A relative import (``from .bodies import Body``, ``from . import inertia``) is resolved against
    ``module``, the file's own dotted name (its package for an ``__init__.py``)."""
    with open(path) as f:
        tree = ast.parse(f.read(), path)
    package = None
    if module is not None:
        package = module if os.path.basename(path) == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, (), node.lineno
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module, tuple(a.name for a in node.names), node.lineno
        elif isinstance(node, ast.ImportFrom) and node.level > 0:
            assert package is not None, "%s:%d: a relative import, and no module name to resolve it" % (
                path, node.lineno)
            base = package.split(".")
            base = base[:len(base) - (node.level - 1)]
            if node.module:
                yield ".".join(base + [node.module]), tuple(a.name for a in node.names), node.lineno
            else:       # from . import a, b: each name is a module of the package
                for a in node.names:
                    yield ".".join(base + [a.name]), (), node.lineno


def _is_within(name, roots):
    return any(name == r or name.startswith(r + ".") for r in roots)


BRICK_MODULES = [(m, p) for m, p in _modules() if _is_within(m, BRICK_FOLDERS)]


@pytest.mark.parametrize("module,path", BRICK_MODULES, ids=[m for m, _ in BRICK_MODULES])
def test_the_brick_imports_only_the_brick_and_its_libraries(module, path):
    stdlib = sys.stdlib_module_names
    bad = []
    for name, _names, line in _imports(path, module):
        top = name.split(".")[0]
        if top in stdlib or name == "ev3bike" or _is_within(name, BRICK_ALLOWED):
            continue
        bad.append("%s:%d imports %s" % (os.path.relpath(path, REPO), line, name))
    assert not bad, "\n".join(bad)


#: what the simulated bike may import of the package: it stands in for the hardware, below the
#: runtime (data flows parameters -> physics -> ... -> onboard -> log -> lab, docs/architecture.md):
#: the physics it integrates, the HAL it implements, the error types, the log reader, itself
SIM_ALLOWED = ("ev3bike.sim", "ev3bike.physics", "ev3bike.hal", "ev3bike.errors", "ev3bike.logs")
SIM_MODULES = [(m, p) for m, p in _modules() if _is_within(m, ("ev3bike.sim",))]


def _sim_violations(path, module):
    return ["%s:%d imports %s" % (os.path.relpath(path, REPO), line, name)
            for name, _names, line in _imports(path, module)
            if name.startswith("ev3bike.") and not _is_within(name, SIM_ALLOWED)]


@pytest.mark.parametrize("module,path", SIM_MODULES, ids=[m for m, _ in SIM_MODULES])
def test_the_simulator_imports_nothing_downstream_of_the_runtime(module, path):
    bad = _sim_violations(path, module)
    assert not bad, "\n".join(bad)


def test_the_simulator_check_sees_an_import_of_the_lab(tmp_path):
    """``--latency-log`` once read its log through ``ev3bike.lab.logs``: the rule flags that arrow."""
    p = tmp_path / "backend.py"
    p.write_text("def f():\n    from ev3bike.lab.logs import read_log\n    from ev3bike.logs import read_log\n")
    assert _sim_violations(str(p), "ev3bike.sim.backend") == ["%s:2 imports ev3bike.lab.logs" % os.path.relpath(str(p), REPO)]


def test_no_module_imports_another_modules_private_name():
    bad = []
    for module, path in _modules():
        for name, names, line in _imports(path, module):
            if not name.startswith("ev3bike"):
                continue
            for n in names:
                if n.startswith("_") and not n.startswith("__"):
                    bad.append("%s:%d imports %s from %s" % (os.path.relpath(path, REPO), line, n, name))
    assert not bad, "\n".join(bad)


def _defined(tree):
    """Every name a module defines: functions, classes, assigned names and attributes, arguments."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            out.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, (ast.Store, ast.Del)):
            out.add(node.attr)
        elif isinstance(node, ast.arg):
            out.add(node.arg)
    return out


def _private(name):
    return name.startswith("_") and not name.startswith("__")


def _private_attributes(tree):
    """``(attribute, line)``: every ``obj._name`` read on an object other than ``self`` or ``cls``
    (a subclass using its base's protected part is the convention the underscore allows)."""
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and _private(node.attr)
                and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))):
            yield node.attr, node.lineno


def private_attribute_uses(paths):
    """``obj._name`` in one module where ``_name`` is defined by another module of the package and not
    by this one: a module reaching into another's private attribute (``log._cached`` from the
    lab's predictor). A private name of a third-party library (argparse's, ev3dev2's) is not
    defined here and is not this rule's business."""
    trees = {}
    for module, path in paths:
        with open(path) as f:
            trees[module] = (path, ast.parse(f.read(), path))
    defined = {m: _defined(t) for m, (_p, t) in trees.items()}
    owners = {}
    for m, names in defined.items():
        for n in names:
            if _private(n):
                owners.setdefault(n, []).append(m)
    bad = []
    for m, (path, tree) in trees.items():
        for attr, line in _private_attributes(tree):
            if attr in defined[m] or attr not in owners:
                continue
            bad.append("%s:%d reads %s, private to %s" % (os.path.relpath(path, REPO), line, attr,
                                                         ", ".join(sorted(owners[attr]))))
    return bad


def test_no_module_reads_another_modules_private_attribute():
    bad = private_attribute_uses(list(_modules()))
    assert not bad, "\n".join(bad)


def test_the_private_attribute_check_sees_a_cross_module_read(tmp_path):
    """The rule catches what the lab once did (``log._cached`` from another module), and not a module's
    own private attribute nor a third-party one."""
    (tmp_path / "owner.py").write_text("class Log(object):\n    def _cached(self, k):\n        return self._kept\n")
    (tmp_path / "user.py").write_text("def f(log, parser):\n    parser._actions\n    return log._cached('y')\n")
    mods = [("owner", str(tmp_path / "owner.py")), ("user", str(tmp_path / "user.py"))]
    bad = private_attribute_uses(mods)
    assert len(bad) == 1 and "user.py:3 reads _cached, private to owner" in bad[0], bad


def test_the_check_sees_a_pc_import(tmp_path):
    """The rule would catch a brick module importing the simulator (a check that can fail)."""
    p = tmp_path / "m.py"
    p.write_text("def f():\n    from ev3bike.sim import World\n    import numpy\n")
    found = [n for n, _names, _ in _imports(str(p)) if not _is_within(n, BRICK_ALLOWED)]
    assert found == ["ev3bike.sim", "numpy"]


def test_the_checks_resolve_relative_imports(tmp_path):
    """``from .x import _y`` is another module's private name, and ``from ..sim import World`` in a
    brick folder is the simulator: the relative forms are read as the absolute ones they stand for."""
    pkg = tmp_path / "ev3bike" / "onboard"
    pkg.mkdir(parents=True)
    (pkg / "m.py").write_text("from .schema import _PLANS, number\nfrom ..sim import World\nfrom . import log\n")
    found = list(_imports(str(pkg / "m.py"), "ev3bike.onboard.m"))
    assert found == [("ev3bike.onboard.schema", ("_PLANS", "number"), 1), ("ev3bike.sim", ("World",), 2),
                     ("ev3bike.onboard.log", (), 3)]
    (pkg / "__init__.py").write_text("from .laws import LAWS\n")
    assert list(_imports(str(pkg / "__init__.py"), "ev3bike.onboard")) == [("ev3bike.onboard.laws", ("LAWS",), 1)]


def test_no_two_classes_of_the_package_share_a_name():
    """A class name says which class it is across the package (two ``RideLog`` once, the lab's and the
    replay's, two ``Schedule``, the design's and the loader's): a reader of ``Schedule`` knows which."""
    where = {}
    for module, path in _modules():
        with open(path) as f:
            tree = ast.parse(f.read(), path)
        for node in tree.body:
            if isinstance(node, ast.ClassDef):
                where.setdefault(node.name, []).append(module)
    shared = dict((name, modules) for name, modules in where.items() if len(modules) > 1)
    assert not shared, shared
