"""RGS metrics by CROG's own rules (HilbertXu/CROG: utils/grasp_eval.py, engine/crog_engine.py), to compare with
its published numbers. ``ogrg rgs eval --metric crog``; ``--metric paper`` is ``grasp.metrics`` (exact geometry).

What CROG's code does, and this module with it:
- rectangle IoU on pixels: the corners (``cv2.boxPoints``, truncated to int) are rasterized into a 480x640 image
  by ``skimage.draw.polygon(x, y, shape=(480, 640))``, which takes x as the *row*, so every pixel at x >= 480 is
  dropped (a rectangle past x = 480 has no area: IoU 0) and y >= 480 is dropped after it;
- the angle rule: a pair is rejected only when |a-b| > 30 and |a+b| > 30 degrees (angles in (-90, 90]), which
  accepts +45 against -45 (perpendicular grasps);
- the ground truth's height set to 20 px and its width clipped to [0, 100] px; the prediction's height is 20;
- J@N: the best IoU over every (prediction, ground truth) pair that passes the angle rule is > 0.25;
- a sigmoid on the quality and width maps before peak finding, and the mask thresholded at > 0.35;
- mask IoU per sample as intersection / (union + 1e-6) (an empty pair scores 0).

scikit-image is not installed here, so the polygons are rasterized with ``cv2.fillPoly``, which also fills the
pixels on the polygon's outline (skimage keeps those whose centre passes its crossing test): a rectangle covers
about one pixel row and column more, and IoUs differ from CROG's by a little. The clipping is CROG's.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from ogrg_robot.grasp.metrics import IOU_THRESHOLD, RgsScores, angles_close
from ogrg_robot.grasp.rectangles import GraspRect

IMAGE_SHAPE = (480, 640)  # rows, columns: OCID-VLG's frames, as CROG passes them to skimage
MASK_THRESHOLD = 0.35
HEIGHT_PX = 20.0
MAX_WIDTH_PX = 100.0
ANY_N = 5


def rasterize(rect: GraspRect, shape: tuple[int, int] = IMAGE_SHAPE) -> np.ndarray:
    """The boolean (shape[0], shape[0]) pixels CROG counts for a rectangle: x < shape[0] and y < shape[0]."""
    corners = np.trunc(rect.corners()).astype(np.int32)  # np.int0 truncates toward zero
    # skimage.draw.polygon(x, y, shape) clips x to shape[0] and y to shape[1]; CROG then keeps y < shape[0] and
    # indexes area[y, x]: an image of x < 480 and y < 480. cv2 draws (column, row) points and clips to the image.
    image = np.zeros((shape[0], min(shape)), dtype=np.uint8)
    cv2.fillPoly(image, [corners.reshape(-1, 1, 2)], 1)
    return image.astype(bool)


def crog_rect_iou(pred: GraspRect, gt: GraspRect) -> float:
    """CROG's calculate_iou without its angle test: the rasterized pixels' IoU (0 when neither has any)."""
    a, b = rasterize(pred), rasterize(gt)
    union = int(np.logical_or(a, b).sum())
    return int(np.logical_and(a, b).sum()) / union if union > 0 else 0.0


def crog_match_iou(pred: GraspRect, gt: GraspRect) -> float:
    """calculate_iou: 0 where the angle rule rejects the pair, else the rasterized IoU."""
    if not angles_close(pred.angle, gt.angle, reference_angle_test=True):
        return 0.0
    return crog_rect_iou(pred, gt)


def crog_jaccard_hit(preds: Sequence[GraspRect], gts: Sequence[GraspRect], top_n: int) -> bool:
    """calculate_jacquard_index on the first ``top_n`` predictions (best first)."""
    targets = [g.replace(height=HEIGHT_PX, width=float(np.clip(g.width, 0.0, MAX_WIDTH_PX))) for g in gts]
    chosen = [p.replace(height=HEIGHT_PX) for p in list(preds)[:top_n]]
    best = max((crog_match_iou(p, g) for g in targets for p in chosen), default=0.0)
    return best > IOU_THRESHOLD


def crog_mask_iou(pred: np.ndarray, gt: np.ndarray) -> tuple[float, int, int]:
    """(IoU as CROG computes it, intersection, union) of two boolean masks."""
    pred, gt = np.asarray(pred, dtype=bool), np.asarray(gt, dtype=bool)
    if pred.shape != gt.shape:
        raise ValueError(f"mask shapes differ: {pred.shape} vs {gt.shape}")
    inter, union = int(np.logical_and(pred, gt).sum()), int(np.logical_or(pred, gt).sum())
    return inter / (union + 1e-6), inter, union


class CrogScores(RgsScores):
    """RgsScores with CROG's rules: its mask IoU, its J@1 (the top peak) and J@Any (the top five)."""

    def add(self, pred_mask: np.ndarray, gt_mask: np.ndarray, preds: Sequence[GraspRect],
            gts: Sequence[GraspRect]) -> None:
        iou, inter, union = crog_mask_iou(pred_mask, gt_mask)
        self.ious.append(iou)
        self.intersections += inter
        self.unions += union
        self.j1.append(crog_jaccard_hit(preds, gts, 1))
        self.j_any.append(crog_jaccard_hit(preds, gts, ANY_N))
