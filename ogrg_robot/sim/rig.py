"""The simulated rig: a pybullet Panda with a soft gripper and a fixed camera over the table.

Registered as the entry point ``rig.sim`` (``SimRig``); ``ogrg_robot.rig.open_rig`` checks its
options against ``SimRigConfig`` and calls ``SimRig.from_config``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ogrg_robot.rig import Rig, RigConfig
from ogrg_robot.sim.arm import SimArm
from ogrg_robot.sim.camera import SimCamera
from ogrg_robot.sim.gripper import SoftGripper
from ogrg_robot.sim.spec import SceneSpec
from ogrg_robot.sim.world import SimWorld


@dataclass(frozen=True)
class SimRigConfig:
    """The simulated rig's options, as ``open_rig(sim_config(), **options)`` takes them (see ``open_sim_rig``)."""

    seed: int = 0
    scene: SceneSpec | None = None
    camera_size: tuple[int, int] = (320, 240)  # width, height
    T_base_camera: np.ndarray | None = None


@dataclass
class SimRig(Rig):
    """A rig whose devices live in one simulated world, which also knows the scene's ground truth."""

    config_class: ClassVar[type[SimRigConfig]] = SimRigConfig
    world: SimWorld = field(kw_only=True)

    @classmethod
    def from_config(cls, config: RigConfig, options: SimRigConfig) -> SimRig:
        return open_sim_rig(config, seed=options.seed, scene=options.scene, camera_size=options.camera_size,
                            T_base_camera=options.T_base_camera)

    @property
    def truth(self) -> SimWorld:
        return self.world

    def close(self) -> None:
        super().close()
        self.world.close()


def open_sim_rig(
    config: RigConfig,
    seed: int = 0,
    scene: SceneSpec | None = None,
    camera_size: tuple[int, int] = (320, 240),
    T_base_camera: np.ndarray | None = None,
) -> SimRig:
    """Build the world, put the arm at ``config.home_q`` with the gripper open, load ``scene``.

    ``scene`` None gives an empty table. ``seed`` seeds the camera's optional noise; the
    scene's own randomness comes from ``scene.seed``. ``T_base_camera`` None gives the
    default top-down camera (see ogrg_robot.sim.camera.look_down_pose).
    """
    world = SimWorld(seed=seed)
    try:
        # The arm goes home before the objects arrive, so it never starts inside one.
        world.reset_robot(config.home_q, finger_opening=0.04)
        arm = SimArm(world)
        gripper = SoftGripper(world)
        gripper.open()
        if scene is not None:
            world.load_scene(scene)
        else:
            world.set_background(0)
        camera = SimCamera(world, size=camera_size, T_base_camera=T_base_camera, seed=seed)
    except BaseException:
        world.close()
        raise
    return SimRig(config, arm, gripper, camera, world=world)
