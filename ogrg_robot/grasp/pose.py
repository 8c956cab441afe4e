"""From a planar grasp in the image to a 6-D tool pose in the robot base frame."""

from __future__ import annotations

import numpy as np

from ogrg_robot.hardware import CameraIntrinsics
from ogrg_robot.perception import PixelGrasp


def pixel_to_camera(u: float, v: float, z: float, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Back-project pixel (u, v) at metric depth z into the camera frame."""
    return np.array([(u - intrinsics.cx) * z / intrinsics.fx, (v - intrinsics.cy) * z / intrinsics.fy, z])


def top_down_pose(p_base: np.ndarray, closing_dir_base: np.ndarray) -> np.ndarray:
    """T_base_tool for a vertical grasp: tool z points down, fingers close along tool y."""
    y = np.array([closing_dir_base[0], closing_dir_base[1], 0.0])
    norm = np.linalg.norm(y)
    if norm < 1e-9:
        raise ValueError("closing direction is vertical; a top-down grasp needs a horizontal one")
    y /= norm
    z = np.array([0.0, 0.0, -1.0])
    x = np.array([-y[1], y[0], 0.0])  # y x z, written out: np.cross takes 27 us, and the checked pick asks often
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = p_base
    return T


# How far below the seen surface the fingers' centre closes (the fingertips go 1.1 cm further). 2.5 cm took the
# fingertips past the widest part of a 7 cm ball or can-sized object, where the open hand leaves 1-4 mm a side:
# most grasps lost in the shifted domain were the open fingers landing on the object's own top (experiments.md).
FINGER_DEPTH_M = 0.015
# The depth of every collected grasp attempt (the labels of the shipped MGN and the RGS fixture): kept, so that a
# collection made again writes the same labels.
LABEL_FINGER_DEPTH_M = 0.025


def grasp_pose_in_base(
    grasp: PixelGrasp,
    intrinsics: CameraIntrinsics,
    T_base_camera: np.ndarray,
    table_z: float = 0.0,
    depth_into_object: float = FINGER_DEPTH_M,
    min_height: float = 0.015,
) -> np.ndarray:
    """T_base_tool for ``grasp``: the fingers' centre goes below the seen surface.

    The camera sees the top of the object; the fingers close ``depth_into_object`` below
    it, but never lower than half the object's height above the table nor below
    ``min_height`` (the fingertips must clear the table).
    """
    R = T_base_camera[:3, :3]
    p_surface = R @ pixel_to_camera(grasp.u, grasp.v, grasp.depth, intrinsics) + T_base_camera[:3, 3]
    # The closing direction: a short step along the angle in the image, back-projected.
    step = 10.0
    du, dv = np.cos(grasp.angle) * step, -np.sin(grasp.angle) * step
    p_step = R @ pixel_to_camera(grasp.u + du, grasp.v + dv, grasp.depth, intrinsics) + T_base_camera[:3, 3]
    height = p_surface[2] - table_z
    grasp_height = max(min_height, height - depth_into_object, height / 2)
    p_grasp = np.array([p_surface[0], p_surface[1], table_z + grasp_height])
    return top_down_pose(p_grasp, p_step - p_surface)
