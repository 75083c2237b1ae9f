"""Inertia of solids, checked against a brute-force sum over point masses (an independent oracle)."""
import numpy as np
import pytest

from ev3bike.physics import inertia


def point_cloud_inertia(points, mass, about=(0.0, 0.0, 0.0)):
    """``I = sum m_i (|r_i|^2 E - r_i r_i^T)`` over equal point masses, about a point."""
    r = points - np.asarray(about)
    m = mass / len(points)
    return m * (np.sum(r * r) * np.eye(3) - r.T @ r)


def grid(n, lows, highs):
    axes = [lo + (np.arange(n) + 0.5) * (hi - lo) / n for lo, hi in zip(lows, highs)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def test_box_matches_point_masses():
    pts = grid(40, (-0.1, -0.04, -0.02), (0.1, 0.04, 0.02))
    np.testing.assert_allclose(inertia.box(2.0, 0.2, 0.08, 0.04), point_cloud_inertia(pts, 2.0), rtol=2e-3, atol=1e-9)


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_cylinders_match_point_masses(axis):
    pts = grid(60, (-0.05, -0.05, -0.05), (0.05, 0.05, 0.05))
    k = inertia.axis_index(axis)
    radial = np.delete(pts, k, axis=1)
    rho = np.hypot(radial[:, 0], radial[:, 1])
    length = 0.06
    solid = pts[(rho <= 0.04) & (np.abs(pts[:, k]) <= length / 2)]
    np.testing.assert_allclose(inertia.solid_cylinder(1.0, length, 0.08, axis), point_cloud_inertia(solid, 1.0), rtol=1e-2, atol=1e-8)
    tube = pts[(rho <= 0.04) & (rho >= 0.025) & (np.abs(pts[:, k]) <= length / 2)]
    np.testing.assert_allclose(inertia.hollow_cylinder(1.0, length, 0.04, 0.025, axis), point_cloud_inertia(tube, 1.0), rtol=2e-2, atol=1e-8)


def test_parallel_axis_matches_point_masses():
    pts = grid(20, (-0.1, -0.04, -0.02), (0.1, 0.04, 0.02))
    offset = np.array([0.3, 0.0, -0.2])
    about_origin = point_cloud_inertia(pts + offset, 2.0)
    np.testing.assert_allclose(inertia.parallel_axis(point_cloud_inertia(pts, 2.0), 2.0, offset), about_origin, rtol=1e-12, atol=1e-12)


def test_rotation_keeps_the_invariants():
    I = inertia.box(1.0, 0.3, 0.2, 0.1)
    R = inertia.rotation_about_y(np.radians(30))
    J = inertia.rotate(I, R)
    assert np.trace(J) == pytest.approx(np.trace(I), rel=1e-14)
    np.testing.assert_allclose(np.linalg.eigvalsh(J), np.linalg.eigvalsh(I), rtol=1e-13)
    assert J[0, 2] != 0 and J[0, 1] == 0


def test_axis_distances_are_per_axis_steiner():
    np.testing.assert_allclose(inertia.axis_distances(2.0, (0.1, 0.2, 0.3)), np.diag([0.02, 0.08, 0.18]))


def test_positive_definite_check():
    assert inertia.is_positive_definite(np.diag([1.0, 2.0, 3.0]))
    assert not inertia.is_positive_definite(np.diag([1.0, -2.0, 3.0]))
    assert not inertia.is_positive_definite(np.array([[1.0, 2.0, 0], [2.0, 1.0, 0], [0, 0, 1.0]]))
