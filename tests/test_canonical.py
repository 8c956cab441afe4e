"""A simulated rig described by its file, and the model's view of any calibrated camera.

The reference answers are independent of the code under test: the table plane's depth comes from
intersecting each pixel's ray with z = 0 here, and the canonical view is compared with what the
look-down camera itself renders of the same scene.
"""

from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pytest

from ogrg_robot.canonical import CanonicalView
from ogrg_robot.errors import OgrgError
from ogrg_robot.rig import load_config, open_rig
from ogrg_robot.sim import scenes
from ogrg_robot.sim.camera import intrinsics_from_fov, look_at_pose

ROOT = Path(__file__).resolve().parents[1]
TILT_30 = (0.55, 0.375, 0.6495)  # 0.75 m from the workspace centre, 30 degrees from vertical, to the robot's left


def _rig_file(tmp_path: Path, camera: str) -> Path:
    path = tmp_path / "rig.toml"
    path.write_text(f'name = "sim-test"\ndriver = "sim"\n[safety]\nspeed_scale = 1.0\n[camera]\n{camera}\n')
    return path


def _plane_depth(T_base_camera: np.ndarray, k, z_plane: float = 0.0) -> np.ndarray:
    """Depth along the optical axis of the plane z = z_plane, pixel by pixel (ray-plane intersection)."""
    vv, uu = np.mgrid[0:k.height, 0:k.width]
    rays_cam = np.stack([(uu - k.cx) / k.fx, (vv - k.cy) / k.fy, np.ones(uu.shape)], axis=-1)
    rays_base = rays_cam @ T_base_camera[:3, :3].T
    s = (z_plane - T_base_camera[2, 3]) / rays_base[..., 2]  # ray parameter = depth, since rays_cam z = 1
    return s


def test_the_rig_files_camera_pose_and_intrinsics_reach_the_frames(tmp_path):
    path = _rig_file(tmp_path, f"position = {list(TILT_30)}\nlook_at = [0.55, 0.0, 0.0]\nwidth = 320\nheight = 240")
    rig = open_rig(load_config(path))
    try:
        frame = rig.camera.capture()
        assert (frame.intrinsics.width, frame.intrinsics.height) == (320, 240)
        np.testing.assert_allclose(frame.T_base_camera, look_at_pose(TILT_30, (0.55, 0.0, 0.0)), atol=1e-9)
        optical_axis = frame.T_base_camera[:3, 2]
        assert np.degrees(np.arccos(-optical_axis[2])) == pytest.approx(30.0, abs=0.01)
        expected = _plane_depth(frame.T_base_camera, frame.intrinsics)
        table = np.isfinite(frame.depth) & (frame.segmentation < 0)
        centre = np.zeros_like(table)
        centre[60:180, 80:240] = True  # the table top around the workspace centre (the arm is out of view)
        error = np.abs(frame.depth - expected)[table & centre]
        assert error.size > 10000 and np.max(error) < 0.002, np.max(error)
    finally:
        rig.close()


def test_stereo_depth_noise_has_the_configured_spread_and_millimetre_steps(tmp_path):
    path = _rig_file(tmp_path, "width = 320\nheight = 240\ndepth_noise = \"stereo\"\ndepth_noise_m = 0.002")
    rig = open_rig(load_config(path))
    try:
        noisy = rig.camera.capture()
        expected = _plane_depth(noisy.T_base_camera, noisy.intrinsics)  # 0.75 m straight down: the reference distance
        patch = (slice(90, 150), slice(120, 200))  # bare table under the camera
        residual = (noisy.depth - expected)[patch]
        assert np.isfinite(residual).all()
        assert float(np.std(residual)) == pytest.approx(0.002, rel=0.15)
        steps = noisy.depth[patch] / 0.001
        np.testing.assert_allclose(steps, np.round(steps), atol=1e-3)
    finally:
        rig.close()


def test_an_unknown_camera_key_is_refused_by_name(tmp_path):
    path = _rig_file(tmp_path, "positon = [0.5, 0.0, 0.7]")
    with pytest.raises(OgrgError, match=r"\[camera\] has unknown key 'positon'; allowed: position, look_at"):
        load_config(path)


def test_the_default_camera_is_already_the_canonical_view():
    rig = open_rig(load_config("sim"), scene=scenes.demo_scene())
    try:
        frame = rig.camera.capture()
        assert CanonicalView.look_down().apply(frame) is frame  # the shipped figures' frames, untouched
    finally:
        rig.close()


def test_a_tilted_frame_redrawn_as_the_look_down_camera_sees_the_same_objects_at_the_same_depth(tmp_path):
    rig = open_rig(load_config("sim"), scene=scenes.demo_scene())
    try:
        look_down = rig.camera.capture()
        rig.camera.T_base_camera = look_at_pose(TILT_30, (0.55, 0.0, 0.0))
        tilted = rig.camera.capture()
    finally:
        rig.close()
    redrawn = CanonicalView.look_down().apply(tilted)
    assert redrawn.rgb.shape == look_down.rgb.shape
    np.testing.assert_allclose(redrawn.T_base_camera, look_down.T_base_camera)
    objects = look_down.segmentation >= 0
    assert (redrawn.segmentation == look_down.segmentation)[objects].mean() > 0.8
    assert (redrawn.segmentation == look_down.segmentation).mean() > 0.97
    depth_error = np.abs(redrawn.depth - look_down.depth)
    assert np.nanmedian(depth_error[objects]) < 0.002
    assert np.isfinite(redrawn.depth).all()  # what the tilted camera could not see is drawn as table


@pytest.mark.slow
def test_a_relation_is_grounded_and_grasped_under_a_30_degree_tilt(tmp_path):
    from typer.testing import CliRunner

    from ogrg_robot.cli import app

    result = CliRunner().invoke(app, ["trial", "--rig", str(ROOT / "rigs" / "sim-tilted-30.toml"), "--instruction",
                                      "pass the mustard bottle below the sponge", "--data-dir", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert "grounded: mustard_bottle (instance 2)" in result.output
    assert "right object; grasped" in result.output


def test_a_real_rigs_file_runs_in_simulation_with_its_calibrated_camera(tmp_path):
    from calibration.file import calibrated_pose, save_calibration
    from ogrg_robot.sim.rig import sim_twin
    from test_calibration_file import T_BASE_CAMERA, make_calibration, real_rig_file

    save_calibration(make_calibration(created=datetime.now(timezone.utc)), tmp_path / "cal.toml")
    config = load_config(real_rig_file(tmp_path, 'calibration = "cal.toml"'))
    twin = sim_twin(config, calibrated_pose(config))
    assert not twin.is_real and twin.workspace == config.workspace and twin.home_q == config.home_q
    rig = open_rig(twin)
    try:
        frame = rig.camera.capture()
    finally:
        rig.close()
    np.testing.assert_allclose(frame.T_base_camera, T_BASE_CAMERA)
    k = frame.intrinsics
    assert (k.fx, k.fy, k.width, k.height) == (600.0, 600.0, 640, 480)  # the calibration's own intrinsics


def test_a_real_rig_without_calibration_cannot_be_simulated(tmp_path):
    from ogrg_robot.sim.rig import sim_twin
    from test_calibration_file import real_rig_file

    with pytest.raises(OgrgError, match="no calibration to place its camera in simulation"):
        sim_twin(load_config(real_rig_file(tmp_path)), None)


def test_the_grasp_protocols_run_on_a_simulated_rigs_file_and_refuse_a_real_one(tmp_path):
    from ogrg_robot.evaluate import open_eval_rig
    from test_calibration_file import real_rig_file

    rig = open_eval_rig(load_config(ROOT / "rigs" / "sim-tilted.toml"))
    try:
        np.testing.assert_allclose(rig.camera.T_base_camera, look_at_pose((0.55, 0.1941, 0.7244), (0.55, 0.0, 0.0)))
        assert (rig.camera.intrinsics.width, rig.camera.intrinsics.height) == (640, 480)
    finally:
        rig.close()
    with pytest.raises(OgrgError, match="the grasp protocols run in simulation"):
        open_eval_rig(load_config(real_rig_file(tmp_path)))


def test_the_redrawn_depth_is_less_noisy_than_the_cameras(tmp_path):
    path = _rig_file(tmp_path, "depth_noise = \"stereo\"\ndepth_noise_m = 0.002")  # a D435 straight down
    rig = open_rig(load_config(path))
    try:
        noisy = rig.camera.capture()
    finally:
        rig.close()
    redrawn = CanonicalView.look_down().apply(noisy)
    spread = {}
    for name, frame in (("camera", noisy), ("redrawn", redrawn)):
        h, w = frame.depth.shape
        patch = (slice(3 * h // 8, 5 * h // 8), slice(3 * w // 8, 5 * w // 8))  # bare table at the centre
        spread[name] = float(np.std((frame.depth - _plane_depth(frame.T_base_camera, frame.intrinsics))[patch]))
    assert spread["camera"] == pytest.approx(0.002, rel=0.2)
    assert spread["redrawn"] < 0.5 * spread["camera"], spread


def test_the_camera_median_keeps_holes_and_edges_and_takes_off_noise():
    from ogrg_robot.canonical import median_valid

    rng = np.random.default_rng(0)
    depth = np.full((60, 80), 1.0)
    depth[:, 40:] = 0.9  # a step: an object's top 10 cm nearer than the table
    noisy = depth + rng.normal(0.0, 0.008, depth.shape)
    noisy[:, 39] = np.nan  # no reading along the edge, as a stereo camera gives
    noisy[10:14, 10:14] = np.nan
    smoothed = median_valid(noisy.astype(np.float32), 5)
    assert np.array_equal(np.isnan(smoothed), np.isnan(noisy))  # nothing invented, nothing lost
    assert np.all(np.abs(smoothed[5:-5, 36:39] - 1.0) < 0.03) and np.all(np.abs(smoothed[5:-5, 40:43] - 0.9) < 0.03)
    flat = (slice(20, 50), slice(5, 30))
    assert np.std(smoothed[flat]) < 0.5 * np.std(noisy[flat])


def test_a_far_tilted_noisy_camera_does_not_grow_the_objects_outlines():
    """Far from a tilted camera a D435's noise is 6-10 mm: re-drawn, the objects keep their outlines (the pixels
    standing over the table are those of the same frame without noise, within a tenth)."""
    rig = open_rig(load_config("sim"), scene=scenes.demo_scene())
    try:
        rig.camera.T_base_camera = look_at_pose((0.55, 0.6, 0.82), (0.55, 0.0, 0.0))  # 1.0 m away, 37 degrees
        rig.camera.set_intrinsics(intrinsics_from_fov(640, 480, 48.0))
        clean = rig.camera.capture()
        rig.camera.depth_model, rig.camera.depth_noise_std = "stereo", 0.005
        noisy = rig.camera.capture()
    finally:
        rig.close()
    view = CanonicalView.look_down()
    standing = {name: int(np.count_nonzero(_height_above_table(view.apply(frame)) > 0.01))
                for name, frame in (("clean", clean), ("noisy", noisy))}
    assert abs(standing["noisy"] - standing["clean"]) < 0.1 * standing["clean"], standing


def _height_above_table(frame) -> np.ndarray:
    return _plane_depth(frame.T_base_camera, frame.intrinsics) - frame.depth  # look-down view: depth = height
