"""Domain randomization of the simulated camera and scene: pose, lens, light, noise and clutter, and the
objects' look: meshes, colour, scale, textures, and the table's texture.

A ``Domain`` is one draw: a camera pose, intrinsics, lighting, depth/RGB noise and clutter. ``sample_domain``
draws it from ``DomainRanges`` for a seed (a tuple of ints, e.g. (data set seed, scene index)), each
factor from its own generator ``default_rng([*seed, factor])``: a scene's randomization is a pure
function of its seed, and switching a factor off (``Factors``) changes no other factor's draw.

Two sets of ranges: ``TRAINING`` (what collection samples) and ``SHIFTED`` (what the shifted
benchmark samples: beyond every training range, so a model is measured on conditions it never saw).
Every pose keeps the workspace in view (``sees_workspace``).

Object factors (``Factors``: ``meshes``, ``colour_jitter``, ``scale``, ``object_textures``, ``table_texture``)
are off unless named, so every draw made before they existed is unchanged; they come from generators of
their own (``default_rng([*seed, 7100])`` for the table, ``[*seed, 7101 + k, i]`` for object ``i``), and a
``Domain``'s ``looks.restyle(spec)`` applies them to a scene before it is built:

- meshes: every object is its look-alike mesh (ogrg_robot.sim.meshes) instead of its primitive.
- colour_jitter: hue, saturation and value each moved uniformly within +-``colour_jitter`` (0.03 of a turn,
  0.2, 0.15; white, gray and black gain at most a quarter of the saturation), drawn again until the colour is still nearest its own name (CIE L*a*b*, ``catalog.nearest_colour``)
  by a margin (its own at most ``NAME_MARGIN`` of the next nearest) and under the darkest object texture
  (``textures.OBJECT_TEXTURE_MEAN``); the catalog colour after ``COLOUR_TRIES``.
- scale: uniform in ``scale`` (0.85 to 1.15) in 1 % steps, mass by the cube; capped so the narrow side stays
  within ``MAX_GRASP_WIDTH`` (7.2 cm of the 8 cm opening), and no more than 1 where the grown object would come
  within ``scenes.MIN_GAP / 2`` of a neighbour (the layout was made for scale 1).
- object_textures: each object, with probability ``texture_share`` (0.5), wears a grey label or pattern
  (ogrg_robot.sim.textures.object_texture_path) drawn from ``object_textures`` (0..499; shifted: 500..599).
- table_texture: the table wears texture ``table_textures`` (100..399; shifted: 400..449) instead of the
  scene's background: more tables than the 20 training backgrounds, none of the held-out ones (20..29).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import CameraIntrinsics
from ogrg_robot.sim.camera import Lighting, SimCamera, intrinsics_from_fov, look_at_pose, sees_workspace
from ogrg_robot.sim.spec import WORKSPACE_X, WORKSPACE_Y, Clutter, SceneSpec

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
    # Object factors (off unless Factors names them; see the module docstring).
    colour_jitter: tuple[float, float, float] = (0.03, 0.2, 0.15)  # max |change| of hue (turns), sat., value
    scale: tuple[float, float] = (0.85, 1.15)
    texture_share: float = 0.5  # of the objects wearing a texture
    object_textures: tuple[int, int] = (0, 500)  # object texture indices (first, last + 1)
    table_textures: tuple[int, int] = (100, 400)  # table texture indices (first, last + 1)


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
    clutter=(2, 4), clutter_meshes=(800, 1000), object_textures=(500, 600), table_textures=(400, 450),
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
    # The objects' look: off unless named (see the module docstring).
    meshes: bool = False
    colour_jitter: bool = False
    scale: bool = False
    object_textures: bool = False
    table_texture: bool = False

    @classmethod
    def only(cls, names: str) -> Factors:
        """The factors named in ``names`` ("pose,lighting"; "all": every camera and clutter factor, the
        ones on by default) vary, the others do not."""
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
    looks: ObjectLooks | None = None  # the object factors: ``looks.restyle(spec)`` before the scene is built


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
    return Domain(T, k, lighting, depth_noise, rgb_noise, blur, clutter, summary,
                  looks=sample_looks(seed, ranges, factors))


OBJECT_FACTORS = ("meshes", "colour_jitter", "scale", "object_textures", "table_texture")
NAME_MARGIN = 0.7  # a jittered colour's distance to its own name, at most this share of the next nearest's
COLOUR_TRIES = 20
MAX_GRASP_WIDTH = 0.072  # m: an object's narrow side at most, scaled (the Panda opens 8 cm)


@dataclass(frozen=True)
class ObjectLooks:
    """The object factors of one draw. Per-object values are drawn when applied to a scene (they depend on
    its objects), from each object's own generators: a scene's look is a pure function of the seed."""

    seed: tuple[int, ...]
    ranges: DomainRanges
    factors: Factors
    table_texture: int | None  # None: the scene's own background

    @property
    def active(self) -> bool:
        return any(getattr(self.factors, n) for n in OBJECT_FACTORS)

    def restyle(self, spec: SceneSpec) -> SceneSpec:
        """``spec`` with the object factors applied (``spec`` itself when none is on)."""
        if not self.active:
            return spec
        from ogrg_robot.sim import catalog

        f, r = self.factors, self.ranges
        objects = []
        for i, placed in enumerate(spec.objects):
            obj = catalog.get(placed.name)
            colour_rng, scale_rng, texture_rng = (np.random.default_rng([*self.seed, 7101 + k, i]) for k in range(3))
            rgb = jitter_colour(obj.colour, colour_rng, r.colour_jitter) if f.colour_jitter else None
            scale = 1.0
            if f.scale:
                cap = MAX_GRASP_WIDTH / catalog.narrow_width(obj)
                scale = min(round(float(scale_rng.uniform(*r.scale)), 2), math.floor(cap * 100) / 100)
            texture = None
            if f.object_textures and texture_rng.random() < r.texture_share:
                texture = int(texture_rng.integers(*r.object_textures))
            objects.append(replace(placed, scale=scale, rgb=rgb, texture=texture, mesh=f.meshes))
        if f.scale:
            objects = _keep_apart(objects, spec.drop_height > 0)
        background = self.table_texture if self.table_texture is not None else spec.background
        return replace(spec, objects=tuple(objects), background=background)


def sample_looks(seed: tuple[int, ...], ranges: DomainRanges = TRAINING, factors: Factors = Factors()) -> ObjectLooks:
    """The object factors for ``seed`` (see the module docstring); nothing is drawn for a factor that is off."""
    table = None
    if factors.table_texture:
        from ogrg_robot.sim.textures import HELDOUT_FAMILY_START

        table = int(np.random.default_rng([*seed, 7100]).integers(*ranges.table_textures))
        # Never a held-out family's table (textures.HELDOUT_FAMILY_BACKGROUNDS): unseen means unseen.
        assert table < HELDOUT_FAMILY_START, f"table texture {table} is a held-out family's"
    return ObjectLooks(tuple(int(v) for v in seed), ranges, factors, table)


def jitter_colour(name: str, rng: np.random.Generator,
                  jitter: tuple[float, float, float]) -> tuple[float, float, float]:
    """Colour ``name`` moved in hue, saturation and value within ``jitter``, still nearest its own name."""
    import colorsys

    from ogrg_robot.sim import catalog
    from ogrg_robot.sim.textures import OBJECT_TEXTURE_MEAN

    h, s, v = colorsys.rgb_to_hsv(*catalog.COLOURS[name])
    for _ in range(COLOUR_TRIES):
        dh, ds, dv = (float(rng.uniform(-j, j)) for j in jitter)
        if s < 0.1:
            ds = abs(ds) * 0.25  # white, gray, black: a tinge at most, or they turn pastel
        rgb = colorsys.hsv_to_rgb((h + dh) % 1.0, min(1.0, max(0.0, s + ds)), min(1.0, max(0.0, v + dv)))
        d = catalog.colour_distances(rgb)
        own = d.pop(name)
        # Near its own name, and still nearest it under the darkest texture a scene may put on it.
        shaded = tuple(OBJECT_TEXTURE_MEAN * c for c in rgb)
        if own <= NAME_MARGIN * min(d.values()) and catalog.nearest_colour(shaded) == name:  # type: ignore[arg-type]
            return (float(rgb[0]), float(rgb[1]), float(rgb[2]))
    return catalog.COLOURS[name]


def _keep_apart(objects: list, dropped: bool) -> list:
    """Grown objects back to scale 1 where they would come closer to a neighbour than the layout allows."""
    from ogrg_robot.sim import scenes

    def shape(o):
        f = scenes.footprint(o.name, dropped)
        core = tuple((o.scale * x, o.scale * y) for x, y in f.core)
        return scenes.Shape(core, o.scale * f.radius).moved(o.x, o.y, o.yaw)

    changed = True
    while changed:
        changed = False
        for i, a in enumerate(objects):
            for j, b in enumerate(objects):
                if j <= i or (a.scale <= 1.0 and b.scale <= 1.0):
                    continue
                base = scenes.shape_distance(shape(replace(a, scale=1.0)), shape(replace(b, scale=1.0)))
                if scenes.shape_distance(shape(a), shape(b)) < min(scenes.MIN_GAP / 2, base):
                    objects[i], objects[j] = replace(a, scale=min(a.scale, 1.0)), replace(b, scale=min(b.scale, 1.0))
                    a = objects[i]
                    changed = True
    return objects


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
