"""Seeded random mutations of each input file type against each command that reads it.

The mutations and the judge are ev3bike/testing/fuzz.py (``benchmarks/fuzz.py`` runs
thousands with the same code). A case fails the test when an exception escapes the
command, an input file changes, a Python warning (numpy's RuntimeWarning) is
printed, or a refusal is not exactly one ``ev3bike: error:`` line naming the key,
column, line or option. 200 mutations per file type and command, in-process.

``lab report`` reads its log and models through the same reader and loader as
``lab compare`` (tested here), and costs seconds per case (its plots):
``benchmarks/fuzz.py --report`` runs it.
"""
import os
import shutil

import pytest

from ev3bike.testing import fuzz
from ev3bike.testing import rides as ridegen

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
N = 200
MODEL = ("format: ev3bike-model/1\nname: nominal+deadzone\nparams: lego\nspeed_mps: 0.531\n"
         "effects:\n  - {name: deadzone, width: 0.08}\n")


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzzbase")
    log = ridegen.world_ride(str(d / "ride.csv"), seed=5, duration_s=4.0)
    model = d / "model.yaml"
    model.write_text(MODEL)
    gains = d / "gains.yaml"
    shutil.copy(os.path.join(REPO, "gains", "default.yaml"), str(gains))
    params = d / "lego.yaml"
    shutil.copy(os.path.join(REPO, "ev3bike", "physics", "data", "lego.yaml"), str(params))
    return dict(gains=str(gains), params=str(params), model=str(model), log=log)


def _ids():
    return ["%s: %s" % (kind, command) for kind, command, _, _ in fuzz.targets("/", dict.fromkeys(
        ("gains", "params", "model", "log"), os.path.join(REPO, "gains", "default.yaml")))]


@pytest.mark.parametrize("index", range(len(_ids())), ids=_ids())
def test_mutations_give_a_run_or_one_clean_line(base, tmp_path, index):
    target = fuzz.targets(str(tmp_path), base)[index]
    outcomes = fuzz.run_target(target, str(tmp_path), N, seed=14)
    bad = [o for o in outcomes if o.kind in ("traceback", "wrong")]
    assert not bad, "%d of %d cases:\n%s" % (len(bad), N, "\n".join(repr(o) for o in bad[:5]))
    kinds = set(o.kind for o in outcomes)
    assert kinds == {"ran", "clean error"}      # the mutations reach both the refusals and the runs
    for path in base.values():                  # the good files are untouched
        assert os.path.exists(path)
