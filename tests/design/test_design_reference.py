"""The design against the thesis script's output (Octave, ``tests/data/thesis/reference-corrected*.json``).

Reference for every number here: GNU Octave running the repaired Appendix A
script ``tests/data/thesis/appendix-a.m`` (variant ``corrected``) at V = 0.531, 0.3,
0.4 and 0.6 m/s; keys ``K_lqr``, ``K_lqrd``, ``L_kalman_dt_delayed``,
``P_kalman_dt``, ``L_kalman_ct``, ``P_kalman_ct``, ``Ad``, ``Bd``,
``closed_loop_eig_lqrd``. Tolerance 1e-6 relative.
"""
import numpy as np
import pytest

from design_reference import (QUANTITIES, REFERENCE_FILES, RefStateSpace, load_reference, ours, rel_err,
                              theirs, thesis_settings)
from ev3bike.design.kalman import kalman_delayed, lqe
from ev3bike.design.lqr import lqr, lqrd
from ev3bike.design.schedule import DesignSettings, design_at
from ev3bike.physics import load_params, state_space

SPEEDS = sorted(REFERENCE_FILES)
TOL = 1e-6


@pytest.fixture(scope="module")
def lego():
    return load_params("lego")


@pytest.mark.parametrize("speed", SPEEDS)
def test_functions_on_reference_matrices(speed):
    """lqr / lqrd / lqe / kalman_delayed on the reference file's own A, B, G."""
    ref = load_reference(speed)
    s = RefStateSpace(ref)
    Q, R = np.diag([10.0, 5.0, 10.0, 1.0]), np.array([[1.0]])
    K_lqr, _, E = lqr(s.A, s.B, Q, R)
    assert rel_err(K_lqr, ref["K_lqr"]) < TOL
    # closed_loop_eig_lqr: the continuous loop has the fast pole near -229 1/s
    ref_E = sorted(complex(a, b).real for a, b in ref["closed_loop_eig_lqr"])
    assert rel_err(sorted(E.real), ref_E) < TOL
    K, _, _ = lqrd(s.A, s.B, Q, R, 0.01)
    assert rel_err(K, ref["K_lqrd"]) < TOL
    Ad, Bd, Gd, L, P = kalman_delayed(s.A, s.B, s.G, s.C, ref["Qn"], ref["Rn"], 0.01)
    assert rel_err(Ad, ref["Ad"]) < TOL
    assert rel_err(np.hstack([Bd, Gd]), ref["Bd"]) < TOL
    assert rel_err(L, ref["L_kalman_dt_delayed"]) < TOL
    assert rel_err(P, ref["P_kalman_dt"]) < TOL
    L_ct, P_ct, _ = lqe(s.A, s.G, s.C, ref["Qn"], ref["Rn"])
    assert rel_err(L_ct, ref["L_kalman_ct"]) < TOL
    assert rel_err(P_ct, ref["P_kalman_ct"]) < TOL


@pytest.mark.parametrize("speed", SPEEDS)
@pytest.mark.parametrize("name,key", QUANTITIES)
def test_end_to_end_from_lego_parameters(lego, speed, name, key):
    """design_at(state_space(load_params("lego"), V)) with the parameters' own weights."""
    ref = load_reference(speed)
    design = design_at(state_space(lego, speed), DesignSettings.from_params(lego, thesis=True), speed)
    assert rel_err(ours(design, name), theirs(ref, key)) < TOL


def test_lego_weights_are_the_thesis_weights(lego):
    """The built-in parameters carry Appendix A's Ts, Q, R, Qn, Rn (reference file's Qn, Rn)."""
    ref = load_reference(0.531)
    mine = DesignSettings.from_params(lego, thesis=True)
    want = thesis_settings(ref)
    assert mine.sample_time_s == want.sample_time_s
    for key in ("Q", "R", "Qn", "Rn"):
        assert rel_err(getattr(mine, key), getattr(want, key)) < 1e-12, key


def test_the_continuous_kalman_reference_is_the_less_accurate_one():
    """Why L_ct / P_ct agree to ~7e-8 only: Octave's P_kalman_ct leaves a larger Riccati residual.

    Residual of A P + P A' - P C' Rn^-1 C P + G Qn G' = 0, relative to G Qn G'.
    """
    ref = load_reference(0.531)
    s = RefStateSpace(ref)
    Qn, Rn = np.array(ref["Qn"]), np.array(ref["Rn"])

    def residual(P):
        X = s.A @ P + P @ s.A.T - P @ s.C.T @ np.linalg.solve(Rn, s.C @ P) + s.G @ Qn @ s.G.T
        return np.max(np.abs(X)) / np.max(np.abs(s.G @ Qn @ s.G.T))

    _, P, _ = lqe(s.A, s.G, s.C, Qn, Rn)
    assert residual(P) < 1e-10
    assert residual(np.array(ref["P_kalman_ct"])) > 10 * residual(P)
