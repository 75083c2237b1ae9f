"""Cross-check against the thesis's own script run live in GNU Octave, at speeds the stored
reference files do not cover (``tests/data/thesis/appendix-a.m corrected V``).

Skipped when Octave with its control package is not installed (``.ci/run`` installs them).
"""
import json
import shutil
import subprocess

import numpy as np
import pytest

from ev3bike.design.schedule import DesignSettings, design_at
from ev3bike.physics import load_params, state_space

from thesis_reference import SCRIPT
pytestmark = [
    pytest.mark.skipif(shutil.which("octave") is None, reason="GNU Octave is not installed (apt-get install octave octave-control)"),
]


@pytest.fixture(scope="module", params=[0.35, 0.45])
def octave(request, tmp_path_factory):
    run = subprocess.run(["octave", "--no-gui", "-q", SCRIPT, "corrected", repr(request.param)],
                         cwd=str(tmp_path_factory.mktemp("octave")), capture_output=True, text=True, timeout=300)
    if "control" in run.stderr and "package" in run.stderr and not run.stdout.strip():
        pytest.skip("Octave's control package is missing: %s" % run.stderr.strip().splitlines()[0])
    return json.loads(run.stdout)


def rel_err(got, want):
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    return np.max(np.abs(got - want)) / np.max(np.abs(want))


def test_model_and_gains_match_octave(octave):
    p = load_params("lego")
    ss = state_space(p, octave["V"])
    for name in ("A", "B", "G"):
        assert rel_err(getattr(ss, name), octave[name]) < 1e-9, name
    d = design_at(ss, DesignSettings.from_params(p, thesis=True), octave["V"])
    assert rel_err(d.K, octave["K_lqrd"]) < 1e-6
    assert rel_err(d.K_lqr, octave["K_lqr"]) < 1e-6
    assert rel_err(d.L, octave["L_kalman_dt_delayed"]) < 1e-6
    assert rel_err(d.P, octave["P_kalman_dt"]) < 1e-6
    assert rel_err(d.Ad, octave["Ad"]) < 1e-6
    assert rel_err(np.hstack([d.Bd, d.Gd]), octave["Bd"]) < 1e-6
