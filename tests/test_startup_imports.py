"""The ``ev3bike`` command imports what the chosen command needs, not every area's numerics.

Every command registers every area's subcommands, which imports each area's package: on
2026-12-21 ``ev3bike.lab``'s eager ``__init__`` made ``ev3bike --help`` and ``ev3bike watch
--help`` import 951 modules, scipy among them (~6 s wall at load 4, 2.4-2.9 s CPU), and
``ev3bike.physics`` and ``ev3bike.view`` brought numpy. The packages now name their API through
:mod:`ev3bike.lazy` (113 modules); these tests hold the command to it in a real process and check
that every public name is still importable as it was.
"""
import json
import os
import subprocess
import sys
import textwrap

import pytest

import ev3bike.design
import ev3bike.lab
import ev3bike.physics
import ev3bike.view

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: 951 with the lab's eager __init__, 259 without it, 113 without numpy (2026-12-21)
MAX_MODULES = 200

#: run the ev3bike command as ``python -m ev3bike.cli ARGV`` does, then write the modules it imported
_RUN_CLI = textwrap.dedent("""
    import json, runpy, sys
    out, sys.argv = sys.argv[1], ["ev3bike"] + sys.argv[2:]
    try:
        runpy.run_module("ev3bike.cli", run_name="__main__")
    except SystemExit as done:
        status = done.code
    with open(out, "w") as f:
        json.dump({"status": status, "modules": sorted(sys.modules)}, f)
""")


def _modules_of(argv, tmp_path):
    out = tmp_path / "modules.json"
    run = subprocess.run([sys.executable, "-c", _RUN_CLI, str(out)] + argv, capture_output=True, text=True,
                         cwd=REPO, timeout=120)
    assert run.returncode == 0, run.stderr
    assert "usage: ev3bike" in run.stdout
    done = json.loads(out.read_text())
    assert done["status"] == 0
    return done["modules"]


@pytest.mark.parametrize("argv", [["--help"], ["watch", "--help"], ["fetch", "--help"], ["lab", "--help"],
                                  ["design", "--help"]], ids=" ".join)
def test_a_command_s_help_imports_no_numerics_and_few_modules(argv, tmp_path):
    modules = _modules_of(argv, tmp_path)
    heavy = [m for m in ("numpy", "scipy", "matplotlib", "control") if m in modules]
    assert not heavy, "ev3bike %s imported %s" % (" ".join(argv), ", ".join(heavy))
    assert len(modules) < MAX_MODULES, "ev3bike %s imported %d modules" % (" ".join(argv), len(modules))
    # the subcommands are all there: the lab's and the design's registered without their numerics
    assert "ev3bike.lab.cli" in modules and "ev3bike.design.cli" in modules


@pytest.mark.parametrize("package", [ev3bike.lab, ev3bike.design, ev3bike.physics, ev3bike.view],
                         ids=lambda p: p.__name__)
def test_every_public_name_is_importable_and_is_what_its_module_defines(package):
    assert package.__all__
    for name in package.__all__:
        value = getattr(package, name)
        assert not isinstance(value, type(sys)), "%s.%s is a module" % (package.__name__, name)
        assert name in dir(package)
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        getattr(package, "no_such_name")


def test_a_name_spelt_like_its_module_stays_the_name_after_the_module_is_imported(tmp_path):
    # The import system binds a submodule on its package as it loads it: ev3bike.lab.cli imports
    # ev3bike.lab.compare (the module) before anything asks the package for compare (the function).
    check = textwrap.dedent("""
        import sys, types
        import ev3bike.lab.compare, ev3bike.design.lqr
        from ev3bike.lab import compare
        from ev3bike.design import lqr
        from ev3bike.physics import meijaard     # a module imported through the package, as params.py does
        from ev3bike.lab import predict          # a module that is no public name: still the module
        assert compare is sys.modules["ev3bike.lab.compare"].compare, compare
        assert lqr is sys.modules["ev3bike.design.lqr"].lqr, lqr
        assert isinstance(predict, types.ModuleType), predict
        assert isinstance(meijaard, types.ModuleType), meijaard
        print("ok")
    """)
    run = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True, cwd=REPO, timeout=120)
    assert run.returncode == 0 and run.stdout.strip() == "ok", run.stderr


def test_a_name_is_imported_only_when_first_used(tmp_path):
    # a package of its own, so that nothing else in the process has imported its module
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "__init__.py").write_text(
        "from ev3bike.lazy import lazy_exports\n"
        "__all__ = lazy_exports(__name__, {'thing': '.thing', 'dumps': 'json'})\n")
    (tmp_path / "pkg" / "thing.py").write_text("def thing():\n    return 42\n")
    check = textwrap.dedent("""
        import sys
        import pkg
        assert "pkg.thing" not in sys.modules
        assert sorted(pkg.__all__) == ["dumps", "thing"]
        from pkg import thing, dumps
        assert "pkg.thing" in sys.modules and thing() == 42 and dumps([1]) == "[1]"
        assert pkg.__dict__["thing"] is thing    # cached: the next look-up is a plain attribute's
        print("ok")
    """)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), REPO]))
    run = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True, cwd=tmp_path, env=env,
                         timeout=60)
    assert run.returncode == 0 and run.stdout.strip() == "ok", run.stderr
