"""The scene's objects from depth alone, numbered on a picture, so an operator can name the right one.

No learning: the frame's points are taken into the robot base frame, the table is the plane fitted
to the most common height, and the objects are the connected regions of pixels standing above it
(``scipy.ndimage.label``). The numbering is deterministic (left to right by centre, then top to
bottom), so the picture saved after a trial and a later ``ogrg trials label ID --object N`` agree.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import RGBDFrame

ABOVE_TABLE_M = 0.008  # a point this far above the table plane belongs to an object (depth noise stays below)
TABLE_BAND_M = 0.01  # points this close to the most common height are the table's, for the plane fit
MIN_OBJECT_PIXELS = 40  # smaller regions are noise, edges or crumbs


def base_points(frame: RGBDFrame) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, 3) base-frame points and the (H, W) mask of valid depth."""
    k = frame.intrinsics
    z = np.asarray(frame.depth, dtype=float)
    valid = np.isfinite(z) & (z > 0)
    z = np.where(valid, z, 0.0)
    vs, us = np.mgrid[0:z.shape[0], 0:z.shape[1]]
    camera = np.stack([(us - k.cx) * z / k.fx, (vs - k.cy) * z / k.fy, z], axis=-1)
    T = np.asarray(frame.T_base_camera, dtype=float)
    return camera @ T[:3, :3].T + T[:3, 3], valid


def height_above_table(frame: RGBDFrame) -> tuple[np.ndarray, np.ndarray]:
    """Each pixel's height above the fitted table plane (m) and the valid-depth mask."""
    points, valid = base_points(frame)
    if valid.sum() < 3:
        raise OgrgError("the frame has almost no valid depth: the objects cannot be told from the table")
    z = points[..., 2][valid]
    counts, edges = np.histogram(z, bins=max(10, int((z.max() - z.min()) / 0.005) + 1))
    table_z = 0.5 * (edges[np.argmax(counts)] + edges[np.argmax(counts) + 1])
    band = valid & (np.abs(points[..., 2] - table_z) < TABLE_BAND_M)
    xy = points[band][:, :2]
    # z = a x + b y + c through the table's points: a slightly tilted calibration still finds the table
    design = np.column_stack([xy, np.ones(len(xy))])
    coef, *_ = np.linalg.lstsq(design, points[band][:, 2], rcond=None)
    plane = points[..., 0] * coef[0] + points[..., 1] * coef[1] + coef[2]
    return np.where(valid, points[..., 2] - plane, 0.0), valid


def segment_objects(frame: RGBDFrame) -> list[np.ndarray]:
    """Boolean masks of the objects standing on the table, in their picture order (number = index + 1)."""
    from scipy import ndimage

    height, valid = height_above_table(frame)
    above = ndimage.binary_opening(valid & (height > ABOVE_TABLE_M), iterations=1)
    labels, n = ndimage.label(above)
    masks = [labels == i for i in range(1, n + 1)]
    masks = [m for m in masks if m.sum() >= MIN_OBJECT_PIXELS]
    centres = [np.argwhere(m).mean(axis=0) for m in masks]  # (v, u)
    order = sorted(range(len(masks)), key=lambda i: (round(float(centres[i][1])), round(float(centres[i][0]))))
    return [masks[i] for i in order]


def outlined_picture(frame: RGBDFrame, masks: list[np.ndarray], path: Path,
                     highlight: np.ndarray | None = None) -> Path:
    """``frame`` as a PNG with each object outlined and its number (1, 2, ...) on it; ``highlight`` (the grounded
    mask) tinted, so the operator sees what the robot chose."""
    import cv2

    from ogrg_robot.pictures import draw_number, save_picture

    image = np.ascontiguousarray(frame.rgb[:, :, ::-1]).copy()  # OpenCV draws and writes BGR
    if highlight is not None and highlight.shape == image.shape[:2]:
        image[highlight] = (0.5 * image[highlight] + 0.5 * np.array([200, 0, 255])).astype(np.uint8)
    for number, mask in enumerate(masks, 1):
        contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(image, contours, -1, (0, 255, 255), 2)
        v, u = (int(round(float(c))) for c in np.argwhere(mask).mean(axis=0))
        draw_number(image, u, v, number)
    return save_picture(image, path)
