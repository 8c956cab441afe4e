"""A small data set in the OCID-VLG layout, written from *simulated* scenes.

It lets the OCID-VLG loader, RGS training and evaluation run without the real data set.
Nothing in it is OCID-VLG: scenes are catalog objects on a table seen from above, the
referring expressions come from ``ogrg_robot.language`` (the paper's four kinds), and the
grasp rectangles from the target's mask, optionally checked by simulated picks (below).
``fixture.json`` at the root says so.

Two renderers:
- ``"sim"``: the simulated rig (pybullet), through ``ogrg_robot.rig.open_rig``;
- ``"procedural"``: a numpy ray-cast of the same scene specs (boxes, cylinders, spheres and
  capsules, top surfaces only) through a pinhole camera that looks straight down, as the
  simulated camera does. Fast and dependency-free; used where the sim rig is not installed.
``"auto"`` takes the sim when its driver loads, else the procedural renderer.

Grasp labels: candidates come from the target's mask geometry (``geometric_grasps``: an
antipodal closing chord that fits the 8 cm opening with both fingers on free table). With
``grasp_labels="executed"`` (the default with the sim renderer) each candidate is also tried
with a simulated pick (``SimGraspExecutor``, about half a second each) and kept only when it
lifted the object; "geometric" keeps them untried (the procedural renderer has no physics).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ogrg_robot.grasp.rectangles import JAW_SIZE_M, GraspRect
from ogrg_robot.hardware import CameraIntrinsics
from ogrg_robot.perception import SceneObject
from ogrg_robot.sim import catalog
from ogrg_robot.sim.spec import WORKSPACE_X, WORKSPACE_Y, PlacedObject, SceneSpec
from ogrg_robot.sim.textures import TRAIN_BACKGROUNDS

OCID_SIZE = (480, 640)  # (H, W)
CAMERA_POSITION = (0.55, 0.0, 0.75)  # straight down over the workspace centre, as ogrg_robot.sim.camera
CAMERA_VFOV_DEG = 36.0
GRIPPER_OPENING_M = 0.08
FINGER_MARGIN_M = 0.008


@dataclass
class RenderedScene:
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres, NaN = no reading
    instances: np.ndarray  # (H, W) int32, 0 = background, else the object's instance id
    objects: list[SceneObject]
    intrinsics: CameraIntrinsics
    renderer: str
    frame: object = None  # the simulated rig's RGBDFrame, when it rendered the scene
    spec: object = None


# --- scenes ------------------------------------------------------------------------------


def sample_scene(rng: np.random.Generator, n_objects: int, background: int = 0) -> SceneSpec:
    """Catalog objects at random, non-overlapping places and yaws in the workspace."""
    try:  # the simulation helper's sampler, when present, so both data sets look alike
        from ogrg_robot.sim import scenes  # type: ignore[attr-defined]

        return scenes.random_scene(rng, n_objects=n_objects, duplicates=bool(rng.random() < 0.5), background=background)
    except (ImportError, AttributeError, TypeError):
        pass
    names = [o.name for o in catalog.CATALOG]
    placed: list[PlacedObject] = []
    radii: list[float] = []
    for _ in range(200):
        if len(placed) >= n_objects:
            break
        obj = catalog.get(str(rng.choice(names)))
        r = _footprint_radius(obj)
        x = float(rng.uniform(WORKSPACE_X[0] + r, WORKSPACE_X[1] - r))
        y = float(rng.uniform(WORKSPACE_Y[0] + r, WORKSPACE_Y[1] - r))
        if all(math.hypot(x - p.x, y - p.y) > r + rp + 0.03 for p, rp in zip(placed, radii)):
            placed.append(PlacedObject(obj.name, x, y, float(rng.uniform(-math.pi, math.pi))))
            radii.append(r)
    return SceneSpec(objects=tuple(placed), background=background, seed=int(rng.integers(1 << 31)))


def _footprint_radius(obj: catalog.CatalogObject) -> float:
    if obj.geometry == "box":
        return 0.5 * math.hypot(obj.size[0], obj.size[1])
    if obj.geometry == "capsule":
        return obj.size[0] + obj.size[1] / 2
    return obj.size[0]


# --- the procedural renderer -----------------------------------------------------------------


def procedural_intrinsics(size: tuple[int, int] = OCID_SIZE) -> CameraIntrinsics:
    h, w = size
    f = (h / 2) / math.tan(math.radians(CAMERA_VFOV_DEG) / 2)
    return CameraIntrinsics(fx=f, fy=f, cx=(w - 1) / 2, cy=(h - 1) / 2, width=w, height=h)


def _table_texture(rng: np.random.Generator, size: tuple[int, int], index: int) -> np.ndarray:
    h, w = size
    tex_rng = np.random.default_rng(10_000 + index)
    base = tex_rng.uniform(0.35, 0.65, 3)
    yy, xx = np.mgrid[0:h, 0:w]
    k = tex_rng.uniform(0.01, 0.05, 2)
    pattern = 0.06 * np.sin(xx * k[0] + yy * k[1] + tex_rng.uniform(0, 6))[..., None]
    noise = rng.normal(0, 0.02, (h, w, 1))
    return np.clip(base + pattern + noise, 0, 1)


def render_procedural(spec: SceneSpec, size: tuple[int, int] = OCID_SIZE, seed: int = 0) -> RenderedScene:
    """Ray-cast the tops of ``spec``'s objects from the look-down camera (z-buffered)."""
    rng = np.random.default_rng(seed)
    k = procedural_intrinsics(size)
    h, w = size
    cam_x, cam_y, cam_z = CAMERA_POSITION
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    ray_x, ray_y = (uu - k.cx) / k.fx, (vv - k.cy) / k.fy  # camera x = -base y, camera y = -base x

    height = np.zeros((h, w))
    instances = np.zeros((h, w), dtype=np.int32)
    shade = np.ones((h, w))
    colour = _table_texture(rng, size, spec.background)
    objects: list[SceneObject] = []
    for i, placed in enumerate(spec.objects, start=1):
        obj = catalog.get(placed.name)
        top = obj.height
        surface = np.full((h, w), -np.inf)
        normal_z = np.ones((h, w))
        # Two passes for curved tops: intersect at the top height, then at the surface found.
        guess = np.full((h, w), top)
        for _ in range(2):
            z = cam_z - guess
            bx, by = cam_x - ray_y * z, cam_y - ray_x * z
            dx, dy = bx - placed.x, by - placed.y
            c, s = math.cos(-placed.yaw), math.sin(-placed.yaw)
            lx, ly = c * dx - s * dy, s * dx + c * dy
            surface, normal_z = _surface(obj, lx, ly)
            guess = np.where(np.isfinite(surface), surface, top)
        wins = surface > height
        height[wins] = surface[wins]
        instances[wins] = i
        shade[wins] = 0.7 + 0.3 * normal_z[wins]
        colour[wins] = np.asarray(obj.rgba[:3])
        objects.append(SceneObject(instance_id=i, name=obj.name, position=(placed.x, placed.y, obj.height / 2)))
    rgb = colour * shade[..., None] + rng.normal(0, 0.015, (h, w, 3))
    rgb = (np.clip(rgb, 0, 1) * 255).astype(np.uint8)
    depth = (cam_z - height + rng.normal(0, 0.001, (h, w))).astype(np.float32)
    depth[rng.random((h, w)) < 0.003] = np.nan  # a few dropped readings, as a real sensor has
    return RenderedScene(rgb, depth, instances, objects, k, "procedural")


def _surface(obj: catalog.CatalogObject, lx: np.ndarray, ly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Top-surface height (-inf outside) and the normal's z component, in the object's frame."""
    g = obj.geometry
    out = np.full(lx.shape, -np.inf)
    nz = np.ones(lx.shape)
    if g == "box":
        inside = (np.abs(lx) <= obj.size[0] / 2) & (np.abs(ly) <= obj.size[1] / 2)
        out[inside] = obj.size[2]
    elif g == "cylinder":
        inside = lx**2 + ly**2 <= obj.size[0] ** 2
        out[inside] = obj.size[1]
    else:
        r = obj.size[0]
        if g == "sphere":
            dist2 = lx**2 + ly**2
        else:  # capsule lying along its local x axis
            along = np.maximum(np.abs(lx) - obj.size[1] / 2, 0.0)
            dist2 = along**2 + ly**2
        inside = dist2 <= r**2
        cap = np.sqrt(np.clip(r**2 - dist2, 0, None))
        out[inside] = r + cap[inside]
        nz[inside] = cap[inside] / r
    return out, nz


def render_sim_factory(size: tuple[int, int] = OCID_SIZE) -> Callable[[SceneSpec, int], RenderedScene]:
    """A renderer backed by the simulated rig (pybullet); raises OgrgError when it is not installed."""
    from ogrg_robot.rig import open_rig, sim_config

    rig = open_rig(sim_config(), camera_size=(size[1], size[0]))
    world = rig.world

    def render(spec: SceneSpec, seed: int) -> RenderedScene:
        import cv2

        if world is not None:
            world.load_scene(spec)
        frame = rig.camera.capture()
        objects = rig.truth.objects() if rig.truth is not None else []
        seg = frame.segmentation if frame.segmentation is not None else np.full(frame.depth.shape, -1)
        instances = np.where(seg >= 0, seg + 1, 0).astype(np.int32)  # 0 stays background
        objects = [SceneObject(o.instance_id + 1, o.name, o.position) for o in objects]
        rgb, depth, k = frame.rgb, frame.depth, frame.intrinsics
        same_pixels = rgb.shape[:2] == size
        if not same_pixels:
            sy, sx = size[0] / rgb.shape[0], size[1] / rgb.shape[1]
            rgb = cv2.resize(rgb, (size[1], size[0]), interpolation=cv2.INTER_CUBIC)
            depth = cv2.resize(depth, (size[1], size[0]), interpolation=cv2.INTER_NEAREST)
            instances = cv2.resize(instances, (size[1], size[0]), interpolation=cv2.INTER_NEAREST)
            k = CameraIntrinsics(k.fx * sx, k.fy * sy, (k.cx + 0.5) * sx - 0.5, (k.cy + 0.5) * sy - 0.5, size[1], size[0])
        scene = RenderedScene(rgb, depth.astype(np.float32), instances, objects, k, "sim")
        scene.spec = spec
        scene.frame = frame if same_pixels else None  # executed checks need the rectangles' own pixels
        return scene

    render.close = rig.close  # type: ignore[attr-defined]
    render.rig = rig  # type: ignore[attr-defined]
    return render


class SimGraspExecutor:
    """Tries a grasp rectangle on the simulated rig: plan the pick, run it, see whether the object came up.

    An attempt starts from the scene as rendered (the scene is reloaded after every attempt,
    which moves things) with the arm at home; the approach above the grasp is a teleport, the
    descend, close and lift are simulated. Needs the sim rig and ``ogrg_robot.motion``.
    """

    def __init__(self, rig) -> None:
        from ogrg_robot.motion.kinematics import ArmKinematics
        from ogrg_robot.motion.limits import limits_for

        self.rig = rig
        self.world = rig.world
        self.kinematics = ArmKinematics()
        self.limits = limits_for(getattr(rig.arm, "model", "panda"))
        self.attempts = 0
        self.successes = 0

    def attempt(self, spec: SceneSpec, frame, rect: GraspRect, body_id: int) -> bool:
        from ogrg_robot.grasp.codec import rect_to_pixel_grasp
        from ogrg_robot.grasp.pose import grasp_pose_in_base
        from ogrg_robot.motion.pick import GripperCommand, Move, PlanFailure, Verify, plan_pick

        home = np.asarray(self.rig.config.home_q, dtype=float)
        grasp = rect_to_pixel_grasp(rect, frame.depth, frame.intrinsics.fx, mask=frame.segmentation == body_id)
        if grasp is None:
            return False
        self.attempts += 1
        try:
            T = grasp_pose_in_base(grasp, frame.intrinsics, frame.T_base_camera)
            plan = plan_pick(T, home, self.kinematics, self.limits, self.rig.config.workspace, 1.0, home)
            if isinstance(plan, PlanFailure):
                return False
            for step in plan.steps:
                if isinstance(step, Move) and step.label == "approach":
                    self.world.reset_robot(step.trajectory.q[-1])
                elif isinstance(step, Move):
                    self.rig.arm.follow(step.trajectory)
                elif isinstance(step, GripperCommand):
                    self.rig.gripper.close() if step.action == "close" else self.rig.gripper.open()
                elif isinstance(step, Verify):
                    lifted = body_id in self.rig.truth.lifted()
                    self.successes += int(lifted)
                    return lifted
            return False
        except Exception:  # noqa: BLE001 - a collision or fault during an attempt is a failed grasp
            return False
        finally:
            self.world.reset_robot(home)
            self.rig.gripper.open()
            self.world.load_scene(spec)


# --- grasp rectangles from mask geometry -------------------------------------------------------


def _first_exit(mask: np.ndarray, starts: np.ndarray, dirs: np.ndarray, max_t: float, step: float = 0.5) -> np.ndarray:
    """Distance along each ray from ``starts`` (N, 2, as u, v) to the first pixel outside ``mask``; inf if none."""
    h, w = mask.shape
    ts = np.arange(0.0, max_t + step, step)
    pts = starts[:, None, :] + ts[None, :, None] * dirs[:, None, :]
    cols, rows = np.round(pts[..., 0]).astype(int), np.round(pts[..., 1]).astype(int)
    valid = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    inside = np.zeros(valid.shape, dtype=bool)
    inside[valid] = mask[rows[valid], cols[valid]]
    outside = ~inside
    first = np.argmax(outside, axis=1)
    return np.where(outside.any(axis=1), ts[first], np.inf)


def geometric_grasps(
    instances: np.ndarray,
    instance_id: int,
    px_per_m: float,
    rng: np.random.Generator,
    *,
    n_centres: int = 40,
    n_angles: int = 12,
    max_grasps: int = 10,
    friction_cone_deg: float = 20.0,
    background: int = 0,
) -> list[GraspRect]:
    """Grasp rectangles on one instance's mask, from its geometry alone (not executed).

    For sampled centres on the mask and ``n_angles`` closing directions, the chord through
    the mask is measured; a (centre, angle) pair is kept when the chord fits the 8 cm opening
    with a margin on both sides, it is antipodal (the mask outline's normal at each end lies
    within ``friction_cone_deg`` of the closing direction: no corner-cutting chords), and both
    finger pads land on free table (``instances == background``; the simulated camera's
    segmentation uses -1). The rectangle is centred on the chord's midpoint.
    """
    import cv2
    from scipy.ndimage import gaussian_filter

    mask = instances == instance_id
    if mask.sum() < 20:
        return []
    core = cv2.erode(mask.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    vs, us = np.nonzero(core if core.sum() >= 10 else mask)
    picks = rng.choice(len(us), size=min(n_centres, len(us)), replace=False)
    centres = np.stack([us[picks], vs[picks]], axis=1).astype(float)
    angles = np.arange(n_angles) * (np.pi / n_angles) - np.pi / 2
    dirs = np.stack([np.cos(angles), -np.sin(angles)], axis=1)  # (A, 2) as (du, dv)
    max_open = GRIPPER_OPENING_M * px_per_m
    margin = FINGER_MARGIN_M * px_per_m
    jaw = JAW_SIZE_M * px_per_m

    n, a = len(centres), len(angles)
    starts = np.repeat(centres, a, axis=0)
    d = np.tile(dirs, (n, 1))
    t_plus = _first_exit(mask, starts, d, max_open).reshape(n, a)
    t_minus = _first_exit(mask, starts, -d, max_open).reshape(n, a)
    chord = t_plus + t_minus
    ok = np.isfinite(chord) & (chord + 2 * margin <= max_open)

    # Outward normals of the outline: minus the gradient of the smoothed mask.
    smooth = gaussian_filter(mask.astype(np.float32), 2.0)
    gv, gu = np.gradient(smooth)
    cos_cone = math.cos(math.radians(friction_cone_deg))
    h, w = mask.shape

    def outward(p: np.ndarray) -> np.ndarray | None:
        c, r = int(round(p[0])), int(round(p[1]))
        if not (0 <= r < h and 0 <= c < w):
            return None
        g = -np.array([gu[r, c], gv[r, c]])
        norm = np.linalg.norm(g)
        return g / norm if norm > 1e-6 else None

    candidates: list[GraspRect] = []
    for i, j in zip(*np.nonzero(ok)):
        n_plus = outward(centres[i] + (t_plus[i, j] - 1.0) * dirs[j])
        n_minus = outward(centres[i] - (t_minus[i, j] - 1.0) * dirs[j])
        if n_plus is None or n_minus is None or n_plus @ dirs[j] < cos_cone or -(n_minus @ dirs[j]) < cos_cone:
            continue
        shift = (t_plus[i, j] - t_minus[i, j]) / 2
        centre = centres[i] + shift * dirs[j]
        width = chord[i, j] + 2 * margin
        rect = GraspRect(float(centre[0]), float(centre[1]), float(angles[j]), float(width), float(jaw))
        if _fingers_free(rect, instances, h, w, background):
            candidates.append(rect)
    rng.shuffle(candidates)
    chosen: list[GraspRect] = []
    for rect in candidates:  # spread them out: no two nearly the same grasp
        if all(math.hypot(rect.x - c.x, rect.y - c.y) > 4 or abs(math.remainder(rect.angle - c.angle, math.pi)) > 0.3
               for c in chosen):
            chosen.append(rect)
            if len(chosen) >= max_grasps:
                break
    return chosen


def _fingers_free(rect: GraspRect, instances: np.ndarray, h: int, w: int, background: int = 0) -> bool:
    d = rect.closing_direction
    n = np.array([-d[1], d[0]])
    centre = np.array([rect.x, rect.y])
    for side in (-1.0, 1.0):
        for s in np.linspace(-0.5, 0.5, 5):
            p = centre + side * (rect.width / 2) * d + s * rect.height * n
            c, r = int(round(p[0])), int(round(p[1]))
            if not (0 <= r < h and 0 <= c < w) or instances[r, c] != background:
                return False
    return True


# --- referring expressions -----------------------------------------------------------------------


def describe(objects: list[SceneObject], target: SceneObject, rng: np.random.Generator) -> str:
    """A referring expression that singles out ``target`` among ``objects``.

    Uses ``ogrg_robot.language`` when it is installed; otherwise a few templates built
    on category, colour and left/right/front/back (the image top is the table's far side).
    """
    try:
        from ogrg_robot import language

        ins = language.generate(objects, rng, targets=[target.instance_id])
        if ins is not None:
            return str(ins.text)
    except (ImportError, AttributeError):
        pass
    info = {o.instance_id: catalog.get(o.name) for o in objects}
    me = info[target.instance_id]
    same_cat = [o for o in objects if info[o.instance_id].category == me.category]
    if len(same_cat) == 1:
        phrase = f"the {me.category}"
    elif sum(info[o.instance_id].colour == me.colour for o in same_cat) == 1:
        phrase = f"the {me.colour} {me.category}"
    else:
        # base +y is the image's left, +x its top ("far"); pick the extreme that is unique
        keyed = {
            "leftmost": lambda o: o.position[1],
            "rightmost": lambda o: -o.position[1],
            "farthest": lambda o: o.position[0],
            "nearest": lambda o: -o.position[0],
        }
        options = [word for word, key in keyed.items() if max(same_cat, key=key) is target]
        phrase = f"the {options[int(rng.integers(len(options)))] if options else 'leftmost'} {me.category}"
    verb = ["pick up {}", "grasp {}", "give me {}", "{}", "take {}"][int(rng.integers(5))]
    return verb.format(phrase)


# --- writing the data set ------------------------------------------------------------------------


@dataclass
class FixtureSummary:
    root: Path
    renderer: str
    grasp_labels: str
    counts: dict[str, int] = field(default_factory=dict)  # expressions per split
    scenes: int = 0


def write_fixture(
    root: str | Path,
    scenes: int = 12,
    seed: int = 0,
    *,
    version: str = "multiple",
    renderer: str = "auto",
    size: tuple[int, int] = OCID_SIZE,
    objects_per_scene: tuple[int, int] = (2, 5),
    expressions_per_scene: int = 3,
    split_fractions: tuple[float, float, float] = (0.6, 0.2, 0.2),
    grasp_labels: str = "auto",
    attempts_per_target: int = 6,
) -> FixtureSummary:
    """Write ``scenes`` simulated scenes under ``root`` in the OCID-VLG layout.

    ``grasp_labels``: "geometric" keeps every antipodal mask grasp; "executed" (sim renderer
    only) tries up to ``attempts_per_target`` of them with a simulated pick and keeps those
    that lifted the object (targets with no lifting grasp get no expression); "auto" is
    executed with the sim renderer, else geometric.
    """
    import cv2

    root = Path(root)
    if grasp_labels not in ("auto", "geometric", "executed"):
        from ogrg_robot.errors import OgrgError

        raise OgrgError(f"unknown grasp labels '{grasp_labels}'; use auto, geometric or executed")
    render, renderer_name, close = _pick_renderer(renderer, size)
    if grasp_labels == "auto":
        grasp_labels = "executed" if renderer_name == "sim" else "geometric"
    executor = None
    if grasp_labels == "executed":
        if renderer_name != "sim":
            close()
            from ogrg_robot.errors import OgrgError

            raise OgrgError("executed grasp labels need the simulated rig (renderer sim); it did not load")
        executor = SimGraspExecutor(render.rig)
    rng = np.random.default_rng(seed)
    order = rng.permutation(scenes)
    # every split gets a scene once there are three; train takes what is left
    n_val = max(1 if scenes >= 3 else 0, int(round(split_fractions[1] * scenes)))
    n_test = max(1 if scenes >= 3 else 0, int(round(split_fractions[2] * scenes)))
    n_train = max(1, scenes - n_val - n_test)
    split_of = {int(s): ("train" if r < n_train else "val" if r < n_train + n_val else "test") for r, s in enumerate(order)}
    entries: dict[str, list[dict]] = {"train": [], "val": [], "test": []}
    question_index = 0
    intrinsics: dict | None = None
    try:
        for k in range(scenes):
            scene_rng = np.random.default_rng([seed, k])
            spec = sample_scene(scene_rng, int(scene_rng.integers(objects_per_scene[0], objects_per_scene[1] + 1)),
                                background=int(scene_rng.choice(list(TRAIN_BACKGROUNDS))))
            scene = render(spec, int(scene_rng.integers(1 << 31)))
            intrinsics = scene.intrinsics.to_dict()
            seq, name = f"sim/table/top/seq{k // 4:02d}", f"result_{k:05d}.png"
            base = root / seq
            for sub in ("rgb", "depth", "seg_mask_instances_combi"):
                (base / sub).mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(base / "rgb" / name), scene.rgb[:, :, ::-1])
            depth_mm = np.nan_to_num(scene.depth * 1000.0, nan=0.0)
            cv2.imwrite(str(base / "depth" / name), np.clip(np.round(depth_mm), 0, 65535).astype(np.uint16))
            cv2.imwrite(str(base / "seg_mask_instances_combi" / name), scene.instances.astype(np.uint16))
            targets = [o for o in scene.objects if (scene.instances == o.instance_id).sum() >= 50]
            scene_rng.shuffle(targets)
            made = 0
            for target in targets:
                if made >= expressions_per_scene:
                    break
                mask = scene.instances == target.instance_id
                z = float(np.nanmedian(scene.depth[mask]))
                grasps = geometric_grasps(scene.instances, target.instance_id, scene.intrinsics.fx / z, scene_rng)
                if executor is not None:
                    if scene.frame is None:
                        from ogrg_robot.errors import OgrgError

                        raise OgrgError(f"the simulated camera did not render at {size[1]}x{size[0]}; executed grasp "
                                        "labels need that size (or use --grasp-labels geometric)")
                    grasps = [g for g in grasps[:attempts_per_target]
                              if executor.attempt(scene.spec, scene.frame, g, target.instance_id - 1)]
                if not grasps:
                    continue
                vs, us = np.nonzero(mask)
                entries[split_of[k]].append({
                    "image_filename": f"{seq},{name}",
                    "box": [int(us.min()), int(vs.min()), int(us.max() - us.min() + 1), int(vs.max() - vs.min() + 1)],
                    "grasps": [np.round(g.corners(), 2).tolist() for g in grasps],
                    "answer": int(target.instance_id),
                    "question": describe(scene.objects, target, scene_rng),
                    "target": target.name,
                    "question_index": question_index,
                    "program": None,
                })
                question_index += 1
                made += 1
    finally:
        close()
    refer = root / "refer" / version
    refer.mkdir(parents=True, exist_ok=True)
    for split, items in entries.items():
        (refer / f"{split}_expressions.json").write_text(json.dumps({"data": items}))
    summary = FixtureSummary(root, renderer_name, grasp_labels, {s: len(v) for s, v in entries.items()}, scenes)
    labels_text = ("geometric (antipodal mask chords), not executed" if executor is None else
                   f"executed: antipodal mask grasps kept when a simulated pick lifted the object "
                   f"({executor.successes} of {executor.attempts} attempts lifted)")
    (root / "fixture.json").write_text(json.dumps({
        "what": "SIMULATED scenes in the OCID-VLG layout; not OCID-VLG data",
        "generator": "ogrg_robot.sim.ocid_fixture.write_fixture",
        "renderer": renderer_name,
        "grasp_labels": labels_text,
        "seed": seed,
        "scenes": scenes,
        "expressions": summary.counts,
        "versions": [version],
        "intrinsics": intrinsics,  # the camera of every scene (OCID-VLG itself ships none)
    }, indent=2))
    return summary


def _pick_renderer(renderer: str, size: tuple[int, int]):
    from ogrg_robot.errors import OgrgError

    if renderer not in ("auto", "sim", "procedural"):
        raise OgrgError(f"unknown fixture renderer '{renderer}'; use auto, sim or procedural")
    if renderer in ("auto", "sim"):
        try:
            sim = render_sim_factory(size)
            return sim, "sim", sim.close
        except (OgrgError, ImportError):
            if renderer == "sim":
                raise
    return (lambda spec, seed: render_procedural(spec, size, seed)), "procedural", (lambda: None)
