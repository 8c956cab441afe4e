"""The one way to execute a pick plan: follow its Move, GripperCommand and Verify steps in order.

Errors of the devices propagate (``DriverError`` for a blocked or faulted arm); callers decide
what a fault means. A step of an unknown type is a planner bug and raises ``TypeError``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from ogrg_robot.errors import DriverError, OgrgError
from ogrg_robot.hardware import Arm, Gripper
from ogrg_robot.motion.pick import GripperCommand, Move, PickPlan, Verify

if TYPE_CHECKING:
    from ogrg_robot.record import TrialRecorder


def execute_plan(
    plan: PickPlan,
    arm: Arm,
    gripper: Gripper,
    *,
    lifted: Callable[[], list[int]] | None = None,
    stop_at_verify: bool = False,
    teleport_approach: Callable[[np.ndarray], None] | None = None,
    recorder: TrialRecorder | None = None,
    before_release: Callable[[], None] | None = None,
) -> list[int]:
    """Run ``plan`` on ``arm`` and ``gripper``; returns what ``lifted()`` gave at the Verify step.

    ``lifted`` reports the instance ids off the table (simulated ground truth); without it, or
    when the plan has no Verify step, the result is empty. ``stop_at_verify`` ends the plan at
    Verify (no hand-over). ``teleport_approach(q)`` replaces following the "approach" move: it
    puts the arm at the move's last configuration ``q`` (simulated data generation).
    ``recorder`` logs the measured joint states of each move and each gripper command.
    ``before_release()`` is called before the gripper opens at the hand-over ("release"): it
    returns when the operator has taken hold of the object. A guarded move (the descent) that stopped at
    contact ends there: the gripper closes where it stands and the next move is planned again from there.
    """
    seen: list[int] = []
    stopped_at_contact = False  # the last move was guarded and stopped before its end: the next starts from there
    for step in plan.steps:
        if isinstance(step, Move):
            if teleport_approach is not None and step.label == "approach":
                teleport_approach(step.trajectory.q[-1])
                continue
            trajectory = step.trajectory
            if stopped_at_contact and plan.rejoin is not None:
                try:
                    trajectory = plan.rejoin(trajectory, arm.joint_state().q)
                except OgrgError as exc:  # the arm stands at contact, holding: a fault of this trial, stop here
                    raise DriverError(str(exc)) from None
            result = arm.follow(trajectory)
            stopped_at_contact = result.contact
            if recorder is not None:
                recorder.log_joint_states(result.states, step.label)
        elif isinstance(step, GripperCommand):
            if step.label == "release" and before_release is not None:
                before_release()
            if step.action == "close":
                gripper.close()
            else:
                gripper.open()
            if recorder is not None:
                recorder.log_gripper(step.action)
        elif isinstance(step, Verify):
            if lifted is not None:
                seen = lifted()
            if stop_at_verify:
                break
        else:
            raise TypeError(f"unknown pick plan step {step!r}: expected Move, GripperCommand or Verify")
    return seen


def closed_gripper_warning(gripper: Gripper) -> str | None:
    """What makes opening the gripper before a trial a risk: it reads closed, or says it holds something."""
    holding = gripper.holding()
    if holding:
        return f"the gripper ({gripper.describe()}) reports holding something"
    if gripper.is_closed:
        return f"the gripper ({gripper.describe()}) reads closed and may hold something"
    return None
