"""Test-time views: the grounder on flipped copies of the frame, its mask probabilities averaged.

``FlipViewsGrounder(grounder, flips)`` wraps an ``OGRGGrounder`` (as detectron2's ``GeneralizedRCNNWithTTA``
wraps a model): each view flips the image and depth ("h": mirrored left-right, "v": upside down) and the
instruction's words to match ("left" <-> "right", "top" <-> "bottom", ...), all views of all texts run in one
batch of the inner grounder's network, each probability map is flipped back and the views are averaged. The
inner grounder then turns the averaged scores into its grounding (threshold, region, relations). An RGS
model's grasp maps come from the first view, the frame itself.
"""

from __future__ import annotations

import re

import numpy as np

from ogrg_robot.hardware import RGBDFrame
from ogrg_robot.model.inference import OGRGGrounder, TextScores, first_logits, mask_probability
from ogrg_robot.model.inference_config import VIEWS
from ogrg_robot.model.preprocess import unletterbox
from ogrg_robot.perception import Grounder, Grounding

_SIDE = re.compile(r"\b(left|right)(most)?\b", re.IGNORECASE)
_UPSIDE_DOWN = {"top": "bottom", "bottom": "top", "upper": "lower", "lower": "upper", "topmost": "bottommost",
                "bottommost": "topmost", "uppermost": "lowermost", "lowermost": "uppermost", "above": "below",
                "below": "above", "under": "above", "beneath": "above", "underneath": "above"}
_VERTICAL = re.compile(r"\b(" + "|".join(_UPSIDE_DOWN) + r")\b", re.IGNORECASE)


def mirrored_instruction(text: str) -> str:
    """The instruction for the left-right mirrored image: "left" and "right" (and "-most") swapped."""
    def swap(m: re.Match[str]) -> str:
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


class FlipViewsGrounder:
    """``grounder`` with its mask probabilities averaged over the flipped ``views`` (the first: the frame)."""

    def __init__(self, grounder: OGRGGrounder, views: tuple[str, ...]) -> None:
        if not views or views[0] != "":
            raise ValueError(f"the first view must be the frame itself (''), got {views}")
        self.grounder = grounder
        self.views = views
        self.name = grounder.name

    def ground(self, frame: RGBDFrame, instruction: str) -> Grounding:
        return self.grounder.ground_scored(frame, instruction, self.scores)

    def scores(self, frame: RGBDFrame, texts: list[str]) -> TextScores:
        """Each text on every view, in one batch: per text its probability averaged over the views."""
        # The frame itself is flipped, before letterboxing, so the depth's nearest-neighbour downsampling
        # reads other pixels: the views differ a little more from each other.
        inputs = [self.grounder.prepare(flipped(frame.rgb, view), flipped(frame.depth, view)) for view in self.views]
        out = self.grounder.forward(inputs, [flipped_instruction(text, view) for text in texts for view in self.views])
        probability = mask_probability(out).reshape(len(texts), len(self.views), *out["mask"].shape[-2:])
        scores = [np.mean([flipped(np.clip(unletterbox(p, view_input.box), 0.0, 1.0), view)  # flipped back
                           for p, view_input, view in zip(per_view, inputs, self.views)], axis=0)
                  for per_view in probability]
        return TextScores(scores, inputs[0], first_logits(out))


def with_views(grounder: OGRGGrounder) -> Grounder:
    """``grounder`` wrapped in the test-time views its inference config names (itself for "none")."""
    views = VIEWS[grounder.inference.views_for(grounder.config.task)]
    return FlipViewsGrounder(grounder, views) if len(views) > 1 else grounder
