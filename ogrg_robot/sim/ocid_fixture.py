"""A small data set in the OCID-VLG layout, written from *simulated* scenes.

It lets the OCID-VLG loader, RGS training and evaluation run without the real data set.
Nothing in it is OCID-VLG: scenes come from ``ogrg_robot.sim.scenes.random_scene``, rendered
by the simulated rig's camera at 640x480; the referring expressions come from
``ogrg_robot.language`` (the paper's four kinds), and the grasp rectangles from the target's
mask, optionally checked by simulated picks (below). ``fixture.json`` at the root says so.

Grasp labels: candidates come from the target's mask geometry (``geometric_grasps``: an
antipodal closing chord that fits the 8 cm opening with both fingers on free table). With
``grasp_labels="executed"`` (the default) each candidate is also tried with a simulated pick
(``SimGraspExecutor``, about half a second each, through ``ogrg_robot.motion.execute``) and
kept only when it lifted the object; "geometric" keeps them untried.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ogrg_robot.errors import DriverError, OgrgError
from ogrg_robot.grasp.rectangles import JAW_SIZE_M, GraspRect
from ogrg_robot.hardware import RGBDFrame
from ogrg_robot.perception import SceneObject
from ogrg_robot.sim import catalog
from ogrg_robot.sim.rig import SimRig
from ogrg_robot.sim.spec import SceneSpec
from ogrg_robot.sim.textures import TRAIN_BACKGROUNDS

OCID_SIZE = (480, 640)  # (H, W)
GRIPPER_OPENING_M = 0.08
FINGER_MARGIN_M = 0.008
RENDERERS = ("auto", "sim")  # the values ``write_fixture(renderer=...)`` takes: both are the simulated rig


@dataclass
class RenderedScene:
    frame: RGBDFrame  # the simulated camera's capture: rgb, depth, intrinsics, pose
    instances: np.ndarray  # (H, W) int32, 0 = background, else the object's instance id (body id + 1)
    objects: list[SceneObject]  # instance ids as in ``instances``


class SimSceneRenderer:
    """Scene specs rendered by the simulated rig's camera at ``size`` (H, W)."""

    def __init__(self, size: tuple[int, int] = OCID_SIZE) -> None:
        from ogrg_robot.rig import sim_config
        from ogrg_robot.sim.rig import open_sim_rig

        self.rig = open_sim_rig(sim_config(), camera_size=(size[1], size[0]))

    def render(self, spec: SceneSpec) -> RenderedScene:
        world = self.rig.world
        world.load_scene(spec)
        frame = self.rig.camera.capture()
        assert frame.segmentation is not None, "the simulated camera always segments"
        instances = np.where(frame.segmentation >= 0, frame.segmentation + 1, 0).astype(np.int32)
        objects = [SceneObject(o.instance_id + 1, o.name, o.position) for o in world.objects()]
        return RenderedScene(frame, instances, objects)

    def close(self) -> None:
        self.rig.close()


class SimGraspExecutor:
    """Tries a grasp rectangle on the simulated rig: plan the pick, run it, see whether the object came up.

    An attempt starts from the scene as rendered (the scene is reloaded after every attempt,
    which moves things) with the arm at home; the approach above the grasp is a teleport, the
    descend, close and lift are simulated. A blocked arm (DriverError) is a failed grasp; any
    other error propagates.
    """

    def __init__(self, rig: SimRig) -> None:
        from ogrg_robot.motion.kinematics import ArmKinematics
        from ogrg_robot.motion.limits import limits_for

        self.rig = rig
        self.world = rig.world
        self.kinematics = ArmKinematics()
        self.limits = limits_for(rig.arm.model)
        self.attempts = 0
        self.successes = 0

    def attempt(self, spec: SceneSpec, frame: RGBDFrame, rect: GraspRect, body_id: int) -> bool:
        from ogrg_robot.grasp.codec import rect_to_pixel_grasp
        from ogrg_robot.grasp.pose import LABEL_FINGER_DEPTH_M, grasp_pose_in_base
        from ogrg_robot.motion.execute import execute_plan
        from ogrg_robot.motion.pick import PlanFailure, plan_pick

        assert frame.segmentation is not None, "the simulated camera always segments"
        home = np.asarray(self.rig.config.home_q, dtype=float)
        grasp = rect_to_pixel_grasp(rect, frame.depth, frame.intrinsics.fx, mask=frame.segmentation == body_id)
        if grasp is None:
            return False
        self.attempts += 1
        try:
            T = grasp_pose_in_base(grasp, frame.intrinsics, frame.T_base_camera, depth_into_object=LABEL_FINGER_DEPTH_M)
            plan = plan_pick(T, home, self.kinematics, self.limits, self.rig.config.workspace, 1.0, home)
            if isinstance(plan, PlanFailure):
                return False
            lifted = body_id in execute_plan(plan, self.rig.arm, self.rig.gripper, lifted=self.world.lifted,
                                             stop_at_verify=True, teleport_approach=self.world.reset_robot)
        except DriverError:  # the simulated arm was blocked (a collision): a failed grasp
            return False
        finally:
            self.world.reset_robot(home)
            self.rig.gripper.open()
            self.world.load_scene(spec)
        self.successes += int(lifted)
        return lifted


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

    From ``ogrg_robot.language``; where it finds none, a few templates built on category,
    colour and left/right/front/back (the image top is the table's far side).
    """
    from ogrg_robot import language

    ins = language.generate(objects, rng, targets=[target.instance_id])
    if ins is not None:
        return str(ins.text)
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

    ``renderer`` is "auto" or "sim": both render with the simulated rig. ``grasp_labels``:
    "geometric" keeps every antipodal mask grasp; "executed" (and "auto") tries up to
    ``attempts_per_target`` of them with a simulated pick and keeps those that lifted the
    object (targets with no lifting grasp get no expression).
    """
    import cv2

    from ogrg_robot.sim import scenes as scene_sampler

    root = Path(root)
    if renderer not in RENDERERS:
        raise OgrgError(f"fixture renderer '{renderer}': the fixture renders with the simulated rig; use auto or sim")
    if grasp_labels not in ("auto", "geometric", "executed"):
        raise OgrgError(f"unknown grasp labels '{grasp_labels}'; use auto, geometric or executed")
    if grasp_labels == "auto":
        grasp_labels = "executed"
    sim = SimSceneRenderer(size)
    executor = SimGraspExecutor(sim.rig) if grasp_labels == "executed" else None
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
            n_objects = int(scene_rng.integers(objects_per_scene[0], objects_per_scene[1] + 1))
            background = int(scene_rng.choice(list(TRAIN_BACKGROUNDS)))
            spec = scene_sampler.random_scene(scene_rng, n_objects=n_objects, duplicates=bool(scene_rng.random() < 0.5),
                                              background=background)
            scene_rng.integers(1 << 31)  # a draw no renderer uses; the grasp and expression draws follow it
            scene = sim.render(spec)
            frame = scene.frame
            intrinsics = frame.intrinsics.to_dict()
            seq, name = f"sim/table/top/seq{k // 4:02d}", f"result_{k:05d}.png"
            base = root / seq
            for sub in ("rgb", "depth", "seg_mask_instances_combi"):
                (base / sub).mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(base / "rgb" / name), frame.rgb[:, :, ::-1])
            depth_mm = np.nan_to_num(frame.depth * 1000.0, nan=0.0)
            cv2.imwrite(str(base / "depth" / name), np.clip(np.round(depth_mm), 0, 65535).astype(np.uint16))
            cv2.imwrite(str(base / "seg_mask_instances_combi" / name), scene.instances.astype(np.uint16))
            targets = [o for o in scene.objects if (scene.instances == o.instance_id).sum() >= 50]
            scene_rng.shuffle(targets)
            made = 0
            for target in targets:
                if made >= expressions_per_scene:
                    break
                mask = scene.instances == target.instance_id
                z = float(np.nanmedian(frame.depth[mask]))
                grasps = geometric_grasps(scene.instances, target.instance_id, frame.intrinsics.fx / z, scene_rng)
                if executor is not None:
                    grasps = [g for g in grasps[:attempts_per_target]
                              if executor.attempt(spec, frame, g, target.instance_id - 1)]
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
        sim.close()
    refer = root / "refer" / version
    refer.mkdir(parents=True, exist_ok=True)
    for split, items in entries.items():
        (refer / f"{split}_expressions.json").write_text(json.dumps({"data": items}))
    summary = FixtureSummary(root, "sim", grasp_labels, {s: len(v) for s, v in entries.items()}, scenes)
    labels_text = ("geometric (antipodal mask chords), not executed" if executor is None else
                   f"executed: antipodal mask grasps kept when a simulated pick lifted the object "
                   f"({executor.successes} of {executor.attempts} attempts lifted)")
    (root / "fixture.json").write_text(json.dumps({
        "what": "SIMULATED scenes in the OCID-VLG layout; not OCID-VLG data",
        "generator": "ogrg_robot.sim.ocid_fixture.write_fixture",
        "renderer": "sim",
        "grasp_labels": labels_text,
        "seed": seed,
        "scenes": scenes,
        "expressions": summary.counts,
        "versions": [version],
        "intrinsics": intrinsics,  # the camera of every scene (OCID-VLG itself ships none)
    }, indent=2))
    return summary
