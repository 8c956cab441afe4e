"""A rig: one arm, one gripper, one fixed camera, its calibration and its safety limits.

Rigs are described by TOML files (see ``rigs/example-panda.toml``) or by the name
``sim`` for the built-in simulated Panda with a soft gripper.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import Arm, Camera, Gripper
from ogrg_robot.perception import SceneTruth

# The Panda's usual ready pose: elbow up, flange pointing down, above the workspace.
PANDA_HOME_Q = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)


@dataclass(frozen=True)
class Workspace:
    """An axis-aligned box in the base frame that no planned tool pose may leave.

    ``table_z`` is the table surface; the fingertips must stay ``floor_margin`` above it.
    """

    lo: tuple[float, float, float] = (0.25, -0.35, 0.0)
    hi: tuple[float, float, float] = (0.80, 0.35, 0.70)
    table_z: float = 0.0
    floor_margin: float = 0.005

    def contains(self, p_base: np.ndarray) -> bool:
        p = np.asarray(p_base, dtype=float)
        return bool(np.all(p >= np.asarray(self.lo)) and np.all(p <= np.asarray(self.hi)))


@dataclass
class RigConfig:
    name: str
    driver: str | None = None  # a whole-rig driver (e.g. "sim"); else per-device sections
    arm: dict[str, Any] = field(default_factory=dict)
    gripper: dict[str, Any] = field(default_factory=dict)
    camera: dict[str, Any] = field(default_factory=dict)
    calibration: Path | None = None
    workspace: Workspace = field(default_factory=Workspace)
    speed_scale: float = 0.1  # fraction of the arm's velocity/acceleration/jerk limits
    home_q: tuple[float, ...] = PANDA_HOME_Q
    calibration_max_age_days: float = 30.0
    source: Path | None = None  # the file it was read from

    @property
    def is_real(self) -> bool:
        return self.driver != "sim"


@dataclass
class Rig:
    config: RigConfig
    arm: Arm
    gripper: Gripper
    camera: Camera
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def truth(self) -> SceneTruth | None:
        """Ground truth of the scene: only a simulated rig (ogrg_robot.sim.rig.SimRig) has it."""
        return None

    @property
    def name(self) -> str:
        return self.config.name

    @property
    def is_real(self) -> bool:
        return self.config.is_real

    def close(self) -> None:
        for device in (self.arm, self.gripper, self.camera, *self.extras.values()):
            close = getattr(device, "disconnect", None) or getattr(device, "close", None)
            try:
                if close is not None:
                    close()
            except Exception:  # noqa: BLE001 - closing must reach every device
                pass


def sim_config(**overrides: Any) -> RigConfig:
    cfg = RigConfig(name="sim", driver="sim", speed_scale=1.0)
    for key, value in overrides.items():
        setattr(cfg, key, value)
    return cfg


def load_config(path: str | Path) -> RigConfig:
    """Read a rig TOML file; ``sim`` names the built-in simulated rig."""
    if str(path) == "sim":
        return sim_config()
    path = Path(path)
    if not path.is_file():
        raise OgrgError(f"rig file {path} does not exist; pass --rig sim or a rig TOML file (see rigs/example-panda.toml)")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise OgrgError(f"rig file {path} is not valid TOML: {exc}") from None
    try:
        safety = raw.get("safety", {})
        ws = Workspace(
            lo=tuple(safety.get("workspace_min", Workspace.lo)),
            hi=tuple(safety.get("workspace_max", Workspace.hi)),
            table_z=float(safety.get("table_z", 0.0)),
        )
        calibration = raw.get("calibration")
        if calibration is not None:
            calibration = (path.parent / calibration).resolve()
        cfg = RigConfig(
            name=str(raw["name"]),
            driver=raw.get("driver"),
            arm=dict(raw.get("arm", {})),
            gripper=dict(raw.get("gripper", {})),
            camera=dict(raw.get("camera", {})),
            calibration=calibration,
            workspace=ws,
            speed_scale=float(safety.get("speed_scale", 0.1)),
            home_q=tuple(float(x) for x in raw.get("home_q", PANDA_HOME_Q)),
            calibration_max_age_days=float(raw.get("calibration_max_age_days", 30.0)),
            source=path,
        )
    except KeyError as exc:
        raise OgrgError(f"rig file {path} lacks the key {exc}; see rigs/example-panda.toml") from None
    if not 0.0 < cfg.speed_scale <= 1.0:
        raise OgrgError(f"rig file {path}: safety.speed_scale must be in (0, 1], got {cfg.speed_scale}")
    if cfg.driver is None:
        for section in ("arm", "gripper", "camera"):
            if "driver" not in getattr(cfg, section):
                raise OgrgError(f"rig file {path}: [{section}] needs a 'driver' entry")
    return cfg


def open_rig(
    config: RigConfig,
    use_calibration: bool = True,
    warn: Callable[[str], None] | None = None,
    **options: Any,
) -> Rig:
    """Build and connect the rig's devices by driver name, and apply its calibration.

    ``options`` go to a whole-rig driver (the simulator takes ``seed``, ``scene`` ...).
    ``use_calibration`` reads the rig's calibration file and sets ``rig.camera.T_base_camera``
    from it: a real rig without one is refused before any device connects; a stale one, or
    one made for another rig, is used and ``warn(message)`` is called (default: a
    ``calibration.file.CalibrationWarning``). The simulated rig uses a file only when its
    config names one. `ogrg calibrate` opens rigs with ``use_calibration=False``.
    """
    from ogrg_robot.registry import load_factory

    calibration = None
    if use_calibration:
        from calibration.file import calibration_for_rig

        calibration = calibration_for_rig(config, warn=warn)
    if config.driver is not None:
        rig = load_factory("rig", config.driver)(config, **options)
    else:
        devices = []
        try:
            for kind in ("arm", "gripper", "camera"):
                section = dict(getattr(config, kind))
                if kind == "arm":  # the rig's speed limit caps the arm driver unless it sets its own
                    section.setdefault("speed_scale", config.speed_scale)
                device = load_factory(kind, section.pop("driver"))(section)
                device.connect()
                devices.append(device)
        except BaseException:
            for device in devices:
                device.disconnect()
            raise
        arm, gripper, camera = devices
        rig = Rig(config=config, arm=arm, gripper=gripper, camera=camera)
    if calibration is not None:
        from calibration.file import apply_calibration

        try:
            apply_calibration(rig, calibration, warn=warn)
        except BaseException:
            rig.close()
            raise
    return rig
