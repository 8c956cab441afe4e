"""Scene descriptions: which catalog objects go where. Pure data, no simulator.

The base frame has x pointing away from the robot and y to its left; the table surface
is z = 0. The simulated camera looks straight down with the image's top towards +x and
the image's left towards +y, so "top/bottom/left/right" in language mean the same in
the image and on the table.
"""

from __future__ import annotations

from dataclasses import dataclass, field

# The region objects are placed in (base frame, metres).
WORKSPACE_X = (0.38, 0.72)
WORKSPACE_Y = (-0.18, 0.18)


@dataclass(frozen=True)
class PlacedObject:
    name: str  # catalog name
    x: float
    y: float
    yaw: float  # rad, about base z


@dataclass(frozen=True)
class Clutter:
    """An object no instruction names: one of pybullet_data's 1000 random meshes (``random_urdfs/NNN``)."""

    mesh: int  # 0..999
    x: float
    y: float
    yaw: float
    size_m: float  # its longest side


@dataclass(frozen=True)
class SceneSpec:
    objects: tuple[PlacedObject, ...]
    background: int = 0  # texture index; see ogrg_robot.sim.textures
    seed: int = 0  # seeds whatever the simulator randomises while building (drops, settling)
    drop_height: float = 0.0  # > 0: objects fall from this height (the paper's "dropped at random")
    tags: dict = field(default_factory=dict, hash=False, compare=False)
