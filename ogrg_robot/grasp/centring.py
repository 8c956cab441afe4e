"""Centre a grasp across the object on the object's top, the part of it that every camera sees.

A camera beside the table sees an object's near side and its top; its far side is hidden. The
mask then covers the near part, a grasp picked on it lies towards the camera, and the far finger
comes down on the object's own hidden far half (on a 55-degree rig, 1-2 cm off a ball's centre; the
Panda's open fingers leave 1-2 mm a side around a 7 cm ball). The top of a ball, a can, a box or a
cup's rim is seen from any camera over the table, and its middle is the object's middle: so the
grasp is moved along its closing direction to the middle of the object's highest points under the
fingers' path. Straight down, the grasp is already there and barely moves.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ogrg_robot.grasp.pose import grasp_pose_in_base
from ogrg_robot.hardware import RGBDFrame
from ogrg_robot.perception import PixelGrasp

PATH_HALF_WIDTH_M = 0.01  # the object's points this close to the fingers' closing line are under their path
# The top: points within this of the path's highest (its TOP_PERCENTILE-th height: one noisy pixel is not it).
# A thin band, so that a ball's top stays whole in view: a 55-degree camera sees a 7 cm ball's top 1.8 cm past its
# centre, and a 3 mm band reaches 1.4 cm from it (a 1 cm band, 2.4 cm, is cut on the far side and left the grasps
# 1 cm short; docs/experiments.md).
TOP_BAND_M = 0.003
TOP_PERCENTILE = 98
MAX_SHIFT_M = 0.03  # never further than this: a mask reaching onto a taller neighbour must not drag the grasp off
MIN_POINTS = 5


def centre_on_top(grasp: PixelGrasp, frame: RGBDFrame, points: np.ndarray, pixels: np.ndarray,
                  table_z: float = 0.0) -> PixelGrasp:
    """``grasp`` moved along its closing direction to the middle of the object's top under the fingers' path.

    ``points`` (N, 3): the object's base-frame points, ``pixels`` (N, 2): their (u, v) in ``frame`` (both as
    ``geometric.ObjectPoints`` gives them). The new grasp is the object pixel nearest that middle, at its own depth;
    the rotation and width are kept. Too few points under the path: ``grasp`` as it was."""
    if len(points) < MIN_POINTS:
        return grasp
    T = grasp_pose_in_base(grasp, frame.intrinsics, frame.T_base_camera, table_z=table_z)
    closing, along, centre = T[:2, 1], T[:2, 0], T[:2, 3]
    rel = points[:, :2] - centre
    path = np.flatnonzero(np.abs(rel @ along) <= PATH_HALF_WIDTH_M)
    if len(path) < MIN_POINTS:
        return grasp
    heights = points[path, 2]
    top = path[heights >= np.percentile(heights, TOP_PERCENTILE) - TOP_BAND_M]
    across = rel[top] @ closing
    shift = float(np.clip(0.5 * (across.min() + across.max()), -MAX_SHIFT_M, MAX_SHIFT_M))
    middle = centre + shift * closing
    i = top[int(np.argmin(((points[top, :2] - middle) ** 2).sum(axis=1)))]
    u, v = (int(c) for c in pixels[i])
    return dataclasses.replace(grasp, u=float(u), v=float(v), depth=float(frame.depth[v, u]))
