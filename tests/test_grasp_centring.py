"""A grasp is centred across the object on its top: a camera beside the table sees only the object's near side.

The reference is the simulator's pose of the object, which the centring never reads: a grasp is placed on the mask
where the MGN's picks on a tilted rig went, centred, and picked in pybullet.
"""

import math
from pathlib import Path

import numpy as np
import pytest
from test_checked_pick_turns import _image_angle
from test_grasp_depth import pick_at

from ogrg_robot.canonical import CanonicalView
from ogrg_robot.grasp.centring import centre_on_top
from ogrg_robot.grasp.geometric import ObjectPoints
from ogrg_robot.grasp.pose import grasp_pose_in_base
from ogrg_robot.hardware import RGBDFrame
from ogrg_robot.perception import PixelGrasp
from ogrg_robot.rig import PANDA_HOME_Q, load_config, open_rig, sim_config
from ogrg_robot.sim.rig import SimRig, open_sim_rig
from ogrg_robot.sim.spec import PlacedObject, SceneSpec

ROOT = Path(__file__).resolve().parents[1]
BALL = "baseball"  # 7 cm across: the open fingers' inner faces are 7.2 cm apart
BALL_XY = (0.5, 0.0)


def _tilted_rig(tmp_path: Path) -> SimRig:
    """rigs/shifts/tilt55.toml's camera (55 degrees from vertical, beside the table) without its depth noise."""
    text = (ROOT / "rigs/shifts/tilt55.toml").read_text()
    path = tmp_path / "tilt55.toml"
    path.write_text(text.replace('depth_noise = "stereo"', 'depth_noise = "none"'))
    rig = open_rig(load_config(path))
    assert isinstance(rig, SimRig)
    return rig


def _seen_ball(rig: SimRig) -> tuple[RGBDFrame, np.ndarray, int, np.ndarray]:
    """The model's view of a lone ball, its mask there, its id and its true centre."""
    rig.world.load_scene(SceneSpec(objects=(PlacedObject(BALL, *BALL_XY, 0.0),)))
    rig.world.reset_robot(PANDA_HOME_Q, finger_opening=0.04)
    camera_frame = rig.camera.capture()
    frame = CanonicalView.look_down(rig.config.workspace.table_z).apply(camera_frame)
    (ball,) = rig.world.objects()
    return frame, frame.segmentation == ball.instance_id, ball.instance_id, rig.world.pose(ball.instance_id)[:3, 3]


def _grasp_at(frame: RGBDFrame, mask: np.ndarray, xy: np.ndarray, closing_base: np.ndarray) -> PixelGrasp:
    """A grasp on the mask pixel whose point lies nearest the base-frame ``xy``, closing along ``closing_base``."""
    seen = ObjectPoints(frame, mask)
    i = int(np.argmin(((seen.points[:, :2] - xy) ** 2).sum(axis=1)))
    u, v = (int(c) for c in seen.pixels[i])
    return PixelGrasp(u=float(u), v=float(v), angle=_image_angle(frame, seen.points[i], closing_base), width=0.08,
                      depth=float(frame.depth[v, u]))


def _offsets(grasp: PixelGrasp, frame: RGBDFrame, centre: np.ndarray) -> tuple[float, float]:
    """How far the grasp's tool centre is from ``centre``: across (along the closing direction) and along it."""
    T = grasp_pose_in_base(grasp, frame.intrinsics, frame.T_base_camera)
    d = T[:2, 3] - centre[:2]
    return float(d @ T[:2, 1]), float(d @ T[:2, 0])


def _pick(rig: SimRig, frame: RGBDFrame, grasp: PixelGrasp, instance_id: int) -> str:
    rig.world.load_scene(SceneSpec(objects=(PlacedObject(BALL, *BALL_XY, 0.0),)))  # as it was when seen
    rig.world.reset_robot(PANDA_HOME_Q, finger_opening=0.04)
    return pick_at(rig, grasp_pose_in_base(grasp, frame.intrinsics, frame.T_base_camera), instance_id)


def test_on_a_55_degree_rig_a_grasp_towards_the_camera_lands_on_the_ball_and_centred_lifts_it(tmp_path):
    rig = _tilted_rig(tmp_path)
    try:
        frame, mask, ball, centre = _seen_ball(rig)
        camera = rig.camera.capture().T_base_camera[:3, 3]
        line_of_sight = (centre - camera)[:2] / np.linalg.norm((centre - camera)[:2])
        closing = np.array([*line_of_sight, 0.0])  # the far finger comes down on the hidden far half
        points = ObjectPoints(frame, mask)
        # Where the MGN's picks on this rig went in the grasps lost going down: 1.0-2.4 cm towards the camera.
        for towards_camera in (0.005, 0.012, 0.02):
            seen = _grasp_at(frame, mask, centre[:2] - towards_camera * line_of_sight, closing)
            assert _offsets(seen, frame, centre)[0] < -towards_camera + 0.002
            centred = centre_on_top(seen, frame, points.points, points.pixels, rig.config.workspace.table_z)
            across, along = _offsets(centred, frame, centre)
            assert abs(across) < 0.003, (towards_camera, across)
            assert abs(along - _offsets(seen, frame, centre)[1]) < 0.003  # moved across only
            assert math.isclose(centred.angle, seen.angle) and centred.width == seen.width
        seen = _grasp_at(frame, mask, centre[:2] - 0.012 * line_of_sight, closing)
        assert _pick(rig, frame, seen, ball) == "blocked"
        centred = centre_on_top(seen, frame, points.points, points.pixels, rig.config.workspace.table_z)
        assert _pick(rig, frame, centred, ball) == "lifted"
    finally:
        rig.close()


@pytest.fixture(scope="module")
def seen_from_above():
    """A lone ball seen by the look-down training camera, and a grasp on the mask pixel over its centre."""
    rig = open_sim_rig(sim_config())
    try:
        frame, mask, _, centre = _seen_ball(rig)
    finally:
        rig.close()
    return frame, mask, centre, _grasp_at(frame, mask, centre[:2], np.array([1.0, 0.0, 0.0]))


def test_seen_from_straight_above_a_grasp_on_the_balls_middle_stays_there(seen_from_above):
    frame, mask, centre, seen = seen_from_above
    points = ObjectPoints(frame, mask)
    centred = centre_on_top(seen, frame, points.points, points.pixels)
    assert abs(_offsets(seen, frame, centre)[0]) < 0.003
    assert abs(_offsets(centred, frame, centre)[0]) < 0.003
    assert np.hypot(centred.u - seen.u, centred.v - seen.v) <= 2.0


def test_a_grasp_with_too_few_points_under_its_path_is_left_as_it_is(seen_from_above):
    frame, mask, _, seen = seen_from_above
    assert centre_on_top(seen, frame, np.zeros((0, 3)), np.zeros((0, 2), dtype=int)) is seen
    points = ObjectPoints(frame, mask)
    far_away = points.points + np.array([0.0, 0.3, 0.0])  # nothing under the fingers' path
    assert centre_on_top(seen, frame, far_away, points.pixels) is seen
