"""Domain randomization: seeded, switchable factor by factor, always seeing the workspace, and the shifted
ranges beyond the training ones (a benchmark of conditions training never sampled)."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from ogrg_robot.errors import OgrgError
from ogrg_robot.sim.camera import look_down_pose, sees_workspace
from ogrg_robot.sim.randomize import SHIFTED, TRAINING, Factors, sample_domain

SIZE = (640, 480)


def _tilt_deg(T: np.ndarray) -> float:
    return float(np.degrees(np.arccos(-T[2, 2])))  # the optical axis against straight down


def test_a_domain_is_a_pure_function_of_its_seed():
    a, b = sample_domain((3, 17), size=SIZE), sample_domain((3, 17), size=SIZE)
    np.testing.assert_array_equal(a.T_base_camera, b.T_base_camera)
    assert (a.intrinsics, a.lighting, a.depth_noise_m, a.rgb_noise) == (b.intrinsics, b.lighting, b.depth_noise_m,
                                                                        b.rgb_noise)
    assert not np.array_equal(a.T_base_camera, sample_domain((3, 18), size=SIZE).T_base_camera)


@pytest.mark.parametrize("factor", [f.name for f in dataclasses.fields(Factors)])
def test_each_factor_switches_off_and_leaves_the_others_unchanged(factor):
    every = sample_domain((5, 2), size=SIZE)
    without = sample_domain((5, 2), factors=Factors(**{factor: False}), size=SIZE)
    if factor == "pose":
        np.testing.assert_allclose(without.T_base_camera, look_down_pose())
    else:
        np.testing.assert_array_equal(without.T_base_camera, every.T_base_camera)
    assert (without.lighting is None) == (factor == "lighting")
    if factor != "lighting":
        assert without.lighting == every.lighting
    assert (without.depth_noise_m == 0.0) == (factor == "depth_noise")
    assert (without.rgb_noise == 0.0 and without.blur_px == 0.0) == (factor == "rgb_noise")
    assert (without.intrinsics == every.intrinsics) == (factor != "intrinsics")


def test_every_drawn_camera_sees_the_whole_workspace_and_shifted_ones_lie_beyond_the_training_ranges():
    for i in range(40):
        for ranges in (TRAINING, SHIFTED):
            d = sample_domain((11, i), ranges, size=SIZE)
            assert sees_workspace(d.intrinsics, d.T_base_camera)
            assert ranges.tilt_deg[0] - 1e-6 <= _tilt_deg(d.T_base_camera) <= ranges.tilt_deg[1] + 1.0  # aim offset
    for lo_hi in ("distance_m", "tilt_deg", "vfov_deg", "depth_noise_m", "rgb_noise", "blur_px"):
        assert getattr(SHIFTED, lo_hi)[0] >= getattr(TRAINING, lo_hi)[1], lo_hi
    assert SHIFTED.ambient[1] <= TRAINING.ambient[0] and SHIFTED.light_tint > TRAINING.light_tint


@pytest.mark.slow
def test_randomized_collection_stores_the_canonical_view_and_is_the_same_for_any_worker_count(tmp_path):
    from ogrg_robot.canonical import CanonicalView
    from ogrg_robot.sim.collect import CollectConfig, collect

    written = {}
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        collect(CollectConfig(out_dir=out, scenes=4, seed=8, grasps_per_scene=1, workers=workers,
                              domain="training"), progress=False)
        written[workers] = {p.name: p.read_bytes() for p in sorted(out.glob("scene_*.npz"))}
    assert written[1] == written[2] and len(written[1]) == 4
    scene = np.load(tmp_path / "w1" / "scene_000000.npz")
    view = CanonicalView.look_down()
    np.testing.assert_allclose(scene["T_base_camera"], view.T_base_view)
    np.testing.assert_allclose(scene["K"], view.intrinsics.K)
    assert np.isfinite(scene["depth"]).all() and (scene["segmentation"] >= 1).any()


def test_a_run_can_vary_only_the_factors_it_names():
    assert Factors.only("all") == Factors()
    assert Factors.only("lighting") == Factors(pose=False, intrinsics=False, lighting=True, depth_noise=False,
                                               rgb_noise=False, clutter=False)
    assert Factors.only("pose, depth-noise") == Factors(pose=True, intrinsics=False, lighting=False,
                                                        depth_noise=True, rgb_noise=False, clutter=False)
    with pytest.raises(OgrgError, match="name factors from pose, intrinsics"):
        Factors.only("light")
    only_light = sample_domain((5, 2), SHIFTED, Factors.only("lighting"), size=SIZE)
    np.testing.assert_allclose(only_light.T_base_camera, look_down_pose())
    assert only_light.lighting == sample_domain((5, 2), SHIFTED, size=SIZE).lighting
    assert only_light.depth_noise_m == 0.0 and only_light.rgb_noise == 0.0


@pytest.fixture(scope="module")
def sim():
    from ogrg_robot.rig import sim_config
    from ogrg_robot.sim.rig import open_sim_rig

    rig = open_sim_rig(sim_config())
    yield rig
    rig.close()


def test_shifted_clutter_is_seen_by_the_camera_but_is_no_scene_object(sim):
    from ogrg_robot.rig import PANDA_HOME_Q
    from ogrg_robot.sim.spec import PlacedObject, SceneSpec

    domain = sample_domain((4242, 3), SHIFTED, Factors.only("clutter"), size=SIZE)
    assert SHIFTED.clutter[0] <= len(domain.clutter) <= SHIFTED.clutter[1]
    assert all(SHIFTED.clutter_meshes[0] <= c.mesh < SHIFTED.clutter_meshes[1] for c in domain.clutter)
    assert sample_domain((4242, 3), TRAINING, size=SIZE).clutter == ()  # training scenes have none
    assert sample_domain((4242, 3), SHIFTED, Factors(clutter=False), size=SIZE).clutter == ()
    world = sim.world
    world.start_case(SceneSpec((PlacedObject("red_cup", 0.45, 0.10, 0.0),)), np.asarray(PANDA_HOME_Q))
    (cup,) = world.objects()
    clutter = world.add_clutter(domain.clutter)
    assert clutter and [o.instance_id for o in world.objects()] == [cup.instance_id]
    seen = sim.camera.render().body
    for body in clutter:
        assert (seen == body).sum() > 20  # on the table, in view
    assert set(np.unique(sim.camera.capture().segmentation)) == {-1, cup.instance_id}  # no object of the truth
    np.testing.assert_allclose(world.objects()[0].position, cup.position, atol=0.005)  # kept its clearance
    world.load_scene(SceneSpec((PlacedObject("red_cup", 0.45, 0.10, 0.0),)))
    bodies = set(np.unique(sim.camera.render().body))
    assert bodies <= {-1, world.table_id, world.robot_id, *world.object_ids()}  # the next scene has none


# -- the objects' look: meshes, colour, scale, textures, the table ----------------------------------------

OBJECT_FACTORS_ON = Factors(pose=False, intrinsics=False, lighting=False, depth_noise=False, rgb_noise=False,
                            clutter=False, meshes=True, colour_jitter=True, scale=True, object_textures=True,
                            table_texture=True)


def _hash(*parts) -> str:
    import hashlib

    m = hashlib.sha256()
    for part in parts:
        m.update(part if isinstance(part, bytes) else repr(part).encode())
    return m.hexdigest()[:16]


def _domain_hash(d) -> str:
    return _hash(d.T_base_camera.tobytes(), d.intrinsics, d.lighting, d.depth_noise_m, d.rgb_noise, d.blur_px,
                 d.clutter)


def _frame_hash(f) -> str:
    return _hash(f.rgb.tobytes(), f.depth.astype(np.float32).tobytes(), f.segmentation.astype(np.int32).tobytes())


# Taken with the code before the object factors existed (commit 99c3629): the default draws, the clean demo
# frame and collected scenes must stay exactly these, or every published figure would move.
# collect_training: the re-drawn frames of the commit that added canonical.CAMERA_MEDIAN_PX (before it:
# 2e1d53d5aebf08a9); the object factors leave it as it is.
BEFORE = {"training": "1e7029e7e2ced137", "shifted": "a5838b93f5137afb", "demo_frame": "914acdcc99c01ba0",
          "collect_clean": "52a94ccdec2dea1a", "collect_training": "da326f60883b5d4e"}


def test_the_default_draws_and_the_clean_scene_are_what_they_were_before_the_object_factors():
    from ogrg_robot.rig import PANDA_HOME_Q, sim_config
    from ogrg_robot.sim import scenes
    from ogrg_robot.sim.rig import open_sim_rig

    assert _domain_hash(sample_domain((5, 2), TRAINING, size=SIZE)) == BEFORE["training"]
    assert _domain_hash(sample_domain((5, 2), SHIFTED, size=SIZE)) == BEFORE["shifted"]
    spec = scenes.demo_scene()
    assert sample_domain((5, 2), TRAINING, size=SIZE).looks.restyle(spec) is spec  # object factors off
    rig = open_sim_rig(sim_config())  # a fresh one: segmentation ids are body ids, which count what was loaded
    try:
        rig.gripper.open()
        rig.world.start_case(spec, np.asarray(PANDA_HOME_Q))
        assert _frame_hash(rig.camera.capture()) == BEFORE["demo_frame"]
    finally:
        rig.close()


@pytest.mark.slow
def test_collected_scenes_are_what_they_were_before_the_object_factors(tmp_path):
    from ogrg_robot.sim.collect import CollectConfig, SceneCollector

    for domain in ("clean", "training"):
        collector = SceneCollector(CollectConfig(out_dir=tmp_path, seed=3, grasps_per_scene=1, domain=domain))
        data = collector.collect_scene(1)
        collector.rig.close()
        assert "object_looks" not in data
        assert _hash(*[np.asarray(data[k]).tobytes() for k in sorted(data)]) == BEFORE[f"collect_{domain}"], domain


def _scene():
    from ogrg_robot.sim import scenes

    return scenes.random_scene(np.random.default_rng(4), n_objects=7, duplicates=True, background=3)


def test_the_object_factors_are_a_pure_function_of_the_seed():
    from ogrg_robot.sim.randomize import sample_looks

    spec = _scene()
    a = sample_looks((9, 1), TRAINING, OBJECT_FACTORS_ON).restyle(spec)
    assert a == sample_looks((9, 1), TRAINING, OBJECT_FACTORS_ON).restyle(spec)
    assert a != sample_looks((9, 2), TRAINING, OBJECT_FACTORS_ON).restyle(spec)
    assert all(o.mesh for o in a.objects) and all(o.rgb is not None for o in a.objects)
    assert len({o.scale for o in a.objects}) > 2 and any(o.texture is not None for o in a.objects)
    assert any(o.texture is None for o in a.objects)  # about half wear one
    assert a.background != spec.background and TRAINING.table_textures[0] <= a.background < TRAINING.table_textures[1]
    assert [(o.name, o.x, o.y, o.yaw) for o in a.objects] == [(o.name, o.x, o.y, o.yaw) for o in spec.objects]
    # Through the domain too, whichever camera factors are on: the same looks.
    via_domain = sample_domain((9, 1), TRAINING, dataclasses.replace(OBJECT_FACTORS_ON, pose=True), size=SIZE)
    assert via_domain.looks.restyle(spec) == a


@pytest.mark.parametrize("factor", ["meshes", "colour_jitter", "scale", "object_textures", "table_texture"])
def test_each_object_factor_switches_off_and_leaves_the_others_unchanged(factor):
    from ogrg_robot.sim.randomize import sample_looks

    spec = _scene()
    every = sample_looks((9, 1), TRAINING, OBJECT_FACTORS_ON).restyle(spec)
    without = sample_looks((9, 1), TRAINING, dataclasses.replace(OBJECT_FACTORS_ON, **{factor: False})).restyle(spec)
    fields_of = {"meshes": "mesh", "colour_jitter": "rgb", "scale": "scale", "object_textures": "texture"}
    defaults = {"mesh": False, "rgb": None, "scale": 1.0, "texture": None}
    for e, w in zip(every.objects, without.objects):
        for name, default in defaults.items():
            if fields_of.get(factor) == name:
                assert getattr(w, name) == default
            else:
                assert getattr(w, name) == getattr(e, name)
    assert (without.background == spec.background) == (factor == "table_texture")
    assert sample_looks((9, 1), TRAINING, Factors()).restyle(spec) is spec  # all off: the scene as it was


def test_colour_jitter_keeps_every_colour_within_its_name():
    from ogrg_robot.sim import catalog
    from ogrg_robot.sim.randomize import jitter_colour

    for name, rgb in catalog.COLOURS.items():
        rng = np.random.default_rng(1)
        drawn = [jitter_colour(name, rng, TRAINING.colour_jitter) for _ in range(200)]
        assert all(catalog.nearest_colour(c) == name for c in drawn), name
        moved = [c for c in drawn if np.abs(np.subtract(c, rgb)).max() > 0.02]
        assert len(moved) > 150, name  # it does vary
    # Textures only darken or lighten: a jittered colour under the darkest mean a texture may have keeps its name.
    from ogrg_robot.sim.textures import OBJECT_TEXTURE_MEAN

    for name in catalog.COLOURS:
        rng = np.random.default_rng(2)
        for _ in range(50):
            c = jitter_colour(name, rng, TRAINING.colour_jitter)
            assert catalog.nearest_colour(tuple(OBJECT_TEXTURE_MEAN * v for v in c)) == name, (name, c)


def test_scale_stays_within_15_percent_the_gripper_and_the_layout():
    from ogrg_robot.sim import catalog, scenes
    from ogrg_robot.sim.randomize import MAX_GRASP_WIDTH, sample_looks

    factors = Factors.only("scale")
    seen = []
    for i in range(30):
        spec = scenes.random_scene(np.random.default_rng(i), n_objects=int(3 + i % 5), duplicates=bool(i % 2))
        scaled = sample_looks((2, i), TRAINING, factors).restyle(spec)
        for o in scaled.objects:
            assert 0.85 <= o.scale <= 1.15 and round(o.scale, 2) == o.scale
            assert o.scale * catalog.narrow_width(catalog.get(o.name)) <= MAX_GRASP_WIDTH + 1e-9
            seen.append(o.scale)

        def foot(o):
            f = scenes.footprint(o.name)
            return scenes.Shape(tuple((o.scale * x, o.scale * y) for x, y in f.core), o.scale * f.radius).moved(
                o.x, o.y, o.yaw)

        for a, b in itertools.combinations(scaled.objects, 2):
            assert scenes.shape_distance(foot(a), foot(b)) >= scenes.MIN_GAP / 2 - 1e-9
    assert min(seen) < 0.88 and max(seen) > 1.12  # the whole range is used


def test_a_run_names_object_factors_like_the_others():
    assert Factors.only("meshes, colour-jitter") == Factors(
        pose=False, intrinsics=False, lighting=False, depth_noise=False, rgb_noise=False, clutter=False,
        meshes=True, colour_jitter=True)
    assert not any(getattr(Factors(), n) for n in ("meshes", "colour_jitter", "scale", "object_textures",
                                                   "table_texture"))  # off unless named


def test_collection_turns_the_object_factors_on_by_name(tmp_path):
    import json

    from ogrg_robot.sim.collect import CollectConfig, SceneCollector, object_factors

    assert object_factors("none") == () and object_factors("meshes, table-texture") == ("meshes", "table_texture")
    assert len(object_factors("all")) == 5
    with pytest.raises(OgrgError, match="--objects 'mesh': name factors from meshes, colour_jitter"):
        object_factors("mesh")
    collector = SceneCollector(CollectConfig(out_dir=tmp_path, seed=3, grasps_per_scene=0, objects="all"))
    data = collector.collect_scene(1)
    collector.rig.close()
    looks = json.loads(str(data["object_looks"]))
    assert json.loads(str(data["object_factors"])) == list(object_factors("all"))
    assert len(looks) == len(json.loads(str(data["objects"]))) and all(entry["mesh"] for entry in looks)
    assert TRAINING.table_textures[0] <= int(data["background"]) < TRAINING.table_textures[1]
    assert (data["segmentation"] >= 1).any()
