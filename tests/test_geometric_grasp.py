"""The geometric grasp: across the mask's narrow axis, width from depth, robust surface depth."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from ogrg_robot.grasp.geometric import GeometricGraspPredictor
from ogrg_robot.grasp.pose import grasp_pose_in_base
from ogrg_robot.hardware import CameraIntrinsics, RGBDFrame
from ogrg_robot.perception import Grounding

FX = 600.0
TOP_Z = 0.60  # the object's top surface, metres from the camera
TABLE_Z = 0.70  # the table, metres from the camera
INTR = CameraIntrinsics(FX, FX, 160.0, 120.0, 320, 240)
# Looking straight down from 0.7 m over (0.55, 0): image right = base -y, image down = base -x.
T_BASE_CAMERA = np.array([[0.0, -1.0, 0.0, 0.55], [-1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, TABLE_Z], [0, 0, 0, 1.0]])


def rotated_rectangle(length_px: float, width_px: float, long_axis_deg: float, centre=(160.0, 120.0)) -> np.ndarray:
    """Corners of a rectangle whose long axis is ``long_axis_deg`` CCW from image right, as seen."""
    a = math.radians(long_axis_deg)
    along = np.array([math.cos(a), -math.sin(a)])  # (du, dv): v points down
    across = np.array([math.sin(a), math.cos(a)])
    c = np.asarray(centre)
    return np.array([c + sa * length_px / 2 * along + sb * width_px / 2 * across
                     for sa, sb in ((1, 1), (1, -1), (-1, -1), (-1, 1))])


def frame_with(corners: np.ndarray, nan_fraction: float = 0.0, seed: int = 0) -> tuple[RGBDFrame, np.ndarray]:
    mask = np.zeros((INTR.height, INTR.width), np.uint8)
    cv2.fillPoly(mask, [np.round(corners * 16).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
    depth = np.full(mask.shape, TABLE_Z, np.float32)
    depth[mask > 0] = TOP_Z
    rng = np.random.default_rng(seed)
    depth[rng.random(mask.shape) < nan_fraction] = np.nan
    frame = RGBDFrame(rgb=np.zeros((*mask.shape, 3), np.uint8), depth=depth, intrinsics=INTR,
                      T_base_camera=T_BASE_CAMERA, timestamp=0.0)
    return frame, mask.astype(bool)


def angle_diff_mod_pi(a: float, b: float) -> float:
    return abs((a - b + math.pi / 2) % math.pi - math.pi / 2)


@pytest.mark.parametrize("long_axis_deg", [0.0, 17.0, 30.0, 45.0, 72.0, 90.0, 123.0, 160.0, -35.0])
def test_closes_across_the_minor_axis_with_the_right_width(long_axis_deg):
    width_px = 50  # 5 cm at 0.6 m with fx = 600
    frame, mask = frame_with(rotated_rectangle(130, width_px, long_axis_deg))
    g = GeometricGraspPredictor(margin=0.01).predict(frame, Grounding(mask=mask))
    assert g is not None
    expected = math.radians(long_axis_deg + 90.0)  # closing direction, CCW as seen
    assert math.degrees(angle_diff_mod_pi(g.angle, expected)) < 3.0
    assert -math.pi / 2 <= g.angle < math.pi / 2
    assert g.width == pytest.approx(0.05 + 0.01, abs=0.003)
    assert g.depth == pytest.approx(TOP_Z, abs=1e-6)
    assert math.hypot(g.u - 160.0, g.v - 120.0) < 1.5


def test_angle_convention_matches_the_pose_conversion():
    """A bar lying along image u is closed along image v, which is base x for this camera."""
    frame, mask = frame_with(rotated_rectangle(130, 40, 0.0))
    g = GeometricGraspPredictor().predict(frame, Grounding(mask=mask))
    assert abs(abs(g.angle) - math.pi / 2) < math.radians(2)
    T = grasp_pose_in_base(g, frame.intrinsics, frame.T_base_camera)
    closing = T[:3, 1]  # fingers close along tool y
    assert abs(closing[0]) > 0.99 and abs(closing[1]) < 0.05
    assert T[2, 3] == pytest.approx(0.1 - 0.015, abs=1e-3)  # 1.5 cm into a 10 cm tall object (FINGER_DEPTH_M)


def test_too_wide_or_empty_gives_no_grasp():
    frame, mask = frame_with(rotated_rectangle(140, 100, 20.0))  # 10 cm across its narrow side
    assert GeometricGraspPredictor(max_width=0.08).predict(frame, Grounding(mask=mask)) is None
    empty = np.zeros_like(mask)
    assert GeometricGraspPredictor().predict(frame, Grounding(mask=empty)) is None


def test_width_is_capped_at_the_opening():
    frame, mask = frame_with(rotated_rectangle(140, 76, 10.0))  # 7.6 cm + 1 cm margin > 8 cm
    g = GeometricGraspPredictor(max_width=0.08, margin=0.01).predict(frame, Grounding(mask=mask))
    assert g is not None and g.width == pytest.approx(0.08)


def test_depth_ignores_invalid_pixels():
    frame, mask = frame_with(rotated_rectangle(120, 50, 40.0), nan_fraction=0.4, seed=3)
    g = GeometricGraspPredictor().predict(frame, Grounding(mask=mask))
    assert g is not None and g.depth == pytest.approx(TOP_Z, abs=1e-6)
    all_nan = frame.depth.copy()
    all_nan[mask] = np.nan
    frame.depth = all_nan
    assert GeometricGraspPredictor().predict(frame, Grounding(mask=mask)) is None


def test_curved_mask_centre_lies_on_the_object():
    """A banana-like arc: its centroid is off the object; the grasp centre must not be."""
    mask = np.zeros((INTR.height, INTR.width), np.uint8)
    cv2.ellipse(mask, (160, 160), (90, 90), 0, 200, 340, 1, thickness=24)
    depth = np.where(mask > 0, TOP_Z, TABLE_Z).astype(np.float32)
    frame = RGBDFrame(rgb=np.zeros((*mask.shape, 3), np.uint8), depth=depth, intrinsics=INTR,
                      T_base_camera=T_BASE_CAMERA, timestamp=0.0)
    g = GeometricGraspPredictor().predict(frame, Grounding(mask=mask.astype(bool)))
    assert g is not None
    u, v = int(round(g.u)), int(round(g.v))
    assert mask[v, u] and mask[max(v - 6, 0):v + 7, u].sum() >= 10  # well inside the arc, not on its edge
    assert g.width == pytest.approx(0.024 + 0.01, abs=0.004)


def _square_with_neighbour(height: float, offsets: tuple[float, float]):
    """A 4 x 4 cm block, 3 cm tall (no narrow axis), and a box ``height`` tall beside it along image u.

    ``offsets``: the box's near and far sides, metres from the block's centre; 4 cm wide across.
    """
    frame, mask = frame_with(rotated_rectangle(40, 40, 0.0))
    frame.depth[mask] = TABLE_Z - 0.03
    z = TABLE_Z - height
    u0, u1 = (int(round(160 + d * FX / z)) for d in offsets)
    half = int(round(0.02 * FX / z))
    frame.depth[120 - half:120 + half, u0:u1] = z
    return frame, mask


def test_round_or_square_objects_are_taken_from_the_free_side():
    blind = GeometricGraspPredictor(hand=None)
    # A box where the open fingers would land (4-6 cm off the centre along u): turn away from it.
    frame, mask = _square_with_neighbour(0.05, (0.04, 0.06))
    assert math.degrees(angle_diff_mod_pi(blind.predict(frame, Grounding(mask=mask)).angle, 0.0)) < 1
    free = GeometricGraspPredictor().predict(frame, Grounding(mask=mask))
    assert math.degrees(angle_diff_mod_pi(free.angle, 0.0)) > 40
    # A tall box beyond the fingers but under the hand (8-10 cm off): also in the way.
    frame, mask = _square_with_neighbour(0.10, (0.08, 0.10))
    tall = GeometricGraspPredictor().predict(frame, Grounding(mask=mask))
    assert math.degrees(angle_diff_mod_pi(tall.angle, 0.0)) > 20
    # A low one there (4 cm): the hand passes over it (its underside is 3.5 cm above the fingers' centre).
    frame, mask = _square_with_neighbour(0.04, (0.08, 0.10))
    low = GeometricGraspPredictor().predict(frame, Grounding(mask=mask))
    assert math.degrees(angle_diff_mod_pi(low.angle, 0.0)) < 1


def test_elongated_objects_keep_closing_across_their_axis_even_when_crowded():
    frame, mask = frame_with(rotated_rectangle(130, 40, 0.0))
    frame.depth[:, :] = np.where(mask, TOP_Z, TABLE_Z - 0.10)  # everything around is tall: all blocked
    g = GeometricGraspPredictor().predict(frame, Grounding(mask=mask))
    assert g is not None and math.degrees(angle_diff_mod_pi(g.angle, math.pi / 2)) <= 20.0 + 1e-6


def test_sides_seen_in_perspective_do_not_widen_the_grasp():
    """A 5 cm wide, 10 cm tall box off the optical axis: the camera sees one side wall too."""
    cx, top_z = INTR.cx, TABLE_Z - 0.10
    x_left, x_right = -0.125, -0.075  # the box's sides, camera x (m): the right side faces the camera
    depth = np.full((INTR.height, INTR.width), TABLE_Z, np.float32)
    mask = np.zeros(depth.shape, bool)
    rows = slice(70, 170)  # 10 cm long at the top's depth
    u_top = (int(np.ceil(cx + FX * x_left / top_z)), int(np.floor(cx + FX * x_right / top_z)))
    u_wall_end = int(np.floor(cx + FX * x_right / TABLE_Z))
    depth[rows, u_top[0]:u_top[1] + 1] = top_z
    for u in range(u_top[1] + 1, u_wall_end + 1):  # the wall: x = x_right, depth from the top to the table
        depth[rows, u] = FX * x_right / (u - cx)
    mask[rows, u_top[0]:u_wall_end + 1] = True
    assert (u_wall_end - u_top[0] + 1) * top_z / FX > 0.058  # in pixels at the top's depth it looks 6 cm wide
    frame = RGBDFrame(rgb=np.zeros((*depth.shape, 3), np.uint8), depth=depth, intrinsics=INTR,
                      T_base_camera=T_BASE_CAMERA, timestamp=0.0)
    g = GeometricGraspPredictor(margin=0.01).predict(frame, Grounding(mask=mask))
    assert g is not None and math.degrees(angle_diff_mod_pi(g.angle, 0.0)) < 3
    assert g.width == pytest.approx(0.05 + 0.01, abs=0.003)
    assert g.depth == pytest.approx(top_z, abs=1e-3)
