"""The MGN's window around the grounded object: a square of the frame, a fixed size in metres, scaled to the input.

Not in the paper, whose MGN sees the whole frame (``MGNConfig.crop_m`` = 0, the letterbox of preprocess.py). On the
simulated rig the whole 320 x 240 frame letterboxed into 112 px leaves one stride-4 output cell per 23 mm, about
two cells across a 7 cm object, while the hand leaves 1-4 mm a side. A window of ``crop_m`` (0.22 m: the open
hand and what is around it) centred on the mask gives cells of about 8 mm for the same computation.

The window is square, so angles mean the same in the frame and the input (as with the letterbox). RGB and depth
are normalised on the whole frame first (depth relative to the frame's median, as without a window), then
sampled into the window: RGB bilinear, depth and mask nearest; outside the frame is 0 (the mean colour, "at the
median depth", no mask), as the letterbox's padding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ogrg_robot.model.preprocess import normalise_depth, normalise_rgb

# The window is at least this much wider than the mask's bounding box, so a long object keeps its ends.
MARGIN = 1.25


@dataclass(frozen=True)
class CropBox:
    """A square window of a ``frame_w`` x ``frame_h`` frame (top-left corner (x0, y0) and ``side``, in frame
    pixels, edges not centres) that the ``size`` x ``size`` model input shows."""

    frame_w: int
    frame_h: int
    size: int
    x0: float
    y0: float
    side: float

    @property
    def scale(self) -> float:
        """Input pixels per frame pixel."""
        return self.size / self.side

    @classmethod
    def around(cls, mask: np.ndarray, depth: np.ndarray, fx: float, size: int, side_m: float,
               jitter: tuple[float, float] = (0.0, 0.0)) -> CropBox:
        """The window of ``side_m`` metres (at the mask's median depth) centred on the mask's bounding box.

        ``jitter``: the centre moved by these fractions of the side (training, so the MGN does not learn that
        the object is always in the middle).
        """
        h, w = mask.shape
        rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
        if not rows.size:
            return cls(w, h, size, 0.0, 0.0, float(max(w, h)))
        valid = depth[mask & np.isfinite(depth) & (depth > 0)]
        anywhere = depth[np.isfinite(depth) & (depth > 0)]
        z = float(np.median(valid)) if valid.size else float(np.median(anywhere)) if anywhere.size else 1.0
        extent = max(rows[-1] + 1 - rows[0], cols[-1] + 1 - cols[0])
        side = max(side_m * fx / z, MARGIN * extent)
        cx = (cols[0] + cols[-1] + 1) / 2 + jitter[0] * side
        cy = (rows[0] + rows[-1] + 1) / 2 + jitter[1] * side
        return cls(w, h, size, float(cx - side / 2), float(cy - side / 2), float(side))

    def matrix(self) -> np.ndarray:
        """The 2 x 3 affine map from frame pixel centres to input pixel centres (cv2's convention)."""
        s = self.scale
        return np.array([[s, 0.0, (0.5 - self.x0) * s - 0.5], [0.0, s, (0.5 - self.y0) * s - 0.5]])

    def to_input(self, u: float, v: float) -> tuple[float, float]:
        s = self.scale
        return (u + 0.5 - self.x0) * s - 0.5, (v + 0.5 - self.y0) * s - 0.5

    def sample(self, array: np.ndarray, nearest: bool = False) -> np.ndarray:
        """An (H, W) or (H, W, C) frame-sized array as the window shows it, (S, S) or (S, S, C); outside is 0."""
        import cv2

        flags = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
        out = cv2.warpAffine(np.ascontiguousarray(array), self.matrix(), (self.size, self.size), flags=flags,
                             borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        return out[..., None] if out.ndim == 2 and array.ndim == 3 else out

    def to_frame_maps(self, maps: np.ndarray) -> np.ndarray:
        """Input-sized maps (C, S, S) back at the frame's size (C, H, W); 0 outside the window."""
        import cv2

        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
        return np.stack([cv2.warpAffine(np.ascontiguousarray(m, dtype=np.float32), self.matrix(),
                                        (self.frame_w, self.frame_h), flags=flags,
                                        borderMode=cv2.BORDER_CONSTANT, borderValue=0) for m in maps])


def crop_inputs(rgb: np.ndarray, depth: np.ndarray, mask: np.ndarray, box: CropBox
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The MGN's (3, S, S) image, (1, S, S) depth and (1, S, S) mask, float32, in window ``box``."""
    image = box.sample(normalise_rgb(rgb).transpose(1, 2, 0)).transpose(2, 0, 1)
    d = box.sample(normalise_depth(depth), nearest=True)[None]
    m = box.sample(np.asarray(mask, dtype=np.float32), nearest=True)[None]
    return (np.ascontiguousarray(image, dtype=np.float32), d.astype(np.float32), m.astype(np.float32))
