"""Scene descriptions: which catalog objects go where. Pure data, no simulator.

The base frame has x pointing away from the robot and y to its left; the table surface
is z = table_z (the rig's, 0 by default), where the world puts a scene's objects: a scene
gives only their places on it. The simulated camera looks straight down with the image's top towards +x and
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
    """A catalog object's place, and how it looks: the defaults are the catalog primitive in its colour.

    The look fields are drawn by ``ogrg_robot.sim.randomize`` (object factors, off by default).
    """

    name: str  # catalog name
    x: float
    y: float
    yaw: float  # rad, about base z
    scale: float = 1.0  # uniform, of the catalog size (and its mass by the cube)
    rgb: tuple[float, float, float] | None = None  # None: the catalog colour
    texture: int | None = None  # an object texture (ogrg_robot.sim.textures.object_texture_path); None: plain
    mesh: bool = False  # the look-alike mesh of ogrg_robot.sim.meshes instead of the primitive

    @property
    def restyled(self) -> bool:
        """Whether anything differs from the catalog primitive in its colour."""
        return self.scale != 1.0 or self.rgb is not None or self.texture is not None or self.mesh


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
