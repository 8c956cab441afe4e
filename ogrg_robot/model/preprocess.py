"""Frame -> model tensors, shared by training and inference so that both see the same inputs.

Geometry: a letterbox. The frame is scaled uniformly to fit an S x S square and centred,
with padding around it. A uniform scale keeps image angles unchanged, so grasp angles mean
the same in the frame and in the model's input; pixel lengths scale by ``Letterbox.scale``.

RGB: uint8 -> [0, 1] -> ImageNet mean/std (what Swin and ResNet weights expect); padding is
0 after normalisation (the mean colour).

Depth: metric z with NaN where invalid (RGBDFrame's convention). It is resized with
nearest-neighbour (no mixing across edges or with NaN), then expressed relative to the
median valid depth of the frame, in units of DEPTH_SCALE_M, and clipped to +-DEPTH_CLIP:
``d = clip((z - median) / 0.1 m, -5, 5)``. Closer than the median (objects on a table seen
from above) is negative. Invalid pixels and padding become 0, i.e. "at the median depth",
the most likely value, so that holes do not look like edges. Relative depth makes the
input independent of the camera's height above the table.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch  # imported where tensors are made: the CLI imports this module without torch

IMAGENET_MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32)
IMAGENET_STD = np.array([0.229, 0.224, 0.225], dtype=np.float32)
DEPTH_SCALE_M = 0.1
DEPTH_CLIP = 5.0


@dataclass(frozen=True)
class Letterbox:
    """Where a frame of ``frame_w`` x ``frame_h`` lies inside the ``size`` x ``size`` model input."""

    frame_w: int
    frame_h: int
    size: int
    scale: float  # input pixels per frame pixel
    new_w: int
    new_h: int
    pad_x: int
    pad_y: int

    @classmethod
    def fit(cls, frame_h: int, frame_w: int, size: int) -> Letterbox:
        scale = min(size / frame_w, size / frame_h)
        new_w, new_h = max(1, round(frame_w * scale)), max(1, round(frame_h * scale))
        return cls(frame_w, frame_h, size, scale, new_w, new_h, (size - new_w) // 2, (size - new_h) // 2)

    def to_input(self, u: float, v: float) -> tuple[float, float]:
        """Frame pixel (u, v) -> input pixel (pixel centres map to pixel centres)."""
        return ((u + 0.5) * self.new_w / self.frame_w - 0.5 + self.pad_x,
                (v + 0.5) * self.new_h / self.frame_h - 0.5 + self.pad_y)

    def to_frame(self, u: float, v: float) -> tuple[float, float]:
        return ((u - self.pad_x + 0.5) * self.frame_w / self.new_w - 0.5,
                (v - self.pad_y + 0.5) * self.frame_h / self.new_h - 0.5)

    def content(self, array: np.ndarray) -> np.ndarray:
        """The part of an input-sized array (..., S, S) that covers the frame."""
        return array[..., self.pad_y : self.pad_y + self.new_h, self.pad_x : self.pad_x + self.new_w]


def _resize(array: np.ndarray, w: int, h: int, nearest: bool = False) -> np.ndarray:
    import cv2

    if nearest:
        interp = cv2.INTER_NEAREST
    else:
        interp = cv2.INTER_AREA if (w < array.shape[1] and h < array.shape[0]) else cv2.INTER_LINEAR
    return cv2.resize(array, (w, h), interpolation=interp)


def letterbox_array(array: np.ndarray, box: Letterbox, nearest: bool = False, fill: float = 0.0) -> np.ndarray:
    """Put an (H, W) or (H, W, C) frame-sized array into the letterbox (targets: masks nearest, maps linear)."""
    resized = _resize(array, box.new_w, box.new_h, nearest=nearest)
    if resized.ndim == 2 and array.ndim == 3:  # cv2 drops a single channel
        resized = resized[..., None]
    out = np.full((box.size, box.size) + array.shape[2:], fill, dtype=resized.dtype)
    out[box.pad_y : box.pad_y + box.new_h, box.pad_x : box.pad_x + box.new_w] = resized
    return out


def unletterbox(array: np.ndarray, box: Letterbox, nearest: bool = False) -> np.ndarray:
    """An input-sized map (S, S) or (C, S, S) back at the frame's size, (H, W) or (C, H, W)."""
    crop = box.content(np.asarray(array, dtype=np.float32))
    if crop.ndim == 2:
        return _resize(crop, box.frame_w, box.frame_h, nearest=nearest)
    return np.stack([_resize(c, box.frame_w, box.frame_h, nearest=nearest) for c in crop])


def normalise_depth(depth: np.ndarray) -> np.ndarray:
    """Metric depth (NaN = invalid) -> the model's relative depth; invalid -> 0 (see module docstring)."""
    depth = np.asarray(depth, dtype=np.float32)
    valid = np.isfinite(depth) & (depth > 0)
    out = np.zeros_like(depth)
    if valid.any():
        median = float(np.median(depth[valid]))
        out[valid] = np.clip((depth[valid] - median) / DEPTH_SCALE_M, -DEPTH_CLIP, DEPTH_CLIP)
    return out


def normalise_rgb(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 -> (3, H, W) float32, ImageNet-normalised."""
    x = (np.asarray(rgb, dtype=np.float32) / 255.0 - IMAGENET_MEAN) / IMAGENET_STD
    return np.ascontiguousarray(x.transpose(2, 0, 1))


@dataclass
class FrameTensors:
    image: torch.Tensor  # (3, S, S) float32, normalised; padding 0
    depth: torch.Tensor  # (1, S, S) float32, relative depth; invalid/padding 0
    box: Letterbox


def prepare_frame(rgb: np.ndarray, depth: np.ndarray | None, size: int) -> FrameTensors:
    """The model inputs for one frame: letterboxed, normalised RGB and depth at ``size`` x ``size``."""
    import torch

    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must be (H, W, 3), got {rgb.shape}")
    box = Letterbox.fit(rgb.shape[0], rgb.shape[1], size)
    image = np.zeros((3, size, size), np.float32)
    image[:, box.pad_y : box.pad_y + box.new_h, box.pad_x : box.pad_x + box.new_w] = normalise_rgb(
        _resize(rgb, box.new_w, box.new_h)
    )
    d = np.zeros((1, size, size), np.float32)
    if depth is not None:
        small = _resize(np.asarray(depth, dtype=np.float32), box.new_w, box.new_h, nearest=True)
        d[0, box.pad_y : box.pad_y + box.new_h, box.pad_x : box.pad_x + box.new_w] = normalise_depth(small)
    return FrameTensors(torch.from_numpy(image), torch.from_numpy(d), box)


def tokenize(tokenizer, texts: list[str], max_tokens: int, pad_to_max: bool = True):
    """(input_ids, attention_mask), both (B, L) int64, truncated to ``max_tokens``.

    L is ``max_tokens`` (fixed shapes for training), or with ``pad_to_max=False`` the longest
    sentence's length: the model ignores padding, so the outputs are the same and a short
    instruction costs less (inference).
    """
    padding = "max_length" if pad_to_max else "longest"
    enc = tokenizer(list(texts), padding=padding, truncation=True, max_length=max_tokens, return_tensors="pt")
    return enc["input_ids"], enc["attention_mask"]
