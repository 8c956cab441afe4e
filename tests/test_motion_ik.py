"""Pinocchio kinematics: IK round trips, reported failures, and the tool-axis convention."""

from __future__ import annotations

import numpy as np
import pytest

from ogrg_robot.assets import panda_urdf_path
from ogrg_robot.grasp.pose import top_down_pose
from ogrg_robot.motion.kinematics import (
    FINGERTIP_BEYOND_TOOL,
    IK_POSITION_TOL,
    IK_ROTATION_TOL,
    ArmKinematics,
    pose_error,
)
from ogrg_robot.rig import PANDA_HOME_Q
from ogrg_robot.sim.spec import WORKSPACE_X, WORKSPACE_Y

HOME = np.array(PANDA_HOME_Q)


def test_model_has_seven_arm_joints_and_two_fixed_fingers(kin):
    assert kin.model.nq == 9
    assert kin.fk(HOME).shape == (4, 4)


def test_ik_round_trip_on_random_reachable_targets(kin, limits):
    """fk(ik(T)) is within 1 mm / 0.5 deg of T whenever IK says success, and IK fails rarely."""
    rng = np.random.default_rng(7)
    successes = 0
    n = 40
    for _ in range(n):
        q_true = rng.uniform(limits.q_lo, limits.q_hi)  # reachable by construction
        T = kin.fk(q_true)
        result = kin.ik(T, HOME, limits)
        dp, dr = pose_error(kin.fk(result.q), T)  # measured here, not trusted from the result
        assert limits.contains(result.q)
        assert result.success == (dp <= IK_POSITION_TOL and dr <= IK_ROTATION_TOL)
        assert result.position_error_m == pytest.approx(dp, abs=1e-6)
        assert result.rotation_error_rad == pytest.approx(dr, abs=1e-6)
        successes += result.success
    # Random configurations include awkward ones pressed against joint limits; a handful may
    # be reported as failures, but never most of them.
    assert successes >= 0.9 * n


def test_ik_solves_every_top_down_grasp_over_the_scene_area(kin, limits):
    """The grasps the loop asks for (tool down, any yaw, anywhere objects are placed) all solve."""
    rng = np.random.default_rng(11)
    flip = np.diag([-1.0, -1.0, 1.0, 1.0])
    for x in np.linspace(*WORKSPACE_X, 4):
        for y in np.linspace(*WORKSPACE_Y, 4):
            for z in (0.015, 0.15):
                angle = rng.uniform(-np.pi, np.pi)
                T = top_down_pose(np.array([x, y, z]), np.array([np.cos(angle), np.sin(angle), 0.0]))
                # The gripper is symmetric: one of the two yaws must be solvable.
                results = [kin.ik(T_try, HOME, limits) for T_try in (T, T @ flip)]
                assert any(r.success for r in results), (x, y, z, angle)
                for T_try, r in zip((T, T @ flip), results):
                    if r.success:
                        dp, dr = pose_error(kin.fk(r.q), T_try)
                        assert dp <= IK_POSITION_TOL and dr <= IK_ROTATION_TOL


def test_ik_from_a_nearby_seed_stays_near_it(kin, limits):
    q_near = HOME + np.array([0.1, -0.05, 0.05, 0.1, -0.05, 0.05, 0.1])
    result = kin.ik(kin.fk(q_near), HOME, limits)
    assert result.success
    # The arm is redundant (7 joints for 6 constraints), so IK need not return q_near itself,
    # but it must stay on the seed's branch: no joint far from where it started.
    assert np.abs(result.q - q_near).max() < 0.3


def test_unreachable_target_is_a_reported_failure(kin, limits):
    T = np.eye(4)
    T[:3, 3] = [2.0, 0.0, 0.5]  # 2 m away: beyond the Panda's ~0.85 m reach
    result = kin.ik(T, HOME, limits, restarts=3)
    assert not result.success
    assert not result  # the result is falsy when IK failed
    assert result.position_error_m > 0.5
    assert limits.contains(result.q)
    assert result.iterations > 0


def test_ik_rejects_a_matrix_that_is_not_a_pose(kin, limits):
    T = np.eye(4)
    T[:3, :3] *= 2.0
    with pytest.raises(ValueError, match="rotation"):
        kin.ik(T, HOME, limits)


def test_fingers_close_along_tool_y_and_tool_z_points_to_the_fingertips(kin):
    """The convention grasp/pose.py relies on, read from the URDF's finger joints."""
    q = HOME + np.array([0.3, 0.2, -0.1, 0.2, 0.4, -0.3, 0.5])  # any configuration
    T_tool = kin.fk(q)
    T_tool_base = np.linalg.inv(T_tool)

    def in_tool(frame: str) -> np.ndarray:
        return (T_tool_base @ kin.frame_pose(q, frame))[:3, 3]

    left, right, hand = in_tool("panda_leftfinger"), in_tool("panda_rightfinger"), in_tool("panda_hand")
    # The fingers sit symmetrically on tool y (left at +y) and move along it.
    assert left[1] > 0.01 and right[1] < -0.01
    np.testing.assert_allclose(left[[0, 2]], right[[0, 2]], atol=1e-9)
    np.testing.assert_allclose(left[0], 0.0, atol=1e-9)
    np.testing.assert_allclose(hand[:2], 0.0, atol=1e-9)
    # The hand lies behind the tool point along -z: tool z points out of the hand.
    assert hand[2] < -0.05
    # Opening the fingers moves the left one along tool +y.
    closed = ArmKinematics(finger_opening=0.0)
    left_closed = (T_tool_base @ closed.frame_pose(q, "panda_leftfinger"))[:3, 3]
    np.testing.assert_allclose(left - left_closed, [0.0, 0.04, 0.0], atol=1e-9)


def test_top_down_pose_from_grasp_module_matches_the_tool_axes(kin, limits):
    """top_down_pose(p, d): after IK the fingers really close along d, pointing down at p."""
    p = np.array([0.55, 0.05, 0.03])
    d = np.array([np.cos(0.6), np.sin(0.6), 0.0])
    T = top_down_pose(p, d)
    result = kin.ik(T, HOME, limits)
    assert result.success
    q = result.q
    left = kin.frame_pose(q, "panda_leftfinger")[:3, 3]
    right = kin.frame_pose(q, "panda_rightfinger")[:3, 3]
    hand = kin.frame_pose(q, "panda_hand")[:3, 3]
    closing = (left - right) / np.linalg.norm(left - right)
    assert abs(closing @ d) > 0.999  # the fingers close along the requested direction
    assert hand[2] > p[2] + 0.05  # the hand is above the grasp point: the tool points down
    np.testing.assert_allclose(kin.fk(q)[:3, 3], p, atol=IK_POSITION_TOL)


def test_fingertip_offset_matches_the_finger_mesh(kin):
    """FINGERTIP_BEYOND_TOOL is where the finger collision mesh really ends, along tool z."""
    mesh = panda_urdf_path().parent / "meshes" / "collision" / "finger.obj"
    lines = [line for line in mesh.read_text().splitlines() if line.startswith("v ")]
    vertices = np.array([[float(v) for v in line.split()[1:4]] for line in lines])
    T_tool_finger = np.linalg.inv(kin.fk(HOME)) @ kin.frame_pose(HOME, "panda_leftfinger")
    np.testing.assert_allclose(T_tool_finger[:3, :3], np.eye(3), atol=1e-9)  # finger z is tool z
    tip_z = T_tool_finger[2, 3] + vertices[:, 2].max()
    assert tip_z == pytest.approx(FINGERTIP_BEYOND_TOOL, abs=2e-4)
    tips = kin.fingertip_points(kin.fk(HOME))
    np.testing.assert_allclose(tips[:, 2], kin.fk(HOME)[2, 3] - FINGERTIP_BEYOND_TOOL, atol=1e-3)
