"""The simulated rig: a pybullet Panda with a soft gripper and a fixed camera over the table.

Registered as the entry point ``rig.sim`` (``SimRig``); ``ogrg_robot.rig.open_rig`` checks its
options against ``SimRigConfig`` and calls ``SimRig.from_config``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import ClassVar

import numpy as np

from ogrg_robot.errors import OgrgError
from ogrg_robot.rig import CameraCalibration, Rig, RigConfig
from ogrg_robot.sim.arm import SimArm
from ogrg_robot.sim.camera import SimCamera, SimCameraConfig

DEFAULT_SIZE = (320, 240)  # the look-down camera's image, width x height
from ogrg_robot.sim.gripper import SoftGripper
from ogrg_robot.sim.spec import SceneSpec
from ogrg_robot.sim.world import SimWorld


@dataclass(frozen=True)
class SimRigConfig:
    """The simulated rig's options, as ``open_rig(sim_config(), **options)`` takes them (see ``open_sim_rig``)."""

    seed: int = 0
    scene: SceneSpec | None = None
    camera_size: tuple[int, int] | None = None  # width, height; None: the rig file's [camera], else 320x240
    T_base_camera: np.ndarray | None = None  # None: the rig file's [camera], else the look-down camera


@dataclass
class SimRig(Rig):
    """A rig whose devices live in one simulated world, which also knows the scene's ground truth."""

    config_class: ClassVar[type[SimRigConfig]] = SimRigConfig
    file_sections: ClassVar[dict[str, type]] = {"camera": SimCameraConfig}
    world: SimWorld = field(kw_only=True)

    @classmethod
    def from_config(cls, config: RigConfig, options: SimRigConfig) -> SimRig:
        camera = config.driver_sections.get("camera")
        if camera is not None and options.camera_size is None and options.T_base_camera is None:
            return open_sim_rig(config, seed=options.seed, scene=options.scene, camera=camera)
        return open_sim_rig(config, seed=options.seed, scene=options.scene,
                            camera_size=options.camera_size or DEFAULT_SIZE, T_base_camera=options.T_base_camera)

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
    camera: SimCameraConfig | None = None,
) -> SimRig:
    """Build the world (its table top at ``config.workspace.table_z``), put the arm at ``config.home_q`` with the
    gripper open, load ``scene``.

    ``scene`` None gives an empty table. ``seed`` seeds the camera's optional noise; the
    scene's own randomness comes from ``scene.seed``. ``T_base_camera`` None gives the
    default top-down camera 0.75 m above the table (see ogrg_robot.sim.camera.default_pose). ``camera`` (a rig file's
    [camera]) replaces ``camera_size`` and ``T_base_camera`` with its pose, intrinsics and depth noise.
    """
    world = SimWorld(seed=seed, table_z=config.workspace.table_z)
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
        sim_camera = (SimCamera(world, size=camera_size, T_base_camera=T_base_camera, seed=seed) if camera is None
                      else SimCamera.from_config(world, camera, seed=seed))
    except BaseException:
        world.close()
        raise
    return SimRig(config, arm, gripper, sim_camera, world=world)


def sim_twin(config: RigConfig, calibration: CameraCalibration | None) -> RigConfig:
    """The simulated rig in the place of ``config``'s real one, to try its camera placement before the robot.

    The camera sits where ``calibration`` puts it, with its recorded intrinsics (else a D435's field of view at
    the calibrated image size);
    the workspace box, the table's height and the home pose are the real rig's.
    """
    if calibration is None:
        raise OgrgError(f"rig '{config.name}' has no calibration to place its camera in simulation: run "
                        f"`ogrg calibrate --rig {config.source}` first, or use --rig sim")
    T = np.asarray(calibration.T_base_camera, dtype=float)
    pose = tuple((float(r[0]), float(r[1]), float(r[2]), float(r[3])) for r in T)
    k = calibration.intrinsics
    camera = SimCameraConfig(T_base_camera=pose, width=calibration.width or 640, height=calibration.height or 480)
    if k is not None:
        camera = replace(camera, width=k.width, height=k.height, fx=k.fx, fy=k.fy, cx=k.cx, cy=k.cy)
    return replace(config, name=f"{config.name}-sim", driver="sim", arm=None, gripper=None, camera=None,
                   calibration=None, speed_scale=1.0, driver_sections={"camera": camera})
