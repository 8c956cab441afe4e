"""The OGRG network as a grounder (``ogrg_robot.perception.Grounder``).

``OGRGGrounder.ground(frame, instruction) -> Grounding``: letterbox the frame, run OGRG on it, threshold the
mask probability (``InferenceConfig.mask_threshold``, else the checkpoint's), keep its connected region with the
highest mean probability (``one_region``, ``region_rule``: an instruction names one object, so a mask split over
several candidates is narrowed to the likeliest) and map it back to the frame. A Rel instruction is grounded as
its reference and its target's noun, the relation applied to their positions (``relations``). The flipped
test-time views are a wrapper around this grounder (``views.FlipViewsGrounder``), which scores every view in one
batch and hands the averaged scores to ``ground_scored``. An RGS model also fills ``Grounding.maps`` at the
frame's size:
    "quality"  Q in [0, 1]
    "angle"    grasp closing direction, radians in (-pi/2, pi/2], counter-clockwise from the
               image x axis as seen in the image (PixelGrasp's convention), = atan2(sin2, cos2) / 2
    "width_px" gripper opening in frame pixels
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy import ndimage
from scipy.special import expit  # a sigmoid that does not overflow on large logits

from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import RGBDFrame
from ogrg_robot.model.config import OGRGConfig
from ogrg_robot.model.inference_config import DEFAULT_INFERENCE, InferenceConfig
from ogrg_robot.model.preprocess import FrameTensors, prepare_frame, tokenize, unletterbox
from ogrg_robot.perception import Grounding

MIN_REGION_SHARE = 2.5e-4  # of the frame: a smaller region of the noun's mask is a speck, not a candidate

# How likeliest_region scores each region (InferenceConfig.region_rule).
REGION_SCORES = {"mean": ndimage.mean, "mass": ndimage.sum}


@dataclass(frozen=True)
class TextScores:
    """The network's answers for a list of texts on one frame."""

    scores: list[np.ndarray]  # per text: the mask probability (H, W) at the frame's size
    inputs: FrameTensors  # the unflipped frame's network inputs (its letterbox)
    logits: dict[str, np.ndarray]  # the first text's outputs on those inputs, at the input's size


Scorer = Callable[[RGBDFrame, list[str]], TextScores]


def first_logits(out: dict[str, torch.Tensor]) -> dict[str, np.ndarray]:
    """The first text's outputs on the first image of a batch."""
    return {k: v[0, 0].float().cpu().numpy() for k, v in out.items()}


def mask_probability(out: dict[str, torch.Tensor]) -> np.ndarray:
    """The mask probability (B, S, S) of each image-text pair of a batch."""
    return expit(out["mask"][:, 0].float().cpu().numpy())


class OGRGGrounder:
    name = "ogrg"

    def __init__(self, model: torch.nn.Module, tokenizer, config: OGRGConfig, device: str | torch.device = "cpu",
                 check_instruction: Callable[[str], object] | None = None,
                 inference: InferenceConfig = DEFAULT_INFERENCE) -> None:
        self.model = model.to(device).eval()
        # Channels-last weights where the convolutions are (the rest is attention and linear layers):
        # the depth branch and the head run ~1.2x faster on CPU, same results. Inference only:
        # safetensors saves contiguous tensors alone.
        for part in ("depth", "head"):
            if getattr(model, part, None) is not None:
                getattr(model, part).to(memory_format=torch.channels_last)
        self.tokenizer = tokenizer
        self.config = config
        self.device = torch.device(device)
        # Raises OgrgError for an instruction the model cannot have learned (words outside its
        # training vocabulary): a network always returns some mask, so it must be refused before.
        self.check_instruction = check_instruction
        self.inference = inference
        self.relations = inference.relations_for(config.task)
        self.mask_threshold = inference.threshold_for(config.mask_threshold)

    # -- the network ------------------------------------------------------------------------

    def prepare(self, rgb: np.ndarray, depth: np.ndarray) -> FrameTensors:
        """The network's inputs for an image and its depth (the depth is left out for a model without it)."""
        return prepare_frame(np.ascontiguousarray(rgb), np.ascontiguousarray(depth) if self.config.use_depth else None,
                             self.config.image_size)

    @torch.inference_mode()
    def forward(self, inputs: Sequence[FrameTensors], texts: Sequence[str]) -> dict[str, torch.Tensor]:
        """The network on a batch: ``texts`` holds, for each text in turn, one text per input (text ``k`` goes
        with ``inputs[k % len(inputs)]``); every output has one row per text."""
        ids, attn = tokenize(self.tokenizer, list(texts), self.config.max_tokens, pad_to_max=False)
        return self.model(
            torch.stack([x.image for x in inputs]).to(self.device),
            torch.stack([x.depth for x in inputs]).to(self.device) if self.config.use_depth else None,
            ids.to(self.device),
            attn.to(self.device),
            texts_per_image=len(texts) // len(inputs),
        )

    def scores(self, frame: RGBDFrame, texts: list[str]) -> TextScores:
        """The network on the frame with each text, in one batch."""
        x = self.prepare(frame.rgb, frame.depth)
        out = self.forward([x], texts)
        scores = [np.clip(unletterbox(p, x.box), 0.0, 1.0) for p in mask_probability(out)]
        return TextScores(scores, x, first_logits(out))

    # -- from scores to a grounding -----------------------------------------------------------

    def ground(self, frame: RGBDFrame, instruction: str) -> Grounding:
        return self.ground_scored(frame, instruction, self.scores)

    def ground_scored(self, frame: RGBDFrame, instruction: str, scores: Scorer) -> Grounding:
        """The grounding of ``instruction`` with the network's answers from ``scores`` (this grounder's own, or
        a test-time wrapper's)."""
        if self.check_instruction is not None:
            self.check_instruction(instruction)
        if self.relations == "geometric":
            related = self._ground_relation(frame, instruction, scores)
            if related is not None:
                return related
        return self._ground_text(frame, instruction, scores)

    def _ground_relation(self, frame: RGBDFrame, instruction: str, scores: Scorer) -> Grounding | None:
        """A Rel instruction as its reference and target noun, related by their positions; None when
        ``instruction`` is no Rel instruction or either noun finds nothing (the network's own answer then)."""
        from ogrg_robot import language
        from ogrg_robot.grasp.geometric import mask_position

        try:
            query = language.parse(instruction)
        except OgrgError:
            return None  # refusing is check_instruction's job; this step only reads what it can parse
        if not isinstance(query.where, language.Relation):
            return None
        reference, target = scores(frame, [f"the {query.where.reference.text()}", f"the {query.noun.text()}"]).scores
        threshold = self.mask_threshold
        reference_mask = likeliest_region(reference >= threshold, reference, self.inference.region_rule)
        p_ref = mask_position(frame, reference_mask)
        labels, count = ndimage.label(target >= threshold, structure=np.ones((3, 3), dtype=bool))
        regions, positions = [], []
        for k in range(1, count + 1):
            region = labels == k
            # Specks are no candidates, and neither is the reference itself ("the cup next to the cup").
            if region.sum() < MIN_REGION_SHARE * region.size or 2 * (region & reference_mask).sum() >= region.sum():
                continue
            p = mask_position(frame, region)
            if p is not None:
                regions.append(region)
                positions.append(p)
        if p_ref is None or not regions:
            return None
        fits = language.where_scores(query.where, [tuple(p) for p in positions], tuple(p_ref))
        best = int(np.argmax(fits))
        return Grounding(mask=regions[best], score=(target * regions[best]).astype(np.float32))

    def _ground_text(self, frame: RGBDFrame, instruction: str, scores: Scorer) -> Grounding:
        """The network's grounding of the whole instruction (the paper's)."""
        cfg = self.config
        answer = scores(frame, [instruction])
        (score,), x, logits = answer.scores, answer.inputs, answer.logits
        maps: dict[str, np.ndarray] = {}
        if cfg.task == "rgs":
            maps["quality"] = np.clip(unletterbox(logits["quality"], x.box), 0.0, 1.0)
            sin2, cos2 = unletterbox(np.stack([logits["sin2"], logits["cos2"]]), x.box)  # resize before atan2
            maps["angle"] = 0.5 * np.arctan2(sin2, cos2)
            width_in = np.clip(unletterbox(logits["width"], x.box), 0.0, None) * cfg.width_scale_px
            maps["width_px"] = width_in / x.box.scale
        mask = score >= self.mask_threshold
        if self.inference.one_region:
            mask = likeliest_region(mask, score, self.inference.region_rule)
        return Grounding(mask=mask, score=score.astype(np.float32), maps=maps)


def likeliest_region(mask: np.ndarray, score: np.ndarray, rule: str = "mean") -> np.ndarray:
    """The 8-connected region of ``mask`` with the most ``score`` by ``rule`` (the mask itself if it has one region)."""
    labels, count = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))
    if count <= 1:
        return mask
    value = REGION_SCORES[rule](score, labels, index=np.arange(1, count + 1))
    return labels == 1 + int(np.argmax(value))


def load_grounder(path: str | Path, device: str | torch.device = "cpu", expect: str | None = None, *,
                  inference: InferenceConfig = DEFAULT_INFERENCE,
                  check_instruction: Callable[[str], object] | None = None) -> OGRGGrounder:
    """An OGRGGrounder from a checkpoint (its tokenizer from the config's text source, offline).

    One view: ``views.with_views`` wraps it in the test-time views ``inference`` names.
    """
    from ogrg_robot.model.backbones import load_tokenizer
    from ogrg_robot.model.checkpoint import load_ogrg

    model, config = load_ogrg(path, expect=expect, device=device)
    return OGRGGrounder(model, load_tokenizer(config.text), config, device=device,
                        check_instruction=check_instruction, inference=inference)
