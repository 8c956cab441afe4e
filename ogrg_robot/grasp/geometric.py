"""A geometric grasp baseline: top-down, across the mask's narrow axis, height from depth.

Centre: the mask pixel nearest the mask's centroid (the centroid itself may fall outside a
curved or hollow mask), moved across the object to the middle of its cross-section there.
Angle: the closing direction is the mask's minor principal axis (PCA of the mask pixels'
coordinates), as ``PixelGrasp.angle`` counts it: counter-clockwise as seen in the image,
``atan2(-dv, du)``, folded into [-pi/2, pi/2) since a parallel grasp is symmetric.
Width: the object's extent across, within a finger's width of the centre, plus a margin,
measured on the mask's points in the base frame (each pixel back-projected at its own depth).
Depth: the median valid depth of the mask pixels near the centre.

Neighbours: with a ``hand`` geometry (the Panda hand by default), each candidate closing
direction is checked against the depth image's point cloud: the open fingers must come down
beside the object, and the hand's underside over it, without meeting anything else. A round
or square object (no clear narrow axis) may be taken from any side, so the direction with room
nearest the principal axis wins; an elongated one is turned at most 20 degrees off its minor
axis, or taken up to 3 cm off its centre along its axis. If every candidate is blocked the least
blocked one is returned: the attempt may still succeed by pushing the neighbour aside.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ogrg_robot.grasp.pose import FINGER_DEPTH_M, grasp_pose_in_base
from ogrg_robot.hardware import RGBDFrame
from ogrg_robot.perception import Grounding, PixelGrasp

FINGER_HALF_WIDTH = 0.01  # m: the band along the object whose extent the fingers must span
DEPTH_WINDOW = 3  # px: half-size of the window for the surface depth (7 x 7)
ROUND_RATIO = 1.3  # major/minor spread below this: no clear narrow axis, any side will do
ROUND_STEP = math.radians(15)  # candidate directions for round objects
ELONGATED_TURN = (0.0, math.radians(10), -math.radians(10), math.radians(20), -math.radians(20))
ELONGATED_SHIFT = (0.015, -0.015, 0.03, -0.03)  # m along the object's axis
CLEARANCE = 0.005  # m: extra room required around the fingers and under the hand
TABLE_TOLERANCE = 0.005  # m: points this close above the table are the table


@dataclass(frozen=True)
class HandGeometry:
    """The gripper around its tool frame (z towards the object, fingers closing along y), open, in metres."""

    finger_inner: float = 0.036  # finger's inner face from the centre
    finger_outer: float = 0.070  # finger's outer face from the centre
    finger_half_width: float = 0.015  # half the finger's width along x
    fingertip_depth: float = 0.011  # fingertips below the tool origin
    hand_half_length: float = 0.108  # half the hand's length along y
    hand_half_width: float = 0.036  # half the hand's width along x
    hand_height: float = 0.035  # the hand's underside above the tool origin


PANDA_HAND = HandGeometry()  # pybullet_data's panda.urdf, measured from its collision boxes


class GeometricGraspPredictor:
    name = "geometric"

    def __init__(self, max_width: float = 0.08, margin: float = 0.01, hand: HandGeometry | None = PANDA_HAND,
                 table_z: float = 0.0, depth_into_object: float = FINGER_DEPTH_M) -> None:
        self.depth_into_object = depth_into_object  # grasp_pose_in_base's
        self.max_width = max_width
        self.margin = margin
        self.hand = hand
        self.table_z = table_z

    def predict(self, frame: RGBDFrame, grounding: Grounding) -> PixelGrasp | None:
        mask = np.asarray(grounding.mask, dtype=bool)
        vs, us = np.nonzero(mask)
        if len(us) == 0:
            return None
        pts = np.column_stack([us, vs]).astype(np.float64)
        centroid = pts.mean(axis=0)
        start = pts[int(np.argmin(((pts - centroid) ** 2).sum(axis=1)))]
        obj = ObjectPoints(frame, mask)
        if len(obj.pixels) == 0:
            return None  # no valid depth on the object
        minor, spread_ratio = _minor_axis(pts)
        base_angle = math.atan2(-minor[1], minor[0])
        if spread_ratio < ROUND_RATIO:
            turns = [k * ROUND_STEP for k in range(int(round(math.pi / ROUND_STEP)))]
            turns.sort(key=lambda t: min(t, math.pi - t))  # nearest the principal axis first
            options = [(t, start) for t in turns]
        else:  # turn a little, or slide along the object, away from a neighbour; 10 degrees ~ 1.5 cm
            starts = self._starts_along(frame, mask, pts, start, minor)
            costs = {(t, s): abs(t) / math.radians(10) + abs(s) / 0.015 for t in ELONGATED_TURN for s in starts}
            options = [(t, starts[s]) for t, s in sorted(costs, key=costs.__getitem__)]
        candidates = [g for t, p in options if (g := self._grasp_along(frame, mask, obj, p, base_angle + t))]
        if not candidates:
            return None
        if self.hand is None:
            return candidates[0]
        cloud = neighbour_cloud(frame, mask, self.hand, self.table_z, around=candidates[0])
        blocked = [hand_collisions(g, frame, cloud, obj.points, self.hand, self.table_z, self.depth_into_object)
                   for g in candidates]
        return candidates[int(np.argmin(blocked))]  # argmin: the first (most direct) among the free

    def _starts_along(self, frame: RGBDFrame, mask: np.ndarray, pts: np.ndarray, start: np.ndarray,
                      minor: np.ndarray) -> dict[float, np.ndarray]:
        """Shift (m) -> the mask pixel that far from ``start`` along the object's axis (0 -> ``start``)."""
        depth = _surface_depth(frame.depth, mask, int(start[0]), int(start[1]))
        if depth is None:
            return {0.0: start}
        px_per_m = frame.intrinsics.fx / depth
        major = np.array([minor[1], -minor[0]])
        starts = {0.0: start}
        for shift in ELONGATED_SHIFT:
            target = start + shift * px_per_m * major
            i = int(np.argmin(((pts - target) ** 2).sum(axis=1)))
            if np.hypot(*(pts[i] - target)) <= 2.0:
                starts[shift] = pts[i]
        return starts

    def _grasp_along(self, frame: RGBDFrame, mask: np.ndarray, obj: "ObjectPoints", start: np.ndarray,
                     angle: float) -> PixelGrasp | None:
        """The grasp closing along image ``angle`` across the object near ``start``; None if too wide.

        The width is measured on the object's points in the base frame (each pixel at its own
        depth), so the object's sides that the camera sees in perspective do not widen it.
        """
        depth = _surface_depth(frame.depth, mask, int(start[0]), int(start[1]))
        if depth is None:
            return None
        probe = PixelGrasp(u=float(start[0]), v=float(start[1]), angle=angle, width=self.max_width, depth=depth)
        T = grasp_pose_in_base(probe, frame.intrinsics, frame.T_base_camera, table_z=self.table_z,
                               depth_into_object=self.depth_into_object)
        closing, along_dir, centre = T[:2, 1], T[:2, 0], T[:2, 3]
        rel = obj.points[:, :2] - centre
        in_band = np.abs(rel @ along_dir) <= FINGER_HALF_WIDTH
        if not in_band.any():
            return None
        across = rel[in_band] @ closing
        lo, hi = float(across.min()), float(across.max())
        extent = hi - lo + depth / frame.intrinsics.fx  # + a pixel's size
        if extent > self.max_width:
            return None
        # Centre the fingers on the cross-section: the object pixel nearest its middle.
        middle = centre + 0.5 * (lo + hi) * closing
        i = int(np.argmin(((obj.points[:, :2] - middle) ** 2).sum(axis=1)))
        u, v = obj.pixels[i]
        depth = _surface_depth(frame.depth, mask, int(u), int(v)) or depth
        folded = (angle + math.pi / 2) % math.pi - math.pi / 2
        return PixelGrasp(u=float(u), v=float(v), angle=folded, width=min(extent + self.margin, self.max_width),
                          depth=depth)


class ObjectPoints:
    """The object's pixels with a valid depth, and their points in the base frame."""

    def __init__(self, frame: RGBDFrame, mask: np.ndarray) -> None:
        vs, us = np.nonzero(mask & np.isfinite(frame.depth) & (frame.depth > 0))
        self.pixels = np.column_stack([us, vs])
        self.points = pixels_to_base(frame, us.astype(np.float64), vs.astype(np.float64), frame.depth[vs, us])


def pixels_to_base(frame: RGBDFrame, u: np.ndarray, v: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(N, 3) base-frame points of pixels (u, v) at depths z."""
    intr = frame.intrinsics
    z = np.asarray(z, dtype=np.float64)
    p_cam = np.column_stack([(u - intr.cx) * z / intr.fx, (v - intr.cy) * z / intr.fy, z])
    T = frame.T_base_camera
    return p_cam @ T[:3, :3].T + T[:3, 3]


def mask_position(frame: RGBDFrame, mask: np.ndarray) -> np.ndarray | None:
    """The base-frame (x, y) of what ``mask`` covers (the median of its points); None without valid depth on it."""
    points = ObjectPoints(frame, mask).points
    return np.median(points[:, :2], axis=0) if len(points) else None


def _minor_axis(pts: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit minor principal axis (du, dv) of the points, and the major/minor spread ratio."""
    if len(pts) < 3:
        return np.array([1.0, 0.0]), 1.0
    eigvals, eigvecs = np.linalg.eigh(np.cov(pts.T))  # ascending
    ratio = math.sqrt(max(eigvals[1], 0.0) / eigvals[0]) if eigvals[0] > 1e-12 else math.inf
    return eigvecs[:, 0], ratio


def neighbour_cloud(frame: RGBDFrame, mask: np.ndarray, hand: HandGeometry = PANDA_HAND, table_z: float = 0.0,
                    around: PixelGrasp | None = None) -> np.ndarray:
    """Base-frame points of everything but the object and the table, within the hand's reach of the
    grasp centre ``around`` (of any mask pixel when None)."""
    intr = frame.intrinsics
    vs, us = np.nonzero(mask)
    if around is not None:
        us, vs = np.array([around.u]), np.array([around.v])
    valid = frame.depth[mask & np.isfinite(frame.depth) & (frame.depth > 0)]
    near = around.depth if around is not None else (float(valid.min()) if valid.size else 0.5)
    reach_px = (math.hypot(hand.hand_half_length, hand.hand_half_width) + 0.02) * max(intr.fx, intr.fy) / near
    h, w = mask.shape
    u0, u1 = max(0, int(us.min() - reach_px)), min(w, int(us.max() + reach_px) + 1)
    v0, v1 = max(0, int(vs.min() - reach_px)), min(h, int(vs.max() + reach_px) + 1)
    z = frame.depth[v0:v1, u0:u1].astype(np.float64)
    keep = np.isfinite(z) & (z > 0) & ~mask[v0:v1, u0:u1]
    vv, uu = np.nonzero(keep)
    cloud = pixels_to_base(frame, (uu + u0).astype(np.float64), (vv + v0).astype(np.float64), z[keep])
    return cloud[cloud[:, 2] > table_z + TABLE_TOLERANCE]  # the table is no obstacle


def hand_collisions(grasp: PixelGrasp, frame: RGBDFrame, cloud: np.ndarray, object_points: np.ndarray,
                    hand: HandGeometry = PANDA_HAND, table_z: float = 0.0,
                    depth_into_object: float = FINGER_DEPTH_M, clearance: float = CLEARANCE) -> int:
    """How many points the open fingers or the hand, grown by ``clearance`` on every side, would meet going down
    to ``grasp`` (0: a free way down).

    ``cloud``: the neighbours' points (neighbour_cloud); the fingers must land beside the object
    itself too (``object_points``), while the hand passes over it.
    """
    (count,) = hand_collision_counts(grasp, frame, cloud, object_points, hand, table_z, depth_into_object,
                                     (clearance,))
    return count


def hand_collision_counts(grasp: PixelGrasp, frame: RGBDFrame, cloud: np.ndarray, object_points: np.ndarray,
                          hand: HandGeometry = PANDA_HAND, table_z: float = 0.0,
                          depth_into_object: float = FINGER_DEPTH_M,
                          clearances: tuple[float, ...] = (CLEARANCE,)) -> tuple[int, ...]:
    """``hand_collisions`` at each of ``clearances``, the points moved into the tool's frame once."""
    h = hand
    T = grasp_pose_in_base(grasp, frame.intrinsics, frame.T_base_camera, table_z=table_z,
                           depth_into_object=depth_into_object)

    def tool(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = (points - T[:3, 3]) @ T[:3, :3]
        return np.abs(p[:, 0]), np.abs(p[:, 1]), p[:, 2]

    def fingers(x, y, z, c: float) -> np.ndarray:
        return (x <= h.finger_half_width + c) & (y >= h.finger_inner - c) & (y <= h.finger_outer + c) \
            & (z <= h.fingertip_depth + c)

    (x, y, z), on_object = tool(cloud), tool(object_points)
    counts = []
    for c in clearances:
        under_hand = (x <= h.hand_half_width + c) & (y <= h.hand_half_length + c) & (z <= -h.hand_height + c)
        counts.append(int(np.count_nonzero(fingers(x, y, z, c) | under_hand))
                      + int(np.count_nonzero(fingers(*on_object, c))))
    return tuple(counts)


def _surface_depth(depth: np.ndarray, mask: np.ndarray, u: int, v: int) -> float | None:
    """Median valid depth of the mask pixels near (u, v), widening the window if none is valid."""
    h, w = mask.shape
    for half in (DEPTH_WINDOW, 3 * DEPTH_WINDOW):
        v0, v1, u0, u1 = max(0, v - half), min(h, v + half + 1), max(0, u - half), min(w, u + half + 1)
        win = depth[v0:v1, u0:u1][mask[v0:v1, u0:u1]]
        win = win[np.isfinite(win) & (win > 0)]
        if win.size:
            return float(np.median(win))
    everywhere = depth[mask]
    everywhere = everywhere[np.isfinite(everywhere) & (everywhere > 0)]
    return float(np.median(everywhere)) if everywhere.size else None
