"""RGA training: the OGRG grounding model and the MGN on collected simulated scenes.

Data: folders of ``scene_NNNNNN.npz`` from `ogrg collect`. Grounding samples are
(frame, instruction, target mask); MGN samples are (frame, target mask, pixel, rotation,
success label) from the executed grasp attempts. The MGN is conditioned on the ground-truth
mask in training and on the grounder's mask at test time, as in the paper's pipeline.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch.utils.data import Dataset

from ogrg_robot.errors import OgrgError
from ogrg_robot.model.config import OGRGConfig, with_mask_threshold
from ogrg_robot.model.preprocess import Letterbox, letterbox_array, prepare_frame, tokenize
from ogrg_robot.train.mix import Mix

if TYPE_CHECKING:
    from ogrg_robot.train.engine import TrainConfig, TrainResult

ScenesDirs = Path | list[Path]  # one collected folder, or several


def scene_files(scene_dirs: ScenesDirs) -> list[Path]:
    """The scene files of one collected folder, or of several in the order given."""
    files = []
    for scene_dir in scene_dirs if isinstance(scene_dirs, (list, tuple)) else [scene_dirs]:
        found = sorted(Path(scene_dir).glob("scene_*.npz"))
        if not found:
            raise OgrgError(f"no collected scenes in {scene_dir}: run `ogrg collect --out {scene_dir}` first")
        files += found
    return files


@dataclass
class _Frame:
    image: torch.Tensor
    depth: torch.Tensor
    segmentation: np.ndarray  # letterboxed instance ids
    box: Letterbox
    # An exported trial's masks (``ogrg trials export``: the grounded one, then any correction), letterboxed, by
    # the id its instructions and grasps name: they may overlap, which one id map cannot hold.
    masks: dict[int, np.ndarray] | None = None

    def target(self, instance: int) -> np.ndarray:
        """The boolean mask of ``instance``."""
        if self.masks is not None:
            return self.masks[instance]
        return self.segmentation == instance


def _check_not_shifted(path: Path, data) -> None:
    if "domain" in data and str(data["domain"]) == "shifted":
        raise OgrgError(f"{path} was collected in the shifted domain, which is for evaluation only: "
                        "train on --domain clean or training scenes")


class _SceneCache:
    """Letterboxed inputs per scene, computed once: the data set is small enough to hold in memory."""

    def __init__(self, files: list[Path], size: int) -> None:
        self.frames: list[_Frame] = []
        self.records: list[dict] = []
        for path in files:
            with np.load(path) as data:
                _check_not_shifted(path, data)
                x = prepare_frame(data["rgb"], data["depth"], size)
                seg = letterbox_array(data["segmentation"].astype(np.int32), x.box, nearest=True, fill=-1)
                masks = None
                if "masks" in data:
                    masks = {i: letterbox_array(m.astype(np.int32), x.box, nearest=True, fill=0) > 0
                             for i, m in enumerate(np.asarray(data["masks"]), 1)}
                self.frames.append(_Frame(x.image, x.depth, seg, x.box, masks))
                self.records.append({"instructions": json.loads(str(data["instructions"])),
                                     "grasps": np.asarray(data["grasps"]).reshape(-1, 5)})


class GroundingDataset(Dataset):
    """One item per (scene, instruction): image, depth, tokens and the target mask.

    ``flip_augment``: each item is drawn in one of the four flipped views at random (the image,
    depth and masks flipped, the instruction's sides swapped to match, as the test-time views do),
    so that every scene also teaches its mirrored and upside-down twins.
    """

    def __init__(self, scene_dir: ScenesDirs, config: OGRGConfig, tokenizer, flip_augment: bool = False) -> None:
        from ogrg_robot.model.inference_config import VIEWS
        from ogrg_robot.model.views import flipped_instruction

        self.cache = _SceneCache(scene_files(scene_dir), config.image_size)
        self.items = [(s, ins) for s, rec in enumerate(self.cache.records) for ins in rec["instructions"]]
        if not self.items:
            raise OgrgError(f"the scenes in {scene_dir} hold no instructions")
        self.views = VIEWS["flips"] if flip_augment else VIEWS["none"]
        tokens = [tokenize(tokenizer, [flipped_instruction(ins["text"], view) for _, ins in self.items],
                           config.max_tokens) for view in self.views]
        self.input_ids = torch.stack([ids for ids, _ in tokens])  # (views, items, L)
        self.attention_mask = torch.stack([attn for _, attn in tokens])

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        return self.item(i, int(torch.randint(len(self.views), ())) if len(self.views) > 1 else 0)

    def item(self, i: int, v: int = 0) -> dict[str, torch.Tensor]:
        """Item ``i`` in view ``v`` (an index into ``self.views``)."""
        s, ins = self.items[i]
        frame = self.cache.frames[s]
        mask = torch.from_numpy(frame.target(ins["target"]).astype(np.float32))[None]
        # The reference object of a Rel instruction, for the auxiliary loss (all zeros, and not counted, otherwise).
        ref = ins.get("reference")
        reference = (torch.zeros_like(mask) if ref is None
                     else torch.from_numpy(frame.target(ref).astype(np.float32))[None])
        # The letterbox is centred, so flipping the model input is flipping the frame.
        dims = [d for axis, d in (("v", -2), ("h", -1)) if axis in self.views[v]]
        image, depth = frame.image, frame.depth
        if dims:
            image, depth, mask, reference = (t.flip(dims) for t in (image, depth, mask, reference))
        return {"image": image, "depth": depth, "input_ids": self.input_ids[v, i],
                "attention_mask": self.attention_mask[v, i], "mask": mask, "reference": reference,
                "has_reference": torch.tensor(ref is not None)}


class GraspDataset(Dataset):
    """One item per executed grasp attempt: MGN inputs, the labelled pixel and rotation, and the label."""

    def __init__(self, scene_dir: ScenesDirs, config: OGRGConfig) -> None:
        size = config.mgn.image_size
        self.cache = _SceneCache(scene_files(scene_dir), size)
        self.items = []
        for s, rec in enumerate(self.cache.records):
            box = self.cache.frames[s].box
            for u, v, k, label, target in rec["grasps"]:
                ui, vi = box.to_input(float(u), float(v))
                ui, vi = int(np.clip(round(ui), 0, size - 1)), int(np.clip(round(vi), 0, size - 1))
                self.items.append((s, ui, vi, int(k), float(label), int(target)))
        if not self.items:
            raise OgrgError(f"the scenes in {scene_dir} hold no grasp attempts: collect with --grasps-per-scene > 0")

    def positives(self) -> float:
        return float(np.mean([it[4] for it in self.items]))

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        s, u, v, k, label, target = self.items[i]
        frame = self.cache.frames[s]
        mask = torch.from_numpy(frame.target(target).astype(np.float32))[None]
        return {"image": frame.image, "depth": frame.depth, "mask": mask, "u": torch.tensor(u),
                "v": torch.tensor(v), "rotation": torch.tensor(k), "label": torch.tensor(label)}


class WindowGraspDataset(Dataset):
    """GraspDataset for an MGN that sees a window around the mask (``MGNConfig.crop_m`` > 0, model/crop.py).

    Each attempt gets its own window, centred on its target's mask moved by up to JITTER of the side (seeded by
    the attempt's index), so that the object is not always in the middle; attempts outside it are left out.
    """

    JITTER = 0.1

    def __init__(self, scene_dir: ScenesDirs, config: OGRGConfig, seed: int = 0) -> None:
        from ogrg_robot.model.crop import CropBox, crop_inputs

        size, side_m = config.mgn.image_size, config.mgn.crop_m
        self.items: list[dict[str, torch.Tensor]] = []
        for path in scene_files(scene_dir):
            with np.load(path) as data:
                _check_not_shifted(path, data)
                rgb, depth = data["rgb"], np.asarray(data["depth"], dtype=np.float32)
                fx = float(np.asarray(data["K"])[0, 0])
                seg = np.asarray(data["segmentation"])
                masks = np.asarray(data["masks"]) > 0 if "masks" in data else None
                for u, v, k, label, target in np.asarray(data["grasps"]).reshape(-1, 5):
                    mask = masks[int(target) - 1] if masks is not None else seg == int(target)
                    rng = np.random.default_rng((seed, len(self.items)))
                    box = CropBox.around(mask, depth, fx, size, side_m,
                                         jitter=tuple(rng.uniform(-self.JITTER, self.JITTER, 2)))
                    ui, vi = (round(c) for c in box.to_input(float(u), float(v)))
                    if not (0 <= ui < size and 0 <= vi < size):
                        continue
                    image, d, m = (torch.from_numpy(t) for t in crop_inputs(rgb, depth, mask, box))
                    self.items.append({"image": image, "depth": d, "mask": m, "u": torch.tensor(ui),
                                       "v": torch.tensor(vi), "rotation": torch.tensor(int(k)),
                                       "label": torch.tensor(float(label))})
        if not self.items:
            raise OgrgError(f"the scenes in {scene_dir} hold no grasp attempts: collect with --grasps-per-scene > 0")

    def positives(self) -> float:
        return float(np.mean([float(it["label"]) for it in self.items]))

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        return self.items[i]


def grasp_dataset(scene_dir: ScenesDirs, config: OGRGConfig, seed: int = 0) -> Dataset:
    """The MGN's training items as its config sees frames: the whole frame, or a window around each mask."""
    if config.mgn.crop_m > 0:
        return WindowGraspDataset(scene_dir, config, seed)
    return GraspDataset(scene_dir, config)


def grounding_loss(use_depth: bool, reference_weight: float = 0.0):
    """RGA's loss on the target mask, plus ``reference_weight`` x the same loss on Rel instructions' reference."""
    from ogrg_robot.model.losses import rga_loss

    def loss_fn(model, batch):
        out = model(batch["image"], batch["depth"] if use_depth else None, batch["input_ids"],
                    batch["attention_mask"])
        loss = rga_loss(out, batch["mask"])[0]
        rel = batch["has_reference"]
        if reference_weight > 0 and bool(rel.any()):
            loss = loss + reference_weight * rga_loss({"mask": out["reference"][rel]}, batch["reference"][rel])[0]
        return loss

    return loss_fn


def mgn_loss_fn(model, batch):
    from ogrg_robot.model.losses import mgn_loss

    # Only the labelled rotation is computed: its logits are channel 0 of a one-rotation output.
    logits = model(batch["image"], batch["depth"], batch["mask"], rotation=batch["rotation"])
    return mgn_loss(logits, batch["u"], batch["v"], torch.zeros_like(batch["rotation"]), batch["label"])


def _config(preset: str, image_size: int | None, reference_head: bool = False) -> OGRGConfig:
    from ogrg_robot.model.config import resolve_config

    config = resolve_config(preset, "rga")
    if image_size:
        config = dataclasses.replace(config, image_size=image_size)
    return dataclasses.replace(config, reference_head=True) if reference_head else config


def train_grounding(scene_dir: ScenesDirs, preset: str, cfg: TrainConfig, export: Path | None = None,
                    image_size: int | None = None, freeze_text: bool = False, init: Path | None = None,
                    reference_weight: float = 0.0, flip_augment: bool = False, mix: Mix | None = None) -> TrainResult:
    """Train OGRG-RGA on collected scenes; ``export`` writes the final model as a checkpoint file.

    ``init``: start from the tensors of this checkpoint that fit (the rest as a fresh model has them).
    ``reference_weight`` > 0 adds the auxiliary loss on Rel instructions' reference object (and its output).
    ``mix``: simulated scenes drawn in at a ratio, beside ``scene_dir`` (e.g. exported trials), so as not to forget.
    """
    from ogrg_robot.model.backbones import load_tokenizer
    from ogrg_robot.model.checkpoint import load_fitting, save_checkpoint
    from ogrg_robot.model.ogrg import OGRG
    from ogrg_robot.train.engine import dist_info, train

    config = _config(preset, image_size, reference_head=reference_weight > 0)
    model = OGRG(config, load_pretrained=not cfg.resume)
    if init is not None and not cfg.resume:
        load_fitting(model, init)
    if freeze_text:
        # The pretrained BERT stays as shipped (its features still pass through the aligners'
        # gated updates); a checkpoint then needs no copy of it, which keeps `tiny` under 30 MB.
        model.text.requires_grad_(False)
    tokenizer = load_tokenizer(config.text)
    dataset: Dataset = GroundingDataset(scene_dir, config, tokenizer, flip_augment=flip_augment)
    if mix is not None:
        dataset = mix.around(dataset, GroundingDataset(mix.dirs, config, tokenizer, flip_augment=flip_augment),
                             cfg.seed)
    result = train(model, grounding_loss(config.use_depth, reference_weight), dataset, cfg,
                   model_config=config.to_dict())
    if export is not None and dist_info().is_main:
        save_checkpoint(export, config, ogrg=model.eval())
    return result


def train_mgn(scene_dir: ScenesDirs, preset: str, cfg: TrainConfig, export: Path | None = None,
              init: Path | None = None, mix: Mix | None = None, crop_m: float | None = None) -> TrainResult:
    """Train the MGN on the executed grasp attempts of collected scenes; ``init``: start from this checkpoint's
    MGN (to fine-tune it on other data), and from its window (``crop_m``, model/crop.py) unless one is given."""
    from ogrg_robot.model.checkpoint import load_mgn, save_checkpoint
    from ogrg_robot.model.mgn import MGN
    from ogrg_robot.train.engine import dist_info, train

    config = _config(preset, None)
    start = None
    if init is not None:
        start, start_config = load_mgn(init)
        differ = [d for d in config.differences(start_config) if d.startswith("mgn.") and "crop_m" not in d]
        if differ:
            raise OgrgError(f"checkpoint {init} has an MGN unlike '{config.name}': differs in "
                            f"{'; '.join(differ[:3])}; use the matching preset or checkpoint")
        config = dataclasses.replace(config, mgn=dataclasses.replace(config.mgn, crop_m=start_config.mgn.crop_m))
    if crop_m is not None:
        config = dataclasses.replace(config, mgn=dataclasses.replace(config.mgn, crop_m=crop_m))
    model = MGN(config.mgn, load_pretrained=not cfg.resume)
    if start is not None and not cfg.resume:
        model.load_state_dict(start.state_dict())
    dataset: Dataset = grasp_dataset(scene_dir, config, cfg.seed)
    if mix is not None:
        dataset = mix.around(dataset, grasp_dataset(mix.dirs, config, cfg.seed), cfg.seed)
    result = train(model, mgn_loss_fn, dataset, cfg, model_config=config.to_dict())
    if export is not None and dist_info().is_main:
        save_checkpoint(export, config, mgn=model.eval())
    return result


def export_run(run_dir: Path, out: Path, mask_threshold: float | None = None) -> tuple[str, int]:
    """The latest checkpoint of an `ogrg train --task rga|mgn` run as a file `ogrg trial` loads.

    Lets a long run be evaluated while it trains (its `--export` is written only at the end).
    ``mask_threshold``: the grounding model's mask threshold to store (one chosen on validation scenes).
    Returns the part ("ogrg" or "mgn") and the step the checkpoint was taken at.
    """
    from safetensors import safe_open

    from ogrg_robot.model.checkpoint import save_checkpoint
    from ogrg_robot.model.mgn import MGN
    from ogrg_robot.model.ogrg import OGRG
    from ogrg_robot.train.engine import STATE_JSON, WEIGHTS_FILE, checkpoint_dir, load_weights

    folder = checkpoint_dir(run_dir)
    if not (folder / STATE_JSON).is_file():
        raise OgrgError(f"no training checkpoint in {run_dir}: pass the --out folder of an `ogrg train` run "
                        "that has written one (every --checkpoint-every steps, 200 by default)")
    state = json.loads((folder / STATE_JSON).read_text())
    if not state.get("model_config"):
        raise OgrgError(f"the checkpoint in {run_dir} does not record its model's config; it cannot be exported")
    config = OGRGConfig.from_dict(state["model_config"])
    if mask_threshold is not None:
        config = with_mask_threshold(config, mask_threshold)
    with safe_open(str(folder / WEIGHTS_FILE), framework="pt") as f:
        is_mgn = all(key.startswith(("trunk.", "grasp_net.")) for key in f.keys())
    if is_mgn:
        mgn = MGN(config.mgn, load_pretrained=False)
        load_weights(mgn, folder / WEIGHTS_FILE)
        save_checkpoint(out, config, mgn=mgn.eval())
        return "mgn", int(state["step"])
    ogrg = OGRG(config, load_pretrained=True)
    pretrained_text = {k: v.clone() for k, v in ogrg.text.state_dict().items()}
    load_weights(ogrg, folder / WEIGHTS_FILE)
    if all(torch.equal(v, pretrained_text[k]) for k, v in ogrg.text.state_dict().items()):
        ogrg.text.requires_grad_(False)  # trained with --freeze-text: the file need not copy it
    save_checkpoint(out, config, ogrg=ogrg.eval())
    return "ogrg", int(state["step"])
