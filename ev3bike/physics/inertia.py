"""Inertia tensors of primitive solids, rotations and Huygens–Steiner.

Pure functions on 3x3 numpy arrays, SI units (kg, m, kg m^2). Axes follow the
Meijaard et al. (2007) body frame: x forward, y to the right, z down. These are
the formulas of thesis section 2.5 ("Inertia Matrices") and Appendix A.
"""
import numpy as np

_AXES = {"x": 0, "y": 1, "z": 2}


def axis_index(axis):
    """0, 1, 2 for ``"x"``, ``"y"``, ``"z"``."""
    try:
        return _AXES[axis]
    except KeyError:
        raise ValueError("axis must be one of x, y, z, not %r" % (axis,))


def box(mass, size_x, size_y, size_z):
    """Solid cuboid about its centre: ``I_xx = m (b^2 + c^2) / 12`` and cyclic.

    ``size_*`` are the full edge lengths along each axis (thesis blocks F, G, D).
    """
    a2, b2, c2 = size_x ** 2, size_y ** 2, size_z ** 2
    return mass / 12.0 * np.diag([b2 + c2, a2 + c2, a2 + b2])


def _cylinder(axial, transverse, axis):
    diag = [transverse, transverse, transverse]
    diag[axis_index(axis)] = axial
    return np.diag(diag)


def solid_cylinder(mass, length, diameter, axis):
    """Solid cylinder about its centre, symmetry axis along ``axis``.

    ``I_axial = m r^2 / 2``, ``I_transverse = m (3 r^2 + l^2) / 12`` with r = d/2.
    Appendix A prints ``3*d/2`` and ``m*d/4`` for these (blocks A, B, C, E); the
    corrected variant, used here, has ``3*(d/2)^2`` and ``m*(d/2)^2/2``
    (see ``docs/thesis-variants.md``).
    """
    r2 = (diameter / 2.0) ** 2
    return _cylinder(mass * r2 / 2.0, mass * (3.0 * r2 + length ** 2) / 12.0, axis)


def hollow_cylinder(mass, length, outer_radius, inner_radius, axis):
    """Thick-walled tube about its centre (a LEGO wheel with its tyre).

    ``I_axial = m (R^2 + r^2) / 2``, ``I_transverse = m (3 (R^2 + r^2) + l^2) / 12``
    (Appendix A: ``A_yy = 1/2*m_rw*(R_rw^2+0.026^2)``, ``A_xx = 1/12*m_rw*(3*(R_rw^2+0.026^2)+s^2)``).
    """
    rr = outer_radius ** 2 + inner_radius ** 2
    return _cylinder(mass * rr / 2.0, mass * (3.0 * rr + length ** 2) / 12.0, axis)


def rotation_about_y(angle):
    """Rotation matrix about y by ``angle`` (rad): Appendix A's ``R`` for the 30 deg tilt.

    ``R = [[cos, 0, sin], [0, 1, 0], [-sin, 0, cos]]``.
    """
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rotate(inertia, rotation):
    """Express a tensor given in a rotated frame in the parent frame: ``R I R^T``."""
    return rotation @ inertia @ rotation.T


def parallel_axis(inertia, mass, offset):
    """Huygens–Steiner: tensor about a point at ``-offset`` from the centre of mass.

    ``I_P = I_G + m (|d|^2 E - d d^T)`` with d the vector from P to the centre of
    mass. Products of inertia follow the tensor convention (``I_xz = -sum m x z``).
    """
    d = np.asarray(offset, dtype=float)
    return inertia + mass * (d @ d * np.eye(3) - np.outer(d, d))


def axis_distances(mass, distances):
    """The thesis's per-axis Huygens–Steiner term ``diag(m r_x^2, m r_y^2, m r_z^2)``.

    Appendix A moves each block's inertia to its body's axes one axis at a time
    (``IxxF = ... + m1*r1^2``, ``IzzF = ... + m1*r1z^2``): ``r_x`` is the distance
    between the block's own x axis and the parallel body x axis, and so on. The
    three distances need not come from one offset vector, so this is not
    :func:`parallel_axis`; it adds no products of inertia.
    """
    return mass * np.diag(np.asarray(distances, dtype=float) ** 2)


def is_positive_definite(inertia):
    """True when the symmetric tensor has only positive eigenvalues."""
    sym = np.allclose(inertia, inertia.T, rtol=0, atol=1e-15 * max(1.0, np.abs(inertia).max()))
    return bool(sym and np.all(np.linalg.eigvalsh(inertia) > 0))
