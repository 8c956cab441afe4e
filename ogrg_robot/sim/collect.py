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

import numpy as np

from ogrg_robot.errors import OgrgError
from ogrg_robot.perception import SceneObject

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
    backgrounds: str = "train"  # "train" or "heldout"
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


_collector: "SceneCollector | None" = None


def _init_worker(cfg: CollectConfig) -> None:
    global _collector
    _collector = SceneCollector(cfg)


def _write_in_worker(index: int) -> str:
    return str(_collector.write(index))


class SceneCollector:
    """Owns one simulated rig and turns scene indices into npz files."""

    def __init__(self, cfg: CollectConfig) -> None:
        from ogrg_robot.motion.kinematics import ArmKinematics
        from ogrg_robot.motion.limits import limits_for
        from ogrg_robot.rig import open_rig, sim_config

        self.cfg = cfg
        self.rig = open_rig(sim_config())
        self.world = self.rig.world
        self.kinematics = ArmKinematics()
        self.limits = limits_for("panda")

    def write(self, index: int) -> Path:
        data = self.collect_scene(index)
        path = scene_path(self.cfg.out_dir, index)
        tmp = path.with_suffix(".tmp.npz")
        np.savez_compressed(tmp, **data)
        os.replace(tmp, path)  # a killed worker never leaves a half-written scene
        return path

    def collect_scene(self, index: int) -> dict[str, np.ndarray]:
        from ogrg_robot import language
        from ogrg_robot.sim import scenes

        rng = np.random.default_rng([self.cfg.seed, index])
        spec = self._scene(rng)
        frame, objects = self._load(spec)
        counts = Counter(o.name for o in objects)
        repeated = [o.instance_id for o in objects if counts[o.name] > 1]
        instructions = []
        for kind in KINDS:
            for _ in range(self.cfg.instructions_per_kind):
                ins = None
                share = self.cfg.repeated_target_share  # 0 draws nothing: data sets collected before stay the same
                if kind in ("abs", "rel") and repeated and share > 0 and rng.random() < share:
                    ins = language.generate(objects, rng, kind=kind, targets=repeated)
                if ins is None:
                    ins = language.generate(objects, rng, kind=kind)
                if ins is not None:
                    instructions.append({"text": ins.text, "kind": ins.kind, "target": ins.target,
                                         "reference": ins.reference})
        grasps = self._grasp_attempts(spec, frame, objects, rng)
        # Simulator body ids depend on what was loaded before: store ids 1..n in scene order instead,
        # so that a scene file is the same whichever worker wrote it and after what.
        canonical = {o.instance_id: i + 1 for i, o in enumerate(objects)}
        segmentation = np.full(frame.segmentation.shape, -1, np.int32)
        for body, new_id in canonical.items():
            segmentation[frame.segmentation == body] = new_id
        for ins in instructions:
            ins["target"] = canonical[ins["target"]]
            ins["reference"] = canonical.get(ins["reference"])
        for g in grasps:
            g[4] = canonical[int(g[4])]
        objects = [SceneObject(canonical[o.instance_id], o.name, o.position) for o in objects]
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
        }

    def _scene(self, rng: np.random.Generator):
        from ogrg_robot.sim import catalog, scenes

        if self.cfg.protocol_share > 0 and rng.random() < self.cfg.protocol_share:
            name = catalog.CATALOG[int(rng.integers(len(catalog.CATALOG)))].name
            background = self._background(rng)
            try:
                return scenes.grasp_eval_scene(rng, name, int(rng.choice([4, 7])), background)
            except OgrgError:
                pass  # three of this object and the distractors do not fit: a random scene instead
        return scenes.random_scene(
            rng,
            n_objects=int(rng.integers(self.cfg.min_objects, self.cfg.max_objects + 1)),
            duplicates=bool(rng.random() < 0.5),
            background=self._background(rng),
        )

    def _background(self, rng: np.random.Generator) -> int:
        from ogrg_robot.sim.textures import HELDOUT_BACKGROUNDS, TRAIN_BACKGROUNDS

        pool = TRAIN_BACKGROUNDS if self.cfg.backgrounds == "train" else HELDOUT_BACKGROUNDS
        return int(rng.choice(list(pool)))

    def _load(self, spec):
        from ogrg_robot.rig import PANDA_HOME_Q

        self.rig.gripper.open()
        self.world.start_case(spec, np.asarray(PANDA_HOME_Q))  # the arm out of the way while the objects settle
        return self.rig.camera.capture(), self.rig.truth.objects()

    def _grasp_attempts(self, spec, frame, objects, rng) -> list[list[float]]:
        """Try grasps at sampled pixels and rotations; label each by whether its target was lifted."""
        visible = [o for o in objects if (frame.segmentation == o.instance_id).sum() > 20]
        attempts = []
        for _ in range(self.cfg.grasps_per_scene if visible else 0):
            target = visible[int(rng.integers(len(visible)))]
            u, v, k = self._sample_action(frame, target.instance_id, rng)
            label = self._attempt(frame, u, v, k, target.instance_id)
            attempts.append([u, v, k, float(label), target.instance_id])
            self._load(spec)  # the attempt moved things: rebuild the identical scene
        return attempts

    def _sample_action(self, frame, instance_id: int, rng) -> tuple[int, int, int]:
        """Half of the attempts near the geometric grasp (to see successes), half anywhere on the object."""
        from ogrg_robot.grasp.geometric import GeometricGraspPredictor
        from ogrg_robot.perception import Grounding

        mask = frame.segmentation == instance_id
        vs, us = np.nonzero(mask)
        if rng.random() < 0.5:
            g = GeometricGraspPredictor().predict(frame, Grounding(mask=mask))
            if g is not None:
                k = int(np.round(g.angle / np.deg2rad(30))) % N_ROTATIONS
                u = int(np.clip(g.u + rng.normal(0, 2), 0, mask.shape[1] - 1))
                v = int(np.clip(g.v + rng.normal(0, 2), 0, mask.shape[0] - 1))
                return u, v, int((k + rng.choice([0, 0, 0, 1, -1])) % N_ROTATIONS)
        i = int(rng.integers(len(us)))
        return int(us[i]), int(vs[i]), int(rng.integers(N_ROTATIONS))

    def _attempt(self, frame, u: int, v: int, k: int, instance_id: int) -> bool:
        from ogrg_robot.grasp.pose import grasp_pose_in_base
        from ogrg_robot.motion.pick import GripperCommand, Move, PlanFailure, Verify, plan_pick
        from ogrg_robot.perception import PixelGrasp
        from ogrg_robot.rig import PANDA_HOME_Q

        depth = float(frame.depth[v, u])
        if not np.isfinite(depth):
            return False
        grasp = PixelGrasp(u=u, v=v, angle=k * np.deg2rad(30), width=self.cfg.grasp_width, depth=depth)
        T = grasp_pose_in_base(grasp, frame.intrinsics, frame.T_base_camera)
        plan = plan_pick(T, np.asarray(PANDA_HOME_Q), self.kinematics, self.limits, self.rig.config.workspace,
                         1.0, np.asarray(PANDA_HOME_Q))
        if isinstance(plan, PlanFailure):
            return False
        for step in plan.steps:
            if isinstance(step, Move) and step.label == "approach":
                self.world.reset_robot(step.trajectory.q[-1])  # skip the long approach: teleport above the grasp
            elif isinstance(step, Move):
                try:
                    self.rig.arm.follow(step.trajectory)
                except Exception:  # noqa: BLE001 - a collision during an attempt is a failed grasp
                    return False
            elif isinstance(step, GripperCommand):
                if step.action == "close":
                    self.rig.gripper.close()
                else:
                    self.rig.gripper.open()
            elif isinstance(step, Verify):
                return instance_id in self.rig.truth.lifted()
        return False
