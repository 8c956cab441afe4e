"""The franky arm checks franky's own predicted path (not only the planned one) before sending a move.

Against franky-sim on loopback, with test_driver_franka's fixtures: the check sees the path Ruckig predicts for
franky (close to the plan, not equal to it), a hit refuses the move before anything moves, and the planner's
collision checker with a declared obstacle on the path refuses it naming the obstacle.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from test_driver_franka import FR3, STEP_A, arm, sim  # noqa: F401 - the fixtures

from ogrg_robot.errors import DriverError
from ogrg_robot.loop import _executed_path_check
from ogrg_robot.motion.geometry import Obstacle
from ogrg_robot.motion.kinematics import ArmKinematics
from ogrg_robot.motion.pick import Move, PickPlan
from ogrg_robot.motion.trajectory import chain_joint_moves, plan_joint_move
from ogrg_robot.rig import Workspace


class Recorder:
    """A path check that reports ``hit`` (None: clear) and keeps what it was given."""

    def __init__(self, hit: str | None = None) -> None:
        self.hit = hit
        self.calls: list[tuple[np.ndarray, object]] = []

    def __call__(self, q: np.ndarray, trajectory) -> str | None:
        self.calls.append((np.array(q), trajectory))
        return self.hit


@pytest.mark.slow
def test_the_check_gets_frankys_predicted_path_and_a_clear_path_runs(arm):  # noqa: F811
    q0 = arm.joint_state().q
    q1, q2 = q0 + STEP_A, q0 + 0.5 * STEP_A
    trajectory = chain_joint_moves([q0, q1, q2], FR3, speed_scale=0.5, label="approach")
    check = Recorder()
    arm.path_check = check
    try:
        arm.follow(trajectory)
    finally:
        arm.path_check = None
    assert len(check.calls) == 1 and check.calls[0][1] is trajectory
    q = check.calls[0][0]
    planned = np.asarray(trajectory.q)
    assert q.shape == planned.shape
    np.testing.assert_allclose(q[0], q0)
    np.testing.assert_allclose(q[-1], q2)
    assert min(np.abs(s - q1).max() for s in q) < 1e-9  # through the rest point between the two pieces
    deviation = np.abs(q - planned).max()
    assert 1e-4 < deviation <= arm.max_path_deviation  # franky's own path, not the plan's samples
    assert np.abs(arm.joint_state().q - q2).max() < arm.goal_tolerance  # clear: it ran


def test_a_reported_hit_refuses_the_move_before_it_moves(arm):  # noqa: F811
    q0 = arm.joint_state().q
    check = Recorder("panda_link5 would hit obstacle 'camera stand' 40% of the way")
    arm.path_check = check
    move = plan_joint_move(q0, q0 + STEP_A, FR3, speed_scale=0.5, label="handover")
    try:
        with pytest.raises(DriverError, match=r"^'handover' refused before moving: on franky's predicted path "
                                              r"panda_link5 would hit obstacle 'camera stand' 40% of the way; "):
            arm.follow(move)
    finally:
        arm.path_check = None
    assert len(check.calls) == 1
    assert np.abs(arm.joint_state().q - q0).max() < 1e-3


def test_the_trial_loops_check_refuses_an_obstacle_on_frankys_path(arm):  # noqa: F811
    """The check the trial loop gives a real rig's arm: the planner's collision checker, its workspace box."""
    kin = ArmKinematics()  # the Panda's chain, the FR3's up to the flange (test_driver_franka), with the Franka Hand
    q0 = arm.joint_state().q
    move = plan_joint_move(q0, q0 + STEP_A, FR3, speed_scale=0.5, label="approach")
    plan = PickPlan(steps=[Move(move, "approach")], T_base_grasp_used=kin.fk(q0 + STEP_A), q_grasp=q0 + STEP_A)
    probe = Recorder("probe")  # refuses, so the arm stays: only franky's predicted path is wanted here
    arm.path_check = probe
    with pytest.raises(DriverError, match="probe"):
        arm.follow(move)
    q_franky = probe.calls[0][0]
    p = kin.fk(q_franky[len(q_franky) // 2])[:3, 3]  # the tool point halfway along franky's path
    assert np.linalg.norm(p - kin.fk(q0)[:3, 3]) > 0.05  # away from where the arm stands
    stand = Obstacle(name="camera stand", shape="box", position=(float(p[0]), float(p[1]), float(p[2])),
                     size=(0.05, 0.05, 0.05))
    services = SimpleNamespace(kinematics=kin)

    def rig(*obstacles: Obstacle) -> SimpleNamespace:
        workspace = Workspace(lo=(-2.0, -2.0, -2.0), hi=(2.0, 2.0, 2.0), table_z=-0.5)
        return SimpleNamespace(config=SimpleNamespace(workspace=workspace, obstacles=obstacles))

    assert _executed_path_check(plan, services, rig())(q_franky, move) is None  # clear without the stand
    arm.path_check = _executed_path_check(plan, services, rig(stand))
    try:
        with pytest.raises(DriverError, match=r"^'approach' refused before moving: on franky's predicted path "
                                              r"\w+ would hit obstacle 'camera stand' \d+% of the way; "):
            arm.follow(move)
    finally:
        arm.path_check = None
    assert np.abs(arm.joint_state().q - q0).max() < 1e-3
