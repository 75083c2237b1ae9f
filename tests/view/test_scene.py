import math
from pathlib import Path

import numpy as np
import pytest

from ev3bike.physics import load_params
from ev3bike.physics.inertia import box
from ev3bike.view.scene import build_scene, equivalent_box, steer_geometry

LEGO = load_params("lego")
BENCH = load_params("benchmark")
SEGMENTS = 20


def parts(scene, name):
    found = [p for p in scene.parts if p.name == name]
    assert found, "no part %r in %s" % (name, [p.name for p in scene.parts])
    return found


def cylinder_axis(part):
    lo, hi = part.vertices[:SEGMENTS].mean(axis=0), part.vertices[SEGMENTS:2 * SEGMENTS].mean(axis=0)
    d = hi - lo
    return d / np.linalg.norm(d), lo, hi


def test_steer_axis_meets_the_ground_at_wheelbase_plus_trail():
    (x0, _, z0), axis = steer_geometry(LEGO)
    assert x0 == pytest.approx(0.221 + 0.0237) and z0 == 0
    # tilted back by lambda = 30 deg from vertical (Appendix A: lambda = 90 - alfa)
    assert math.degrees(math.acos(axis[2])) == pytest.approx(30.0)
    assert axis[0] > 0      # pointing down it goes forward: the top leans back


def test_lego_fork_legs_lie_along_the_steer_axis():
    scene = build_scene(LEGO)
    axis = np.array(scene.steer_axis)
    for leg in parts(scene, "B (fork leg)") + parts(scene, "C (fork leg)"):
        direction, _, _ = cylinder_axis(leg)
        assert abs(direction @ axis) == pytest.approx(1.0, abs=1e-9)
        assert leg.group == "front_frame"


def test_lego_rear_frame_blocks_are_tilted_as_built():
    # Appendix A: the rear frame's blocks F and G are rotated by R, 30 deg about y;
    # their long (x) edge therefore rises 30 deg towards the front.
    scene = build_scene(LEGO)
    brick = parts(scene, "F (EV3 brick)")[0]
    edge = brick.vertices[4] - brick.vertices[0]          # along the block's own x
    assert np.linalg.norm(edge) == pytest.approx(0.206)
    assert math.degrees(math.atan2(-edge[2], edge[0])) == pytest.approx(30.0)
    # block F is drawn at its body's centre of mass plus its draw_at, in the tilted frame
    centre = brick.vertices.mean(axis=0)
    rf = LEGO.bodies["rear_frame"]
    c, s = math.cos(rf.tilt), math.sin(rf.tilt)
    offset = np.array(rf.blocks[0].draw_at)
    expected = np.array(rf.com) + np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) @ offset
    assert centre == pytest.approx(expected)


def test_wheels_have_their_radius_about_their_hubs():
    for params in (LEGO, BENCH):
        scene = build_scene(params)
        for group, hub in (("rear_wheel", scene.rear_hub), ("front_wheel", scene.front_hub)):
            pts = np.vstack([p.vertices for p in scene.parts if p.group == group])
            r = np.hypot(pts[:, 0] - hub[0], pts[:, 2] - hub[2])
            assert r.max() == pytest.approx(params.bodies[group].radius, rel=1e-6)
        lo, hi = scene.bounds()
        assert hi[2] <= 0.01 * scene.size      # nothing sinks into the ground


def test_kickstand_reaches_the_ground_when_down():
    scene = build_scene(LEGO)
    leg = parts(scene, "kickstand")[0]
    assert leg.vertices[:, 2].max() == pytest.approx(0.0, abs=0.005)
    assert leg.vertices[:, 1].max() < 0           # on the left, clear of the frame
    assert not [p for p in build_scene(LEGO, kickstand=False).parts if p.group == "kickstand"]


def test_equivalent_box_has_the_body_inertia():
    body = BENCH.bodies["rear_frame"]
    edges, axes = equivalent_box(body.mass, body.inertia)
    tensor = axes @ box(body.mass, *edges) @ axes.T
    assert tensor == pytest.approx(np.asarray(body.inertia), abs=1e-9)


def test_benchmark_frames_drawn_from_their_bodies():
    scene = build_scene(BENCH)
    rider = parts(scene, "rear_frame (box of equal inertia)")[0]
    assert rider.vertices.mean(axis=0) == pytest.approx(BENCH.bodies["rear_frame"].com)
    assert parts(scene, "fork") and parts(scene, "handlebar")
    assert scene.notes == []


def test_a_users_file_draws(tmp_path):
    text = (Path(__file__).resolve().parents[2] / "ev3bike/physics/data/benchmark.yaml").read_text()
    text = text.replace("wheelbase: 1.02", "wheelbase: 0.8").replace("name: benchmark", "name: my-bike")
    path = tmp_path / "my-bike.yaml"
    path.write_text(text)
    scene = build_scene(load_params(str(path)))
    assert scene.front_hub[0] == pytest.approx(0.8)
    assert {p.group for p in scene.parts} == {"rear_frame", "front_frame", "rear_wheel", "front_wheel", "kickstand"}
