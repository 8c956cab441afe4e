"""Objects that look like their names: every mesh loads with a collision shape the size of its primitive, the
shapes are what the names say (a hollow cup, a curved banana, a bottle with a neck, cans with rims, a mug
with a handle), the soft gripper lifts each one, and a lab's own objects load from a TOML file."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pybullet as p
import pytest

from ogrg_robot.errors import DriverError, OgrgError
from ogrg_robot.rig import PANDA_HOME_Q
from ogrg_robot.sim import catalog, meshes, scenes
from ogrg_robot.sim.spec import PlacedObject, SceneSpec

MUG = catalog.CatalogObject("blue_mug", "mug", "blue", "cylinder", "cylinder", (0.03, 0.08), 0.1)


@pytest.fixture
def with_mug(monkeypatch):
    """The catalog with a lab's mug added (restored afterwards)."""
    monkeypatch.setattr(catalog, "BY_NAME", dict(catalog.BY_NAME))
    monkeypatch.setattr(catalog, "CATALOG", catalog.CATALOG)
    catalog.register((MUG,))
    return catalog.CATALOG


def _primitive_extents(obj: catalog.CatalogObject) -> tuple[float, float, float]:
    if obj.geometry == "box":
        return obj.size  # type: ignore[return-value]
    if obj.geometry == "cylinder":
        return 2 * obj.size[0], 2 * obj.size[0], obj.size[1]
    if obj.geometry == "sphere":
        return (2 * obj.size[0],) * 3
    return obj.size[1] + 2 * obj.size[0], 2 * obj.size[0], 2 * obj.size[0]


@pytest.fixture(scope="module")
def world():
    from ogrg_robot.sim.world import SimWorld

    w = SimWorld()
    w.reset_robot(PANDA_HOME_Q, finger_opening=0.04)
    yield w
    w.close()


def test_every_mesh_loads_with_a_collision_shape_and_keeps_its_primitives_size(world, with_mug):
    for obj in with_mug:
        (body,) = world.load_scene(SceneSpec((PlacedObject(obj.name, 0.55, 0.0, 0.0, mesh=True),)))
        parts = p.getCollisionShapeData(body, -1, physicsClientId=world.client)
        assert parts and all(part[2] == p.GEOM_MESH for part in parts), obj.name
        have, want = np.array(meshes.object_mesh(obj).extents), np.array(_primitive_extents(obj))
        grow = np.array([0.035 if obj.category == "mug" else 0.007, 0.008 if obj.category == "banana" else 0.004,
                         0.002])  # a mug's handle, a banana's arc, a lemon's tips
        assert np.all(have <= want + grow) and np.all(have >= 0.9 * want), (obj.name, have, want)
        # What pybullet built is that shape (its box no smaller), and it rests about as high as its primitive
        # (a pear tilts onto its narrow end a little).
        lo, hi = p.getAABB(body, physicsClientId=world.client)
        assert np.all(np.sort(np.subtract(hi, lo)) >= np.sort(have) - 0.003), obj.name
        T = world.pose(body)
        top = (meshes.object_mesh(obj).points @ T[:3, :3].T + T[:3, 3])[:, 2].max()
        assert top == pytest.approx(obj.height, abs=0.012), obj.name
        assert abs(world.lowest_point(body)) < 0.004, obj.name  # resting on the table, not in it
        assert world.lifted() == []
        np.testing.assert_allclose(world.objects()[0].position[:2], (0.55, 0.0), atol=0.01, err_msg=obj.name)


def _volume(surface: meshes.Surface) -> float:
    import trimesh

    return float(trimesh.Trimesh(surface.vertices, surface.faces, process=False).volume)


def test_the_shapes_are_what_the_names_say(world):
    cup, _ = meshes._build(catalog.get("red_cup"))
    hull = meshes._hull(cup.vertices)
    assert _volume(cup) < 0.35 * hull.volume  # hollow: mostly air inside the outline
    # ... and a marble dropped into it stays inside, below the rim.
    (body,) = world.load_scene(SceneSpec((PlacedObject("red_cup", 0.55, 0.0, 0.0, mesh=True),)))
    c = world.client
    marble = p.createMultiBody(0.01, p.createCollisionShape(p.GEOM_SPHERE, radius=0.01, physicsClientId=c), -1,
                               (0.55, 0.0, 0.15), physicsClientId=c)
    world.step(480)
    x, y, z = p.getBasePositionAndOrientation(marble, physicsClientId=c)[0]
    p.removeBody(marble, physicsClientId=c)
    assert math.hypot(x - 0.55, y) < 0.03 and 0.005 < z < 0.03

    banana, _ = meshes._build(catalog.get("banana"))
    assert _volume(banana) < 0.95 * meshes._hull(banana.vertices).volume  # curved, not a straight rod
    extent = banana.vertices.max(axis=0) - banana.vertices.min(axis=0)
    assert extent[1] > extent[2] + 0.005  # bent sideways as it lies, round in section

    bottle = meshes.object_mesh(catalog.get("mustard_bottle")).points
    top = bottle[bottle[:, 2] > bottle[:, 2].max() - 0.012]  # the cap
    assert np.abs(top[:, :2]).max() < 0.015 < 0.03 < np.abs(bottle[:, 0]).max()  # a cap narrower than the body

    can, _ = meshes._build(catalog.get("soup_can"))
    r = np.hypot(can.vertices[:, 0], can.vertices[:, 1])
    z = can.vertices[:, 2]
    mid = r[(np.abs(z) < 0.04) & (r > 0.02)].min()  # the wall between the rims
    assert r[z > 0.045].max() > mid + 0.0008 and r[z < -0.045].max() > mid + 0.0008  # rims stand out
    assert z[r < 0.01].max() < 0.05 - 0.002  # the lid is pressed in below the rim

    mug = meshes.object_mesh(MUG)
    ext = mug.extents
    assert ext[0] > ext[1] + 0.015  # the handle sticks out on one side
    assert len(mug.parts) > 13  # base, wall pieces and handle pieces


def test_restyled_objects_each_wear_their_own_colour_and_texture(world):
    from ogrg_robot.sim.camera import SimCamera

    dark, light = (0.55, 0.05, 0.05), (0.95, 0.25, 0.25)
    spec = SceneSpec((PlacedObject("red_cup", 0.5, 0.08, 0.0, mesh=True, rgb=dark),
                      PlacedObject("red_cup", 0.5, -0.08, 0.0, mesh=True, rgb=light),
                      PlacedObject("tissue_box", 0.65, 0.0, 0.0, texture=1)))  # stripes
    a, b, box = world.load_scene(spec)
    r = SimCamera(world).render()
    mean = {body: r.rgb[r.body == body].astype(float).mean(axis=0) for body in (a, b, box)}
    assert mean[b][0] > mean[a][0] + 40  # the same mesh, each instance in its own colour
    (plain,) = world.load_scene(SceneSpec((replace(spec.objects[2], texture=None),)))
    r2 = SimCamera(world).render()
    textured = r.rgb[r.body == box].astype(float)
    untextured = r2.rgb[r2.body == plain].astype(float)
    assert textured[:, 2].std() > untextured[:, 2].std() + 5  # a label or pattern, not a flat colour
    # The texture darkens or lightens, it never changes the colour's name.
    seen = np.array(catalog.COLOURS["blue"]) * textured.mean(axis=0) / untextured.mean(axis=0)
    assert catalog.nearest_colour(tuple(seen)) == "blue"


def test_a_scaled_object_is_built_and_measured_at_its_scale(world):
    for mesh in (False, True):
        (body,) = world.load_scene(SceneSpec((PlacedObject("soup_can", 0.55, 0.0, 0.0, scale=1.15, mesh=mesh),)))
        assert world.pose(body)[2, 3] == pytest.approx(1.15 * 0.1 / 2, abs=0.002)  # standing on its scaled base
        assert p.getDynamicsInfo(body, -1, physicsClientId=world.client)[0] == pytest.approx(0.2 * 1.15**3)
        assert abs(world.lowest_point(body)) < 0.004


@pytest.fixture(scope="module")
def rig():
    from ogrg_robot.rig import sim_config
    from ogrg_robot.sim.rig import open_sim_rig

    r = open_sim_rig(sim_config())
    yield r
    r.close()


@pytest.mark.slow
def test_the_soft_gripper_lifts_every_mesh_object(rig, with_mug, kin, limits):
    """A top-down pick as the collection makes it: the fingers close 2.5 cm below the top (half the height at
    least), across the narrow side, and the object must come up with the hand."""
    from ogrg_robot.grasp.pose import top_down_pose
    from ogrg_robot.motion.execute import execute_plan
    from ogrg_robot.motion.pick import PlanFailure, plan_pick

    world, home = rig.world, np.asarray(PANDA_HOME_Q)
    failed = []
    for obj in with_mug:
        for scale in (0.85, 1.15) if obj.name in ("mustard_bottle", "banana", "red_cup", "baseball") else (1.0,):
            scale = min(scale, math.floor(0.072 / catalog.narrow_width(obj) * 100) / 100)
            rig.gripper.open()
            (body,) = world.start_case(SceneSpec((PlacedObject(obj.name, 0.55, 0.0, 0.3, scale=scale, mesh=True),)),
                                       home)
            T = world.pose(body)
            height = scale * obj.height
            closing = scenes.closing_directions(obj.name)[0] + 0.3
            if obj.category == "mug":
                closing += math.pi / 2  # the fingers come down either side of the cup, clear of its handle
            grasp = top_down_pose(np.array([T[0, 3], T[1, 3], max(0.015, height - 0.025, height / 2)]),
                                  np.array([math.cos(closing), math.sin(closing), 0.0]))
            plan = plan_pick(grasp, home, kin, limits, rig.config.workspace, 1.0, home)
            assert not isinstance(plan, PlanFailure), (obj.name, plan)
            try:
                lifted = execute_plan(plan, rig.arm, rig.gripper, lifted=world.lifted, stop_at_verify=True,
                                      teleport_approach=world.reset_robot)
            except DriverError as exc:  # the hand ran into the object: a failed pick, as collection counts it
                failed.append((obj.name, scale, str(exc)))
                continue
            if lifted != [body]:
                failed.append((obj.name, scale, f"lifted {lifted}"))
    assert failed == []


# -- a lab's own objects ------------------------------------------------------------------------------

GOOD = """
[[object]]
name = "blue_mug"
category = "mug"
colour = "blue"
shape = "cylinder"
geometry = "cylinder"
size = [0.03, 0.08]
mass = 0.1

[[object]]
name = "lab_box"
category = "parts box"
colour = "gray"
shape = "cuboid"
geometry = "box"
size = [0.1, 0.05, 0.04]
mass = 0.2
mesh = "box.obj"
"""


def _write(tmp_path, text: str, mesh_size=(0.1, 0.05, 0.04)):
    import trimesh

    trimesh.creation.box(mesh_size).export(tmp_path / "box.obj")
    path = tmp_path / "lab.toml"
    path.write_text(text)
    return path


def test_a_lab_adds_its_own_objects_from_a_file(tmp_path, world, monkeypatch):
    objects = catalog.load_catalog(_write(tmp_path, GOOD))
    assert [o.name for o in objects] == ["blue_mug", "lab_box"]
    mug, box = objects
    assert (mug.category, mug.colour, mug.shape, mug.geometry, mug.size, mug.mass, mug.mesh) == (
        "mug", "blue", "cylinder", "cylinder", (0.03, 0.08), 0.1, None)
    assert box.mesh == str((tmp_path / "box.obj").resolve())
    monkeypatch.setattr(catalog, "BY_NAME", dict(catalog.BY_NAME))
    monkeypatch.setattr(catalog, "CATALOG", catalog.CATALOG)
    catalog.register(objects)
    assert catalog.get("lab_box") is box and catalog.CATALOG[-2:] == objects
    with pytest.raises(OgrgError, match="already has an object named 'blue_mug'"):
        catalog.register(objects[:1])
    (body,) = world.load_scene(SceneSpec((PlacedObject("lab_box", 0.55, 0.0, 0.0, mesh=True),)))
    assert p.getCollisionShapeData(body, -1, physicsClientId=world.client)
    np.testing.assert_allclose(meshes.object_mesh(box).extents, (0.1, 0.05, 0.04), atol=1e-6)
    assert world.pose(body)[2, 3] == pytest.approx(0.02, abs=0.002) and abs(world.lowest_point(body)) < 0.004


BAD = [
    ("[[object]\nname = ", "is not valid TOML"),
    ("[thing]\na = 1", "lists no objects"),
    (GOOD.replace('mass = 0.1\n', ''), "lacks mass"),
    (GOOD.replace('mass = 0.1\n', 'mass = 0.1\nweight = 2\n'), "unknown keys weight"),
    (GOOD.replace('"blue_mug"', '"Blue Mug"'), "must be snake_case"),
    (GOOD.replace('"blue_mug"', '"red_cup"'), "the name 'red_cup' is taken"),
    (GOOD.replace('colour = "blue"', 'colour = "teal"'), "colour 'teal' is not one of red, green"),
    (GOOD.replace('shape = "cylinder"', 'shape = "round"'), "shape 'round' is not one of cylinder"),
    (GOOD.replace('geometry = "cylinder"', 'geometry = "cone"'), "geometry 'cone' is not one of box"),
    (GOOD.replace('size = [0.03, 0.08]', 'size = [0.03]'), "size for a cylinder is 2 lengths"),
    (GOOD.replace('size = [0.03, 0.08]', 'size = [0.045, 0.08]'), "9.0 cm across its narrow side"),
    (GOOD.replace('mass = 0.1', 'mass = -1'), "mass is in kg"),
    (GOOD.replace('"box.obj"', '"missing.obj"'), "mesh file .*missing.obj does not exist"),
]


@pytest.mark.parametrize("text, message", BAD)
def test_a_bad_catalog_file_is_refused_in_one_line(tmp_path, text, message):
    with pytest.raises(OgrgError, match=message) as info:
        catalog.load_catalog(_write(tmp_path, text))
    assert "\n" not in str(info.value)


def test_a_lab_mesh_of_the_wrong_size_or_a_missing_file_is_refused(tmp_path):
    with pytest.raises(OgrgError, match="the mesh is 100.0 cm along x"):
        catalog.load_catalog(_write(tmp_path, GOOD, mesh_size=(1.0, 0.5, 0.4)))  # in mm-ish units, not metres
    with pytest.raises(OgrgError, match="cannot read the catalog file"):
        catalog.load_catalog(tmp_path / "nope.toml")
