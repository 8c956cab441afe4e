"""Domain randomization: seeded, switchable factor by factor, always seeing the workspace, and the shifted
ranges beyond the training ones (a benchmark of conditions training never sampled)."""

from __future__ import annotations

import dataclasses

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
