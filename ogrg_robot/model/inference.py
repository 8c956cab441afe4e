"""The OGRG network as a grounder (``ogrg_robot.perception.Grounder``).

``OGRGGrounder.ground(frame, instruction) -> Grounding``: letterbox the frame, run OGRG on it, threshold the
mask probability (``InferenceConfig.mask_threshold``, else the checkpoint's), keep its connected region with the
highest mean probability (``one_region``, ``region_rule``: an instruction names one object, so a mask split over
several candidates is narrowed to the likeliest) and map it back to the frame. A Rel instruction is grounded as
its reference and its target's noun, the relation applied to their positions (``relations``); so is what only
people say ("the cup closest to me", "the second bottle from the left", "the tallest box", "between A and B",
"the fruit"): the noun's regions (``regions``) scored by the language's predicates. Which way an instruction
takes, and the texts the network is asked, is ``routes.route``: the generator's instructions take the ways they
always took, with the same texts; only where the network's mask of such an instruction is empty does its
position ("the leftmost cup", "the cup in the upper right") pick among two or more of the noun's regions. The flipped
test-time views are a wrapper around this grounder (``views.FlipViewsGrounder``), which scores every view in one
batch and hands the averaged scores to ``ground_scored``. An RGS model also fills ``Grounding.maps`` at the
frame's size:
    "quality"  Q in [0, 1]
    "angle"    grasp closing direction, radians in (-pi/2, pi/2], counter-clockwise from the
               image x axis as seen in the image (PixelGrasp's convention), = atan2(sin2, cos2) / 2
    "width_px" gripper opening in frame pixels
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy import ndimage
from scipy.special import expit  # a sigmoid that does not overflow on large logits

from ogrg_robot import language
from ogrg_robot.errors import OgrgError
from ogrg_robot.grasp.geometric import mask_position
from ogrg_robot.hardware import RGBDFrame
from ogrg_robot.language.query import Between, Relation
from ogrg_robot.model.bf16 import precision
from ogrg_robot.model.config import OGRGConfig
from ogrg_robot.model.inference_config import DEFAULT_INFERENCE, InferenceConfig
from ogrg_robot.model.preprocess import FrameTensors, prepare_frame, tokenize, unletterbox
from ogrg_robot.model.regions import (
    Region,
    fit_scores,
    objects_in,
    pick_references,
    placed,
    same_object,
    table_height,
)
from ogrg_robot.model.routes import (
    Route,
    candidate_texts,
    noun_texts,
    plain_texts,
    positioned,
    route,
    widened_route,
)
from ogrg_robot.perception import Grounding

MIN_REGION_SHARE = 2.5e-4  # of the frame: a smaller region of the noun's mask is a speck, not a candidate
FALLBACK_CANDIDATES = 2  # the noun's regions a position needs to pick from when the whole instruction lit nothing

# How likeliest_region scores each region (InferenceConfig.region_rule).
REGION_SCORES = {"mean": ndimage.mean, "mass": ndimage.sum}
TEXTS_PER_BATCH = 4  # a noun asked as each of its categories (up to every one) runs in batches of this many texts
PREFIXES_KEPT = 16  # batches of texts whose text prefix the grounder keeps (a trial's instruction and its nouns)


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
                 inference: InferenceConfig = DEFAULT_INFERENCE, backend: str = "torch") -> None:
        from ogrg_robot.model.onnx_backend import check_backend

        check_backend(backend)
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
        # What runs the network: the model itself, or its ONNX Runtime export (the same inputs and outputs).
        self.backend = backend
        self.network: Any = self.model
        if backend == "onnx":
            from ogrg_robot.model.ogrg import OGRG
            from ogrg_robot.model.onnx_backend import OnnxOGRG

            if self.device.type != "cpu" or not isinstance(self.model, OGRG):
                raise OgrgError(f"the onnx backend runs an OGRG network on the CPU, not a {type(self.model).__name__} "
                                f"on {self.device}: use the torch backend")
            self.network = OnnxOGRG(self.model)
        # The words' features before the first aligner, per batch of texts: a trial asks the same instruction
        # frame after frame (an OGRG network only; stand-in models in tests take plain texts).
        self._prefixes: OrderedDict[bytes, torch.Tensor] = OrderedDict()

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
        ids, attn = ids.to(self.device), attn.to(self.device)
        with precision(self.backend, self.device):
            extra = {"text_prefix": self.text_prefix(ids, attn)} if hasattr(self.network, "text_prefix") else {}
            out = self.network(
                torch.stack([x.image for x in inputs]).to(self.device),
                torch.stack([x.depth for x in inputs]).to(self.device) if self.config.use_depth else None,
                ids,
                attn,
                texts_per_image=len(texts) // len(inputs),
                **extra,
            )
        return {name: t.float() for name, t in out.items()}

    def text_prefix(self, ids: torch.Tensor, attn: torch.Tensor) -> torch.Tensor:
        """The network's text prefix for these token rows, kept for the last PREFIXES_KEPT batches of texts."""
        key = b"".join((str(tuple(ids.shape)).encode(), ids.cpu().numpy().tobytes(), attn.cpu().numpy().tobytes()))
        hidden = self._prefixes.get(key)
        if hidden is None:
            hidden = self._prefixes[key] = self.network.text_prefix(ids, attn)
            while len(self._prefixes) > PREFIXES_KEPT:
                self._prefixes.popitem(last=False)
        else:
            self._prefixes.move_to_end(key)
        return hidden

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
        a test-time wrapper's), by the instruction's route (``routes.route``)."""
        if self.check_instruction is not None:
            self.check_instruction(instruction)
        way = route(instruction, self.relations)
        found = self._ground_route(frame, way, scores)
        wider = widened_route(way) if found.empty else None  # "the block" where only wooden blocks are
        if wider is None or way.query is None or self._any_seen(frame, plain_texts(way.query.noun), scores):
            return found
        return self._ground_route(frame, wider, scores)

    def _any_seen(self, frame: RGBDFrame, texts: tuple[str, ...], scores: Scorer) -> bool:
        """Whether the network finds more than a speck for any of ``texts``."""
        return any(int((m >= self.mask_threshold).sum()) >= MIN_REGION_SHARE * m.size
                   for m in asked(frame, list(texts), scores))

    def _ground_route(self, frame: RGBDFrame, way: Route, scores: Scorer) -> Grounding:
        if way.query is not None and way.kind != "text":
            found = self._ground_geometric(frame, way, scores)
            if found is not None:
                return found
        found = self._ground_text(frame, way.text, scores)
        if found.empty and positioned(way):
            # The network lit nothing for the whole instruction (on a camera it never saw, it can light a noun's
            # look-alikes and none of them for "the leftmost ..."): the position picks among the noun's regions.
            # One region (or one cut in parts) is no choice among look-alikes, so that refuses as before.
            picked = self._ground_geometric(frame, way, scores, least=FALLBACK_CANDIDATES)
            if picked is not None:
                return picked
        return found

    def _ground_geometric(self, frame: RGBDFrame, way: Route, scores: Scorer, least: int = 1) -> Grounding | None:
        """The candidate among the noun's regions that the query's position or relation names (the surest
        region when it says none); None when a reference finds nothing or the noun's candidates lie in fewer than
        ``least`` separate places (the text route then)."""
        query = way.query
        assert query is not None
        where = query.where
        references = [where.reference] if isinstance(where, Relation) else \
            [where.first, where.second] if isinstance(where, Between) else []
        nouns = [noun_texts(n) for n in references] + [candidate_texts(query)]
        flat = asked(frame, [t for texts in nouns for t in texts], scores)
        maps, at = [], 0
        for texts in nouns:  # each noun's maps, in its texts' order
            maps.append(flat[at : at + len(texts)])
            at += len(texts)
        # The relation step keeps its own candidates as they always were; the spoken ones drop specks by size and
        # cut a region that holds several objects.
        objects = way.kind != "relation"
        table_z = table_height(frame) if objects else 0.0
        reference_masks: list[np.ndarray] = []
        p_refs: list[tuple[float, float]] = []
        if isinstance(where, Between) and placed(where):  # "the orange on the right", "the two oranges"
            regions = [self._candidates(frame, list(zip(texts, ref_maps)), [], True, table_z)
                       for texts, ref_maps in zip(nouns[:-1], maps[:-1])]
            picked = pick_references(where, regions, frame, table_z)
            if picked is None:
                return None
            reference_masks, p_refs = [r.mask for r in picked], [r.position for r in picked]
        for ref_maps in maps[:-1] if not reference_masks else []:
            mask = self._likeliest_of(ref_maps)
            if mask is None:
                return None
            p = mask_position(frame, mask)
            if p is None:
                return None
            reference_masks.append(mask)
            p_refs.append((float(p[0]), float(p[1])))
        found = self._candidates(frame, list(zip(nouns[-1], maps[-1])), reference_masks, objects, table_z)
        if not found or (least > 1 and separate_places(found) < least):
            return None
        fits = fit_scores(query, found, p_refs, frame, table_z)
        if fits is None:
            return None
        best = found[int(np.argmax(fits))]
        return Grounding(mask=best.mask, score=(best.score * best.mask).astype(np.float32))

    def _likeliest_of(self, maps: list[np.ndarray]) -> np.ndarray | None:
        """The likeliest region (``likeliest_region``) of the likeliest of ``maps`` (one per text of a noun)."""
        rule = self.inference.region_rule
        if len(maps) == 1:  # one text: the relation step's rule as it always was
            return likeliest_region(maps[0] >= self.mask_threshold, maps[0], rule)
        best, value = None, -np.inf
        for score in maps:
            mask = likeliest_region(score >= self.mask_threshold, score, rule)
            if mask.any() and REGION_SCORES[rule](score, mask) > value:
                best, value = mask, REGION_SCORES[rule](score, mask)
        return best

    def _candidates(self, frame: RGBDFrame, asked_maps: list[tuple[str, np.ndarray]], references: list[np.ndarray],
                    objects: bool, table_z: float) -> list[Region]:
        """The noun's candidates over all its texts: its mask's regions that are no speck and no reference ("the
        cup next to the cup") and have a position, one per object (of two that overlap, the surer). ``objects``:
        specks by the catalog's sizes and regions cut into the objects they hold (``regions.objects_in``)."""
        found: list[Region] = []
        for text, score in asked_maps:
            category = language.parse(text).noun.category if objects else None
            labels, count = ndimage.label(score >= self.mask_threshold, structure=np.ones((3, 3), dtype=bool))
            for k in range(1, count + 1):
                region = labels == k
                if region.sum() < MIN_REGION_SHARE * region.size or any(
                        2 * (region & ref).sum() >= region.sum() for ref in references):
                    continue
                if objects:
                    parts = objects_in(frame, region, score, category, table_z)
                else:
                    p = mask_position(frame, region)
                    parts = [] if p is None else [Region(region, score, (float(p[0]), float(p[1])),
                                                         float(score[region].mean()))]
                for part in parts:
                    same = next((i for i, c in enumerate(found) if same_object(c, part)), None)
                    if same is None:
                        found.append(part)
                    elif part.surety > found[same].surety:
                        found[same] = part
        return found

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


def asked(frame: RGBDFrame, texts: list[str], scores: Scorer) -> list[np.ndarray]:
    """Each text's probability map, in batches of TEXTS_PER_BATCH texts (one batch for the relation step's two)."""
    out: list[np.ndarray] = []
    for i in range(0, len(texts), TEXTS_PER_BATCH):
        out += scores(frame, texts[i : i + TEXTS_PER_BATCH]).scores
    return out


def likeliest_region(mask: np.ndarray, score: np.ndarray, rule: str = "mean") -> np.ndarray:
    """The 8-connected region of ``mask`` with the most ``score`` by ``rule`` (the mask itself if it has one region)."""
    labels, count = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))
    if count <= 1:
        return mask
    value = REGION_SCORES[rule](score, labels, index=np.arange(1, count + 1))
    return labels == 1 + int(np.argmax(value))


def load_grounder(path: str | Path, device: str | torch.device = "cpu", expect: str | None = None, *,
                  inference: InferenceConfig = DEFAULT_INFERENCE,
                  check_instruction: Callable[[str], object] | None = None, backend: str = "torch") -> OGRGGrounder:
    """An OGRGGrounder from a checkpoint (its tokenizer from the config's text source, offline).

    One view: ``views.with_views`` wraps it in the test-time views ``inference`` names. ``backend``: "torch", "torch-bf16"
    (bfloat16 autocast, ``bf16``) or "onnx" (ONNX Runtime, ``onnx_backend``).
    """
    from ogrg_robot.model.backbones import load_tokenizer
    from ogrg_robot.model.checkpoint import load_ogrg

    model, config = load_ogrg(path, expect=expect, device=device)
    return OGRGGrounder(model, load_tokenizer(config.text), config, device=device,
                        check_instruction=check_instruction, inference=inference, backend=backend)


def separate_places(found: list[Region]) -> int:
    """How many separate places the candidates cover: the parts one region was cut into count once."""
    if not found:
        return 0
    return int(ndimage.label(np.any([c.mask for c in found], axis=0), structure=np.ones((3, 3), dtype=bool))[1])
