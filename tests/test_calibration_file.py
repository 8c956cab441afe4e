"""The calibration file: round trip, and how a rig's trials use (or refuse) it."""

from datetime import datetime, timedelta, timezone

import numpy as np
import pytest

from calibration.board import BoardSpec
from calibration.file import (
    Calibration,
    CalibrationWarning,
    Residuals,
    calibrated_pose,
    calibration_for_rig,
    load_calibration,
    save_calibration,
)
from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import CameraIntrinsics
from ogrg_robot.rig import CameraCalibration, load_config, open_rig, sim_config

T_BASE_CAMERA = np.array([[0.0, -1.0, 0.0, 0.55], [-1.0, 0.0, 0.0, 0.01], [0.0, 0.0, -1.0, 0.75], [0, 0, 0, 1.0]])
NOW = datetime(2025, 6, 1, 12, 0, tzinfo=timezone.utc)


def make_calibration(rig="lab-panda", created=NOW, width=640, height=480):
    return Calibration(
        rig=rig,
        T_base_camera=T_BASE_CAMERA,
        intrinsics=CameraIntrinsics(600.0, 600.0, (width - 1) / 2, (height - 1) / 2, width, height),
        board=BoardSpec(square_length=0.025, marker_length=0.018),
        method="PARK",
        residuals=Residuals(reprojection_px=0.21, pnp_reprojection_px=0.15, spread_mm=0.4, spread_deg=0.05,
                            dropped=1, rejected=2),
        sample_count=14,
        created=created,
        T_gripper_board=np.eye(4),
        gripper_frame="panda_grasptarget",
        methods=[{"method": "PARK", "score_mm": 0.4}, {"method": "TSAI", "score_mm": 1.2}],
        verify={"poses": 3, "mean_mm": 0.3, "max_mm": 0.5, "mean_deg": 0.04, "max_deg": 0.07},
    )


def real_rig_file(tmp_path, calibration_line="", max_age=30):
    path = tmp_path / "lab.toml"
    path.write_text(
        'name = "lab-panda"\n'
        f"{calibration_line}\n"
        f"calibration_max_age_days = {max_age}\n"
        '[arm]\ndriver = "franky"\nhost = "172.16.0.2"\n'
        '[gripper]\ndriver = "dhas-modbus"\nhost = "192.168.1.20"\ncoil = 0\n'
        '[camera]\ndriver = "realsense"\n'
    )
    return path


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_round_trip(tmp_path, suffix):
    cal = make_calibration()
    path = save_calibration(cal, tmp_path / f"cal{suffix}")
    back = load_calibration(path)
    assert np.allclose(back.T_base_camera, cal.T_base_camera, atol=1e-15)
    assert back.intrinsics == cal.intrinsics and back.board == cal.board
    assert back.residuals == cal.residuals
    assert (back.rig, back.method, back.sample_count, back.mode) == ("lab-panda", "PARK", 14, "eye_to_hand")
    assert back.created == NOW
    assert back.methods == cal.methods and back.verify == cal.verify
    assert back.path == path


def test_toml_file_is_readable(tmp_path):
    text = save_calibration(make_calibration(), tmp_path / "cal.toml").read_text()
    assert 'rig = "lab-panda"' in text and "[residuals]" in text and "reprojection_px = 0.21" in text
    assert "T_base_camera = [\n  [0.0, -1.0, 0.0, 0.55]," in text


def test_a_non_rigid_transform_is_refused(tmp_path):
    path = save_calibration(make_calibration(), tmp_path / "cal.toml")
    path.write_text(path.read_text().replace("[0.0, -1.0, 0.0, 0.55]", "[0.0, -2.0, 0.0, 0.55]"))
    with pytest.raises(OgrgError, match="not a rigid transform"):
        load_calibration(path)


def test_real_rig_without_calibration_refuses_with_a_clear_message(tmp_path):
    config = load_config(real_rig_file(tmp_path))
    with pytest.raises(OgrgError) as exc:
        calibrated_pose(config)
    message = str(exc.value)
    assert message.startswith("rig 'lab-panda' has no calibration file: run `ogrg calibrate --rig ")
    assert str(tmp_path / "lab.toml") in message and "\n" not in message


def test_real_rig_whose_calibration_file_is_missing_refuses(tmp_path):
    config = load_config(real_rig_file(tmp_path, 'calibration = "cal.toml"'))
    with pytest.raises(OgrgError, match=r"calibration file .*cal.toml does not exist: run `ogrg calibrate"):
        calibrated_pose(config)


def test_fresh_calibration_is_used_silently(tmp_path, recwarn):
    save_calibration(make_calibration(), tmp_path / "cal.toml")
    config = load_config(real_rig_file(tmp_path, 'calibration = "cal.toml"'))
    cal = calibration_for_rig(config, now=NOW + timedelta(days=3))
    assert np.allclose(cal.T_base_camera, T_BASE_CAMERA)
    assert not [w for w in recwarn if issubclass(w.category, CalibrationWarning)]


def test_stale_calibration_warns(tmp_path):
    save_calibration(make_calibration(), tmp_path / "cal.toml")
    config = load_config(real_rig_file(tmp_path, 'calibration = "cal.toml"', max_age=7))
    with pytest.warns(CalibrationWarning, match=r"is 10 days old \(limit 7 days\): recalibrate"):
        cal = calibration_for_rig(config, now=NOW + timedelta(days=10))
    assert cal is not None
    seen: list[str] = []
    calibrated_pose(config, seen.append, now=NOW + timedelta(days=10))
    assert len(seen) == 1 and "10 days old" in seen[0]


def test_calibration_made_for_another_rig_warns(tmp_path):
    save_calibration(make_calibration(rig="other-panda"), tmp_path / "cal.toml")
    config = load_config(real_rig_file(tmp_path, 'calibration = "cal.toml"'))
    seen = []
    calibration_for_rig(config, now=NOW, warn=seen.append)
    assert seen == [
        f"calibration {tmp_path / 'cal.toml'} was made for rig 'other-panda', not 'lab-panda': recalibrate with "
        f"`ogrg calibrate --rig {tmp_path / 'lab.toml'}`"
    ]


def test_sim_rig_uses_a_calibration_only_when_given(tmp_path):
    assert calibrated_pose(sim_config()) is None
    path = save_calibration(make_calibration(rig="sim", width=1280, height=960), tmp_path / "sim.toml")
    cal = calibrated_pose(sim_config(calibration=path), now=NOW)
    assert isinstance(cal, CameraCalibration)
    assert np.allclose(cal.T_base_camera, T_BASE_CAMERA)
    assert (cal.width, cal.height, cal.source) == (1280, 960, path)


def test_open_rig_puts_the_camera_at_the_calibrated_pose(tmp_path):
    path = save_calibration(make_calibration(rig="sim", width=1280, height=960), tmp_path / "sim.toml")
    cal = calibrated_pose(sim_config(calibration=path), now=NOW)
    rig = open_rig(sim_config(), calibration=cal, camera_size=(320, 240))
    try:
        assert rig.calibration is cal
        assert np.allclose(rig.camera.T_base_camera, T_BASE_CAMERA)
        assert np.allclose(rig.camera.capture().T_base_camera, T_BASE_CAMERA)
    finally:
        rig.close()
    # Another aspect ratio hints at another camera mode: used, with a warning.
    with pytest.warns(CalibrationWarning, match="was made at 1280x960 but rig 'sim' streams 320x320"):
        rig = open_rig(sim_config(), calibration=cal, camera_size=(320, 320))
    rig.close()
    seen: list[str] = []
    rig = open_rig(sim_config(), calibration=cal, warn=seen.append, camera_size=(320, 320))
    try:
        assert np.allclose(rig.camera.T_base_camera, T_BASE_CAMERA)
        assert len(seen) == 1 and "streams 320x320" in seen[0]
    finally:
        rig.close()


def test_calibrations_are_kept_by_date_and_camera_and_the_newest_is_used(tmp_path):
    from dataclasses import replace

    from calibration.file import keep_calibration

    folder = tmp_path / "calibrations"
    old = replace(make_calibration(created=NOW - timedelta(days=2)), camera_serial="111")
    new = replace(make_calibration(created=NOW), camera_serial="222", T_base_camera=np.eye(4))
    other_rig = replace(make_calibration(rig="other-panda", created=NOW + timedelta(days=1)), camera_serial="333")
    paths = [keep_calibration(c, folder) for c in (new, old, other_rig)]  # written in any order: none is lost
    assert [p.name for p in paths] == ["2025-06-01T120000Z_222.toml", "2025-05-30T120000Z_111.toml",
                                      "2025-06-02T120000Z_333.toml"]
    assert load_calibration(paths[1]).camera_serial == "111"
    config = load_config(real_rig_file(tmp_path, 'calibration = "calibrations"'))
    used = calibration_for_rig(config, now=NOW)
    assert used.path == paths[0] and np.allclose(used.T_base_camera, np.eye(4))  # the newest for this rig


def test_calibrating_onto_a_pinned_file_moves_the_old_one_aside(tmp_path):
    from dataclasses import replace

    from calibration.file import keep_calibration

    pinned = tmp_path / "cal.toml"
    keep_calibration(make_calibration(created=NOW - timedelta(days=5)), pinned)
    keep_calibration(replace(make_calibration(created=NOW), sample_count=20), pinned)
    assert load_calibration(pinned).sample_count == 20
    assert load_calibration(tmp_path / "cal.2025-05-27T120000Z.toml").sample_count == 14


def test_a_folder_without_a_calibration_for_the_rig_says_how_to_make_one(tmp_path):
    (tmp_path / "calibrations").mkdir()
    config = load_config(real_rig_file(tmp_path, 'calibration = "calibrations"'))
    with pytest.raises(OgrgError, match=r"rig 'lab-panda': no calibration for it in .*calibrations: run `ogrg calibrate"):
        calibration_for_rig(config, now=NOW)


def test_another_camera_or_a_poor_residual_warns(tmp_path):
    from dataclasses import replace

    bad = replace(make_calibration(), camera_serial="111",
                  residuals=Residuals(reprojection_px=1.8, pnp_reprojection_px=0.2, spread_mm=0.4, spread_deg=0.05))
    save_calibration(bad, tmp_path / "cal.toml")
    path = real_rig_file(tmp_path, 'calibration = "cal.toml"')
    path.write_text(path.read_text() + 'serial = "999"\n')  # [camera] is the last section
    seen: list[str] = []
    calibration_for_rig(load_config(path), now=NOW, warn=seen.append)
    assert len(seen) == 2
    assert "made with camera 111, but [camera] serial is 999: recalibrate" in seen[0]
    assert "less accurate than a good one (reprojection 1.80 px > 1 px)" in seen[1]
