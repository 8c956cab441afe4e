"""Planar grasp rectangles (5-DoF in the image) and their geometry.

A rectangle is centred at pixel (x, y); ``width`` is the gripper opening, measured along
the closing direction, and ``height`` is the jaw size across it. ``angle`` is the closing
direction in radians, counter-clockwise from the image x axis *as seen in the image* (v
points down, so a direction (du, dv) has angle atan2(-dv, du)), the same convention as
``ogrg_robot.perception.PixelGrasp``. A grasp and its 180-degree turn are the same grasp,
so angles are kept in [-pi/2, pi/2).

Corner points follow the Cornell / OCID-Grasp order that OCID-VLG stores: p1->p2 is a jaw
(``height``), p1->p4 runs along the closing direction (``width``), and the centre is the
midpoint of p1 and p3.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np

JAW_SIZE_M = 0.02  # the jaw size of a grasp rectangle, metres: the fin-ray finger's width


def wrap_half_turn(angle: float | np.ndarray) -> float | np.ndarray:
    """An angle in radians folded into [-pi/2, pi/2): grasps are symmetric under a half turn."""
    wrapped = (np.asarray(angle, dtype=float) + np.pi / 2) % np.pi - np.pi / 2
    return wrapped if np.ndim(angle) else float(wrapped)


@dataclass(frozen=True)
class GraspRect:
    x: float  # centre, pixels (column)
    y: float  # centre, pixels (row)
    angle: float  # closing direction, rad, CCW as seen in the image, in [-pi/2, pi/2)
    width: float  # opening along the closing direction, pixels
    height: float  # jaw size across the closing direction, pixels

    def __post_init__(self) -> None:
        object.__setattr__(self, "angle", wrap_half_turn(self.angle))

    @property
    def closing_direction(self) -> np.ndarray:
        """Unit vector (du, dv) in image coordinates along which the fingers close."""
        return np.array([np.cos(self.angle), -np.sin(self.angle)])

    def corners(self) -> np.ndarray:
        """(4, 2) corner points p1..p4 as (u, v), in the OCID order (see the module doc)."""
        d = self.closing_direction * self.width
        n = np.array([-self.closing_direction[1], self.closing_direction[0]]) * self.height
        p1 = np.array([self.x, self.y]) - d / 2 - n / 2
        return np.stack([p1, p1 + n, p1 + n + d, p1 + d])

    def scaled(self, sx: float, sy: float | None = None, dx: float = 0.0, dy: float = 0.0) -> "GraspRect":
        """The rectangle under the map u' = sx*u + dx, v' = sy*v + dy (isotropic: sy = sx)."""
        sy = sx if sy is None else sy
        if not np.isclose(sx, sy):
            raise ValueError("GraspRect.scaled supports isotropic scaling only; a stretch would shear the rectangle")
        return GraspRect(self.x * sx + dx, self.y * sy + dy, self.angle, self.width * sx, self.height * sx)

    def replace(self, **changes: float) -> "GraspRect":
        values = {k: getattr(self, k) for k in ("x", "y", "angle", "width", "height")}
        values.update(changes)
        return GraspRect(**values)

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.angle, self.width, self.height])

    @classmethod
    def from_array(cls, row: Iterable[float]) -> "GraspRect":
        x, y, angle, width, height = (float(v) for v in row)
        return cls(x, y, angle, width, height)

    @classmethod
    def from_corners(cls, points: np.ndarray) -> "GraspRect":
        """From (4, 2) corner points in the OCID order; a slightly non-rectangular quad is averaged."""
        p = np.asarray(points, dtype=float).reshape(4, 2)
        centre = (p[0] + p[2]) / 2
        along = ((p[3] - p[0]) + (p[2] - p[1])) / 2  # closing direction, averaged over both long edges
        across = ((p[1] - p[0]) + (p[2] - p[3])) / 2
        width = float(np.linalg.norm(along))
        height = float(np.linalg.norm(across))
        angle = float(np.arctan2(-along[1], along[0]))
        return cls(float(centre[0]), float(centre[1]), angle, width, height)


def rects_from_corners(points: np.ndarray | list) -> list[GraspRect]:
    """(N, 4, 2) corner points (as OCID-VLG's ``grasps`` field holds them) to rectangles."""
    arr = np.asarray(points, dtype=float)
    if arr.size == 0:
        return []
    return [GraspRect.from_corners(p) for p in arr.reshape(-1, 4, 2)]


def rects_to_corners(rects: Iterable[GraspRect]) -> np.ndarray:
    rects = list(rects)
    if not rects:
        return np.zeros((0, 4, 2))
    return np.stack([r.corners() for r in rects])


# --- convex polygon geometry (exact; no shapely) --------------------------------------------


def polygon_area(poly: np.ndarray) -> float:
    """Signed-area magnitude of a simple polygon (shoelace)."""
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _ccw(poly: np.ndarray) -> np.ndarray:
    x, y = poly[:, 0], poly[:, 1]
    signed = float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    return poly if signed >= 0 else poly[::-1]


def clip_convex(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """Intersection of two convex polygons (Sutherland-Hodgman); (K, 2), K = 0 when disjoint."""
    output = _ccw(np.asarray(subject, dtype=float))
    clip = _ccw(np.asarray(clip, dtype=float))
    for i in range(len(clip)):
        if len(output) == 0:
            break
        a, b = clip[i], clip[(i + 1) % len(clip)]
        edge = b - a
        # > 0 inside (left of the edge for a counter-clockwise clip polygon)
        side = edge[0] * (output[:, 1] - a[1]) - edge[1] * (output[:, 0] - a[0])
        points: list[np.ndarray] = []
        for j in range(len(output)):
            cur, nxt = output[j], output[(j + 1) % len(output)]
            s_cur, s_nxt = side[j], side[(j + 1) % len(output)]
            if s_cur >= 0:
                points.append(cur)
            if (s_cur >= 0) != (s_nxt >= 0):
                t = s_cur / (s_cur - s_nxt)
                points.append(cur + t * (nxt - cur))
        output = np.array(points) if points else np.zeros((0, 2))
    return output


def rect_iou(a: GraspRect, b: GraspRect) -> float:
    """Area IoU of two rotated rectangles, computed exactly on their polygons."""
    pa, pb = a.corners(), b.corners()
    inter = polygon_area(clip_convex(pa, pb))
    union = polygon_area(pa) + polygon_area(pb) - inter
    return inter / union if union > 0 else 0.0
