"""Calibration moves like trials move: asked for once before the first automatic motion, and every path checked.

``CalibrationMotion`` is what ``collect.move_to`` asks before it moves the arm: the operator's consent (once, in
every mode: the automatic collection, and ``--verify`` after a manual one), then the trial's checks on every
sample of the planned path: the tool point inside the workspace box, the fingertips and the board's corners
above the table, and whole-arm collision checking (self-collision, the table, the rig file's obstacles such as
the camera stand).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from calibration.board import BoardSpec
from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import JointTrajectory

if TYPE_CHECKING:
    from ogrg_robot.motion.collision import CollisionChecker
    from ogrg_robot.motion.kinematics import ArmKinematics
    from ogrg_robot.rig import RigConfig, Workspace

TABLE_CLEARANCE = 0.05  # m: planned board corners and fingertips stay this far above the table
PATH_TABLE_CLEARANCE = TABLE_CLEARANCE / 2  # m: and every sample of a path between them half that


class MotionDeclined(OgrgError):
    """The operator said no before the first automatic calibration motion: nothing moved."""


@dataclass
class CalibrationMotion:
    """The consent and the checks every automatic calibration motion goes through.

    ``confirm(question)`` is asked once, before the first motion; None means nobody is asked (the simulated
    rig, or ``--yes``). ``T_gripper_board`` (where the board sits on the hand) is set once a first solve has
    found it: from then on the board's corners are checked against the table too.
    """

    kinematics: ArmKinematics
    workspace: Workspace
    collision: CollisionChecker | None
    confirm: Callable[[str], bool] | None = None
    question: str = "The arm will move by itself; keep clear and keep the stop button at hand. Start?"
    board: BoardSpec | None = None
    T_gripper_board: np.ndarray | None = None
    _asked: bool = field(default=False, repr=False)

    @classmethod
    def for_rig(cls, config: RigConfig, kinematics: ArmKinematics,
                confirm: Callable[[str], bool] | None) -> CalibrationMotion:
        ws = config.workspace
        return cls(kinematics, ws, kinematics.collision_checker(ws.table_z, config.obstacles, ws.clearance), confirm)

    def allow(self) -> None:
        """Ask before the first motion; raises MotionDeclined (nothing moved) when the answer is no."""
        if self._asked or self.confirm is None:
            return
        if not self.confirm(self.question):
            raise MotionDeclined("calibration cancelled before the first motion: the arm did not move")
        self._asked = True

    def check(self, trajectory: JointTrajectory, label: str) -> None:
        """Raise OgrgError naming what the path would do wrong, before anything moves."""
        kin, ws = self.kinematics, self.workspace
        poses = kin.tool_poses(trajectory.q)
        where = ws.first_outside(poses[:, :3, 3])
        if where is not None:
            raise OgrgError(f"{label}: the tool would leave the workspace box at {where}; start the calibration "
                            "nearer the workspace centre, or correct [safety] in the rig file")
        floor = ws.table_z + PATH_TABLE_CLEARANCE
        if kin.fingertip_points_many(poses)[..., 2].min() < floor:
            raise OgrgError(f"{label}: the path would bring the fingertips within {PATH_TABLE_CLEARANCE * 100:.1f} cm "
                            "of the table; start the calibration from a higher pose")
        if self.board is not None and self.T_gripper_board is not None:
            T_base_board = poses @ self.T_gripper_board
            outline = self.board.outline()
            corners = np.einsum("nij,kj->nki", T_base_board[:, :3, :3], outline) + T_base_board[:, None, :3, 3]
            if corners[..., 2].min() < floor:
                raise OgrgError(f"{label}: the path would bring a corner of the board within "
                                f"{PATH_TABLE_CLEARANCE * 100:.1f} cm of the table; start from a higher pose")
        if self.collision is not None:
            contact = self.collision.first_contact(trajectory)
            if contact is not None:
                raise OgrgError(f"{label}: {contact.describe()} {trajectory.times[contact.sample]:.2f} s into the "
                                f"move; {contact.hint}")
