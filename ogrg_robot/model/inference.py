"""Adapters from the models to the robot side's protocols (``ogrg_robot.perception``).

``OGRGGrounder.ground(frame, instruction) -> Grounding``: letterbox the frame, run OGRG (``mirror``:
averaged with its run on the mirrored image and instruction), threshold the mask probability
(config.mask_threshold), keep its connected region with the most
probability (``one_region``: an instruction names one object, so a mask split over several
candidates is narrowed to the likeliest) and map it back to the frame. An RGS
model also fills ``Grounding.maps`` at the frame's size:
    "quality"  Q in [0, 1]
    "angle"    grasp closing direction, radians in (-pi/2, pi/2], counter-clockwise from the
               image x axis as seen in the image (PixelGrasp's convention), = atan2(sin2, cos2) / 2
    "width_px" gripper opening in frame pixels

``MGNGraspPredictor.predict(frame, grounding) -> PixelGrasp | None``: the argmax of the MGN
affordances A over the grounding mask; angle = k * 30 degrees; depth from the frame at that
pixel, else the median of valid depths nearby, else in the mask; width = the fixed opening l*
(config.mgn.opening_width). ``maps={"affordance": A}`` with A (N, H, W) at the frame's size.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from scipy import ndimage
from scipy.special import expit  # a sigmoid that does not overflow on large logits
import torch

from ogrg_robot.hardware import RGBDFrame
from ogrg_robot.model.config import OGRGConfig
from ogrg_robot.model.preprocess import letterbox_array, prepare_frame, tokenize, unletterbox
from ogrg_robot.perception import Grounding, PixelGrasp


class OGRGGrounder:
    name = "ogrg"

    def __init__(self, model, tokenizer, config: OGRGConfig, device: str | torch.device = "cpu",
                 check_instruction=None):
        self.model = model.to(device).eval()
        self.tokenizer = tokenizer
        self.config = config
        self.device = torch.device(device)
        # Raises OgrgError for an instruction the model cannot have learned (words outside its
        # training vocabulary): a network always returns some mask, so it must be refused before.
        self.check_instruction = check_instruction
        self.one_region = True  # False: the thresholded mask as the network gives it (`ogrg eval --all-regions`)
        # Also ground the mirrored image with "left" and "right" swapped, and average the two mask
        # probabilities: a test-time augmentation that costs a second image in the batch (`ogrg eval --no-mirror`).
        # Off for RGS: its grasp maps come from the first view only, and its grounding measured worse with it.
        self.mirror = config.task == "rga"

    @torch.inference_mode()
    def ground(self, frame: RGBDFrame, instruction: str) -> Grounding:
        if self.check_instruction is not None:
            self.check_instruction(instruction)
        cfg = self.config
        depth = frame.depth if cfg.use_depth else None
        inputs = [prepare_frame(frame.rgb, depth, cfg.image_size)]
        texts = [instruction]
        # The frame itself is mirrored, before letterboxing, so the depth's nearest-neighbour downsampling reads
        # the other pixel of each pair: the second view differs a little more from the first.
        if self.mirror:
            inputs.append(prepare_frame(frame.rgb[:, ::-1].copy(), None if depth is None else depth[:, ::-1].copy(),
                                        cfg.image_size))
            texts.append(mirrored_instruction(instruction))
        ids, attn = tokenize(self.tokenizer, texts, cfg.max_tokens, pad_to_max=False)
        out = self.model(
            torch.stack([x.image for x in inputs]).to(self.device),
            torch.stack([x.depth for x in inputs]).to(self.device) if depth is not None else None,
            ids.to(self.device),
            attn.to(self.device),
        )
        x = inputs[0]
        logits = {k: v[0, 0].float().cpu().numpy() for k, v in out.items()}
        score = np.clip(unletterbox(expit(logits["mask"]), x.box), 0.0, 1.0)
        if self.mirror:
            mirrored = unletterbox(expit(out["mask"][1, 0].float().cpu().numpy()), inputs[1].box)[:, ::-1]
            score = 0.5 * (score + np.clip(mirrored, 0.0, 1.0))
        maps: dict[str, np.ndarray] = {}
        if cfg.task == "rgs":
            maps["quality"] = np.clip(unletterbox(logits["quality"], x.box), 0.0, 1.0)
            sin2, cos2 = unletterbox(np.stack([logits["sin2"], logits["cos2"]]), x.box)  # resize before atan2
            maps["angle"] = 0.5 * np.arctan2(sin2, cos2)
            width_in = np.clip(unletterbox(logits["width"], x.box), 0.0, None) * cfg.width_scale_px
            maps["width_px"] = width_in / x.box.scale
        mask = score >= cfg.mask_threshold
        if self.one_region:
            mask = likeliest_region(mask, score)
        return Grounding(mask=mask, score=score.astype(np.float32), maps=maps)


_SIDE = re.compile(r"\b(left|right)(most)?\b", re.IGNORECASE)


def mirrored_instruction(text: str) -> str:
    """The instruction for the left-right mirrored image: "left" and "right" (and "-most") swapped."""
    def swap(m: re.Match) -> str:
        side = "right" if m.group(1).lower() == "left" else "left"
        return side + (m.group(2) or "")
    return _SIDE.sub(swap, text)


def likeliest_region(mask: np.ndarray, score: np.ndarray) -> np.ndarray:
    """The 8-connected region of ``mask`` holding the most ``score`` (the mask itself if it has one region)."""
    labels, count = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))
    if count <= 1:
        return mask
    mass = ndimage.sum(score, labels, index=np.arange(1, count + 1))
    return labels == 1 + int(np.argmax(mass))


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


class MGNGraspPredictor:
    name = "mgn"

    def __init__(self, model, config: OGRGConfig, device: str | torch.device = "cpu"):
        self.model = model.to(device).eval()
        self.config = config
        self.device = torch.device(device)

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
        rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
        v0, u0 = rows[0], cols[0]  # search the mask's bounding box only
        window = (slice(v0, rows[-1] + 1), slice(u0, cols[-1] + 1))
        masked = np.where(mask[window][None], a[(slice(None), *window)], -1.0)
        k, v, u = np.unravel_index(int(np.argmax(masked)), masked.shape)
        v, u = v + v0, u + u0
        z = _depth_at(np.asarray(frame.depth, dtype=np.float32), int(u), int(v), mask)
        if z is None:
            return None  # no valid depth anywhere on the object: no grasp can be placed
        return PixelGrasp(
            u=float(u), v=float(v), angle=float(k) * self.config.mgn.angle_step,
            width=self.config.mgn.opening_width, depth=z, quality=float(a[k, v, u]), maps={"affordance": a},
        )


def load_grounder(path: str | Path, device: str | torch.device = "cpu", expect: str | None = None) -> OGRGGrounder:
    """An OGRGGrounder from a checkpoint (its tokenizer from the config's text source, offline)."""
    from ogrg_robot.model.backbones import load_tokenizer
    from ogrg_robot.model.checkpoint import load_ogrg

    model, config = load_ogrg(path, expect=expect, device=device)
    return OGRGGrounder(model, load_tokenizer(config.text), config, device=device)


def load_predictor(
    path: str | Path, device: str | torch.device = "cpu", expect: str | None = None
) -> MGNGraspPredictor:
    """An MGNGraspPredictor from a checkpoint holding an MGN."""
    from ogrg_robot.model.checkpoint import load_mgn

    model, config = load_mgn(path, expect=expect, device=device)
    return MGNGraspPredictor(model, config, device=device)
