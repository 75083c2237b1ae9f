"""``gains/robust.yaml``: the session-8 design that stands the 0.04-s delay (docs/design.md, "Session 8").

Written by ``benchmarks/design_box.py`` (the command in its header: SLSQP on the current-estimate law's own
numbers at every scheduled speed, each from the committed ``benchmarks/results/design-box-starts.txt``, with the
goals' loops, the sign share, the lean, the 42-ms transient and the 42-ms duty RMS bounded). A full
regeneration is minutes of CPU; here: the brick loads it as the ``lqr_current`` law it is, its loops are what
docs/design.md says at every entry and half-way (the brick's interpolation), and (slow) its riding-speed entry
is what its command computes there.
"""
import os
import shlex

import numpy as np
import pytest

from ev3bike.onboard.gains import load_gains
from ev3bike.physics import load_params

from benchmark_modules import load

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
ROBUST = os.path.join(REPO, "gains", "robust.yaml")
design_box = load("design_box")


def _command():
    for line in open(ROBUST):
        if line.startswith("# Regenerate with:"):
            return shlex.split(line.split(":", 1)[1].strip())
    raise AssertionError("gains/robust.yaml has no 'Regenerate with' line")


def test_the_brick_loads_it_as_the_current_estimate_law():
    g = load_gains(ROBUST)
    assert g.controller["kind"] == "lqr_current"
    assert [e.speed_mps for e in g.schedule] == [0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.531, 0.6, 0.65]
    argv = _command()
    assert argv[:2] == ["python", "benchmarks/design_box.py"]
    assert "benchmarks/results/design-box-starts.txt" in argv and argv[argv.index("--out") + 1] == "gains/robust.yaml"


def test_its_goal_loops_are_stable_at_every_entry_and_half_way():
    """The delay, the weak motor and the brick's latencies on the true plant with the brick's interpolated law:
    every largest |eig| below 1 (the tuned bound is 0.985-0.997 on the loops it was given; docs/design.md)."""
    p = load_params("lego")
    loops = [(1.0, 0.042), (1.0, 0.032), (0.4, 0.002), (1.5, 0.002), (1.0, 0.0), (1.0, 0.009)]
    rows = design_box.schedule_loops(p, ROBUST, loops)
    assert len(rows) == 17
    worst = max(max(r) for _, _, r in rows)
    assert worst < 1.0, worst
    # without the hidden delay's bound the default's law is unstable at 42 ms at every speed
    default = design_box.schedule_loops(p, os.path.join(REPO, "gains", "default.yaml"), [(1.0, 0.042)])
    assert min(r[0] for _, _, r in default) > 1.0


@pytest.mark.slow
def test_its_riding_speed_entry_is_what_its_command_computes_there():
    """The first step of its command (0.531 m/s, from the committed start, no neighbour yet) redone with the
    command's own options and compared with the file's entry (to 1e-6: the last digits move with the BLAS kernel)."""
    import argparse
    argv = _command()[2:]

    def opt(name):
        return argv[argv.index(name) + 1]
    starts = design_box.read_thetas(os.path.join(REPO, opt("--thetas")))
    args = argparse.Namespace(
        free=opt("--free"), method=opt("--method"), design_latency_ms=[float(opt("--design-latency-ms"))],
        loops=design_box._loops(opt("--loops")), sign_max=float(opt("--sign-max")), lean_cap=1.2,
        evals=int(opt("--evals")), rounds=int(opt("--rounds")), theta=None,
        transient=design_box._transient(opt("--transient")),
        duty_rms_at=design_box._transient(opt("--duty-rms-at"), "--duty-rms-at"))
    p = load_params("lego")
    base = design_box.settings_for("current", p, opt("--weights"))
    d, _ = design_box.tune_at(args, p, base, 0.531, start=starts[0.531])
    entry = [e for e in load_gains(ROBUST).schedule if e.speed_mps == 0.531][0]
    np.testing.assert_allclose(entry.K, d.K[0], rtol=1e-6)
    np.testing.assert_allclose(entry.M, d.M, rtol=1e-6)
    np.testing.assert_allclose(entry.L, d.L, rtol=1e-6)
