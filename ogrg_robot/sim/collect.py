"""`ogrg collect`: visual-language-grasp triplets from the simulated rig, as the paper's RGA set.

One scene = one ``scene_NNNNNN.npz`` file: the RGB-D frame, instance masks, instructions with
their target, and executed grasp attempts labelled at a single pixel and rotation. A scene
is a pure function of (seed, index), so collection is deterministic, resumable (existing
files are skipped) and shardable (``--shard i/n`` takes indices with ``index % n == i``).
"""

from __future__ import annotations

import json
import os
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ogrg_robot.errors import DriverError, OgrgError
from ogrg_robot.hardware import RGBDFrame
from ogrg_robot.perception import SceneObject
from ogrg_robot.sim.spec import Clutter, SceneSpec

if TYPE_CHECKING:
    from ogrg_robot.sim.randomize import Factors, ObjectLooks

N_ROTATIONS = 6  # the paper's MGN: 6 orientations, 30 degrees apart
KINDS = ("abs", "rel", "attr_cls", "attr_base")


@dataclass(frozen=True)
class CollectConfig:
    out_dir: Path
    scenes: int = 1000
    seed: int = 0
    min_objects: int = 1
    max_objects: int = 7
    instructions_per_kind: int = 1
    grasps_per_scene: int = 4
    backgrounds: str = "train"  # a pool of ogrg_robot.sim.textures.BACKGROUND_POOLS: train, heldout, heldout-families
    workers: int = 1
    shard: tuple[int, int] = (0, 1)
    grasp_width: float = 0.08  # the fixed opening l* of RGA
    # Share of scenes laid out as the paper's grasp protocol (three identical instances among
    # distractors, dropped): a spatial instruction is then the only way to tell the target apart.
    protocol_share: float = 0.0
    # Share of spatial (abs/rel) instructions that name one of a repeated object's instances
    # where the scene has one: with a free choice most would name a unique object, and the
    # model could then get away with reading only the noun.
    repeated_target_share: float = 0.8
    # "clean": the look-down training camera. A set of sim.randomize.RANGES ("training"): each scene's camera
    # pose, lens, light and noise drawn from it (seeded by the scene), the frame stored as the canonical view
    # re-draws it, which is what the models see at inference.
    domain: str = "clean"
    # The objects' look (sim.randomize's object factors), drawn per scene from the domain's ranges (the training
    # ones for a clean camera): "none" (the catalog primitives, as before), "all", or names from
    # sim.randomize.OBJECT_FACTORS, comma-separated ("meshes,scale").
    objects: str = "none"
    # Paraphrased instructions (language.paraphrase: as people say them); False: the generator's own templates.
    paraphrases: bool = False


def object_factors(text: str) -> tuple[str, ...]:
    """The object factors that ``--objects text`` turns on."""
    from ogrg_robot.sim.randomize import OBJECT_FACTORS

    text = text.strip()
    if text == "none":
        return ()
    if text == "all":
        return OBJECT_FACTORS
    chosen = tuple(n.strip().replace("-", "_") for n in text.split(",") if n.strip())
    unknown = [n for n in chosen if n not in OBJECT_FACTORS]
    if unknown or not chosen:
        raise OgrgError(f"--objects '{text}': name factors from {', '.join(OBJECT_FACTORS)} (comma-separated), "
                        "or all, or none")
    return chosen


def parse_shard(text: str) -> tuple[int, int]:
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise OgrgError(f"--shard takes i/n, e.g. 0/4, got '{text}'") from None
    if not 0 <= i < n:
        raise OgrgError(f"--shard {text}: i must be in 0..n-1")
    return i, n


def scene_path(out_dir: Path, index: int) -> Path:
    return Path(out_dir) / f"scene_{index:06d}.npz"


def pending_indices(cfg: CollectConfig) -> list[int]:
    i, n = cfg.shard
    return [k for k in range(cfg.scenes) if k % n == i and not scene_path(cfg.out_dir, k).exists()]


def collect(cfg: CollectConfig, progress: bool = True) -> int:
    """Collect every pending scene of this shard; returns how many were written."""
    Path(cfg.out_dir).mkdir(parents=True, exist_ok=True)
    todo = pending_indices(cfg)
    if not todo:
        return 0
    from tqdm import tqdm

    bar = tqdm(total=len(todo), desc="collect", unit="scene", disable=not progress)
    if cfg.workers <= 1:
        collector = SceneCollector(cfg)
        for index in todo:
            collector.write(index)
            bar.update()
    else:
        import multiprocessing as mp

        # spawn: each worker builds its own simulator; pybullet clients do not survive a fork.
        with mp.get_context("spawn").Pool(cfg.workers, initializer=_init_worker, initargs=(cfg,)) as pool:
            for _ in pool.imap_unordered(_write_in_worker, todo):
                bar.update()
    bar.close()
    return len(todo)


_collector: SceneCollector | None = None


def _init_worker(cfg: CollectConfig) -> None:
    global _collector
    _collector = SceneCollector(cfg)


def _write_in_worker(index: int) -> str:
    assert _collector is not None, "the pool's initializer builds the collector"
    return str(_collector.write(index))


def sample_spec(cfg: CollectConfig, rng: np.random.Generator) -> SceneSpec:
    """The scene of one collected index: a grasp-protocol scene (``cfg.protocol_share`` of them) or a random one.

    Backgrounds come from ``cfg.backgrounds``' pool in ogrg_robot.sim.textures (BACKGROUND_POOLS).
    """
    from ogrg_robot.sim import catalog, scenes

    if cfg.protocol_share > 0 and rng.random() < cfg.protocol_share:
        name = catalog.CATALOG[int(rng.integers(len(catalog.CATALOG)))].name
        background = _background(cfg, rng)
        try:
            return scenes.grasp_eval_scene(rng, name, int(rng.choice([4, 7])), background)
        except OgrgError:
            pass  # three of this object and the distractors do not fit: a random scene instead
    return scenes.random_scene(
        rng,
        n_objects=int(rng.integers(cfg.min_objects, cfg.max_objects + 1)),
        duplicates=bool(rng.random() < 0.5),
        background=_background(cfg, rng),
    )


def _background(cfg: CollectConfig, rng: np.random.Generator) -> int:
    from ogrg_robot.sim.textures import HELDOUT_FAMILY_START, background_pool

    background = int(rng.choice(list(background_pool(cfg.backgrounds))))
    # Training scenes never wear a held-out family's table: those are what "unseen" means in the paper protocol.
    assert cfg.backgrounds != "train" or background < HELDOUT_FAMILY_START, background
    return background


def _segmentation(frame: RGBDFrame) -> np.ndarray:
    """The frame's instance ids (body ids, -1 elsewhere), which the simulated camera always writes."""
    assert frame.segmentation is not None
    return frame.segmentation


class SceneCollector:
    """Owns one simulated rig and turns scene indices into npz files."""

    def __init__(self, cfg: CollectConfig) -> None:
        from ogrg_robot.motion.kinematics import ArmKinematics
        from ogrg_robot.motion.limits import limits_for
        from ogrg_robot.rig import sim_config
        from ogrg_robot.sim.rig import open_sim_rig

        self.cfg = cfg
        self.rig = open_sim_rig(sim_config())
        self.world = self.rig.world
        self.kinematics = ArmKinematics()
        self.limits = limits_for("panda")
        from ogrg_robot.canonical import CanonicalView

        self.view = CanonicalView.look_down()
        self._clutter: tuple[Clutter, ...] = ()  # the scene's, in a randomized domain
        self._object_factors = object_factors(cfg.objects)

    def _factors(self) -> Factors:
        from ogrg_robot.sim.randomize import Factors

        return Factors(**{name: True for name in self._object_factors})

    def write(self, index: int) -> Path:
        data = self.collect_scene(index)
        path = scene_path(self.cfg.out_dir, index)
        tmp = path.with_suffix(".tmp.npz")
        np.savez_compressed(tmp, **data)
        os.replace(tmp, path)  # a killed worker never leaves a half-written scene
        return path

    def collect_scene(self, index: int) -> dict[str, Any]:
        """The arrays of scene ``index``'s npz file."""
        from ogrg_robot import language

        rng = np.random.default_rng([self.cfg.seed, index])
        spec = sample_spec(self.cfg, rng)
        if self.cfg.domain != "clean":
            spec = self._randomize_camera(index).restyle(spec)
        elif self._object_factors:
            from ogrg_robot.sim.randomize import TRAINING, sample_looks

            spec = sample_looks((self.cfg.seed, index), TRAINING, self._factors()).restyle(spec)
        frame, objects = self._load(spec)
        counts = Counter(o.name for o in objects)
        repeated = [o.instance_id for o in objects if counts[o.name] > 1]
        instructions: list[dict[str, Any]] = []
        for kind in KINDS:
            for _ in range(self.cfg.instructions_per_kind):
                ins = None
                share = self.cfg.repeated_target_share  # 0 draws no random number here
                if kind in ("abs", "rel") and repeated and share > 0 and rng.random() < share:
                    ins = language.generate(objects, rng, kind=kind, targets=repeated, paraphrase=self.cfg.paraphrases)
                if ins is None:
                    ins = language.generate(objects, rng, kind=kind, paraphrase=self.cfg.paraphrases)
                if ins is not None:
                    instructions.append({"text": ins.text, "kind": ins.kind, "target": ins.target,
                                         "reference": ins.reference})
        grasps = self._grasp_attempts(spec, frame, objects, rng)
        # Simulator body ids depend on what was loaded before: store ids 1..n in scene order instead,
        # so that a scene file is the same whichever worker wrote it and after what.
        canonical = {o.instance_id: i + 1 for i, o in enumerate(objects)}
        bodies = _segmentation(frame)
        segmentation = np.full(bodies.shape, -1, np.int32)
        for body, new_id in canonical.items():
            segmentation[bodies == body] = new_id
        for entry in instructions:
            entry["target"] = canonical[entry["target"]]
            entry["reference"] = canonical.get(entry["reference"])
        for g in grasps:
            g[4] = canonical[int(g[4])]
        objects = [SceneObject(canonical[o.instance_id], o.name, o.position) for o in objects]
        looks = {}
        if self._object_factors:  # how each object looked (only then: other files stay as they were)
            looks = {"object_factors": np.array(json.dumps(list(self._object_factors))),
                     "object_looks": np.array(json.dumps([{"scale": p.scale, "rgb": p.rgb, "texture": p.texture,
                                                           "mesh": p.mesh} for p in spec.objects]))}
        return {
            "rgb": frame.rgb,
            "depth": frame.depth.astype(np.float32),
            "segmentation": segmentation,
            "K": frame.intrinsics.K,
            "T_base_camera": frame.T_base_camera,
            "objects": np.array(json.dumps([{"instance_id": o.instance_id, "name": o.name,
                                             "position": list(o.position)} for o in objects])),
            "instructions": np.array(json.dumps(instructions)),
            "grasps": np.array(grasps, dtype=np.float32).reshape(-1, 5),  # u, v, rotation, label, target
            "background": np.int32(spec.background),
            "domain": np.array(self.cfg.domain),  # training refuses "shifted" scenes: they are for tests only
            **looks,
        }

    def _load(self, spec: SceneSpec) -> tuple[RGBDFrame, list[SceneObject]]:
        from ogrg_robot.rig import PANDA_HOME_Q

        self.rig.gripper.open()
        self.world.start_case(spec, np.asarray(PANDA_HOME_Q))  # the arm out of the way while the objects settle
        if self._clutter:
            self.world.add_clutter(self._clutter)
        frame = self.rig.camera.capture()
        if self.cfg.domain != "clean":
            frame = self.view.apply(frame)
        return frame, self.world.objects()

    def _randomize_camera(self, index: int) -> ObjectLooks:
        """Put the camera in scene ``index``'s domain; returns the domain's object factors (for the scene)."""
        from ogrg_robot.sim.camera import SimCamera
        from ogrg_robot.sim.randomize import RANGES, apply_domain, sample_domain

        camera = self.rig.camera
        assert isinstance(camera, SimCamera)  # the simulated rig's
        domain = sample_domain((self.cfg.seed, index), RANGES[self.cfg.domain], self._factors(), size=(640, 480))
        apply_domain(camera, domain)
        camera.reseed((self.cfg.seed, index))  # the noise of scene ``index``, whichever worker draws it
        self._clutter = domain.clutter
        assert domain.looks is not None  # sample_domain always draws them
        return domain.looks

    def _grasp_attempts(self, spec: SceneSpec, frame: RGBDFrame, objects: list[SceneObject],
                        rng: np.random.Generator) -> list[list[float]]:
        """Try grasps at sampled pixels and rotations; label each by whether its target was lifted."""
        visible = [o for o in objects if (_segmentation(frame) == o.instance_id).sum() > 20]
        attempts = []
        for _ in range(self.cfg.grasps_per_scene if visible else 0):
            target = visible[int(rng.integers(len(visible)))]
            u, v, k = self._sample_action(frame, target.instance_id, rng)
            label = self._attempt(frame, u, v, k, target.instance_id)
            attempts.append([u, v, k, float(label), target.instance_id])
            self._load(spec)  # the attempt moved things: rebuild the identical scene
        return attempts

    def _sample_action(self, frame: RGBDFrame, instance_id: int, rng: np.random.Generator) -> tuple[int, int, int]:
        """Half of the attempts near the geometric grasp (to see successes), half anywhere on the object."""
        from ogrg_robot.grasp.geometric import GeometricGraspPredictor
        from ogrg_robot.grasp.pose import LABEL_FINGER_DEPTH_M
        from ogrg_robot.perception import Grounding

        mask = _segmentation(frame) == instance_id
        vs, us = np.nonzero(mask)
        if rng.random() < 0.5:
            g = GeometricGraspPredictor(depth_into_object=LABEL_FINGER_DEPTH_M).predict(frame, Grounding(mask=mask))
            if g is not None:
                k = int(np.round(g.angle / np.deg2rad(30))) % N_ROTATIONS
                u = int(np.clip(g.u + rng.normal(0, 2), 0, mask.shape[1] - 1))
                v = int(np.clip(g.v + rng.normal(0, 2), 0, mask.shape[0] - 1))
                return u, v, int((k + rng.choice([0, 0, 0, 1, -1])) % N_ROTATIONS)
        i = int(rng.integers(len(us)))
        return int(us[i]), int(vs[i]), int(rng.integers(N_ROTATIONS))

    def _attempt(self, frame: RGBDFrame, u: int, v: int, k: int, instance_id: int) -> bool:
        """One simulated pick at pixel (u, v), rotation k: teleported above the grasp, then descend,
        close and lift; True when ``instance_id`` came up. A blocked arm (DriverError) is a failed
        grasp; any other error is a bug and propagates."""
        from ogrg_robot.grasp.pose import LABEL_FINGER_DEPTH_M, grasp_pose_in_base
        from ogrg_robot.motion.execute import execute_plan
        from ogrg_robot.motion.pick import PlanFailure, plan_pick
        from ogrg_robot.perception import PixelGrasp
        from ogrg_robot.rig import PANDA_HOME_Q

        depth = float(frame.depth[v, u])
        if not np.isfinite(depth):
            return False
        grasp = PixelGrasp(u=u, v=v, angle=k * np.deg2rad(30), width=self.cfg.grasp_width, depth=depth)
        T = grasp_pose_in_base(grasp, frame.intrinsics, frame.T_base_camera, depth_into_object=LABEL_FINGER_DEPTH_M)
        plan = plan_pick(T, np.asarray(PANDA_HOME_Q), self.kinematics, self.limits, self.rig.config.workspace,
                         1.0, np.asarray(PANDA_HOME_Q))
        if isinstance(plan, PlanFailure):
            return False
        try:
            lifted = execute_plan(plan, self.rig.arm, self.rig.gripper, lifted=self.world.lifted,
                                  stop_at_verify=True, teleport_approach=self.world.reset_robot)
        except DriverError:  # the simulated arm was blocked (a collision): a failed grasp
            return False
        return instance_id in lifted
