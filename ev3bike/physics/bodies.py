"""The four rigid bodies of the Whipple bicycle and the solids they are built from.

Meijaard et al. (2007) name them R (rear wheel), B (rear frame), H (front frame,
the fork and handlebar) and F (front wheel); the thesis calls them rw, rf, ff and
fw (section 2.5, Fig. 2.3). Positions are in the Meijaard frame: origin at the
rear-wheel contact point, x forward, z down (heights are negative).
"""
from dataclasses import field
from typing import Optional, Tuple

import numpy as np

from . import inertia as _inertia
from .records import Frozen, frozen

BODY_NAMES = ("rear_wheel", "rear_frame", "front_frame", "front_wheel")


@frozen
class Block(Frozen):
    """One primitive solid of the thesis's decomposition (Fig. 2.4, Appendix A).

    ``dims`` depends on ``shape``:
    ``box``: ``(size_x, size_y, size_z)``;
    ``cylinder``: ``(length, diameter)``; ``hollow_cylinder``: ``(length, outer_radius, inner_radius)``.
    ``axis`` is the cylinder's symmetry axis in the body's (tilted) block frame.
    ``axis_distances`` are the thesis's per-axis parallel-axis distances (m),
    ``counted_axes`` the axes whose moment this block adds to (Appendix A leaves
    one fork leg out of ``IzzBC``), ``draw_at`` the block centre for the 3D view
    (m, block frame relative to the body's centre of mass; not used for inertia).
    """

    name: str
    shape: str
    mass: float
    dims: Tuple[float, ...]
    axis: Optional[str] = None
    axis_distances: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    counted_axes: Tuple[str, ...] = ("x", "y", "z")
    draw_at: Optional[Tuple[float, float, float]] = None
    children: Tuple["Block", ...] = ()

    @property
    def total_mass(self):
        """Mass of the solid, or of its children for a group."""
        if self.shape == "group":
            return sum(child.total_mass for child in self.children)
        return self.mass

    def inertia(self):
        """Tensor about the body's axes in the block frame, as Appendix A composes it."""
        if self.shape == "box":
            own = _inertia.box(self.mass, *self.dims)
        elif self.shape == "cylinder":
            own = _inertia.solid_cylinder(self.mass, self.dims[0], self.dims[1], self.axis)
        elif self.shape == "hollow_cylinder":
            own = _inertia.hollow_cylinder(self.mass, self.dims[0], self.dims[1], self.dims[2], self.axis)
        elif self.shape == "group":
            own = sum((child.inertia() for child in self.children), np.zeros((3, 3)))
        else:
            raise ValueError("unknown shape %r" % (self.shape,))
        total = own + _inertia.axis_distances(self.total_mass, self.axis_distances)
        mask = np.zeros(3)
        for axis in self.counted_axes:
            mask[_inertia.axis_index(axis)] = 1.0
        return total * np.outer(mask, mask)


@frozen
class Body(Frozen):
    """A rigid body: mass, centre of mass (x, y, z) and inertia tensor about it.

    ``radius`` is set for the wheels. ``blocks`` and ``tilt`` record how the
    inertia was composed (empty when the file gave the tensor directly).
    """

    name: str
    mass: float
    com: Tuple[float, float, float]
    inertia: np.ndarray
    radius: Optional[float] = None
    blocks: Tuple[Block, ...] = ()
    tilt: float = 0.0
    source: dict = field(default_factory=dict, compare=False, repr=False)


def inertia_from_blocks(blocks, tilt):
    """Sum of the blocks' tensors in the block frame, rotated by ``tilt`` about y.

    Thesis section 2.5 / Appendix A: ``TF = R*diag(IxxF, IyyF, IzzF)*R'`` with
    ``R`` the 30 deg rotation about y, and ``Tretro = TF + TG``.
    """
    total = sum((block.inertia() for block in blocks), np.zeros((3, 3)))
    return _inertia.rotate(total, _inertia.rotation_about_y(tilt))
