"""What the planner must know of the rig's bodies: the tool on the flange and the obstacles around the arm.

Plain dataclasses, read from a rig file's ``[tool]`` and ``[[obstacles]]`` (``ogrg_robot.rig``); the
collision checker (``ogrg_robot.motion.collision``) and the kinematics turn them into geometry.
Frames: the flange is the URDF's ``panda_link8`` (Franka's flange frame "F"); the tool point is
between the fingertips, its z axis pointing out along the fingers and its y axis the closing
direction (the convention of ``ogrg_robot.motion.kinematics``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ogrg_robot.errors import OgrgError

Vec3 = tuple[float, float, float]


def rpy_matrix(rpy: Vec3) -> np.ndarray:
    """Rotation of roll, pitch, yaw (URDF's fixed-axis x, y, z order), 3x3."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def pose_matrix(xyz: Vec3, rpy: Vec3) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(rpy)
    T[:3, 3] = np.asarray(xyz, dtype=float)
    return T


@dataclass(frozen=True)
class Tool:
    """``[tool]`` of a rig file: the gripper on the flange, as planning, the safety checks and Desk see it.

    The defaults are the Franka Hand's (flange to tool point 0.105 m along z, turned -45 degrees,
    fingers 8 cm apart when open, 0.73 kg). A rig without ``[tool]`` plans with the URDF's own hand
    (``panda_grasptarget``), which these numbers describe.
    """

    flange_to_tcp_xyz: Vec3 = (0.0, 0.0, 0.105)  # m: the tool point in the flange frame
    flange_to_tcp_rpy: Vec3 = (0.0, 0.0, -0.785398163397)  # rad
    fingertip_beyond_tcp: float = 0.0072  # m: how far the fingertips reach past the tool point along tool z
    finger_length: float = 0.054  # m: from the fingertip back towards the flange
    finger_thickness: float = 0.02  # m: each finger's size along tool x and y (collision boxes)
    opening: float = 0.08  # m between the open fingertips
    body_width: float = 0.2  # m: the gripper body between the flange and the fingers, as a box this wide along x and y
    mass: float = 0.73  # kg: what Desk's end-effector settings must say
    com: Vec3 = (-0.01, 0.0, 0.03)  # m: centre of mass in the flange frame

    def __post_init__(self) -> None:
        for name in ("finger_length", "finger_thickness", "opening", "body_width", "mass"):
            if not getattr(self, name) > 0:
                raise OgrgError(f"[tool] {name} must be positive, got {getattr(self, name)}")
        if self.fingertip_beyond_tcp < 0:
            raise OgrgError(f"[tool] fingertip_beyond_tcp must be >= 0, got {self.fingertip_beyond_tcp}")
        reach = float(self.T_flange_tcp[2, 3]) + self.fingertip_beyond_tcp
        if self.finger_length >= reach:
            raise OgrgError(f"[tool] finger_length {self.finger_length} m is longer than the tool reaches past the "
                            f"flange ({reach:.3f} m)")

    @property
    def T_flange_tcp(self) -> np.ndarray:
        """The tool point in the flange frame (4x4)."""
        return pose_matrix(self.flange_to_tcp_xyz, self.flange_to_tcp_rpy)

    @property
    def finger_travel(self) -> float:
        """Each finger's distance from the tool axis when open, m."""
        return 0.5 * self.opening


FRANKA_HAND = Tool()


@dataclass(frozen=True)
class Obstacle:
    """One ``[[obstacles]]`` entry: a box or an upright cylinder the arm must not touch (a camera stand, a wall).

    ``position`` is the shape's centre in the base frame, ``rpy`` its orientation; a box has ``size``
    (x, y, z extents), a cylinder ``radius`` and ``length`` along its z axis.
    """

    name: str
    shape: Literal["box", "cylinder"]
    position: Vec3
    rpy: Vec3 = (0.0, 0.0, 0.0)
    size: Vec3 | None = None
    radius: float | None = None
    length: float | None = None

    def __post_init__(self) -> None:
        where = f"[[obstacles]] '{self.name}'"
        if self.shape == "box":
            if self.size is None or len(self.size) != 3 or min(self.size) <= 0:
                raise OgrgError(f"{where}: a box needs size = [x, y, z], all positive (m)")
        elif self.radius is None or self.length is None or self.radius <= 0 or self.length <= 0:
            raise OgrgError(f"{where}: a cylinder needs radius and length, both positive (m)")

    @property
    def T_base_obstacle(self) -> np.ndarray:
        return pose_matrix(self.position, self.rpy)
