"""The LEGO bike, against Octave's run of the thesis's own script (tests/data/thesis/appendix-a.m, corrected)."""
import numpy as np
import pytest

from ev3bike.physics import load_params, state_space, whipple_matrices
from ev3bike.physics.whipple import lateral_matrices

REL = 1e-9
QUANTITIES = ["m_t", "x_t", "z_t", "m_f", "x_f", "z_f", "T_xx", "T_xz", "T_zz", "F_xx", "F_xz", "F_zz",
              "F_ll", "F_lx", "F_lz", "u", "nu"]


@pytest.fixture(scope="module")
def lego():
    return load_params("lego")


def assert_rel(got, want, rel=REL):
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    scale = np.max(np.abs(want))
    assert np.max(np.abs(got - want)) <= rel * scale, (got, want)


@pytest.mark.parametrize("name", QUANTITIES)
def test_body_and_assembly_quantities(lego, thesis_reference, name):
    # reference-corrected*.json: T_xx ... F_lz, nu, u as printed by appendix-a.m
    assert_rel(whipple_matrices(lego).quantities[name], thesis_reference[name])


def test_gyrostatic_terms(lego, thesis_reference):
    q, V = whipple_matrices(lego).quantities, thesis_reference["V"]
    assert_rel(q["S_F"] * V, thesis_reference["H_f"])   # H_f = D_yy / R_fw * V
    assert_rel(q["S_T"] * V, thesis_reference["H_t"])


def test_thesis_M_C_K(lego, thesis_reference):
    W = whipple_matrices(lego)
    C, K = lateral_matrices(W, thesis_reference["V"], lego.gravity)
    M = W.M.copy()
    M[1, 1] += lego.motor.inertia            # Appendix A: M22 = ... + J
    assert_rel(M, thesis_reference["M"])
    assert_rel(C, thesis_reference["C"])
    assert_rel(K, thesis_reference["K"])


@pytest.mark.parametrize("name", ["A", "B", "G"])
def test_state_space(lego, thesis_reference, name):
    ss = state_space(lego, thesis_reference["V"])
    assert_rel(getattr(ss, name), thesis_reference[name])


def test_open_loop_eigenvalues(lego, thesis_reference):
    got = sorted(state_space(lego, thesis_reference["V"]).eigenvalues, key=lambda z: z.real)
    want = sorted((complex(re, im) for re, im in thesis_reference["open_loop_eig"]), key=lambda z: z.real)
    assert_rel(np.real(got), np.real(want))
    assert np.allclose(np.imag(got), 0) and np.allclose(np.imag(want), 0)


def test_two_unstable_poles_at_the_design_speed(lego):
    # the thesis script's output: about +9.0 and +3.0 1/s at 0.531 m/s
    eig = np.sort(state_space(lego, 0.531).eigenvalues.real)
    assert eig[-1] == pytest.approx(9.02, abs=0.01) and eig[-2] == pytest.approx(2.97, abs=0.01)


def test_output_matrix_has_the_gyro_gain(lego):
    np.testing.assert_array_equal(state_space(lego, 0.5).C, [[0, 1, 0, 0], [0, 0, 0.985, 0]])


def test_blocks_compose_as_the_script(lego):
    # Appendix A, rear wheel: A_xx = 1/12*m_rw*(3*(R_rw^2+0.026^2)+s^2), A_yy = 1/2*m_rw*(R_rw^2+0.026^2)
    m, R, r, s = 0.0346, 0.041, 0.026, 0.015
    I = lego.bodies["rear_wheel"].inertia
    assert I[0, 0] == pytest.approx(m * (3 * (R ** 2 + r ** 2) + s ** 2) / 12, rel=1e-14)
    assert I[1, 1] == pytest.approx(m * (R ** 2 + r ** 2) / 2, rel=1e-14)
    # Appendix A, rear frame: IxxF = 1/12*m1*(d1^2+h1^2)+m1*r1^2, then TF = R*diag*R' with R 30 deg about y
    m1, l1, d1, h1, r1, r1z = 0.3924, 0.206, 0.087, 0.048, 0.02, 0.015
    m2, l2, d2, h2, r2, r2x = 0.2930, 0.110, 0.087, 0.052, 0.02, 0.017
    F = np.diag([(d1 ** 2 + h1 ** 2) / 12 * m1 + m1 * r1 ** 2, (l1 ** 2 + h1 ** 2) / 12 * m1 + m1 * r1 ** 2,
                 (l1 ** 2 + d1 ** 2) / 12 * m1 + m1 * r1z ** 2])
    G = np.diag([(d2 ** 2 + h2 ** 2) / 12 * m2 + m2 * r2x ** 2, (l2 ** 2 + h2 ** 2) / 12 * m2 + m2 * r2 ** 2,
                 (l2 ** 2 + d2 ** 2) / 12 * m2 + m2 * r2 ** 2])
    c, s30 = np.cos(np.radians(30)), np.sin(np.radians(30))
    Rot = np.array([[c, 0, s30], [0, 1, 0], [-s30, 0, c]])
    np.testing.assert_allclose(lego.bodies["rear_frame"].inertia, Rot @ (F + G) @ Rot.T, rtol=1e-13, atol=1e-18)
