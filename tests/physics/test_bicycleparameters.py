"""Bicycles measured with BicycleParameters load as they are written (the Meijaard 2007 parameterisation).

The oracle is the ``bicycleparameters`` package itself (PyPI): its own writer makes the
YAML file, its shipped ``BenchmarkBenchmark.txt`` is the text form, and its
``benchmark_par_to_canonical`` gives the matrices M, C1, K0, K2 ours must match to 1e-12.
"""
import glob
import math
import os

import numpy as np
import pytest

bp = pytest.importorskip("bicycleparameters")
from bicycleparameters.bicycle import benchmark_par_to_canonical  # noqa: E402

from ev3bike.cli import main  # noqa: E402
from ev3bike.physics import load_params, whipple_matrices  # noqa: E402

DATA = os.path.join(os.path.dirname(bp.__file__), "app-data", "bicycles")


def _text_values(path):
    out = {}
    for line in open(path):
        if "=" in line:
            k, v = line.split("=")
            out[k.strip()] = float(v.split("+/-")[0])
    return out


def _assert_matrices(params, values):
    ours = whipple_matrices(params)
    theirs = benchmark_par_to_canonical(dict(values))
    for name, m in zip(("M", "C1", "K0", "K2"), theirs):
        np.testing.assert_allclose(getattr(ours, name), np.asarray(m, dtype=float), rtol=0, atol=1e-12,
                                   err_msg=name)


def test_the_benchmark_text_file_bicycleparameters_ships():
    path = os.path.join(DATA, "Benchmark", "Parameters", "BenchmarkBenchmark.txt")
    p = load_params(path)
    _assert_matrices(p, _text_values(path))
    # and it is the benchmark bicycle of Meijaard et al. (2007), as our own file gives it, to the
    # rounding of that file (I_Hxx 0.0589 for Table 1's 0.05892, I_Hxz -0.0076 for -0.00756, ...)
    ref = whipple_matrices(load_params("benchmark"))
    np.testing.assert_allclose(whipple_matrices(p).M, ref.M, rtol=1e-3)


def test_a_yaml_file_written_by_bicycleparameters(tmp_path):
    from bicycleparameters.parameter_sets import Meijaard2007ParameterSet
    path = os.path.join(DATA, "Benchmark", "Parameters", "BenchmarkBenchmark.txt")
    values = dict(_text_values(path), v=5.0)        # its writer asks for a speed too (we ignore it)
    out = str(tmp_path / "benchmark.yml")
    Meijaard2007ParameterSet(values, True).to_yaml(out)
    p = load_params(out)
    _assert_matrices(p, values)
    assert p.steer_axis_tilt == pytest.approx(math.pi / 10, abs=1e-15)


@pytest.mark.parametrize("bike", ["Browser", "Crescendo", "Fisher", "Pista"])
def test_measured_bicycles_match_bicycleparameters(bike):
    found = glob.glob(os.path.join(DATA, bike, "Parameters", "%sBenchmark.txt" % bike))
    if not found:
        pytest.skip("%s not shipped with this bicycleparameters" % bike)
    _assert_matrices(load_params(found[0]), _text_values(found[0]))


def test_wherever_a_command_takes_a_bike(tmp_path, capsys):
    path = os.path.join(DATA, "Benchmark", "Parameters", "BenchmarkBenchmark.txt")
    assert main(["model", path, "--speed", "5"]) == 0
    assert "eigenvalues" in capsys.readouterr().out
    bad = tmp_path / "Bad.txt"
    bad.write_text("w = 1.02\nlam = pi/10\n")
    assert main(["model", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "line 2" in err
