"""The checked pick turns a blocked MGN grasp: the MGN's rotations are 30 degrees apart, a box lies anywhere."""

import math

import numpy as np
from test_grasp_depth import pick_at

from ogrg_robot.grasp.pose import grasp_pose_in_base
from ogrg_robot.hardware import RGBDFrame
from ogrg_robot.model.mgn_grasp import first_free
from ogrg_robot.perception import PixelGrasp
from ogrg_robot.rig import PANDA_HOME_Q, sim_config
from ogrg_robot.sim.rig import SimRig, open_sim_rig
from ogrg_robot.sim.spec import PlacedObject, SceneSpec

BOX = "sugar_box"  # 9 x 4 cm seen from above, 7 cm tall
CAN = "soup_can"  # 6.4 cm across, 10 cm tall: a neighbour the open fingers must not land on
BOX_YAW = 0.3  # rad


def _image_angle(frame: RGBDFrame, p_base: np.ndarray, direction_base: np.ndarray) -> float:
    """The image angle (perception.PixelGrasp's convention) of a base-frame direction at ``p_base``."""
    T_camera_base = np.linalg.inv(frame.T_base_camera)
    k = frame.intrinsics

    def project(p: np.ndarray) -> np.ndarray:
        c = T_camera_base[:3, :3] @ p + T_camera_base[:3, 3]
        return np.array([k.fx * c[0] / c[2] + k.cx, k.fy * c[1] / c[2] + k.cy])

    du, dv = project(p_base + 0.05 * direction_base) - project(p_base)
    return math.atan2(-dv, du)


def _pick(rig: SimRig, frame: RGBDFrame, grasp: PixelGrasp, instance_id: int) -> str:
    rig.world.reset_robot(PANDA_HOME_Q, finger_opening=0.04)
    return pick_at(rig, grasp_pose_in_base(grasp, frame.intrinsics, frame.T_base_camera), instance_id)


def _scene() -> SceneSpec:
    """The box, and a can beside it where one open finger lands when the hand closes 15 degrees off the box's
    short side; turned onto the short side, the finger passes the can."""
    closing = BOX_YAW + math.pi / 2 + math.radians(15.0)  # base frame: the box's short side turned by 15 degrees
    along, across = np.array([math.cos(closing), math.sin(closing)]), np.array([-math.sin(closing), math.cos(closing)])
    x, y = np.array([0.5, 0.0]) + 0.06 * along + 0.04 * across
    return SceneSpec(objects=(PlacedObject(BOX, 0.5, 0.0, BOX_YAW), PlacedObject(CAN, float(x), float(y), 0.0)))


def _box_id(rig: SimRig) -> int:
    (box,) = [o for o in rig.world.objects() if o.name == BOX]
    return box.instance_id


def _seen(rig: SimRig) -> tuple[RGBDFrame, np.ndarray, PixelGrasp, float]:
    """The frame, the box's mask, a grasp on its centre 15 degrees off its short side (as the MGN's nearest
    rotation can be: they are 30 degrees apart), and the short side's image angle."""
    rig.world.load_scene(_scene())
    rig.world.reset_robot(PANDA_HOME_Q, finger_opening=0.04)
    frame = rig.camera.capture()
    pose = rig.world.pose(_box_id(rig))
    short_side = _image_angle(frame, pose[:3, 3], pose[:3, 1])  # the box's y: its 4 cm side
    mask = frame.segmentation == _box_id(rig)
    v, u = (float(c) for c in np.argwhere(mask).mean(axis=0))
    grasp = PixelGrasp(u=u, v=v, angle=short_side + math.radians(15.0), width=0.08,
                       depth=float(np.median(frame.depth[mask])))
    return frame, mask, grasp, short_side


def test_a_grasp_15_degrees_off_a_box_blocked_by_its_neighbour_is_turned_free_and_lifts_it():
    rig = open_sim_rig(sim_config())
    try:
        frame, mask, mgn_grasp, short_side = _seen(rig)
        # As the MGN would give it, one open finger lands on the can.
        assert _pick(rig, frame, mgn_grasp, _box_id(rig)) == "blocked"
        # Without the turns the checked pick has nothing else to offer.
        assert first_free([mgn_grasp], frame, mask, nudges_deg=()) is mgn_grasp
        picked = first_free([mgn_grasp], frame, mask)
        assert abs(math.remainder(picked.angle - short_side, math.pi)) < math.radians(1.0)  # turned onto the short side
        assert (picked.u, picked.v, picked.depth) == (mgn_grasp.u, mgn_grasp.v, mgn_grasp.depth)
        rig.world.load_scene(_scene())  # the scene as it was before the blocked attempt
        assert _pick(rig, frame, picked, _box_id(rig)) == "lifted"
    finally:
        rig.close()
