"""The pick plan: steps in order, safe and continuous trajectories, vertical descend/lift, failures as values."""

from __future__ import annotations

import numpy as np
import pytest

from ogrg_robot.grasp.pose import top_down_pose
from ogrg_robot.motion.kinematics import IK_POSITION_TOL, IK_ROTATION_TOL, pose_error
from ogrg_robot.motion.pick import GripperCommand, Move, PickPlan, PlanFailure, Verify, plan_pick
from ogrg_robot.rig import PANDA_HOME_Q, Workspace

HOME = np.array(PANDA_HOME_Q)
FLIP = np.diag([-1.0, -1.0, 1.0, 1.0])  # a turn by pi about tool z
EXPECTED_STEPS = [
    (GripperCommand, "open"),
    (Move, "approach"),
    (Move, "descend"),
    (GripperCommand, "grasp"),
    (Move, "lift"),
    (Verify, "verify"),
    (Move, "handover"),
    (GripperCommand, "release"),
    (Move, "home"),
]


def grasp_at(x, y, z, angle=np.pi / 2):
    return top_down_pose(np.array([x, y, z]), np.array([np.cos(angle), np.sin(angle), 0.0]))


def plan(kin, limits, T, workspace=Workspace(), q_start=HOME, speed_scale=1.0, **kwargs):
    return plan_pick(T, q_start, kin, limits, workspace, speed_scale, HOME, **kwargs)


def step(plan_: PickPlan, label: str):
    return next(s for s in plan_.steps if s.label == label)


def test_top_down_pick_succeeds_with_steps_in_order(kin, limits):
    T = grasp_at(0.55, 0.0, 0.03)
    result = plan(kin, limits, T)
    assert isinstance(result, PickPlan), getattr(result, "reason", "")
    assert result.ok
    assert [(type(s), s.label) for s in result.steps] == EXPECTED_STEPS
    actions = [s.action for s in result.steps if isinstance(s, GripperCommand)]
    assert actions == ["open", "close", "open"]
    # The grasp used is the one asked for or the same one turned by pi (the gripper is symmetric).
    used = result.T_base_grasp_used
    assert np.allclose(used, T) or np.allclose(used, T @ FLIP)
    dp, dr = pose_error(kin.fk(result.q_grasp), used)
    assert dp <= IK_POSITION_TOL and dr <= IK_ROTATION_TOL
    # The trajectories join up: from the start, through the grasp, back home.
    trajectories = result.trajectories()
    assert [t.label for t in trajectories] == ["approach", "descend", "lift", "handover", "home"]
    np.testing.assert_allclose(trajectories[0].q[0], HOME)
    for before, after in zip(trajectories, trajectories[1:]):
        np.testing.assert_array_equal(before.q[-1], after.q[0])
    np.testing.assert_array_equal(step(result, "descend").trajectory.q[-1], result.q_grasp)
    np.testing.assert_array_equal(trajectories[-1].q[-1], HOME)
    assert result.duration == pytest.approx(sum(t.duration for t in trajectories))


def test_every_sample_stays_in_the_workspace_above_the_table_and_within_limits(kin, limits):
    workspace = Workspace()
    result = plan(kin, limits, grasp_at(0.62, -0.12, 0.02, angle=0.3), workspace=workspace, speed_scale=0.5)
    assert result.ok, getattr(result, "reason", "")
    lo, hi = np.array(workspace.lo), np.array(workspace.hi)
    for traj in result.trajectories():
        assert np.all(traj.q >= limits.q_lo) and np.all(traj.q <= limits.q_hi)
        np.testing.assert_array_equal(traj.dq[[0, -1]], 0.0)
        for q in traj.q[::5]:
            T = kin.fk(q)
            assert np.all(T[:3, 3] >= lo) and np.all(T[:3, 3] <= hi), traj.label
            # Both fingertips (0.0072 m past the tool point, 4 cm to either side) clear the table.
            tips = T[:3, 3] + 0.0072 * T[:3, 2] + np.outer([1, -1], 0.04 * T[:3, 1])
            assert tips[:, 2].min() >= workspace.table_z + workspace.floor_margin, traj.label


def test_descend_and_lift_follow_the_vertical_line(kin, limits):
    T = grasp_at(0.55, 0.0, 0.03)
    result = plan(kin, limits, T, pregrasp_height=0.10, lift_height=0.15)
    assert result.ok, getattr(result, "reason", "")
    p_grasp = result.T_base_grasp_used[:3, 3]
    for label, z_from, z_to in (("descend", 0.13, 0.03), ("lift", 0.03, 0.18)):
        path = kin.tool_positions(step(result, label).trajectory.q)
        horizontal = np.linalg.norm(path[:, :2] - p_grasp[:2], axis=1)
        assert horizontal.max() < 0.01, (label, horizontal.max())
        assert path[0, 2] == pytest.approx(z_from, abs=IK_POSITION_TOL)
        assert path[-1, 2] == pytest.approx(z_to, abs=IK_POSITION_TOL)
        # Straight down (or up): the height never goes back on itself by more than a millimetre.
        direction = np.sign(z_to - z_from)
        assert np.all(np.diff(path[:, 2]) * direction > -1e-3)
        # The wrist keeps the grasp's orientation on the way.
        for q in step(result, label).trajectory.q[::10]:
            assert pose_error(kin.fk(q), result.T_base_grasp_used)[1] < np.deg2rad(3.0)
    assert step(result, "verify").lift_height == pytest.approx(0.15)


def test_a_tight_line_tolerance_is_met_by_chaining_shorter_moves(kin, limits):
    T = grasp_at(0.7, 0.15, 0.02, angle=1.0)
    loose = plan(kin, limits, T, line_tolerance=0.05)
    tight = plan(kin, limits, T, line_tolerance=0.002)
    assert loose.ok and tight.ok
    for result, tolerance in ((loose, 0.05), (tight, 0.002)):
        path = kin.tool_positions(step(result, "descend").trajectory.q)
        assert np.linalg.norm(path[:, :2] - result.T_base_grasp_used[:2, 3], axis=1).max() <= tolerance
    # The loose plan descends in one move; the tight one stops at rest on the way down.
    def stops(result):
        traj = step(result, "descend").trajectory
        return int(np.sum(np.all(traj.dq == 0.0, axis=1))) - 2  # not counting start and end

    assert stops(loose) == 0 and stops(tight) >= 1


def test_grasp_outside_the_workspace_is_a_plan_failure_with_a_reason(kin, limits):
    result = plan(kin, limits, grasp_at(0.95, 0.0, 0.03))
    assert isinstance(result, PlanFailure)
    assert not result.ok
    assert "grasp pose" in result.reason and "workspace" in result.reason and "x=0.950" in result.reason


def test_unreachable_grasp_inside_a_large_workspace_reports_ik(kin, limits):
    huge = Workspace(lo=(-2.0, -2.0, 0.0), hi=(2.0, 2.0, 2.0))
    result = plan(kin, limits, grasp_at(1.3, 0.0, 0.03), workspace=huge, restarts=2)
    assert isinstance(result, PlanFailure)
    assert "unreachable" in result.reason and "IK failed within 1 mm" in result.reason


def test_grasp_so_low_the_fingertips_hit_the_table_fails(kin, limits):
    result = plan(kin, limits, grasp_at(0.55, 0.0, 0.008))  # the tips would reach z = 0.0008
    assert isinstance(result, PlanFailure)
    assert "fingertips" in result.reason and "table" in result.reason


def test_handover_outside_the_workspace_fails(kin, limits):
    result = plan(kin, limits, grasp_at(0.55, 0.0, 0.03), handover_position=(0.45, 0.0, 0.9))
    assert isinstance(result, PlanFailure)
    assert "hand-over pose" in result.reason and "z=0.900" in result.reason


def test_start_outside_joint_limits_fails(kin, limits):
    q_bad = HOME.copy()
    q_bad[3] = 0.2
    result = plan(kin, limits, grasp_at(0.55, 0.0, 0.03), q_start=q_bad)
    assert isinstance(result, PlanFailure) and "joint limits" in result.reason


def test_yaw_that_would_twist_the_wrist_to_its_limit_is_turned_by_pi(kin, limits):
    """Seen from above, joint 7 = -0.785 - yaw (mod pi) near home; yaw 2.2 asks for joint 7 near -3.0.

    IK can still reach it by twisting the other joints with joint 7 at its limit; the
    planner must prefer the same grasp turned by pi, which the wrist reaches easily.
    """
    T = grasp_at(0.55, 0.0, 0.03, angle=2.2)
    result = plan(kin, limits, T)
    assert result.ok, getattr(result, "reason", "")
    np.testing.assert_allclose(result.T_base_grasp_used, T @ FLIP, atol=1e-12)
    assert abs(result.q_grasp[6] - HOME[6]) < 1.0
    assert "turned by 180 degrees" in result.notes[0]


def test_of_two_feasible_yaws_the_smaller_wrist_turn_is_kept(kin, limits):
    T = grasp_at(0.5, 0.1, 0.05, angle=0.4)
    safe = limits.with_margin(0.02)
    q7 = {}
    for name, T_try in (("given", T), ("flipped", T @ FLIP)):
        r = kin.ik(T_try, HOME, safe)
        assert r.success
        q7[name] = r.q[6]
    result = plan(kin, limits, T)
    assert result.ok
    kept = result.q_grasp[6]
    other = q7["flipped"] if np.allclose(result.T_base_grasp_used, T) else q7["given"]
    assert abs(kept - HOME[6]) <= abs(other - HOME[6]) + 1e-6
