"""execute_plan: the steps in order on the devices given, the hooks its callers use, and no silent failures."""

from __future__ import annotations

import numpy as np
import pytest

from ogrg_robot.errors import DriverError
from ogrg_robot.hardware import Arm, FollowResult, Gripper, JointState, JointTrajectory
from ogrg_robot.motion.execute import execute_plan
from ogrg_robot.motion.pick import GripperCommand, Move, PickPlan, Verify


def _move(label: str, end: float) -> Move:
    q = np.linspace(np.zeros(7), np.full(7, end), 3)
    return Move(JointTrajectory(np.arange(3.0), q, np.zeros_like(q), np.zeros_like(q), label), label)


def _plan() -> PickPlan:
    steps = [GripperCommand("open", "open"), _move("approach", 0.1), _move("descend", 0.2),
             GripperCommand("close", "grasp"), _move("lift", 0.3), Verify(), _move("handover", 0.4),
             GripperCommand("open", "release"), _move("home", 0.0)]
    return PickPlan(steps=steps, T_base_grasp_used=np.eye(4), q_grasp=np.zeros(7))


class _Log:
    def __init__(self) -> None:
        self.calls: list[str] = []


class _Arm(Arm):
    def __init__(self, log: _Log, fail_on: str = "", error: type[BaseException] = DriverError) -> None:
        self.log, self.fail_on, self.error = log, fail_on, error

    def joint_state(self) -> JointState:
        return JointState(np.zeros(7), np.zeros(7), 0.0)

    def follow(self, trajectory: JointTrajectory) -> FollowResult:
        self.log.calls.append(f"follow {trajectory.label}")
        if trajectory.label == self.fail_on:
            raise self.error(f"blocked during {trajectory.label}")
        return FollowResult([JointState(trajectory.q[-1], np.zeros(7), 1.0)])

    def stop(self) -> None:
        self.log.calls.append("stop")


class _Gripper(Gripper):
    def __init__(self, log: _Log) -> None:
        self.log = log

    def open(self) -> None:
        self.log.calls.append("open")

    def close(self) -> None:
        self.log.calls.append("close")

    @property
    def is_closed(self) -> bool:
        return False


class _Recorder:
    def __init__(self, log: _Log) -> None:
        self.log = log

    def log_joint_states(self, states: list[JointState], label: str = "") -> None:
        self.log.calls.append(f"log {label} ({len(states)} states)")

    def log_gripper(self, action: str, t: float | None = None) -> None:
        self.log.calls.append(f"log {action}")


def test_every_step_runs_in_order_and_the_recorder_sees_each_motion():
    log = _Log()
    lifted = execute_plan(_plan(), _Arm(log), _Gripper(log), lifted=lambda: (log.calls.append("verify"), [7])[1],
                          recorder=_Recorder(log))  # type: ignore[arg-type]
    assert lifted == [7]
    assert log.calls == [
        "open", "log open", "follow approach", "log approach (1 states)", "follow descend", "log descend (1 states)",
        "close", "log close", "follow lift", "log lift (1 states)", "verify", "follow handover",
        "log handover (1 states)", "open", "log open", "follow home", "log home (1 states)",
    ]


def test_data_generation_teleports_for_the_approach_and_stops_at_verify():
    log = _Log()
    teleported: list[np.ndarray] = []
    lifted = execute_plan(_plan(), _Arm(log), _Gripper(log), lifted=lambda: [], stop_at_verify=True,
                          teleport_approach=teleported.append)
    assert lifted == []
    assert log.calls == ["open", "follow descend", "close", "follow lift"]
    np.testing.assert_array_equal(teleported[0], np.full(7, 0.1))  # the approach's last configuration


def test_without_ground_truth_nothing_counts_as_lifted():
    log = _Log()
    assert execute_plan(_plan(), _Arm(log), _Gripper(log), stop_at_verify=True) == []


def test_device_errors_propagate_from_where_they_happen():
    log = _Log()
    with pytest.raises(DriverError, match="blocked during descend"):
        execute_plan(_plan(), _Arm(log, fail_on="descend"), _Gripper(log))
    assert log.calls == ["open", "follow approach", "follow descend"]  # nothing after the fault
    with pytest.raises(ZeroDivisionError):
        execute_plan(_plan(), _Arm(_Log(), fail_on="lift", error=ZeroDivisionError), _Gripper(_Log()))


def test_a_step_of_an_unknown_type_is_a_planner_bug():
    plan = _plan()
    plan.steps.insert(2, "wiggle")  # type: ignore[arg-type]
    log = _Log()
    with pytest.raises(TypeError, match="unknown pick plan step 'wiggle'"):
        execute_plan(plan, _Arm(log), _Gripper(log))
    assert log.calls == ["open", "follow approach"]
