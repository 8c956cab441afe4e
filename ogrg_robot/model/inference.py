"""Adapters from the models to the robot side's protocols (``ogrg_robot.perception``).

``OGRGGrounder.ground(frame, instruction) -> Grounding``: letterbox the frame, run OGRG (``views``:
averaged with its runs on the flipped images with the instruction's words flipped to match, see
VIEWS), threshold the mask probability
(config.mask_threshold), keep its connected region with the highest mean
probability (``one_region``, ``region_rule``: an instruction names one object, so a mask split over
several candidates is narrowed to the likeliest) and map it back to the frame. A Rel instruction is
grounded as its reference and its target's noun, the relation applied to their positions (``relations``,
RELATIONS). An RGS
model also fills ``Grounding.maps`` at the frame's size:
    "quality"  Q in [0, 1]
    "angle"    grasp closing direction, radians in (-pi/2, pi/2], counter-clockwise from the
               image x axis as seen in the image (PixelGrasp's convention), = atan2(sin2, cos2) / 2
    "width_px" gripper opening in frame pixels

``MGNGraspPredictor.predict(frame, grounding) -> PixelGrasp | None``: the grasp of the MGN
affordances A (pixel and rotation k; angle = k * 30 degrees) picked by ``pick``:
    "checked"  (default) the best-scoring of up to CANDIDATES distinct grasps on the mask's
               interior (INTERIOR_M inside its edge, or INTERIOR_SHARE of the deepest pixel's
               distance on a narrower object) whose open hand meets nothing on the way down
               (the geometric baseline's check on the depth image); if none is free, the least blocked
    "argmax"   the paper's rule: the argmax over the whole mask
Depth from the frame at that pixel, else the median of valid depths nearby, else in the mask; width =
the fixed opening l* (config.mgn.opening_width). ``maps={"affordance": A}`` with A (N, H, W) at the frame's size.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import torch
from scipy import ndimage
from scipy.special import expit  # a sigmoid that does not overflow on large logits

from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import RGBDFrame
from ogrg_robot.model.config import OGRGConfig
from ogrg_robot.model.preprocess import letterbox_array, prepare_frame, tokenize, unletterbox
from ogrg_robot.perception import Grounding, PixelGrasp


class OGRGGrounder:
    name = "ogrg"

    def __init__(self, model, tokenizer, config: OGRGConfig, device: str | torch.device = "cpu",
                 check_instruction=None):
        self.model = model.to(device).eval()
        # Channels-last weights where the convolutions are (the rest is attention and linear layers):
        # the depth branch and the head run ~1.2x faster on CPU, same results. Inference only:
        # safetensors saves contiguous tensors alone.
        for name in ("depth", "head"):
            if getattr(model, name, None) is not None:
                getattr(model, name).to(memory_format=torch.channels_last)
        self.tokenizer = tokenizer
        self.config = config
        self.device = torch.device(device)
        # Raises OgrgError for an instruction the model cannot have learned (words outside its
        # training vocabulary): a network always returns some mask, so it must be refused before.
        self.check_instruction = check_instruction
        self.one_region = True  # False: the thresholded mask as the network gives it (`ogrg eval --all-regions`)
        self.region_rule = "mean"  # how the likeliest region is chosen: see REGION_RULES (`ogrg eval --region-rule`)
        # Also ground the flipped images with the instruction's sides swapped to match, and average the
        # mask probabilities: a test-time augmentation that costs an image per view in the batch
        # (`ogrg eval --views`). None for RGS: its grasp maps come from the first view only, and its
        # grounding measured worse with the mirrored view.
        self.views = "flips" if config.task == "rga" else "none"
        # How Rel instructions are grounded (RELATIONS; `ogrg eval --relations`). RGS keeps the network's
        # own: its grasp maps come from the whole instruction's run.
        self.relations = "geometric" if config.task == "rga" else "network"

    @torch.inference_mode()
    def ground(self, frame: RGBDFrame, instruction: str) -> Grounding:
        if self.check_instruction is not None:
            self.check_instruction(instruction)
        if self.relations == "geometric":
            related = self._ground_relation(frame, instruction)
            if related is not None:
                return related
        return self._ground_text(frame, instruction)

    def _ground_relation(self, frame: RGBDFrame, instruction: str) -> Grounding | None:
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
        (reference, target), _, _ = self._run(frame, [f"the {query.where.reference.text()}",
                                                      f"the {query.noun.text()}"])
        threshold = self.config.mask_threshold
        reference_mask = likeliest_region(reference >= threshold, reference, self.region_rule)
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
        best = int(np.argmax(language.where_scores(query.where, positions, p_ref)))
        return Grounding(mask=regions[best], score=(target * regions[best]).astype(np.float32))

    def _run(self, frame: RGBDFrame, texts: list[str]):
        """The network on every (text, view) pair, in one batch: per text its mask probability at the frame's
        size averaged over the views; the first view's inputs; the first text's first-view logits."""
        cfg = self.config
        depth = frame.depth if cfg.use_depth else None
        views = VIEWS[self.views]
        # The frame itself is flipped, before letterboxing, so the depth's nearest-neighbour downsampling
        # reads other pixels: the views differ a little more from each other.
        inputs = [prepare_frame(flipped(frame.rgb, view), None if depth is None else flipped(depth, view),
                                cfg.image_size) for view in views]
        batch_texts = [flipped_instruction(text, view) for text in texts for view in views]
        ids, attn = tokenize(self.tokenizer, batch_texts, cfg.max_tokens, pad_to_max=False)
        out = self.model(
            torch.stack([x.image for x in inputs]).to(self.device),
            torch.stack([x.depth for x in inputs]).to(self.device) if depth is not None else None,
            ids.to(self.device),
            attn.to(self.device),
            texts_per_image=len(texts),
        )
        probability = expit(out["mask"][:, 0].float().cpu().numpy()).reshape(len(texts), len(views),
                                                                              *out["mask"].shape[-2:])
        scores = [np.mean([flipped(np.clip(unletterbox(p, view_input.box), 0.0, 1.0), view)  # flipped back
                           for p, view_input, view in zip(per_view, inputs, views)], axis=0)
                  for per_view in probability]
        return scores, inputs[0], {k: v[0, 0].float().cpu().numpy() for k, v in out.items()}

    def _ground_text(self, frame: RGBDFrame, instruction: str) -> Grounding:
        """The network's grounding of the whole instruction (the paper's)."""
        cfg = self.config
        (score,), x, logits = self._run(frame, [instruction])
        maps: dict[str, np.ndarray] = {}
        if cfg.task == "rgs":
            maps["quality"] = np.clip(unletterbox(logits["quality"], x.box), 0.0, 1.0)
            sin2, cos2 = unletterbox(np.stack([logits["sin2"], logits["cos2"]]), x.box)  # resize before atan2
            maps["angle"] = 0.5 * np.arctan2(sin2, cos2)
            width_in = np.clip(unletterbox(logits["width"], x.box), 0.0, None) * cfg.width_scale_px
            maps["width_px"] = width_in / x.box.scale
        mask = score >= cfg.mask_threshold
        if self.one_region:
            mask = likeliest_region(mask, score, self.region_rule)
        return Grounding(mask=mask, score=score.astype(np.float32), maps=maps)


# Test-time views: "h" mirrors the image left-right, "v" turns it upside down (top-down camera:
# both are scenes the model could have seen). Chosen on the validation scenes: 84.98 avg oIoU with
# "mirror", 85.93 with "flips".
VIEWS = {"none": ("",), "mirror": ("", "h"), "flips": ("", "h", "v", "hv")}
_SIDE = re.compile(r"\b(left|right)(most)?\b", re.IGNORECASE)
_UPSIDE_DOWN = {"top": "bottom", "bottom": "top", "upper": "lower", "lower": "upper", "topmost": "bottommost",
                "bottommost": "topmost", "uppermost": "lowermost", "lowermost": "uppermost", "above": "below",
                "below": "above", "under": "above", "beneath": "above", "underneath": "above"}
_VERTICAL = re.compile(r"\b(" + "|".join(_UPSIDE_DOWN) + r")\b", re.IGNORECASE)


def mirrored_instruction(text: str) -> str:
    """The instruction for the left-right mirrored image: "left" and "right" (and "-most") swapped."""
    def swap(m: re.Match) -> str:
        side = "right" if m.group(1).lower() == "left" else "left"
        return side + (m.group(2) or "")
    return _SIDE.sub(swap, text)


def upside_down_instruction(text: str) -> str:
    """The instruction for the upside-down image: top and bottom, above and below... swapped ("pick up" stays)."""
    return _VERTICAL.sub(lambda m: _UPSIDE_DOWN[m.group(1).lower()], text)


def flipped_instruction(text: str, view: str) -> str:
    if "h" in view:
        text = mirrored_instruction(text)
    return upside_down_instruction(text) if "v" in view else text


def flipped(image: np.ndarray, view: str) -> np.ndarray:
    """``image`` (H, W, ...) flipped as ``view`` says; flipping twice gives it back."""
    if "h" in view:
        image = image[:, ::-1]
    if "v" in view:
        image = image[::-1]
    return np.ascontiguousarray(image)


# Rel instructions ("the mustard bottle below the sponge"). "geometric" (the default): the network grounds the
# reference ("the sponge") and the target's noun ("the mustard bottle", which lights up each instance of it),
# and the relation is applied to their base-frame positions from depth, as the instruction language defines
# it (ogrg_robot.language): the candidate that fits it best is the mask. "network": the paper's end-to-end
# grounding of the whole instruction. Chosen on the validation scenes: see the README (Results).
RELATIONS = ("geometric", "network")
MIN_REGION_SHARE = 2.5e-4  # of the frame: a smaller region of the noun's mask is a speck, not a candidate

# "mean": the surest region on average (the default); "mass": the one holding the most probability, which
# favours a large, half-sure region (a neighbour of the named object). On the validation scenes "mean" scored
# 86.99 avg oIoU against 85.93, and named the Rel instructions' object in 85.5% against 82.4%.
REGION_RULES = {"mean": ndimage.mean, "mass": ndimage.sum}


def likeliest_region(mask: np.ndarray, score: np.ndarray, rule: str = "mean") -> np.ndarray:
    """The 8-connected region of ``mask`` with the most ``score`` by ``rule`` (the mask itself if it has one region)."""
    labels, count = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))
    if count <= 1:
        return mask
    value = REGION_RULES[rule](score, labels, index=np.arange(1, count + 1))
    return labels == 1 + int(np.argmax(value))


def _depth_at(depth: np.ndarray, u: int, v: int, mask: np.ndarray, radius: int = 7) -> float | None:
    """The depth at (u, v); else the median of valid depths within ``radius`` px, then 3x that, then in the mask."""
    z = depth[v, u]
    if np.isfinite(z) and z > 0:
        return float(z)
    h, w = depth.shape
    for r in (radius, 3 * radius):
        patch = depth[max(0, v - r) : v + r + 1, max(0, u - r) : u + r + 1]
        ok = patch[np.isfinite(patch) & (patch > 0)]
        if ok.size:
            return float(np.median(ok))
    ok = depth[mask & np.isfinite(depth) & (depth > 0)]
    return float(np.median(ok)) if ok.size else None


# The "checked" pick (chosen on validation cases of the grasp protocol, seed 2000, oracle masks):
# the plain argmax often lands near the mask's edge (the grasp slips off) or closes the open
# fingers onto a neighbour or the object's own top (the arm is blocked on the way down).
INTERIOR_M = 0.02  # m: grasp centres at least this far inside the mask's edge...
INTERIOR_SHARE = 0.7  # ...or, on a narrower object, this share of its deepest pixel's distance
CANDIDATES = 20  # grasps checked for a free way down, best affordance first
CANDIDATE_SPACING_PX = 4  # two candidates of one rotation are at least this far apart (L1)
PICKS = ("checked", "argmax")


class MGNGraspPredictor:
    name = "mgn"

    def __init__(self, model, config: OGRGConfig, device: str | torch.device = "cpu", pick: str = "checked",
                 table_z: float = 0.0):
        if pick not in PICKS:
            raise OgrgError(f"unknown --mgn-pick '{pick}'; choose one of {', '.join(PICKS)}")
        self.model = model.to(device).eval().to(memory_format=torch.channels_last)  # all convolutions: faster on CPU
        self.config = config
        self.device = torch.device(device)
        self.pick = pick
        self.table_z = table_z  # the table's height in the base frame: the collision check ignores it
        self.name = "mgn" if pick == "checked" else f"mgn-{pick}"  # reports tell the two apart

    @torch.inference_mode()
    def affordances(self, frame: RGBDFrame, mask: np.ndarray) -> np.ndarray:
        """A (N, H, W) at the frame's size for a boolean grounding mask (H, W)."""
        size = self.config.mgn.image_size
        x = prepare_frame(frame.rgb, frame.depth, size)
        m = letterbox_array(mask.astype(np.float32), x.box, nearest=True)
        a = self.model.affordance(
            x.image[None].to(self.device), x.depth[None].to(self.device),
            torch.from_numpy(m)[None, None].to(self.device),
        )[0].float().cpu().numpy()
        return np.clip(unletterbox(a, x.box), 0.0, 1.0)

    def predict(self, frame: RGBDFrame, grounding: Grounding) -> PixelGrasp | None:
        mask = np.asarray(grounding.mask, dtype=bool)
        if not mask.any():
            return None
        a = self.affordances(frame, mask)
        depth = np.asarray(frame.depth, dtype=np.float32)
        if self.pick == "argmax":
            candidates = ranked_grasps(a, mask, 1)
        else:
            candidates = ranked_grasps(a, mask_interior(mask, depth, frame.intrinsics.fx), CANDIDATES)
        grasps = []
        for k, v, u in candidates:
            z = _depth_at(depth, u, v, mask)
            if z is None:
                return None  # no valid depth anywhere on the object: no grasp can be placed
            grasps.append(PixelGrasp(u=float(u), v=float(v), angle=float(k) * self.config.mgn.angle_step,
                                     width=self.config.mgn.opening_width, depth=z, quality=float(a[k, v, u]),
                                     maps={"affordance": a}))
        if len(grasps) <= 1:
            return grasps[0] if grasps else None
        return first_free(grasps, frame, mask, self.table_z)


def mask_interior(mask: np.ndarray, depth: np.ndarray, fx: float) -> np.ndarray:
    """The mask's pixels at least INTERIOR_M inside its edge (INTERIOR_SHARE of the deepest one's distance at most)."""
    # The transform of the mask's bounding box, padded by one: the image border is an edge too, and no
    # pixel beyond the box is nearer to the mask than the one on the padding ring, so nothing changes.
    inside = np.zeros(mask.shape)
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if rows.size:
        box = np.s_[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
        inside[box] = ndimage.distance_transform_edt(np.pad(mask[box], 1))[1:-1, 1:-1]
    valid = depth[mask & np.isfinite(depth) & (depth > 0)]
    z = float(np.median(valid)) if valid.size else 1.0
    return inside >= min(INTERIOR_M * fx / z, INTERIOR_SHARE * float(inside.max()))


def ranked_grasps(a: np.ndarray, region: np.ndarray, count: int,
                  spacing: int = CANDIDATE_SPACING_PX) -> list[tuple[int, int, int]]:
    """Up to ``count`` (k, v, u) with the highest affordance in ``region``, best first, spaced apart per rotation."""
    rows, cols = np.flatnonzero(region.any(axis=1)), np.flatnonzero(region.any(axis=0))
    if len(rows) == 0:
        return []
    v0, u0 = rows[0], cols[0]  # search the region's bounding box only
    window = (slice(v0, rows[-1] + 1), slice(u0, cols[-1] + 1))
    scores = np.where(region[window][None], a[(slice(None), *window)], -1.0).ravel()
    shape = (a.shape[0], rows[-1] + 1 - v0, cols[-1] + 1 - u0)
    top = np.argpartition(scores, -min(len(scores), 50 * count))[-50 * count:]
    picked: list[tuple[int, int, int]] = []
    for i in top[np.argsort(scores[top])[::-1]]:
        if scores[i] < 0 or len(picked) == count:
            break
        k, v, u = (int(c) for c in np.unravel_index(int(i), shape))
        if all(k != k2 or abs(v - v2) + abs(u - u2) >= spacing for k2, v2, u2 in picked):
            picked.append((k, v, u))
    return [(k, v + int(v0), u + int(u0)) for k, v, u in picked]


def first_free(grasps: list[PixelGrasp], frame: RGBDFrame, mask: np.ndarray, table_z: float = 0.0) -> PixelGrasp:
    """The first grasp whose open hand meets nothing going down (the geometric check); else the least blocked."""
    from ogrg_robot.grasp.geometric import PANDA_HAND, ObjectPoints, hand_collisions, neighbour_cloud

    cloud = neighbour_cloud(frame, mask, PANDA_HAND, table_z)
    object_points = ObjectPoints(frame, mask).points
    blocked = []
    for g in grasps:
        blocked.append(hand_collisions(g, frame, cloud, object_points, PANDA_HAND, table_z))
        if blocked[-1] == 0:
            return g
    return grasps[int(np.argmin(blocked))]


def load_grounder(path: str | Path, device: str | torch.device = "cpu", expect: str | None = None) -> OGRGGrounder:
    """An OGRGGrounder from a checkpoint (its tokenizer from the config's text source, offline)."""
    from ogrg_robot.model.backbones import load_tokenizer
    from ogrg_robot.model.checkpoint import load_ogrg

    model, config = load_ogrg(path, expect=expect, device=device)
    return OGRGGrounder(model, load_tokenizer(config.text), config, device=device)


def load_predictor(
    path: str | Path, device: str | torch.device = "cpu", expect: str | None = None, pick: str = "checked",
    table_z: float = 0.0,
) -> MGNGraspPredictor:
    """An MGNGraspPredictor from a checkpoint holding an MGN (``pick``, ``table_z``: see MGNGraspPredictor)."""
    from ogrg_robot.model.checkpoint import load_mgn

    model, config = load_mgn(path, expect=expect, device=device)
    return MGNGraspPredictor(model, config, device=device, pick=pick, table_z=table_z)
