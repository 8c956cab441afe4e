"""The RealSense driver against librealsense itself: frames injected through ``rs.software_device``.

The scene seen by the depth camera: a wall at 1.0 m with a box face at 0.6 m and a patch
the sensor could not read (0). The depth camera has other intrinsics than the colour
camera and sits 15 mm beside it, as on a D435, so only a correct alignment puts the box
where the colour camera sees it. Depth units are 0.1 mm (a D405's): only a driver that
reads the scale from the device gets metres right.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest

from drivers.realsense import RealSenseCamera, RealSenseConfig, SoftwareRealSense, save_frame_npz
from ogrg_robot.errors import DriverError, OgrgError
from ogrg_robot.hardware import CameraIntrinsics, RGBDFrame
from ogrg_robot.registry import load_driver, parse_config

COLOR = CameraIntrinsics(fx=80.0, fy=80.0, cx=48.0, cy=36.0, width=96, height=72)
DEPTH = CameraIntrinsics(fx=70.0, fy=70.0, cx=40.0, cy=30.0, width=80, height=60)
BASELINE = 0.015  # m: depth camera origin in the colour frame, along x
WALL, BOX = 1.0, 0.6  # m
BOX_PIXELS = (slice(20, 30), slice(30, 40))  # depth image rows, columns
HOLE_PIXELS = (slice(50, 54), slice(10, 14))


def _scene() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    depth = np.full((DEPTH.height, DEPTH.width), WALL)
    depth[BOX_PIXELS] = BOX
    depth[HOLE_PIXELS] = np.nan  # written as 0, librealsense's "no reading"
    rgb = np.zeros((COLOR.height, COLOR.width, 3), np.uint8)
    rgb[..., 0] = np.arange(COLOR.width, dtype=np.uint8)[None, :] * 2
    rgb[..., 1] = np.arange(COLOR.height, dtype=np.uint8)[:, None] * 3
    T_color_depth = np.eye(4)
    T_color_depth[0, 3] = BASELINE
    return rgb, depth, T_color_depth


def _depth_pixel_in_colour(u: float, v: float, z: float) -> tuple[float, float]:
    """Where the colour camera sees the point behind depth pixel edge (u, v) at depth z."""
    x = (u - DEPTH.cx) * z / DEPTH.fx + BASELINE
    y = (v - DEPTH.cy) * z / DEPTH.fy
    return COLOR.fx * x / z + COLOR.cx, COLOR.fy * y / z + COLOR.cy


@pytest.fixture
def software():
    rgb, depth, T = _scene()
    sw = SoftwareRealSense(rgb, depth, COLOR, DEPTH, T_color_depth=T, depth_units=1e-4, fps=30, serial="sw-435")
    yield sw
    sw.stop_streaming()


@pytest.fixture
def camera(software):
    cam = RealSenseCamera(device=software.device, width=COLOR.width, height=COLOR.height, depth_width=DEPTH.width,
                          depth_height=DEPTH.height, fps=30, timeout_s=1.0, warmup_frames=2)
    software.start_streaming()
    cam.connect()
    yield cam
    cam.disconnect()


def test_rig_file_driver_name_loads_the_camera():
    assert load_driver("camera", "realsense") is RealSenseCamera and RealSenseCamera.config_class is RealSenseConfig


def test_intrinsics_and_depth_scale_come_from_the_device(camera):
    assert camera.intrinsics == COLOR  # the colour stream's: depth is aligned to it
    assert camera.depth_scale == pytest.approx(1e-4)
    assert camera.serial == "sw-435"


def test_frames_are_aligned_to_colour_in_metres(camera):
    T_base_camera = np.eye(4)
    T_base_camera[:3, 3] = [0.5, 0.0, 0.8]
    camera.T_base_camera = T_base_camera
    frame = camera.capture()
    assert isinstance(frame, RGBDFrame)
    rgb, _, _ = _scene()
    np.testing.assert_array_equal(frame.rgb, rgb)  # colour is the reference image, untouched
    assert frame.depth.dtype == np.float32 and frame.depth.shape == (COLOR.height, COLOR.width)
    np.testing.assert_array_equal(frame.T_base_camera, T_base_camera)
    assert frame.intrinsics == COLOR

    # The box face, where the colour camera sees it (not where the depth camera had it).
    (u0, v0), (u1, v1) = _depth_pixel_in_colour(30, 20, BOX), _depth_pixel_in_colour(40, 30, BOX)
    box = frame.depth[int(np.ceil(v0)) + 1:int(v1) - 1, int(np.ceil(u0)) + 1:int(u1) - 1]
    assert box.size > 40
    np.testing.assert_allclose(box, BOX, atol=2e-4)
    # Unshifted depth pixel coordinates would put the box 6 px further left: that wall is at 1 m.
    assert frame.depth[30, int(u0) - 4] == pytest.approx(WALL, abs=2e-4)
    # Wall away from the box and the hole.
    np.testing.assert_allclose(frame.depth[5:15, 60:90], WALL, atol=2e-4)


def test_holes_and_unseen_pixels_are_nan_not_zero(camera):
    frame = camera.capture()
    assert not np.any(frame.depth == 0)
    (u0, v0), (u1, v1) = _depth_pixel_in_colour(10, 50, WALL), _depth_pixel_in_colour(14, 54, WALL)
    hole = frame.depth[int(np.ceil(v0)) + 1:int(v1), int(np.ceil(u0)) + 1:int(u1)]
    assert hole.size >= 6 and np.all(np.isnan(hole))
    # The depth camera's view starts 2.5 colour pixels in from the left edge: column 0 has no depth.
    left_edge, _ = _depth_pixel_in_colour(0, 30, WALL)
    assert left_edge > 1.5
    assert np.all(np.isnan(frame.depth[:, 0]))


def test_capture_returns_a_frame_newer_than_the_call(software):
    cam = RealSenseCamera(device=software.device, width=COLOR.width, height=COLOR.height, depth_width=DEPTH.width,
                          depth_height=DEPTH.height, timeout_s=2.0, warmup_frames=0)
    cam.connect()
    try:
        for _ in range(3):
            software.push()  # frames queued before the call
        rgb, depth, _ = _scene()
        moved = depth.copy()
        moved[:] = 0.9

        def later() -> None:
            software.set_images(rgb, moved)
            software.push()

        timer = threading.Timer(0.2, later)
        timer.start()
        frame = cam.capture()
        timer.join()
        np.testing.assert_allclose(frame.depth[5:15, 60:90], 0.9, atol=2e-4)
    finally:
        cam.disconnect()


@pytest.mark.slow
def test_frames_that_stop_give_a_clear_timeout(camera, software):
    camera.capture()
    software.stop_streaming()  # the cable is pulled
    with pytest.raises(DriverError, match=r"RealSense sw-435 sent no frames for 1 s; check the USB 3 cable"):
        camera.capture()


def test_a_stream_the_camera_does_not_offer_is_named(software):
    cam = RealSenseCamera(device=software.device, width=1280, height=720, depth_width=DEPTH.width,
                          depth_height=DEPTH.height, warmup_frames=0)
    with pytest.raises(DriverError, match=r"offers no 1280x720@30 rgb8 color stream \(offered: 96x72@30 rgb8\)"):
        cam.connect()


def test_replaying_a_recorded_frame_from_the_rig_file(tmp_path):
    rgb, _, _ = _scene()
    depth = np.full((COLOR.height, COLOR.width), 0.75, np.float32)
    depth[10:14, 20:30] = np.nan
    recorded = RGBDFrame(rgb=rgb, depth=depth, intrinsics=COLOR, T_base_camera=np.eye(4), timestamp=0.0)
    path = save_frame_npz(recorded, tmp_path / "frame.npz")
    cam = RealSenseCamera.from_config(RealSenseConfig(software=str(path), timeout_s=1.0))
    cam.connect()
    try:
        frame = cam.capture()
    finally:
        cam.disconnect()
    assert frame.intrinsics == COLOR
    np.testing.assert_array_equal(frame.rgb, rgb)
    np.testing.assert_array_equal(np.isnan(frame.depth), np.isnan(depth))
    np.testing.assert_allclose(frame.depth[~np.isnan(depth)], 0.75, atol=1e-3)


def test_bad_sections_are_refused(tmp_path):
    with pytest.raises(OgrgError, match=r"\[camera\] has unknown key 'exposure'; allowed: driver, serial, width, "):
        parse_config(RealSenseConfig, {"serial": "123", "exposure": 3}, "[camera]", ("driver",))
    with pytest.raises(OgrgError, match=r"\[camera\] serial must be a string, got 123"):
        parse_config(RealSenseConfig, {"serial": 123}, "[camera]", ("driver",))
    with pytest.raises(OgrgError, match="no such file"):
        RealSenseCamera.from_config(RealSenseConfig(software=str(tmp_path / "missing.npz")))
