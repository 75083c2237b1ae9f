"""The benchmark scripts reach the tests by path only (``benchmark_modules.load``), never by name.

``benchmarks/`` holds a ``control.py``: with ``benchmarks/`` on ``sys.path``, ``import control`` is the
benchmark or python-control depending on which a test imported first in that process (CI's one failure,
mended in 09dea8a). ``conftest.py`` fails any test that leaves a benchmark importable by name
(:func:`benchmark_modules.strays`); this file checks the sources beside it, and the check itself.
"""
import ast
import importlib.util
import os
import sys
import types

from benchmark_modules import BENCHMARKS, LOADED_AS, strays

TESTS = os.path.dirname(os.path.abspath(__file__))
SCRIPTS = sorted(name[:-3] for name in os.listdir(BENCHMARKS) if name.endswith(".py"))


def _found_elsewhere(name):
    """Whether ``import name`` finds a module outside ``benchmarks/`` (``control`` is python-control)."""
    spec = importlib.util.find_spec(name)
    return spec is not None and not os.path.abspath(spec.origin or "").startswith(BENCHMARKS + os.sep)


def imported_by_name(source, scripts):
    """The top-level names of ``scripts`` that ``source`` imports (``import x``, ``from x import y``)."""
    names = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names += [alias.name.split(".")[0] for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names.append(node.module.split(".")[0])
    return [name for name in names if name in scripts]


def test_no_test_module_imports_a_benchmark_by_name():
    bad = []
    for folder, _dirs, files in os.walk(TESTS):
        for file in files:
            if file.endswith(".py"):
                with open(os.path.join(folder, file)) as f:
                    names = imported_by_name(f.read(), SCRIPTS)
                bad += ["%s: import %s" % (os.path.relpath(os.path.join(folder, file), TESTS), name)
                        for name in names if not _found_elsewhere(name)]
    assert not bad, "benchmarks imported by name (use benchmark_modules.load): " + ", ".join(bad)


def test_the_collected_tests_left_no_benchmark_importable_by_name():
    """Every test module of this run has been imported (collected) by now, and the tests before this one
    have run: none left ``benchmarks/`` on ``sys.path`` or a benchmark in ``sys.modules`` by its name."""
    assert strays(sys.modules, sys.path) == []


def test_the_source_check_sees_a_benchmark_imported_by_name():
    source = "import os\nimport design_box\nfrom lab_worlds import main\nfrom . import ride\nimport control\n"
    assert imported_by_name(source, SCRIPTS) == ["design_box", "lab_worlds", "control"]
    assert not _found_elsewhere("design_box") and _found_elsewhere("control")


def test_the_process_check_sees_benchmarks_on_the_path_and_a_benchmark_by_name():
    """The two halves of 09dea8a's failure: ``sys.path.insert(0, benchmarks/)`` then ``import control``."""
    control = types.ModuleType("control")
    control.__file__ = os.path.join(BENCHMARKS, "control.py")
    by_path = types.ModuleType(LOADED_AS + "control")
    by_path.__file__ = control.__file__
    elsewhere = types.ModuleType("control")
    elsewhere.__file__ = os.path.join(os.sep, "site-packages", "control", "__init__.py")
    assert len(strays({}, ["", BENCHMARKS + os.sep])) == 1
    assert len(strays({"control": control, by_path.__name__: by_path}, [])) == 1
    assert strays({"control": elsewhere, by_path.__name__: by_path, "sys": sys}, [os.path.dirname(BENCHMARKS)]) == []
    assert strays({"control": control}, [], seen={"control"}) == []
