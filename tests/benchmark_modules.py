"""The benchmark scripts the tests check (``benchmarks/NAME.py``), loaded by path.

Not from ``sys.path``: ``benchmarks/`` holds a ``control.py`` that would hide python-control
from every other test. Each script is loaded once, as ``ev3bike_benchmark_NAME``.
"""
import importlib.util
import os
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def load(name):
    """The module of ``benchmarks/<name>.py``."""
    key = "ev3bike_benchmark_" + name
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(key, os.path.join(REPO, "benchmarks", name + ".py"))
        module = importlib.util.module_from_spec(spec)
        sys.modules[key] = module
        spec.loader.exec_module(module)
    return sys.modules[key]
