"""OCID-VLG (Tziafas et al., 2023) in its published layout, and the letterbox to the model's input.

Layout, under the data set's root::

    refer/<version>/{train,val,test}_expressions.json   {"data": [entry, ...]}
    <seq_path>/rgb/<image_name>                          8-bit colour, 640x480
    <seq_path>/depth/<image_name>                        uint16 millimetres, 0 = no reading
    <seq_path>/seg_mask_instances_combi/<image_name>     instance ids

Each entry has ``image_filename`` ("<seq_path>,<image_name>"), ``box`` ([x, y, w, h] of the
target), ``grasps`` (the target's grasp rectangles as corner points, (N, 4, 2)), ``answer``
(the target's id in the instance mask) and ``question`` (the referring expression); the
published files also carry ``target``, ``program`` and ``question_index``, read when present.

The letterbox into the model's S x S input (scale by min(S/H, S/W), centre, pad) is the
model's own (``ogrg_robot.model.preprocess.Letterbox``), so training, evaluation and the
robot see the same geometry; ``rect_to_input`` / ``rect_to_frame`` move rectangles through it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ogrg_robot.errors import OgrgError
from ogrg_robot.grasp.rectangles import GraspRect, rects_from_corners
from ogrg_robot.model.preprocess import Letterbox

SPLITS = ("train", "val", "test")
MASK_DIR = "seg_mask_instances_combi"


def rect_to_input(rect: GraspRect, box: Letterbox) -> GraspRect:
    """A rectangle in original-image pixels -> model-input pixels (angles are unchanged by a uniform scale)."""
    u, v = box.to_input(rect.x, rect.y)
    s = box.new_w / box.frame_w
    return GraspRect(u, v, rect.angle, rect.width * s, rect.height * s)


def rect_to_frame(rect: GraspRect, box: Letterbox) -> GraspRect:
    """A rectangle in model-input pixels -> original-image pixels."""
    u, v = box.to_frame(rect.x, rect.y)
    s = box.frame_w / box.new_w
    return GraspRect(u, v, rect.angle, rect.width * s, rect.height * s)


@dataclass
class OcidSample:
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32 metres, NaN where the sensor gave no reading
    mask: np.ndarray  # (H, W) bool, the referred instance
    grasps: list[GraspRect]  # in original pixels
    sentence: str
    box: tuple[float, float, float, float]  # x, y, w, h
    instance_id: int
    scene_id: str  # "<seq_path>,<image_name>"
    index: int
    target: str | None = None  # the object's class/instance name, where the file gives it

    @property
    def size(self) -> tuple[int, int]:
        return self.rgb.shape[0], self.rgb.shape[1]

    def letterbox(self, input_size: int) -> Letterbox:
        return Letterbox.fit(self.rgb.shape[0], self.rgb.shape[1], input_size)


def available_versions(root: str | Path) -> list[str]:
    refer = Path(root) / "refer"
    return sorted(p.name for p in refer.iterdir() if p.is_dir()) if refer.is_dir() else []


class OcidVlg:
    """One split of OCID-VLG: ``len(ds)`` entries, ``ds[i]`` an ``OcidSample`` read from disk."""

    def __init__(self, root: str | Path, split: str = "train", version: str = "multiple"):
        self.root = Path(root)
        if split not in SPLITS:
            raise OgrgError(f"unknown OCID-VLG split '{split}'; use one of {', '.join(SPLITS)}")
        refer = self.root / "refer" / version / f"{split}_expressions.json"
        if not refer.is_file():
            versions = available_versions(self.root)
            hint = f"versions found: {', '.join(versions)}" if versions else "no refer/ folder there"
            raise OgrgError(f"OCID-VLG file {refer} does not exist ({hint}); pass --data the data set root "
                            f"and --version one of its refer/ folders")
        raw = json.loads(refer.read_text())
        self.entries: list[dict] = raw["data"] if isinstance(raw, dict) else list(raw)
        self.split, self.version = split, version

    def __len__(self) -> int:
        return len(self.entries)

    def paths(self, index: int) -> dict[str, Path]:
        seq, name = self.entries[index]["image_filename"].split(",")
        base = self.root / seq
        return {"rgb": base / "rgb" / name, "depth": base / "depth" / name, "mask": base / MASK_DIR / name}

    def sentence(self, index: int) -> str:
        return str(self.entries[index]["question"])

    def __getitem__(self, index: int) -> OcidSample:
        import cv2

        if not -len(self) <= index < len(self):
            raise IndexError(index)
        index %= len(self)
        entry = self.entries[index]
        paths = self.paths(index)

        def read(kind: str, flags: int) -> np.ndarray:
            image = cv2.imread(str(paths[kind]), flags)
            if image is None:
                raise OgrgError(f"cannot read {paths[kind]} (entry {index} of {self.split}); "
                                "check the data set is complete")
            return image

        bgr = read("rgb", cv2.IMREAD_COLOR)
        depth_mm = read("depth", cv2.IMREAD_UNCHANGED)
        instances = read("mask", cv2.IMREAD_UNCHANGED)
        x, y, w, h = (float(b) for b in entry["box"])
        depth = depth_mm.astype(np.float32) / 1000.0
        depth[depth_mm == 0] = np.nan
        if instances.ndim == 3:
            instances = instances[..., 0]
        instance_id = int(entry["answer"])
        return OcidSample(
            rgb=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
            depth=depth,
            mask=np.equal(instances, instance_id),
            grasps=rects_from_corners(entry.get("grasps", [])),
            sentence=str(entry["question"]),
            box=(x, y, w, h),
            instance_id=instance_id,
            scene_id=str(entry["image_filename"]),
            index=index,
            target=entry.get("target"),
        )
