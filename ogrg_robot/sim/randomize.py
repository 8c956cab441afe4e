"""Domain randomization of the simulated camera and scene: pose, lens, light, noise and clutter.

A ``Domain`` is one draw: a camera pose, intrinsics, lighting, depth/RGB noise and clutter. ``sample_domain``
draws it from ``DomainRanges`` for a seed (a tuple of ints, e.g. (data set seed, scene index)), each
factor from its own generator ``default_rng([*seed, factor])``: a scene's randomization is a pure
function of its seed, and switching a factor off (``Factors``) changes no other factor's draw.

Two sets of ranges: ``TRAINING`` (what collection samples) and ``SHIFTED`` (what the shifted
benchmark samples: beyond every training range, so a model is measured on conditions it never saw).
Every pose keeps the workspace in view (``sees_workspace``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import CameraIntrinsics
from ogrg_robot.sim.camera import Lighting, SimCamera, intrinsics_from_fov, look_at_pose, sees_workspace
from ogrg_robot.sim.spec import WORKSPACE_X, WORKSPACE_Y, Clutter

CENTRE = (0.55, 0.0, 0.0)  # the workspace centre on the table, which every camera looks towards


@dataclass(frozen=True)
class DomainRanges:
    """Uniform ranges (lo, hi) of each factor."""

    distance_m: tuple[float, float]  # camera to the aimed-at point
    tilt_deg: tuple[float, float]  # from vertical
    yaw_deg: tuple[float, float]  # where around the workspace the camera stands (0: the robot's left, +y)
    aim_offset_m: float  # the aimed-at point moves this far from the workspace centre
    vfov_deg: tuple[float, float]
    principal_offset_px: float  # the principal point moves this far from the image centre
    ambient: tuple[float, float]
    diffuse: tuple[float, float]
    specular: tuple[float, float]
    light_tint: float  # each colour channel of the light in [1 - tint, 1]
    depth_noise_m: tuple[float, float]  # stereo noise RMS at 0.75 m
    rgb_noise: tuple[float, float]  # Gaussian, in 0..255 grey levels
    blur_px: tuple[float, float]  # Gaussian blur sigma
    clutter: tuple[int, int] = (0, 0)  # objects no instruction names, dropped among the scene's
    clutter_meshes: tuple[int, int] = (0, 800)  # which of pybullet_data's random meshes (first, last + 1)
    clutter_size_m: tuple[float, float] = (0.03, 0.06)  # their longest side


TRAINING = DomainRanges(
    distance_m=(0.55, 0.95), tilt_deg=(0.0, 30.0), yaw_deg=(-180.0, 180.0), aim_offset_m=0.03,
    vfov_deg=(36.0, 46.0), principal_offset_px=8.0, ambient=(0.45, 0.75), diffuse=(0.2, 0.5),
    specular=(0.0, 0.2), light_tint=0.15, depth_noise_m=(0.0, 0.003), rgb_noise=(0.0, 4.0), blur_px=(0.0, 0.8),
)
# Beyond every training range: steeper, farther, a wider lens, dimmer and tinted light, more noise, and
# clutter (which the training scenes have none of) from meshes that training never draws.
SHIFTED = DomainRanges(
    distance_m=(0.95, 1.05), tilt_deg=(30.0, 38.0), yaw_deg=(-180.0, 180.0), aim_offset_m=0.04,
    vfov_deg=(46.0, 52.0), principal_offset_px=12.0, ambient=(0.3, 0.45), diffuse=(0.5, 0.65),
    specular=(0.2, 0.3), light_tint=0.3, depth_noise_m=(0.003, 0.005), rgb_noise=(4.0, 8.0), blur_px=(0.8, 1.2),
    clutter=(2, 4), clutter_meshes=(800, 1000),
)
RANGES = {"training": TRAINING, "shifted": SHIFTED}


@dataclass(frozen=True)
class Factors:
    """Which factors vary; a factor switched off keeps the training camera's value."""

    pose: bool = True
    intrinsics: bool = True
    lighting: bool = True
    depth_noise: bool = True
    rgb_noise: bool = True  # and blur
    clutter: bool = True

    @classmethod
    def only(cls, names: str) -> Factors:
        """The factors named in ``names`` ("pose,lighting"; "all": every one) vary, the others do not."""
        every = [f.name for f in fields(cls)]
        if names.strip() == "all":
            return cls()
        chosen = [n.strip().replace("-", "_") for n in names.split(",") if n.strip()]
        unknown = [n for n in chosen if n not in every]
        if unknown or not chosen:
            raise OgrgError(f"--vary '{names}': name factors from {', '.join(every)} (comma-separated), or all")
        return cls(**{n: n in chosen for n in every})


@dataclass(frozen=True)
class Domain:
    """One draw of the camera's conditions (see the module docstring)."""

    T_base_camera: np.ndarray
    intrinsics: CameraIntrinsics
    lighting: Lighting | None
    depth_noise_m: float
    rgb_noise: float
    blur_px: float
    clutter: tuple[Clutter, ...] = ()  # dropped by the world (SimWorld.add_clutter), not by the camera
    summary: dict[str, float] = field(default_factory=dict, compare=False)


def sample_domain(seed: tuple[int, ...], ranges: DomainRanges = TRAINING, factors: Factors = Factors(),
                  size: tuple[int, int] = (320, 240)) -> Domain:
    """A domain drawn from ``ranges`` for ``seed`` (see the module docstring); ``size``: the image, width x height."""
    pose_rng, lens_rng, light_rng, noise_rng, clutter_rng = (np.random.default_rng([*seed, 7001 + i])
                                                             for i in range(5))
    summary: dict[str, float] = {}
    k = intrinsics_from_fov(*size)
    if factors.intrinsics:
        vfov = float(lens_rng.uniform(*ranges.vfov_deg))
        du, dv = lens_rng.uniform(-ranges.principal_offset_px, ranges.principal_offset_px, 2)
        base = intrinsics_from_fov(size[0], size[1], vfov)
        k = replace(base, cx=base.cx + float(du), cy=base.cy + float(dv))
        summary["vfov_deg"] = vfov
    T = look_at_pose((0.55, 0.0, 0.75))
    if factors.pose:
        T, pose_summary = _sample_pose(pose_rng, ranges, k)
        summary.update(pose_summary)
    lighting = None
    if factors.lighting:
        tint = 1.0 - light_rng.uniform(0.0, ranges.light_tint, 3)
        lighting = Lighting(direction=tuple(_upper_hemisphere(light_rng)),  # type: ignore[arg-type]
                            colour=(float(tint[0]), float(tint[1]), float(tint[2])),
                            ambient=float(light_rng.uniform(*ranges.ambient)),
                            diffuse=float(light_rng.uniform(*ranges.diffuse)),
                            specular=float(light_rng.uniform(*ranges.specular)))
    depth_noise = float(noise_rng.uniform(*ranges.depth_noise_m)) if factors.depth_noise else 0.0
    rgb_noise = float(noise_rng.uniform(*ranges.rgb_noise)) if factors.rgb_noise else 0.0
    blur = float(noise_rng.uniform(*ranges.blur_px)) if factors.rgb_noise else 0.0
    clutter = _sample_clutter(clutter_rng, ranges) if factors.clutter else ()
    summary.update(depth_noise_m=depth_noise, rgb_noise=rgb_noise, blur_px=blur, clutter=len(clutter))
    return Domain(T, k, lighting, depth_noise, rgb_noise, blur, clutter, summary)


def _sample_clutter(rng: np.random.Generator, ranges: DomainRanges) -> tuple[Clutter, ...]:
    count = int(rng.integers(ranges.clutter[0], ranges.clutter[1] + 1))
    return tuple(Clutter(mesh=int(rng.integers(*ranges.clutter_meshes)), x=float(rng.uniform(*WORKSPACE_X)),
                         y=float(rng.uniform(*WORKSPACE_Y)), yaw=float(rng.uniform(-math.pi, math.pi)),
                         size_m=float(rng.uniform(*ranges.clutter_size_m))) for _ in range(count))


def _sample_pose(rng: np.random.Generator, ranges: DomainRanges, k: CameraIntrinsics,
                 tries: int = 50) -> tuple[np.ndarray, dict[str, float]]:
    """A pose in ``ranges`` that sees the whole workspace (drawn again until it does)."""
    for _ in range(tries):
        distance = float(rng.uniform(*ranges.distance_m))
        tilt = math.radians(float(rng.uniform(*ranges.tilt_deg)))
        yaw = math.radians(float(rng.uniform(*ranges.yaw_deg)))
        aim = np.array(CENTRE) + np.append(rng.uniform(-ranges.aim_offset_m, ranges.aim_offset_m, 2), 0.0)
        position = aim + distance * np.array([-math.sin(tilt) * math.sin(yaw), math.sin(tilt) * math.cos(yaw),
                                              math.cos(tilt)])
        up_angle = float(rng.uniform(-math.pi, math.pi))  # the image's top in any direction
        T = look_at_pose(position, aim, (math.cos(up_angle), math.sin(up_angle), 0.0))
        if sees_workspace(k, T):
            return T, {"distance_m": distance, "tilt_deg": math.degrees(tilt), "yaw_deg": math.degrees(yaw)}
    raise OgrgError(f"no camera pose in these ranges keeps the workspace in view after {tries} draws; "
                    "widen the field of view or the distance")


def _upper_hemisphere(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    v[2] = abs(v[2]) + 0.5  # from above the table
    return v / np.linalg.norm(v)


def apply_domain(camera: SimCamera, domain: Domain) -> None:
    """Put ``camera`` in ``domain``: its pose, lens, light, depth and colour noise."""
    camera.T_base_camera = np.array(domain.T_base_camera, dtype=float)
    camera.set_intrinsics(domain.intrinsics)
    camera.lighting = domain.lighting
    camera.depth_noise_std = domain.depth_noise_m
    camera.depth_model = "stereo"
    camera.rgb_noise_std = domain.rgb_noise
    camera.blur_px = domain.blur_px
