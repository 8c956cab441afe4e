"""Where a trial recording takes its time and, in simulation, the objects' poses from.

One clock for everything: the arm's joint-state stamps. In simulation they are simulated seconds
(the camera and the gripper's settle times run on the same world clock); on a real rig they are
the robot driver's clock, which also stamps the measured states of every motion. So a gripper
command logged "now" and a motion logged from its stamps land on one timeline.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ogrg_robot.rig import Rig

Clock = Callable[[], float]


def rig_clock(rig: Rig) -> Clock:
    """The rig's clock: the time stamp of the arm's current joint state (it may raise ``DriverError``)."""
    return lambda: float(rig.arm.joint_state().timestamp)


@runtime_checkable
class _PosedTruth(Protocol):
    """Simulated ground truth that can say where each object is (``SimWorld`` is one)."""

    def object_ids(self) -> list[int]: ...

    def pose(self, instance_id: int) -> np.ndarray: ...


@dataclass
class SceneObjects:
    """The scene's objects by instance id: their names and, when asked, their poses (T_base_object)."""

    names: dict[int, str]
    poses: Callable[[], dict[int, np.ndarray]]


def scene_objects(rig: Rig) -> SceneObjects | None:
    """The rig's objects with their poses over time; None on a real rig (no ground truth)."""
    truth = rig.truth
    if truth is None or not isinstance(truth, _PosedTruth):
        return None
    posed: _PosedTruth = truth
    names = {o.instance_id: o.name for o in truth.objects()}
    return SceneObjects(names, lambda: {i: np.asarray(posed.pose(i), dtype=float) for i in posed.object_ids()})
