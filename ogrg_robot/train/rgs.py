"""Referring Grasp Synthesis on OCID-VLG: the training set, training and evaluation.

Samples go through the model's own preprocessing (``ogrg_robot.model.preprocess``): the
frame is letterboxed into S x S, RGB ImageNet-normalised, depth made relative. Targets are
drawn at the input size: the referred instance's mask, and Q / sin 2θ / cos 2θ / P from the
target's grasp rectangles mapped into the input (``ogrg_robot.grasp.codec``, CROG's
recipe: centre regions, Gaussian smoothing with sigma 3 px of the original image, P = opening
in input pixels / ``config.width_scale_px``). ``valid`` marks the letterbox content.

Evaluation follows CROG's protocol: the predicted maps are mapped back to the original
image, the mask is thresholded, grasps are the top peaks of Q (min distance 2 px, Q > 0.4)
with a 20 px jaw, and J@1 / J@Any (top 5) use IoU > 0.25 and the 30-degree angle test; both
our wrap-around-correct test and CROG's reference test are reported.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from scipy.special import expit  # a sigmoid that does not overflow on large logits

from ogrg_robot.errors import OgrgError
from ogrg_robot.grasp.codec import PEAK_THRESHOLD, QUALITY_SIGMA_PX, decode_peaks, encode_grasp_maps
from ogrg_robot.grasp.metrics import RgsScores
from ogrg_robot.train.ocid import OcidVlg, rect_to_input

if TYPE_CHECKING:
    from torch.utils.data import Dataset

TARGET_KEYS = ("mask", "quality", "sin2", "cos2", "width", "valid")
CHECKPOINT_NAME = "ogrg-rgs.safetensors"


@dataclass(frozen=True)
class RgsDataConfig:
    image_size: int = 416
    max_tokens: int = 20
    width_scale_px: float = 100.0  # P = opening in input pixels / this (the model's config.width_scale_px)
    quality_sigma_px: float = QUALITY_SIGMA_PX  # in original-image pixels; scaled into the input
    centre_fraction: float = 0.5
    with_ground_truth: bool = False  # also return the original-size mask and rectangles (evaluation)

    @classmethod
    def for_model(cls, config, **changes) -> RgsDataConfig:
        return cls(image_size=config.image_size, max_tokens=config.max_tokens,
                   width_scale_px=config.width_scale_px, **changes)


class RgsDataset:
    """OCID-VLG samples as model inputs + RGS targets (a torch map-style dataset)."""

    def __init__(self, ocid: OcidVlg, data: RgsDataConfig, tokenizer) -> None:
        import os

        # the tokenizer runs in data-loader workers (forked): its own thread pool would deadlock-warn there
        os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")
        self.ocid, self.data, self.tokenizer = ocid, data, tokenizer

    def __len__(self) -> int:
        return len(self.ocid)

    def __getitem__(self, index: int) -> dict[str, Any]:
        import torch

        from ogrg_robot.model.preprocess import letterbox_array, prepare_frame, tokenize

        s = self.ocid[index]
        size = self.data.image_size
        x = prepare_frame(s.rgb, s.depth, size)
        box = x.box
        rects = [rect_to_input(r, box) for r in s.grasps]
        maps = encode_grasp_maps(rects, (size, size), width_norm=self.data.width_scale_px,
                                 sigma=self.data.quality_sigma_px * box.scale,
                                 centre_fraction=self.data.centre_fraction)
        valid = np.zeros((size, size), np.float32)
        box.content(valid)[...] = 1.0
        ids, attn = tokenize(self.tokenizer, [s.sentence], self.data.max_tokens)
        item: dict[str, Any] = {
            "image": x.image,
            "depth": x.depth,
            "input_ids": ids[0],
            "attention_mask": attn[0],
            # area-averaged (soft at the outline, as CROG's linear warp); cv2's nearest resize shifts by ~1 px
            "mask": torch.from_numpy(letterbox_array(s.mask.astype(np.float32), box))[None],
            "quality": torch.from_numpy(maps.quality)[None],
            "sin2": torch.from_numpy(maps.sin2)[None],
            "cos2": torch.from_numpy(maps.cos2)[None],
            "width": torch.from_numpy(maps.width)[None],
            "valid": torch.from_numpy(valid)[None],
            "index": index,
        }
        if self.data.with_ground_truth:
            item["gt_mask"] = s.mask
            item["gt_grasps"] = s.grasps
            item["frame_size"] = s.size
        return item


def collate_rgs(items: list[dict[str, Any]]) -> dict[str, Any]:
    """Stack tensors; keep per-sample Python values (ground-truth masks, rectangles) as lists."""
    import torch

    out: dict[str, Any] = {}
    for key in items[0]:
        values = [it[key] for it in items]
        if isinstance(values[0], torch.Tensor):
            out[key] = torch.stack(values)
        elif key == "index":
            out[key] = torch.tensor(values)
        else:
            out[key] = values
    return out


def run_model(model, batch: dict[str, Any], use_depth: bool) -> dict:
    return model(batch["image"], batch["depth"] if use_depth else None, batch["input_ids"], batch["attention_mask"])


class RgsLoss:
    """``loss_fn(model, batch)`` for the engine: CROG's RGS loss (``ogrg_robot.model.losses.rgs_loss``)."""

    def __init__(self, use_depth: bool) -> None:
        self.use_depth = use_depth
        self.last_parts: dict[str, float] = {}

    def __call__(self, model, batch):
        from ogrg_robot.model.losses import rgs_loss

        outputs = run_model(model, batch, self.use_depth)
        total, self.last_parts = rgs_loss(outputs, batch["mask"], batch["quality"], batch["sin2"], batch["cos2"],
                                          batch["width"], batch["valid"])
        return total


# --- training ------------------------------------------------------------------------------


@dataclass
class RgsTrainOutcome:
    checkpoint: Path | None  # the exported OGRG checkpoint (rank 0), loadable by load_grounder
    result: Any  # engine.TrainResult
    config: Any  # OGRGConfig
    model: Any = None  # the trained OGRG module


def _model_from_checkpoint(init: str | Path):
    """An RGS model from a checkpoint: all of an RGS one; from an RGA one, every tensor that fits.

    Fine-tuning from the RGA grounding model keeps its backbones and aligners; the parts RGS
    has and RGA lacks (the head's grasp channels, the last aligner's visual gate) start fresh.
    A text encoder the file kept frozen at its pretrained source stays frozen (and out of the file).
    """
    from ogrg_robot.model.checkpoint import load_fitting, load_ogrg, read_checkpoint
    from ogrg_robot.model.config import resolve_config
    from ogrg_robot.model.ogrg import OGRG

    config, meta, _ = read_checkpoint(init)
    if config.task == "rgs":
        model, _ = load_ogrg(init)  # all of it, strictly
        frozen_text = meta.get("text_weights") == "source"
    else:
        model = OGRG(resolve_config(config, task="rgs"), load_pretrained=False)
        frozen_text = load_fitting(model, init)
    if frozen_text:
        model.text.requires_grad_(False)
    return model.train()


def build_rgs_model(preset, image_size: int | None = None, *, init: str | Path | None = None,
                    load_pretrained: bool = True, visual_weights: str | None = None, text_weights: str | None = None):
    """(model, config) for RGS training: a preset name (with ablations), an OGRGConfig, or ``init``'s weights
    (an RGS checkpoint, or an RGA one to fine-tune from)."""
    from ogrg_robot.model.config import OGRGConfig, preset_config, resolve_config
    from ogrg_robot.model.ogrg import OGRG

    if init is not None:
        model = _model_from_checkpoint(init)
        return model, model.config
    if isinstance(preset, OGRGConfig):
        config = resolve_config(preset, task="rgs")
        if image_size is not None:
            config = dataclasses.replace(config, image_size=image_size)
    else:
        config = preset_config(preset, task="rgs", image_size=image_size)
    changes: dict[str, Any] = {}
    if visual_weights:
        changes["visual_weights"] = str(visual_weights)
    if text_weights:
        changes["text"] = dataclasses.replace(config.text, source=str(text_weights))
    if changes:
        config = dataclasses.replace(config, **changes)
    return OGRG(config, load_pretrained=load_pretrained), config


def train_rgs(
    data_root: str | Path,
    cfg,
    *,
    preset="tiny",
    version: str = "multiple",
    image_size: int | None = None,
    init: str | Path | None = None,
    load_pretrained: bool = True,
    visual_weights: str | None = None,
    text_weights: str | None = None,
    limit: int | None = None,
) -> RgsTrainOutcome:
    """Train OGRG-RGS on the train split of an OCID-VLG-layout data set with the shared engine.

    ``cfg`` is an ``engine.TrainConfig``. Writes the engine's resumable checkpoint under
    ``cfg.out_dir/checkpoint`` and, on rank 0, ``cfg.out_dir/ogrg-rgs.safetensors`` in the
    model's checkpoint format (for ``ogrg eval``, ``ogrg trial --task rgs``).
    """
    from ogrg_robot.model.backbones import load_tokenizer
    from ogrg_robot.model.checkpoint import save_checkpoint
    from ogrg_robot.train.engine import dist_info, train

    model, config = build_rgs_model(preset, image_size, init=init, load_pretrained=load_pretrained,
                                    visual_weights=visual_weights, text_weights=text_weights)
    ocid = OcidVlg(data_root, "train", version)
    samples = RgsDataset(ocid, RgsDataConfig.for_model(config), load_tokenizer(config.text))
    dataset = cast("Dataset[Any]", samples)  # a map-style dataset: __len__ and __getitem__
    if limit is not None:
        import torch.utils.data

        dataset = torch.utils.data.Subset(dataset, range(min(limit, len(samples))))
    result = train(model, RgsLoss(config.use_depth), dataset, cfg, collate_fn=collate_rgs,
                   model_config=config.to_dict())
    path = None
    if dist_info().is_main:
        path = save_checkpoint(Path(cfg.out_dir) / CHECKPOINT_NAME, config, ogrg=model,
                               extra={"trained_on": str(data_root), "version": version, "split": "train",
                                      "steps": str(result.step), "epochs": f"{result.epochs_done:.2f}"})
    return RgsTrainOutcome(path, result, config, model)


# --- evaluation ----------------------------------------------------------------------------


@dataclass
class RgsEvalReport:
    scores: dict[str, float]  # mIoU, oIoU, J@1, J@Any (fractions), samples: with the correct angle test
    reference_scores: dict[str, float]  # the same with CROG's reference angle test (metric crog: empty)
    split: str
    version: str
    checkpoint: str | None = None
    per_sample: list[dict] = field(default_factory=list)
    metric: str = "paper"  # METRICS: paper (scores: exact geometry), crog (scores: CROG's evaluation code's rules)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


METRICS = ("paper", "crog")


def predict_sample(outputs: dict[str, np.ndarray], frame_size: tuple[int, int], image_size: int,
                   width_scale_px: float, mask_threshold: float, top_k: int = 5,
                   peak_threshold: float = PEAK_THRESHOLD, metric: str = "paper"):
    """(mask, [(rect, q), ...]) in original-image pixels from one sample's (S, S) output maps.

    ``peak_threshold``: Q peaks at or below it are no grasp (CROG: 0.4). ``metric`` crog decodes as CROG's
    evaluation does: a sigmoid on the quality and width maps (trained raw) and the mask at > 0.35.
    """
    from ogrg_robot.grasp.crog_metrics import MASK_THRESHOLD
    from ogrg_robot.model.preprocess import Letterbox, unletterbox

    box = Letterbox.fit(frame_size[0], frame_size[1], image_size)
    prob = unletterbox(expit(outputs["mask"]), box)
    sin2, cos2 = unletterbox(np.stack([outputs["sin2"], outputs["cos2"]]), box)
    if metric == "crog":
        quality = unletterbox(expit(outputs["quality"]), box)
        width_px = unletterbox(expit(outputs["width"]), box) * width_scale_px / box.scale
        mask = prob > MASK_THRESHOLD
    else:
        quality = np.clip(unletterbox(outputs["quality"], box), 0.0, 1.0)
        width_px = np.clip(unletterbox(outputs["width"], box), 0.0, None) * width_scale_px / box.scale
        mask = prob >= mask_threshold
    grasps = decode_peaks(quality, 0.5 * np.arctan2(sin2, cos2), width_px, top_k=top_k, threshold=peak_threshold)
    return mask, grasps


def evaluate_model(model, config, ocid: OcidVlg, *, batch_size: int = 8, workers: int = 0, device=None,
                   limit: int | None = None, progress: bool = True, keep_per_sample: bool = False,
                   peak_threshold: float = PEAK_THRESHOLD, metric: str = "paper"):
    """(scores, reference_scores, per_sample) of ``model`` on ``ocid``; shards across torchrun ranks.

    ``metric`` crog: scores by CROG's rules (grasp.crog_metrics), and no reference scores (empty)."""
    import torch
    from torch.utils.data import DataLoader, Subset

    from ogrg_robot.grasp.crog_metrics import CrogScores
    from ogrg_robot.model.backbones import load_tokenizer
    from ogrg_robot.train.engine import dist_info

    info = dist_info()
    device = torch.device(device) if device else torch.device("cuda" if torch.cuda.is_available() else "cpu")
    model = model.to(device).eval()
    dataset = RgsDataset(ocid, RgsDataConfig.for_model(config, with_ground_truth=True), load_tokenizer(config.text))
    indices = list(range(len(dataset) if limit is None else min(limit, len(dataset))))
    shard: Subset[Any] = Subset(cast("Dataset[Any]", dataset), indices[info.rank :: info.world_size])
    loader = DataLoader(shard, batch_size=batch_size, shuffle=False, num_workers=workers, collate_fn=collate_rgs)
    if metric not in METRICS:
        raise OgrgError(f"unknown --metric '{metric}'; choose one of {', '.join(METRICS)}")
    make_scores = CrogScores if metric == "crog" else RgsScores
    ours, reference = make_scores(), RgsScores(reference_angle_test=True)
    per_sample: list[dict] = []
    bar = None
    if progress and info.is_main:
        from tqdm import tqdm

        bar = tqdm(total=len(shard), desc=f"eval {ocid.split}", dynamic_ncols=True)
    with torch.inference_mode():
        for batch in loader:
            inputs = {k: batch[k].to(device) for k in ("image", "depth", "input_ids", "attention_mask")}
            out = run_model(model, inputs, config.use_depth)
            out = {k: v[:, 0].float().cpu().numpy() for k, v in out.items()}
            for j in range(len(batch["index"])):
                mask, grasps = predict_sample({k: v[j] for k, v in out.items()}, batch["frame_size"][j],
                                              config.image_size, config.width_scale_px, config.mask_threshold,
                                              peak_threshold=peak_threshold, metric=metric)
                rects = [r for r, _ in grasps]
                ours.add(mask, batch["gt_mask"][j], rects, batch["gt_grasps"][j])
                if metric == "paper":
                    reference.add(mask, batch["gt_mask"][j], rects, batch["gt_grasps"][j])
                if keep_per_sample:
                    per_sample.append({"index": int(batch["index"][j]), "iou": ours.ious[-1], "j1": ours.j1[-1],
                                       "j_any": ours.j_any[-1], "sentence": ocid.sentence(int(batch["index"][j]))})
            if bar is not None:
                bar.update(len(batch["index"]))
    if bar is not None:
        bar.close()
    if info.distributed:
        import torch.distributed as dist

        gathered: list = [None] * info.world_size
        dist.all_gather_object(gathered, (ours, reference, per_sample))
        ours, reference, per_sample = make_scores(), RgsScores(reference_angle_test=True), []
        for o, r, p in gathered:
            ours.merge(o)
            reference.merge(r)
            per_sample += p
    return ours.summary(), reference.summary() if metric == "paper" else {}, per_sample


def eval_rgs(checkpoint: str | Path, data_root: str | Path, *, split: str = "test", version: str = "multiple",
             batch_size: int = 8, workers: int = 0, device=None, limit: int | None = None,
             progress: bool = True, keep_per_sample: bool = False,
             peak_threshold: float = PEAK_THRESHOLD, metric: str = "paper") -> RgsEvalReport:
    """mIoU, oIoU, J@1 and J@Any of an RGS checkpoint on a split of an OCID-VLG-layout data set."""
    from ogrg_robot.model.checkpoint import load_ogrg

    model, config = load_ogrg(checkpoint)
    if config.task != "rgs":
        raise OgrgError(f"checkpoint {checkpoint} is an {config.task.upper()} model: it predicts no grasp maps; "
                        "evaluate an RGS checkpoint (`ogrg train --task rgs`)")
    ocid = OcidVlg(data_root, split, version)
    if len(ocid) == 0:
        raise OgrgError(f"the {split} split of {data_root} (version {version}) has no expressions; pick another --split")
    scores, reference, per_sample = evaluate_model(model, config, ocid, batch_size=batch_size, workers=workers,
                                                   device=device, limit=limit, progress=progress,
                                                   keep_per_sample=keep_per_sample, peak_threshold=peak_threshold,
                                                   metric=metric)
    return RgsEvalReport(scores, reference, split, version, str(checkpoint), per_sample, metric)


def rgs_table(rows: list[tuple[str, dict[str, float]]]) -> str:
    """The paper's Table (grounding mIoU; grasping J@1, J@Any), in percent, as Markdown."""
    lines = ["| Model | mIoU | J@1 | J@Any |", "|---|---:|---:|---:|"]
    for name, s in rows:
        cells = [f"{100 * s[k]:.2f}" if not math.isnan(s[k]) else "-" for k in ("mIoU", "J@1", "J@Any")]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_report(report: RgsEvalReport, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report.to_json(), indent=2))
    return path
