"""A simulated table at another height than the robot's base: a rig file's ``[safety] table_z`` moves it."""

from __future__ import annotations

import os
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pytest

from ogrg_robot.rig import load_config, open_rig
from ogrg_robot.sim import scenes

ROOT = Path(__file__).resolve().parents[1]
OGRG = str(Path(sys.executable).parent / "ogrg")
INSTRUCTION = "pass the mustard bottle below the sponge"


def rig_file(tmp_path: Path, table_z: float) -> Path:
    """The example low-table rig for -0.05; else a simulated rig like it with its table at ``table_z``."""
    if table_z == -0.05:
        return ROOT / "rigs" / "sim-low-table.toml"
    path = tmp_path / "table.toml"
    path.write_text(f'name = "sim-table"\ndriver = "sim"\n[safety]\ntable_z = {table_z}\n'
                    f"workspace_min = [0.25, -0.35, {min(table_z, 0.0)}]\nspeed_scale = 1.0\n")
    return path


def plane_depth(T_base_camera: np.ndarray, k, z_plane: float) -> np.ndarray:
    """Depth along the optical axis of the plane z = z_plane at every pixel (ray-plane intersection)."""
    vv, uu = np.mgrid[0:k.height, 0:k.width]
    rays_base = np.stack([(uu - k.cx) / k.fx, (vv - k.cy) / k.fy, np.ones(uu.shape)], axis=-1) @ T_base_camera[:3, :3].T
    return (z_plane - T_base_camera[2, 3]) / rays_base[..., 2]


def table_centre_error(frame, table_z: float) -> np.ndarray:
    """|measured - plane| depth over the middle quarter of the image where the bare table is seen."""
    error = np.abs(frame.depth - plane_depth(frame.T_base_camera, frame.intrinsics, table_z))
    h, w = frame.depth.shape
    patch = error[3 * h // 8:5 * h // 8, 3 * w // 8:5 * w // 8]
    seen = np.isfinite(patch) & (frame.segmentation[3 * h // 8:5 * h // 8, 3 * w // 8:5 * w // 8] < 0)
    assert seen.mean() > 0.99
    return patch[seen]


@pytest.mark.parametrize("table_z", [-0.05, 0.03])
def test_the_camera_sees_the_bare_table_at_its_height_from_as_high_above_it(tmp_path, table_z):
    config = load_config(rig_file(tmp_path, table_z))
    assert config.workspace.table_z == table_z
    rig = open_rig(config)
    try:
        frame = rig.camera.capture()
    finally:
        rig.close()
    assert frame.T_base_camera[2, 3] == pytest.approx(table_z + 0.75)  # 0.75 m above the table, as over z = 0
    error = table_centre_error(frame, table_z)
    assert error.max() < 0.002, error.max()
    # Not the old table at z = 0 seen from the new height: that plane is 3 to 5 cm off.
    assert np.nanmedian(frame.depth[110:130, 150:170]) == pytest.approx(0.75, abs=0.002)


@pytest.mark.parametrize("table_z", [-0.05, 0.03])
def test_objects_rest_on_the_table_and_none_counts_as_lifted(tmp_path, table_z):
    config = load_config(rig_file(tmp_path, table_z))
    dropped = scenes.random_scene(np.random.default_rng(3), n_objects=5, duplicates=True)
    for spec in (scenes.demo_scene(), dropped):
        rig = open_rig(config, scene=spec)
        try:
            world = rig.world
            assert world.table_z == table_z
            lowest = {world.catalog_object(i).name: world.lowest_point(i) for i in world.object_ids()}
            assert len(world.object_ids()) == len(spec.objects)
            assert all(abs(z - table_z) < 0.003 for z in lowest.values()), lowest
            assert world.lifted() == []
            # Truth heights above the table: spec_objects plans them on the same table.
            planned = scenes.spec_objects(spec, table_z=table_z)
            if spec.drop_height == 0:
                for obj, plan in zip(world.objects(), planned):
                    assert obj.position[2] == pytest.approx(plan.position[2], abs=0.003)
        finally:
            rig.close()


def test_a_camera_given_only_its_position_looks_at_the_workspace_centre_on_the_table(tmp_path):
    path = tmp_path / "tilted.toml"
    path.write_text('name = "tilted-low"\ndriver = "sim"\n[safety]\ntable_z = -0.05\n'
                    "[camera]\nposition = [0.55, 0.25, 0.62]\nwidth = 320\nheight = 240\n")
    rig = open_rig(load_config(path))
    try:
        T = rig.camera.T_base_camera
        frame = rig.camera.capture()
    finally:
        rig.close()
    # The optical axis meets the table (z = -0.05) at the workspace centre.
    axis = T[:3, 2]
    s = (-0.05 - T[2, 3]) / axis[2]
    np.testing.assert_allclose(T[:3, 3] + s * axis, (0.55, 0.0, -0.05), atol=1e-9)
    assert table_centre_error(frame, -0.05).max() < 0.002


def test_a_real_rig_whose_table_is_below_its_base_runs_in_simulation(tmp_path):
    from test_calibration_file import T_BASE_CAMERA, make_calibration, real_rig_file

    from calibration.file import calibrated_pose, save_calibration
    from ogrg_robot.sim.rig import sim_twin

    save_calibration(make_calibration(created=datetime.now(timezone.utc)), tmp_path / "cal.toml")
    path = real_rig_file(tmp_path, 'calibration = "cal.toml"')
    path.write_text(path.read_text() + "[safety]\ntable_z = -0.04\nworkspace_min = [0.25, -0.35, -0.04]\n")
    config = load_config(path)
    twin = sim_twin(config, calibrated_pose(config))  # refused while the simulated table stayed at z = 0
    assert twin.workspace.table_z == -0.04
    rig = open_rig(twin, scene=scenes.demo_scene())
    try:
        frame = rig.camera.capture()
        lowest = [rig.world.lowest_point(i) for i in rig.world.object_ids()]
    finally:
        rig.close()
    np.testing.assert_allclose(frame.T_base_camera, T_BASE_CAMERA)  # the calibrated camera, where it really is
    assert all(abs(z + 0.04) < 0.003 for z in lowest), lowest
    # The bare table beside the objects: its plane from the calibrated pose, 0.79 m below the camera.
    error = np.abs(frame.depth - plane_depth(frame.T_base_camera, frame.intrinsics, -0.04))
    bare = np.isfinite(error) & (frame.segmentation < 0)
    centre = np.zeros_like(bare)
    centre[120:360, 160:480] = True
    assert (bare & centre).sum() > 30000 and error[bare & centre].max() < 0.002


@pytest.mark.slow
@pytest.mark.parametrize("table_z", [-0.05, 0.03])
def test_a_trial_on_a_table_at_another_height_grasps_the_right_bottle(tmp_path, table_z):
    env = {**os.environ, "OGRG_DATA_DIR": str(tmp_path / "data")}
    proc = subprocess.run([OGRG, "trial", "--rig", str(rig_file(tmp_path, table_z)), "--instruction", INSTRUCTION],
                          capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "right object; grasped" in proc.stdout, proc.stdout
