"""The bike as drawn: meshes of its parts, built from a bike parameters file.

Every part belongs to one of the moving groups of the replay: ``rear_frame``,
``front_frame`` (turns about the steer axis), ``rear_wheel`` and
``front_wheel`` (spin about their hubs; the front one also steers), and
``kickstand`` (swings about its pivot on the rear frame). Vertices are in the
Meijaard frame of the upright, unsteered bike (x forward, y right, z down,
origin at the rear contact point, metres), so the renderer only has to apply
the logged motions.

Where the parameters come from the thesis's blocks (the ``lego`` set), each
block is drawn as the solid it stands for, at its ``draw_at`` centre, in its
body's block frame tilted by ``tilt`` about y (Appendix A: ``R`` = 30 deg about
y). Bodies without blocks (the benchmark bicycle, users' files) are drawn as
the uniform box with the same mass and inertia tensor, in its principal axes,
plus struts joining the hubs and the steer axis, so what is drawn still says
where the mass is.
"""
import math
from dataclasses import dataclass, field

import numpy as np

GROUPS = ("rear_frame", "front_frame", "rear_wheel", "front_wheel", "kickstand")

#: Colours (CSS hex) by group; blocks of one body cycle through the list.
PALETTE = {
    "rear_frame": ("#e4e2dc", "#8a8f96", "#c9ccd1"),   # EV3 brick light grey, motors darker
    "front_frame": ("#4b4f55", "#2f3237", "#6a6f76"),
    "rear_wheel": ("#26282b", "#b9bcc1"),                # tyre, rim/spokes
    "front_wheel": ("#26282b", "#b9bcc1"),
    "kickstand": ("#c2362b",),
}

_SEGMENTS = 20


@dataclass
class Part:
    """One drawn solid: its group, name, colour, vertices (n x 3) and faces (index lists)."""

    group: str
    name: str
    color: str
    vertices: np.ndarray
    faces: list

    def to_json(self):
        return {"g": self.group, "n": self.name, "c": self.color,
                "v": [round(float(x), 5) for x in self.vertices.ravel()],
                "f": self.faces}


@dataclass
class Scene:
    """All parts plus the axes the motions turn about (Meijaard frame, m)."""

    parts: list
    steer_point: tuple        # where the steer axis meets the ground (x = w + c)
    steer_axis: tuple         # unit vector along the steer axis, pointing down
    rear_hub: tuple
    front_hub: tuple
    kick_pivot: tuple
    size: float               # a length for the camera: the wheelbase plus a wheel
    name: str = ""
    notes: list = field(default_factory=list)

    def to_json(self):
        return {"parts": [p.to_json() for p in self.parts],
                "steerPoint": list(self.steer_point), "steerAxis": list(self.steer_axis),
                "rearHub": list(self.rear_hub), "frontHub": list(self.front_hub),
                "kickPivot": list(self.kick_pivot), "size": self.size, "name": self.name}

    def bounds(self, group=None):
        """(min xyz, max xyz) of the vertices, of one group or all."""
        pts = np.vstack([p.vertices for p in self.parts if group is None or p.group == group])
        return pts.min(axis=0), pts.max(axis=0)


# --- meshes in a local frame (centred at the origin) -----------------------

def box_mesh(size_x, size_y, size_z):
    """Eight corners and six outward-wound quads of a cuboid centred at 0."""
    hx, hy, hz = size_x / 2.0, size_y / 2.0, size_z / 2.0
    v = np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    faces = [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
    return v, faces


def _axis_frame(axis):
    """Columns (a, b, c): c along the cylinder's ``axis``, a and b across it."""
    i = "xyz".index(axis)
    cols = np.eye(3)
    return cols[:, (i + 1) % 3], cols[:, (i + 2) % 3], cols[:, i]


def tube_mesh(length, outer_radius, inner_radius, axis, segments=_SEGMENTS):
    """A (hollow) cylinder centred at 0; ``inner_radius`` 0 makes it solid.

    Faces: the outer mantle, the inner mantle (hollow only) and the two ends
    (annuli, or polygons for a solid one).
    """
    a, b, c = _axis_frame(axis)
    ang = np.arange(segments) * 2.0 * math.pi / segments
    ring = np.outer(np.cos(ang), a) + np.outer(np.sin(ang), b)
    half = length / 2.0 * c
    outer_lo, outer_hi = ring * outer_radius - half, ring * outer_radius + half
    verts = [outer_lo, outer_hi]
    n = segments
    faces = [[i, (i + 1) % n, n + (i + 1) % n, n + i] for i in range(n)]
    if inner_radius > 0:
        verts += [ring * inner_radius - half, ring * inner_radius + half]
        faces += [[2 * n + i, 3 * n + i, 3 * n + (i + 1) % n, 2 * n + (i + 1) % n] for i in range(n)]
        faces += [[i, 2 * n + i, 2 * n + (i + 1) % n, (i + 1) % n] for i in range(n)]
        faces += [[n + i, n + (i + 1) % n, 3 * n + (i + 1) % n, 3 * n + i] for i in range(n)]
    else:
        faces += [list(range(n - 1, -1, -1)), list(range(n, 2 * n))]
    return np.vstack(verts), faces


def beam_mesh(start, end, thickness):
    """A square-section strut from ``start`` to ``end`` (already placed)."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    d = end - start
    length = float(np.linalg.norm(d))
    if length < 1e-9:
        return None
    c = d / length
    helper = np.array([0.0, 1.0, 0.0]) if abs(c[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    a = np.cross(helper, c)
    a /= np.linalg.norm(a)
    b = np.cross(c, a)
    v, faces = box_mesh(thickness, thickness, length)
    placed = (start + end) / 2.0 + v @ np.column_stack([a, b, c]).T
    return placed, faces


def rotation_about_y(angle):
    """Appendix A's ``R`` (same as :func:`ev3bike.physics.inertia.rotation_about_y`)."""
    from ev3bike.physics.inertia import rotation_about_y as rot
    return rot(angle)


def equivalent_box(mass, inertia):
    """Edge lengths and axes of the uniform box with this mass and inertia tensor.

    For a box ``I_1 = m (b^2 + c^2) / 12`` and cyclic, so
    ``a^2 = 6 (I_2 + I_3 - I_1) / m``; the axes are the tensor's eigenvectors.
    A tensor no box has (a negative square) gets a thin edge of 1 % of the largest.
    """
    moments, axes = np.linalg.eigh(np.asarray(inertia, float))
    total = moments.sum()
    sq = 6.0 * (total - 2.0 * moments) / mass
    largest = math.sqrt(max(sq.max(), 1e-12))
    edges = np.sqrt(np.maximum(sq, (0.01 * largest) ** 2))
    return edges, axes


# --- the bike ------------------------------------------------------------------

def _block_parts(body, group, palette, notes):
    """Parts for the thesis blocks of one body (groups flattened, offsets added)."""
    rot = rotation_about_y(body.tilt)
    com = np.asarray(body.com, float)
    parts = []

    def visit(block, offset):
        here = offset + (np.asarray(block.draw_at, float) if block.draw_at is not None else 0.0)
        if block.shape == "group":
            for child in block.children:
                visit(child, here)
            return
        if block.shape == "box":
            v, f = box_mesh(*block.dims)
        elif block.shape == "cylinder":
            v, f = tube_mesh(block.dims[0], block.dims[1] / 2.0, 0.0, block.axis)
        elif block.shape == "hollow_cylinder":
            v, f = tube_mesh(block.dims[0], block.dims[1], block.dims[2], block.axis)
        else:
            notes.append("%s: block %s has shape %s, not drawn" % (body.name, block.name, block.shape))
            return
        if block.draw_at is None and not np.any(offset):
            notes.append("%s: block %s has no draw_at, drawn at the centre of mass" % (body.name, block.name))
        color = palette[len(parts) % len(palette)]
        parts.append(Part(group, block.name, color, com + (v + here) @ rot.T, f))

    for block in body.blocks:
        visit(block, np.zeros(3))
    return parts


def _wheel_parts(body, group, hub):
    """A tyre (when the body has no blocks) and three spokes, so turning shows."""
    radius = float(body.radius)
    parts = []
    inner = 0.63 * radius
    if not body.blocks:
        width = 0.12 * radius
        v, f = tube_mesh(width, radius, 0.8 * radius, "y")
        parts.append(Part(group, "tyre", PALETTE[group][0], v + hub, f))
        inner = 0.8 * radius
    else:
        for block in body.blocks:
            if block.shape == "hollow_cylinder":
                inner = block.dims[2]
    width = 0.5 * (min((b.dims[0] for b in body.blocks if b.shape == "hollow_cylinder"), default=0.12 * radius))
    for k in range(3):
        ang = k * math.pi / 3.0
        d = np.array([math.cos(ang), 0.0, math.sin(ang)]) * inner
        placed, faces = beam_mesh(hub - d, hub + d, max(width, 0.08 * radius))
        parts.append(Part(group, "spoke", PALETTE[group][1], placed, faces))
    return parts


def _frame_from_inertia(body, group, palette):
    edges, axes = equivalent_box(body.mass, body.inertia)
    v, f = box_mesh(*edges)
    return Part(group, "%s (box of equal inertia)" % body.name, palette[0], np.asarray(body.com) + v @ axes.T, f)


def steer_geometry(params):
    """Ground point and downward unit vector of the steer axis.

    The front contact is at x = w and the trail c is measured from it to where
    the steer axis meets the ground, so that point is (w + c, 0, 0); the axis is
    tilted back from vertical by lambda, so pointing down it is
    (sin lambda, 0, cos lambda) (Meijaard et al. 2007, Fig. 1).
    """
    lam = params.steer_axis_tilt
    return (params.wheelbase + params.trail, 0.0, 0.0), (math.sin(lam), 0.0, math.cos(lam))


def point_on_steer_axis(params, height):
    """The point of the steer axis at ``height`` above the ground (z = -height)."""
    (x0, _, _), (sx, _, sz) = steer_geometry(params)
    s = -height / sz
    return np.array([x0 + s * sx, 0.0, -height])


def build_scene(params, kickstand=True):
    """The :class:`Scene` for a :class:`ev3bike.physics.params.BikeParams`."""
    bodies = params.bodies
    notes = []
    rw, fw = bodies["rear_wheel"], bodies["front_wheel"]
    rear_hub = np.array([0.0, 0.0, -float(rw.radius)])
    front_hub = np.array([float(params.wheelbase), 0.0, -float(fw.radius)])
    parts = []
    for name in ("rear_frame", "front_frame"):
        body = bodies[name]
        if body.blocks:
            parts += _block_parts(body, name, PALETTE[name], notes)
        else:
            parts.append(_frame_from_inertia(body, name, PALETTE[name]))
    for name, hub in (("rear_wheel", rear_hub), ("front_wheel", front_hub)):
        body = bodies[name]
        if body.blocks:
            parts += _block_parts(body, name, PALETTE[name], notes)
        parts += _wheel_parts(body, name, hub)

    rf, ff = bodies["rear_frame"], bodies["front_frame"]
    r_max = max(rw.radius, fw.radius)
    strut = 0.06 * r_max
    head_low = point_on_steer_axis(params, max(-ff.com[2], fw.radius * 1.3))
    head_high = point_on_steer_axis(params, max(-rf.com[2], -ff.com[2]) + 0.3 * fw.radius)
    if not rf.blocks:
        # a frame: rear hub -> centre of mass -> head tube
        for a, b in ((rear_hub, rf.com), (rf.com, head_high), (rear_hub, head_low)):
            beam = beam_mesh(a, b, strut)
            if beam is not None:
                parts.append(Part("rear_frame", "strut", PALETTE["rear_frame"][1], *beam))
    if not ff.blocks:
        for a, b in ((front_hub, head_low), (head_low, head_high)):
            beam = beam_mesh(a, b, strut)
            if beam is not None:
                parts.append(Part("front_frame", "fork", PALETTE["front_frame"][1], *beam))
        bar = beam_mesh(head_high + [0, -0.5 * r_max, 0], head_high + [0, 0.5 * r_max, 0], strut)
        parts.append(Part("front_frame", "handlebar", PALETTE["front_frame"][0], *bar))

    lo = np.vstack([p.vertices for p in parts if p.group == "rear_frame"]).min(axis=0)
    # The kickstand is not a body of the model (its mass is in the rear frame):
    # a leg on the left, hinged half-way up the rear frame, that reaches the
    # ground 25 deg out from vertical when down (thesis 3.2: down to calibrate
    # and start, up 30 deg once running).
    pivot = np.array([float(rf.com[0]), float(lo[1]) - 0.004, 0.5 * float(rf.com[2])])
    if kickstand:
        out = math.radians(25.0)
        leg = -pivot[2] / math.cos(out)
        foot = pivot + leg * np.array([0.0, -math.sin(out), math.cos(out)])
        beam = beam_mesh(pivot, foot, 0.1 * r_max)
        parts.append(Part("kickstand", "kickstand", PALETTE["kickstand"][0], *beam))
    steer_point, steer_axis = steer_geometry(params)
    size = float(params.wheelbase + rw.radius + fw.radius)
    return Scene(parts=parts, steer_point=tuple(steer_point), steer_axis=tuple(steer_axis),
                 rear_hub=tuple(rear_hub), front_hub=tuple(front_hub), kick_pivot=tuple(pivot),
                 size=size, name=getattr(params, "name", ""), notes=notes)
