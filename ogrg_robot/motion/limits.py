"""Joint limits per arm model: position, velocity, acceleration and jerk, all 7-vectors in SI units.

Planners read limits from here by the arm's model name (``Arm.model``) so that a Panda and an
FR3 never share one set of numbers by accident.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ogrg_robot.errors import OgrgError


@dataclass(frozen=True)
class ArmLimits:
    """Joint limits of one arm model (rad, rad/s, rad/s^2, rad/s^3)."""

    model: str
    q_lo: np.ndarray
    q_hi: np.ndarray
    dq_max: np.ndarray
    ddq_max: np.ndarray
    dddq_max: np.ndarray

    def __post_init__(self) -> None:
        for name in ("q_lo", "q_hi", "dq_max", "ddq_max", "dddq_max"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (7,):
                raise ValueError(f"ArmLimits.{name} must have 7 entries, got shape {value.shape}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if np.any(self.q_lo >= self.q_hi):
            raise ValueError(f"ArmLimits({self.model}): every q_lo must be below its q_hi")
        for name in ("dq_max", "ddq_max", "dddq_max"):
            if np.any(getattr(self, name) <= 0):
                raise ValueError(f"ArmLimits({self.model}).{name} must be positive")

    def with_margin(self, rad: float) -> "ArmLimits":
        """The same limits with the position range shrunk by ``rad`` at both ends of every joint."""
        if rad < 0:
            raise ValueError(f"a joint-limit margin must be >= 0, got {rad}")
        if np.any(self.q_hi - self.q_lo <= 2 * rad):
            raise ValueError(f"a margin of {rad} rad leaves no range on some joint of the {self.model}")
        return ArmLimits(self.model, self.q_lo + rad, self.q_hi - rad, self.dq_max, self.ddq_max, self.dddq_max)

    def contains(self, q: np.ndarray, tol: float = 0.0) -> bool:
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.q_lo - tol) and np.all(q <= self.q_hi + tol))

    def clip(self, q: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(q, dtype=float), self.q_lo, self.q_hi)

    @property
    def q_mid(self) -> np.ndarray:
        return 0.5 * (self.q_lo + self.q_hi)


# Franka's published limits: https://frankaemika.github.io/docs/control_parameters.html
# ("Limits for Panda", also source/control-parameters-joint-panda.csv in github.com/frankaemika/docs).
_PANDA = dict(
    q_lo=[-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973],
    q_hi=[2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973],
    dq_max=[2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61],
    ddq_max=[15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0],
    dddq_max=[7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0],
)

# Franka Research 3, same page, "Limits for Franka Research 3" (github.com/frankaemika/docs,
# source/control-parameters-joint-fr3.csv and control-parameters-joint-fr3-rectangular.csv).
# The FR3's velocity limit depends on the joint position; for planners with fixed velocity
# limits Franka suggests a rectangular position/velocity box, which is used here (it is also
# what libfranka's rate limiter and franka_ros' URDF use). Acceleration 10 and jerk 5000 are
# the FR3's joint-space limits for every joint.
_FR3 = dict(
    q_lo=[-2.3093, -1.5133, -2.4937, -2.7478, -2.4800, 0.8521, -2.6895],
    q_hi=[2.3093, 1.5133, 2.4937, -0.4461, 2.4800, 4.2094, 2.6895],
    dq_max=[2.0, 1.0, 1.5, 1.25, 3.0, 1.5, 3.0],
    ddq_max=[10.0] * 7,
    dddq_max=[5000.0] * 7,
)

_KNOWN: dict[str, dict[str, Any]] = {"panda": _PANDA, "fr3": _FR3}


def known_models() -> list[str]:
    return sorted(_KNOWN)


def limits_for(model: str) -> ArmLimits:
    """The published joint limits of ``model`` ("panda" or "fr3", case-insensitive)."""
    key = str(model).strip().lower()
    if key not in _KNOWN:
        raise OgrgError(
            f"no joint limits for arm model '{model}'; known models: {', '.join(known_models())} "
            "(set the rig's arm model to one of them)"
        )
    return ArmLimits(model=key, **_KNOWN[key])
