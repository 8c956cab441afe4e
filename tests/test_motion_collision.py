"""Whole-arm collision checking of pick plans, and the rig's own tool in planning."""

from __future__ import annotations

import numpy as np
from test_motion_pick import grasp_at

from ogrg_robot.motion.collision import HeldBox
from ogrg_robot.motion.geometry import FRANKA_HAND, Obstacle, Tool
from ogrg_robot.motion.kinematics import ArmKinematics
from ogrg_robot.motion.limits import limits_for
from ogrg_robot.motion.pick import PickPlan, PlanFailure, plan_pick
from ogrg_robot.motion.trajectory import plan_joint_move
from ogrg_robot.rig import PANDA_HOME_Q, Workspace

HOME = np.array(PANDA_HOME_Q)
FOREARM = ("panda_link4", "panda_link5")
# A camera stand from the table up to 1 m at the left of the workspace, where the forearm swings by.
CAMERA_STAND = Obstacle("camera_stand", "cylinder", (0.35, 0.30, 0.5), radius=0.025, length=1.0)
# An elbow folded onto the upper arm, with the tool point inside the workspace: link 2 touches link 5.
FOLDED = np.array([0.0, -0.785, 1.434, -2.895, -1.53, 1.571, 0.785])


def plan(kin, limits, T, obstacles=(), workspace=Workspace(), **kwargs):
    checker = kin.collision_checker(workspace.table_z, obstacles, workspace.clearance)
    return plan_pick(T, HOME, kin, limits, workspace, 1.0, HOME, collision=checker, **kwargs)


def test_a_plan_whose_forearm_would_hit_a_camera_stand_is_refused_naming_the_link(kin, limits):
    T = grasp_at(0.55, 0.25, 0.03)
    assert plan(kin, limits, T).ok  # clear without the stand
    assert kin.collision_checker(0.0, (CAMERA_STAND,)).first_contact_path(HOME[None]) is None  # home is clear of it

    result = plan(kin, limits, T, obstacles=(CAMERA_STAND,))

    assert isinstance(result, PlanFailure)
    assert "obstacle 'camera_stand'" in result.reason
    assert result.reason.startswith("approach: ")
    assert any(f"{link} would hit obstacle 'camera_stand'" in result.reason for link in FOREARM), result.reason


def test_a_self_colliding_pose_is_refused_naming_both_links(kin, limits):
    checker = kin.collision_checker(0.0)
    assert limits.with_margin(0.02).contains(FOLDED)
    contact = checker.first_contact(plan_joint_move(HOME, FOLDED, limits, 1.0))
    assert contact is not None and {contact.first, contact.second} == {"panda_link2", "panda_link5"}

    # As the hand-over configuration of a pick, it is refused: the tool point alone (in the box) would pass.
    result = plan(kin, limits, grasp_at(0.55, 0.0, 0.03), handover_q=FOLDED)
    assert isinstance(result, PlanFailure)
    assert result.reason.startswith("handover: ")
    assert "panda_link2 would hit panda_link5" in result.reason or "panda_link5 would hit panda_link2" in result.reason
    assert "the arm would hit itself" in result.reason
    unchecked = plan_pick(grasp_at(0.55, 0.0, 0.03), HOME, kin, limits, Workspace(), 1.0, HOME, handover_q=FOLDED)
    assert unchecked.ok


def test_the_held_object_is_checked_from_the_grasp_to_the_release(kin, limits):
    T = grasp_at(0.55, 0.0, 0.10)  # a 10 cm object: it hangs 9.5 cm below the tool point once lifted
    handover = (0.45, -0.30, 0.40)
    clear = plan(kin, limits, T, handover_position=handover)
    assert isinstance(clear, PickPlan)
    carry = next(t for t in clear.trajectories() if t.label == "handover")
    # A lamp under the hand-over path: the fingers pass above it, the object they hold does not.
    lamp = Obstacle("lamp", "box", (0.468, -0.277, 0.317), size=(0.03, 0.03, 0.03))
    checker = kin.collision_checker(0.0, (lamp,))
    assert checker.first_contact(carry) is None
    held = HeldBox.from_grasp(clear.T_base_grasp_used, 0.0, 0.08, Workspace().floor_margin)
    contact = checker.first_contact(carry, held)
    assert contact is not None and (contact.first, contact.second) == ("the held object", "obstacle 'lamp'")

    result = plan(kin, limits, T, obstacles=(lamp,), handover_position=handover)
    assert isinstance(result, PlanFailure)
    assert result.reason.startswith("handover: the held object would hit obstacle 'lamp'"), result.reason


def test_a_contact_between_two_samples_is_found(kin, limits):
    """The path between samples is checked, not only the samples: a coarse path jumps over a thin wall."""
    q_a, q_b = HOME.copy(), HOME.copy()
    q_a[0], q_b[0] = -1.0, 1.0  # the arm swings about its base
    x, y, _ = kin.fk(HOME)[:3, 3]
    wall = Obstacle("thin wall", "box", (x, y, 0.55), size=(0.2, 0.004, 0.2))  # across the swing, in front
    checker = kin.collision_checker(0.0, (wall,))
    assert checker.first_contact_path(q_a[None]) is None and checker.first_contact_path(q_b[None]) is None
    contact = checker.first_contact_path(np.stack([q_a, q_b]))
    assert contact is not None and contact.second == "obstacle 'thin wall'"


def test_the_arm_keeps_its_clearance_from_the_table_while_the_fingers_go_down_to_it(kin, limits):
    T = grasp_at(0.55, 0.0, 0.02)  # fingertips 1.3 cm above the table, the hand's body about 7 cm
    assert plan(kin, limits, T, workspace=Workspace(clearance=0.01)).ok
    result = plan(kin, limits, T, workspace=Workspace(clearance=0.08))
    assert isinstance(result, PlanFailure)
    assert result.reason.startswith("descend: panda_hand would hit the table's clearance"), result.reason


def test_the_default_tool_numbers_are_the_urdf_hand(kin):
    """[tool]'s defaults describe the Franka Hand: planning with them is planning with panda_grasptarget."""
    with_tool = ArmKinematics(tool=FRANKA_HAND)
    rng = np.random.default_rng(1)
    lim = limits_for("panda")
    for _ in range(5):
        q = rng.uniform(lim.q_lo, lim.q_hi)
        np.testing.assert_allclose(with_tool.fk(q), kin.fk(q), atol=1e-9)
    assert with_tool.fingertip_beyond_tool == kin.fingertip_beyond_tool and with_tool.finger_travel == kin.finger_travel


def test_with_a_longer_tool_the_same_grasp_keeps_its_fingertips_above_the_table(kin, limits):
    """A soft gripper 6 cm longer than the Franka Hand, declared in [tool]: the plan keeps its real fingertips up."""
    long_tool = Tool(flange_to_tcp_xyz=(0.0, 0.0, 0.165), finger_length=0.08, body_width=0.1)
    long_kin = ArmKinematics(tool=long_tool)
    workspace = Workspace()
    floor = workspace.table_z + workspace.floor_margin
    T = grasp_at(0.55, 0.0, 0.015)

    def lowest_real_fingertip(q_path: np.ndarray) -> float:
        """The longer tool's fingertips, from where the flange really is."""
        flanges = [long_kin.frame_pose(q, ArmKinematics.FLANGE_FRAME) for q in q_path]
        return min(long_kin.fingertip_points(F @ long_tool.T_flange_tcp)[:, 2].min() for F in flanges)

    planned = plan(long_kin, limits, T, workspace=workspace)
    assert isinstance(planned, PickPlan), getattr(planned, "reason", "")
    assert min(lowest_real_fingertip(t.q[::4]) for t in planned.trajectories()) >= floor - 1e-6

    # Planned as today, for the Franka Hand's tool point, the same grasp drives the longer fingers into the table.
    as_hand = plan(kin, limits, T, workspace=workspace)
    assert isinstance(as_hand, PickPlan)
    assert lowest_real_fingertip(as_hand.q_grasp[None]) < workspace.table_z - 0.04


def test_a_longer_tool_replaces_the_hands_collision_bodies(kin, limits):
    long_kin = ArmKinematics(tool=Tool(flange_to_tcp_xyz=(0.0, 0.0, 0.165), finger_length=0.08, body_width=0.1))
    names = {o.name for o in long_kin.collision_checker(0.0).geom.geometryObjects}
    assert {"tool_body", "tool_finger_left", "tool_finger_right"} <= names
    assert not any(n.startswith(("panda_hand", "panda_leftfinger", "panda_rightfinger")) for n in names)
