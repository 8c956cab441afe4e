"""How deep the fingers go: above a round object's widest part, where the open hand clears it with room to spare."""

import numpy as np
import pytest

from ogrg_robot.errors import DriverError
from ogrg_robot.grasp.pose import FINGER_DEPTH_M, LABEL_FINGER_DEPTH_M, grasp_pose_in_base
from ogrg_robot.hardware import CameraIntrinsics
from ogrg_robot.motion.execute import execute_plan
from ogrg_robot.motion.kinematics import ArmKinematics
from ogrg_robot.motion.limits import limits_for
from ogrg_robot.motion.pick import PlanFailure, plan_pick
from ogrg_robot.perception import PixelGrasp
from ogrg_robot.rig import PANDA_HOME_Q, sim_config
from ogrg_robot.sim import catalog
from ogrg_robot.sim.rig import SimRig, open_sim_rig
from ogrg_robot.sim.spec import PlacedObject, SceneSpec

INTRINSICS = CameraIntrinsics(width=320, height=240, fx=369.3, fy=369.3, cx=159.5, cy=119.5)
CAMERA_Z = 0.75
BALL = catalog.get("baseball")  # 7 cm across; the open fingers' inner faces are 7.2 cm apart


def _looking_down_at(x: float, y: float) -> np.ndarray:
    """T_base_camera of a camera 0.75 m straight above (x, y), as the simulated rig's."""
    return np.array([[0.0, -1.0, 0.0, x], [-1.0, 0.0, 0.0, y], [0.0, 0.0, -1.0, CAMERA_Z], [0.0, 0.0, 0.0, 1.0]])


def test_the_fingers_close_finger_depth_below_the_seen_top_but_never_below_half_the_height():
    T_cam = _looking_down_at(0.5, 0.0)
    top = PixelGrasp(u=159.5, v=119.5, angle=0.0, width=0.07, depth=CAMERA_Z - 0.10)  # a 10 cm tall box's top
    assert grasp_pose_in_base(top, INTRINSICS, T_cam)[2, 3] == pytest.approx(0.10 - FINGER_DEPTH_M)
    low = PixelGrasp(u=159.5, v=119.5, angle=0.0, width=0.07, depth=CAMERA_Z - 0.02)  # a 2 cm tall soap bar
    assert grasp_pose_in_base(low, INTRINSICS, T_cam)[2, 3] == pytest.approx(0.015)
    # With the fingertips 1.1 cm below the tool, a 7 cm ball is closed on above its widest part.
    ball = PixelGrasp(u=159.5, v=119.5, angle=0.0, width=0.07, depth=CAMERA_Z - BALL.height)
    assert grasp_pose_in_base(ball, INTRINSICS, T_cam)[2, 3] - 0.011 > BALL.height / 2


def _pick_ball(off_centre: float, depth_into_object: float) -> str:
    rig = open_sim_rig(sim_config())
    try:
        rig.world.load_scene(SceneSpec(objects=(PlacedObject(BALL.name, 0.5, 0.0, 0.0),)))
        rig.world.reset_robot(PANDA_HOME_Q, finger_opening=0.04)
        ball = rig.world.objects()[0]
        x, y = ball.position[:2]
        seen = PixelGrasp(u=159.5, v=119.5, angle=0.0, width=0.07, depth=CAMERA_Z - BALL.height)
        T = grasp_pose_in_base(seen, INTRINSICS, _looking_down_at(x, y), depth_into_object=depth_into_object)
        T[:3, 3] += off_centre * T[:3, 1]  # off the ball's centre along the closing direction
        return pick_at(rig, T, ball.instance_id)
    finally:
        rig.close()


def pick_at(rig: SimRig, T_base_tool: np.ndarray, instance_id: int) -> str:
    """Plan and run a pick at ``T_base_tool`` on the simulated rig: "lifted", "not lifted" or "blocked"."""
    plan = plan_pick(T_base_tool, np.asarray(PANDA_HOME_Q), ArmKinematics(), limits_for(rig.arm.model),
                     rig.config.workspace, 1.0, np.asarray(PANDA_HOME_Q))
    assert not isinstance(plan, PlanFailure), plan
    try:
        lifted = execute_plan(plan, rig.arm, rig.gripper, lifted=rig.world.lifted, stop_at_verify=True,
                              teleport_approach=rig.world.reset_robot)
    except DriverError:
        return "blocked"
    return "lifted" if instance_id in lifted else "not lifted"


def test_a_grasp_8_mm_off_a_balls_centre_lifts_it_where_the_collected_depth_was_blocked():
    # The collected attempts' 2.5 cm put the fingertips past the ball's widest part: the open finger lands on it.
    assert _pick_ball(0.008, LABEL_FINGER_DEPTH_M) == "blocked"
    assert _pick_ball(0.008, FINGER_DEPTH_M) == "lifted"
    assert _pick_ball(0.0, FINGER_DEPTH_M) == "lifted"
