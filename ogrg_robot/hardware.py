"""Hardware interfaces (Arm, Gripper, Camera) and the data they exchange.

Units are SI (metres, radians, seconds). Frames are named in variables:
``T_base_camera`` maps points in the camera frame to the robot base frame (4x4).
The camera frame is OpenCV's: x right, y down, z forward along the optical axis.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Literal

import numpy as np


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of an undistorted image of ``width`` x ``height`` pixels."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("fx", "fy", "cx", "cy", "width", "height")}

    @classmethod
    def from_dict(cls, d: dict) -> "CameraIntrinsics":
        return cls(float(d["fx"]), float(d["fy"]), float(d["cx"]), float(d["cy"]), int(d["width"]), int(d["height"]))


@dataclass
class RGBDFrame:
    """One aligned colour + depth capture.

    ``depth`` is metric z along the optical axis, float32 metres, NaN where the sensor
    gave no reading (never 0). ``segmentation`` is instance ids (ground truth, simulated
    rigs only; -1 is background) and must never reach a learned model's input.
    """

    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres, NaN = invalid
    intrinsics: CameraIntrinsics
    T_base_camera: np.ndarray  # (4, 4)
    timestamp: float
    segmentation: np.ndarray | None = None  # (H, W) int32, simulation only


@dataclass
class JointState:
    q: np.ndarray  # (7,) rad
    dq: np.ndarray  # (7,) rad/s
    timestamp: float


@dataclass
class JointTrajectory:
    """A time-sampled joint trajectory that starts and ends at rest.

    ``times`` starts at 0 and is strictly increasing; rows of ``q``, ``dq`` and ``ddq``
    are the states at those times. Produced by ``ogrg_robot.motion`` (Ruckig).
    """

    times: np.ndarray  # (N,)
    q: np.ndarray  # (N, 7)
    dq: np.ndarray  # (N, 7)
    ddq: np.ndarray  # (N, 7)
    label: str = ""  # the pick phase this segment belongs to, e.g. "approach"
    # A guarded move (the descent to a grasp): the arm stops where the contact force at the tool exceeds this (N),
    # and that is the move's end, not a fault. None: contact is a fault (the arm's reflex).
    guard_force_n: float | None = None

    @property
    def duration(self) -> float:
        return float(self.times[-1])


@dataclass
class FollowResult:
    """What an arm measured while following a trajectory."""

    states: list[JointState] = field(default_factory=list)
    contact: bool = False  # a guarded move stopped at contact before its end (``JointTrajectory.guard_force_n``)


class Arm(abc.ABC):
    """A 7-DoF arm that follows joint trajectories.

    Drivers must stop the arm in ``stop`` and in ``__exit__`` whatever the reason, so that
    Ctrl-C or a driver error leaves the robot standing still.
    """

    model: str = "panda"  # selects joint limits in ogrg_robot.motion.limits

    def connect(self) -> None:  # noqa: B027 - optional for drivers without a session
        pass

    def disconnect(self) -> None:  # noqa: B027
        pass

    @abc.abstractmethod
    def joint_state(self) -> JointState: ...

    @abc.abstractmethod
    def follow(self, trajectory: JointTrajectory) -> FollowResult:
        """Execute the trajectory; block until done. Raise DriverError on a fault."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Bring the arm to rest as fast as its limits allow."""

    def recover(self) -> None:  # noqa: B027
        """Clear a recoverable fault (e.g. a Franka reflex)."""

    def __enter__(self) -> "Arm":
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        try:
            self.stop()
        finally:
            self.disconnect()


class Gripper(abc.ABC):
    """A gripper commanded open or closed.

    A soft pneumatic gripper (FESTO DHAS) has no width or force feedback: ``width`` returns
    None and ``holding`` returns None unless a pressure switch is wired.
    """

    kind: Literal["soft", "parallel"] = "soft"
    max_width: float = 0.08  # opening, metres
    check_period_s: float = 0.05  # how often a watch calls ``check`` while the gripper holds

    def connect(self) -> None:  # noqa: B027
        pass

    def disconnect(self) -> None:  # noqa: B027
        pass

    @abc.abstractmethod
    def open(self) -> None:
        """Open and wait for the settle time."""

    @abc.abstractmethod
    def close(self) -> None:
        """Close and wait for the settle time."""

    @property
    @abc.abstractmethod
    def is_closed(self) -> bool:
        """The last commanded state."""

    def width(self) -> float | None:
        return None

    def holding(self) -> bool | None:
        """Whether an object is held, where a sensor can tell; None when it cannot."""
        return None

    def describe(self) -> str:
        """What the gripper is, for reports (e.g. the bus its valve is on)."""
        return type(self).__name__

    def check(self) -> None:  # noqa: B027 - a gripper with nothing to poll has nothing to lose
        """Raise ``DriverError`` naming what was lost when the gripper may no longer hold as commanded.

        Called every ``check_period_s`` from another thread during the motions of a trial while the gripper
        is closed (``ogrg_robot.motion.watch``), so it must be safe beside ``open``/``close``. The default
        polls nothing: a driver whose link can drop (a valve terminal) reads it back here.
        """

    def __enter__(self) -> "Gripper":
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        # Keep the gripper as it is: opening on abort would drop what it holds.
        self.disconnect()


class Camera(abc.ABC):
    """A fixed RGB-D camera.

    Its pose comes from calibration, not from the driver: the rig sets ``T_base_camera``
    after opening the camera, and ``capture`` stamps every frame with it.
    """

    T_base_camera: np.ndarray = np.eye(4)

    def connect(self) -> None:  # noqa: B027
        pass

    def disconnect(self) -> None:  # noqa: B027
        pass

    @property
    @abc.abstractmethod
    def intrinsics(self) -> CameraIntrinsics: ...

    @abc.abstractmethod
    def capture(self) -> RGBDFrame:
        """One aligned frame. ``T_base_camera`` is the camera's calibrated pose."""

    def __enter__(self) -> "Camera":
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.disconnect()
