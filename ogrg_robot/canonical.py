"""The model's view: any calibrated RGB-D frame re-projected into one virtual look-down camera.

The grounder and the MGN learned from a camera straight above the workspace, whose image
axes are the base frame's (image top = base +x, image left = base +y). A lab's camera is
tilted, higher or turned. Through depth and ``T_base_camera`` every pixel is a point in the
base frame, so the frame can be re-drawn as the look-down camera would have seen it; the
network, its flipped views and the image-sense words then mean what they meant in training,
and a grasp found in the re-drawn frame maps back to the base frame through the virtual
camera's own pose (``grasp_pose_in_base`` with the frame's intrinsics and pose).

What the real camera could not see (behind tall objects) is drawn as the table: depth on
the table plane, the colour of the nearest bare table the camera saw, no object in the segmentation.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ogrg_robot.hardware import CameraIntrinsics, RGBDFrame
from ogrg_robot.sim.camera import DEFAULT_POSITION, intrinsics_from_fov, look_down_pose

# Sampling gaps closer than this to a seen pixel are filled from it (a tilted or farther
# camera leaves a grid of one-pixel holes); larger holes are occlusions, drawn as table.
GAP_FILL_PX = 2.0
TABLE_TOLERANCE_M = 0.01  # a seen point this close to the table plane is bare table
SURFACE_M = 0.006  # points this close behind a pixel's nearest one are the same surface: averaged
# A median over this many pixels smooths the re-drawn depth (stereo noise cost 15 points of grasp success;
# chosen on validation cases, docs/experiments.md).
MEDIAN_PX = 5
# The same size of median on the camera's own depth image first, where neighbouring pixels are one surface: a
# tilted or far camera's noise (6-10 mm at 1 m for a D435) otherwise scatters points of an object's top past its
# edge, and the nearest-point rule draws them as a fringe of object around it (docs/experiments.md).
CAMERA_MEDIAN_PX = 5


@dataclass(frozen=True)
class CanonicalView:
    """A virtual camera: ``T_base_view`` (OpenCV convention) and its pinhole ``intrinsics``."""

    T_base_view: np.ndarray
    intrinsics: CameraIntrinsics
    table_z: float = 0.0

    @classmethod
    def look_down(cls, table_z: float = 0.0, size: tuple[int, int] = (320, 240)) -> CanonicalView:
        """The training camera: straight down over the workspace centre, 0.75 m above the table."""
        x, y, height = DEFAULT_POSITION
        return cls(look_down_pose((x, y, table_z + height)), intrinsics_from_fov(*size), table_z)

    def sees_like(self, frame: RGBDFrame, tol_m: float = 1e-4) -> bool:
        """True when ``frame`` already comes from this camera (same pixels, pose within ``tol_m``)."""
        k, v = frame.intrinsics, self.intrinsics
        same_k = np.allclose([k.fx, k.fy, k.cx, k.cy, k.width, k.height], [v.fx, v.fy, v.cx, v.cy, v.width, v.height],
                             atol=1e-6)
        return bool(same_k and np.allclose(frame.T_base_camera, self.T_base_view, atol=tol_m))

    def apply(self, frame: RGBDFrame) -> RGBDFrame:
        """``frame`` as this camera would see it; the frame itself when it already does."""
        if self.sees_like(frame):
            return frame
        return reproject(frame, self.T_base_view, self.intrinsics, self.table_z)


def reproject(frame: RGBDFrame, T_base_view: np.ndarray, view: CameraIntrinsics, table_z: float = 0.0) -> RGBDFrame:
    """Re-draw ``frame`` from a camera at ``T_base_view`` with ``view`` intrinsics (z-buffered point splat)."""
    from scipy import ndimage

    k = frame.intrinsics
    camera_depth = median_valid(frame.depth, CAMERA_MEDIAN_PX)
    vs, us = np.nonzero(np.isfinite(camera_depth) & (camera_depth > 0))
    z = camera_depth[vs, us].astype(np.float64)
    x, y = (us - k.cx) / k.fx * z, (vs - k.cy) / k.fy * z
    T_view_camera = np.linalg.inv(T_base_view) @ np.asarray(frame.T_base_camera, dtype=float)
    # The rotation written out, not as a matrix product: BLAS threads in worker processes sharing two cores
    # spun for minutes on this product of a few hundred thousand points.
    R, t = T_view_camera[:3, :3], T_view_camera[:3, 3]
    xv, yv, zv = (R[i, 0] * x + R[i, 1] * y + R[i, 2] * z + t[i] for i in range(3))
    ahead = zv > 1e-6
    u2 = np.round(view.fx * xv / np.where(ahead, zv, 1.0) + view.cx).astype(np.int64)
    v2 = np.round(view.fy * yv / np.where(ahead, zv, 1.0) + view.cy).astype(np.int64)
    keep = ahead & (u2 >= 0) & (u2 < view.width) & (v2 >= 0) & (v2 < view.height)
    src = np.flatnonzero(keep)
    target = v2[src] * view.width + u2[src]
    # The nearest point per target pixel (in order of depth, each pixel's first) decides what the pixel shows;
    # its depth and colour are the mean of the points within SURFACE_M behind it (one surface, less noise).
    order = np.argsort(zv[src], kind="stable")
    pixels, first, inverse = np.unique(target[order], return_index=True, return_inverse=True)
    chosen = src[order[first]]
    z_sorted = zv[src[order]]
    near = z_sorted <= z_sorted[first][inverse] + SURFACE_M
    count = np.bincount(inverse, weights=near, minlength=len(pixels))
    z_mean = np.bincount(inverse, weights=np.where(near, z_sorted, 0.0), minlength=len(pixels)) / count
    colours = frame.rgb[vs[src[order]], us[src[order]]].astype(np.float64)
    rgb_mean = np.stack([np.bincount(inverse, weights=np.where(near, colours[:, c], 0.0), minlength=len(pixels))
                         for c in range(3)], axis=1) / count[:, None]

    h, w = view.height, view.width
    rows, cols = np.divmod(pixels, w)
    depth = np.full((h, w), np.nan, dtype=np.float32)
    depth[rows, cols] = z_mean
    rgb = np.zeros((h, w, 3), dtype=np.uint8)
    rgb[rows, cols] = np.clip(np.round(rgb_mean), 0, 255).astype(np.uint8)
    seen = np.zeros((h, w), dtype=bool)
    seen[rows, cols] = True
    segmentation = None
    if frame.segmentation is not None:
        segmentation = np.full((h, w), -1, dtype=np.int32)
        segmentation[rows, cols] = frame.segmentation[vs[chosen], us[chosen]]

    if seen.any() and not seen.all():
        distance, (iy, ix) = ndimage.distance_transform_edt(~seen, return_indices=True)
        gap = ~seen & (distance <= GAP_FILL_PX)
        rgb = np.where(gap[..., None], rgb[iy, ix], rgb)
        depth = np.where(gap, depth[iy, ix], depth)
        if segmentation is not None:
            segmentation = np.where(gap, segmentation[iy, ix], segmentation)
        hole = np.isnan(depth)
        if hole.any():  # occluded: the table, coloured as the nearest bare table seen
            table = _table_depth(T_base_view, view, table_z)
            depth = np.where(hole, table, depth).astype(np.float32)
            bare = ~hole & (depth >= table - TABLE_TOLERANCE_M)
            source = bare if bare.any() else ~hole
            _, (ty, tx) = ndimage.distance_transform_edt(~source, return_indices=True)
            rgb = np.where(hole[..., None], rgb[ty, tx], rgb)
    if MEDIAN_PX > 1:  # sensor noise off the surfaces: a median keeps the objects' edges where they are
        depth = ndimage.median_filter(depth, size=MEDIAN_PX, mode="nearest").astype(np.float32)
    return replace(frame, rgb=rgb, depth=depth, intrinsics=view, T_base_camera=np.array(T_base_view, dtype=float),
                   segmentation=segmentation)


def median_valid(depth: np.ndarray, size: int) -> np.ndarray:
    """A ``size`` x ``size`` median of ``depth`` over its valid pixels; pixels without a reading stay without one.

    Each missing reading stands in as its nearest valid neighbour for the median's sake, so that a hole next to an
    edge neither moves the edge nor pulls the surface beside it."""
    from scipy import ndimage

    valid = np.isfinite(depth) & (depth > 0)
    if size <= 1 or not valid.any():
        return depth
    filled = depth
    if not valid.all():
        _, (iy, ix) = ndimage.distance_transform_edt(~valid, return_indices=True)
        filled = depth[iy, ix]
    smoothed = ndimage.median_filter(filled, size=size, mode="nearest")
    return np.where(valid, smoothed, depth).astype(depth.dtype)


def _table_depth(T_base_view: np.ndarray, view: CameraIntrinsics, table_z: float) -> np.ndarray:
    """Depth (z along the view's axis) of the table plane ``z = table_z`` at every pixel; NaN where it is not ahead."""
    vv, uu = np.mgrid[0:view.height, 0:view.width].astype(np.float64)
    R, t = T_base_view[:3, :3], T_base_view[:3, 3]
    ray_z = R[2, 0] * (uu - view.cx) / view.fx + R[2, 1] * (vv - view.cy) / view.fy + R[2, 2]  # base z per unit depth
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = (table_z - t[2]) / ray_z
    return np.where(depth > 0, depth, np.nan)
