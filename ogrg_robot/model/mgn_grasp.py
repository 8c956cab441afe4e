"""The MGN as a grasp predictor (``ogrg_robot.perception.GraspPredictor``).

``MGNGraspPredictor.predict(frame, grounding) -> PixelGrasp | None``: the grasp of the MGN
affordances A (pixel and rotation k; angle = k * 30 degrees) picked by ``InferenceConfig.mgn_pick``:
    "checked"  (default) the best-scoring of up to CANDIDATES distinct grasps on the mask's
               interior (INTERIOR_M inside its edge, or INTERIOR_SHARE of the deepest pixel's
               distance on a narrower object) whose open hand meets nothing on the way down
               (the geometric baseline's check on the depth image), each first moved across the
               object to the middle of its top (grasp.centring: a tilted camera's mask lies towards
               it); a blocked candidate is tried turned by ANGLE_NUDGES_DEG before the next one; if
               none is free, the least blocked
    "argmax"   the paper's rule: the argmax over the whole mask
Depth from the frame at that pixel, else the median of valid depths nearby, else in the mask; width =
the fixed opening l* (config.mgn.opening_width). ``maps={"affordance": A}`` with A (N, H, W) at the frame's size.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy import ndimage

from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import RGBDFrame
from ogrg_robot.model.bf16 import precision
from ogrg_robot.model.config import OGRGConfig
from ogrg_robot.model.crop import CropBox, crop_inputs
from ogrg_robot.model.inference_config import DEFAULT_INFERENCE, InferenceConfig
from ogrg_robot.model.mgn import MGN
from ogrg_robot.model.preprocess import letterbox_array, prepare_frame, unletterbox
from ogrg_robot.perception import Grounding, PixelGrasp


def _depth_at(depth: np.ndarray, u: int, v: int, mask: np.ndarray, radius: int = 7) -> float | None:
    """The depth at (u, v); else the median of valid depths within ``radius`` px, then 3x that, then in the mask."""
    z = depth[v, u]
    if np.isfinite(z) and z > 0:
        return float(z)
    for r in (radius, 3 * radius):
        patch = depth[max(0, v - r) : v + r + 1, max(0, u - r) : u + r + 1]
        ok = patch[np.isfinite(patch) & (patch > 0)]
        if ok.size:
            return float(np.median(ok))
    ok = depth[mask & np.isfinite(depth) & (depth > 0)]
    return float(np.median(ok)) if ok.size else None


# The "checked" pick (chosen on validation cases of the grasp protocol, seed 2000, oracle masks):
# the plain argmax often lands near the mask's edge (the grasp slips off) or closes the open
# fingers onto a neighbour or the object's own top (the arm is blocked on the way down).
INTERIOR_M = 0.02  # m: grasp centres at least this far inside the mask's edge...
INTERIOR_SHARE = 0.7  # ...or, on a narrower object, this share of its deepest pixel's distance
CANDIDATES = 20  # grasps checked for a free way down, best affordance first
CANDIDATE_SPACING_PX = 4  # two candidates of one rotation are at least this far apart (L1)
# The MGN's rotations are 30 degrees apart, so the closing direction can lie up to 15 degrees off an object's side;
# beside a neighbour (or within the check's clearance of the object's own corners) that blocks a grasp a small turn
# frees: a blocked candidate is tried turned by these first (shifted validation cases, seed 2000; experiments.md).
ANGLE_NUDGES_DEG = (7.5, -7.5, 15.0, -15.0)


class MGNGraspPredictor:
    name = "mgn"

    def __init__(self, model: MGN, config: OGRGConfig, device: str | torch.device = "cpu",
                 inference: InferenceConfig = DEFAULT_INFERENCE, table_z: float = 0.0, backend: str = "torch") -> None:
        from ogrg_robot.model.onnx_backend import check_backend

        check_backend(backend)
        self.model = model.to(device).eval().to(memory_format=torch.channels_last)  # all convolutions: faster on CPU
        self.config = config
        self.device = torch.device(device)
        self.pick = inference.mgn_pick
        self.table_z = table_z  # the table's height in the base frame: the collision check ignores it
        self.name = "mgn" if self.pick == "checked" else f"mgn-{self.pick}"  # reports tell the two apart
        # What runs the network: the model itself, or its ONNX Runtime export (onnx_backend).
        self.backend = backend
        self.network: Any = self.model
        if backend == "onnx":
            from ogrg_robot.model.onnx_backend import OnnxMGN

            if self.device.type != "cpu":
                raise OgrgError(f"the onnx backend runs on the CPU, not on {self.device}: use the torch backend")
            self.network = OnnxMGN(self.model, config.mgn.image_size)

    @torch.inference_mode()
    def affordances(self, frame: RGBDFrame, mask: np.ndarray) -> np.ndarray:
        """A (N, H, W) at the frame's size for a boolean grounding mask (H, W)."""
        mgn = self.config.mgn
        if mgn.crop_m > 0:
            box = CropBox.around(mask, np.asarray(frame.depth, dtype=np.float32), frame.intrinsics.fx,
                                 mgn.image_size, mgn.crop_m)
            image, depth, m = (torch.from_numpy(t) for t in crop_inputs(frame.rgb, frame.depth, mask, box))
            return np.clip(box.to_frame_maps(self._affordance(image, depth, m)), 0.0, 1.0)
        x = prepare_frame(frame.rgb, frame.depth, mgn.image_size)
        m = torch.from_numpy(letterbox_array(mask.astype(np.float32), x.box, nearest=True))[None]
        return np.clip(unletterbox(self._affordance(x.image, x.depth, m), x.box), 0.0, 1.0)

    def _affordance(self, image: torch.Tensor, depth: torch.Tensor, mask: torch.Tensor) -> np.ndarray:
        """The network's (N, S, S) affordances for one sample's (C, S, S) inputs."""
        with precision(self.backend, self.device):
            return self.network.affordance(image[None].to(self.device), depth[None].to(self.device),
                                           mask[None].to(self.device))[0].float().cpu().numpy()

    def predict(self, frame: RGBDFrame, grounding: Grounding) -> PixelGrasp | None:
        mask = np.asarray(grounding.mask, dtype=bool)
        if not mask.any():
            return None
        a = self.affordances(frame, mask)
        depth = np.asarray(frame.depth, dtype=np.float32)
        if self.pick == "argmax":
            candidates = ranked_grasps(a, mask, 1)
        else:
            candidates = ranked_grasps(a, mask_interior(mask, depth, frame.intrinsics.fx), CANDIDATES)
        grasps = []
        for k, v, u in candidates:
            z = _depth_at(depth, u, v, mask)
            if z is None:
                return None  # no valid depth anywhere on the object: no grasp can be placed
            grasps.append(PixelGrasp(u=float(u), v=float(v), angle=float(k) * self.config.mgn.angle_step,
                                     width=self.config.mgn.opening_width, depth=z, quality=float(a[k, v, u]),
                                     maps={"affordance": a}))
        if len(grasps) == 0 or self.pick == "argmax":
            return grasps[0] if grasps else None
        from ogrg_robot.grasp.centring import centre_on_top
        from ogrg_robot.grasp.geometric import ObjectPoints

        seen = ObjectPoints(frame, mask)  # once, for the centring and the check
        grasps = [centre_on_top(g, frame, seen.points, seen.pixels, self.table_z) for g in grasps]
        if len(grasps) == 1:
            return grasps[0]
        return first_free(grasps, frame, mask, self.table_z, object_points=seen.points)


def mask_interior(mask: np.ndarray, depth: np.ndarray, fx: float) -> np.ndarray:
    """The mask's pixels at least INTERIOR_M inside its edge (INTERIOR_SHARE of the deepest one's distance at most)."""
    # The transform of the mask's bounding box, padded by one: the image border is an edge too, and no
    # pixel beyond the box is nearer to the mask than the one on the padding ring, so nothing changes.
    inside = np.zeros(mask.shape)
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if rows.size:
        box = np.s_[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
        inside[box] = ndimage.distance_transform_edt(np.pad(mask[box], 1))[1:-1, 1:-1]
    valid = depth[mask & np.isfinite(depth) & (depth > 0)]
    z = float(np.median(valid)) if valid.size else 1.0
    return inside >= min(INTERIOR_M * fx / z, INTERIOR_SHARE * float(inside.max()))


def ranked_grasps(a: np.ndarray, region: np.ndarray, count: int,
                  spacing: int = CANDIDATE_SPACING_PX) -> list[tuple[int, int, int]]:
    """Up to ``count`` (k, v, u) with the highest affordance in ``region``, best first, spaced apart per rotation."""
    rows, cols = np.flatnonzero(region.any(axis=1)), np.flatnonzero(region.any(axis=0))
    if len(rows) == 0:
        return []
    v0, u0 = rows[0], cols[0]  # search the region's bounding box only
    window = (slice(v0, rows[-1] + 1), slice(u0, cols[-1] + 1))
    scores = np.where(region[window][None], a[(slice(None), *window)], -1.0).ravel()
    shape = (a.shape[0], rows[-1] + 1 - v0, cols[-1] + 1 - u0)
    top = np.argpartition(scores, -min(len(scores), 50 * count))[-50 * count:]
    picked: list[tuple[int, int, int]] = []
    for i in top[np.argsort(scores[top])[::-1]]:
        if scores[i] < 0 or len(picked) == count:
            break
        k, v, u = (int(c) for c in np.unravel_index(int(i), shape))
        if all(k != k2 or abs(v - v2) + abs(u - u2) >= spacing for k2, v2, u2 in picked):
            picked.append((k, v, u))
    return [(k, v + int(v0), u + int(u0)) for k, v, u in picked]


def first_free(grasps: list[PixelGrasp], frame: RGBDFrame, mask: np.ndarray, table_z: float = 0.0,
               nudges_deg: tuple[float, ...] = ANGLE_NUDGES_DEG, object_points: np.ndarray | None = None) -> PixelGrasp:
    """The first grasp whose open hand meets nothing going down (the geometric check, with its clearance), each
    blocked one tried turned by ``nudges_deg`` before the next; else the least blocked of all tried.

    Least blocked: the fewest points met by the hand itself (no clearance: where it would collide), then the
    fewest within the clearance. In clutter, and in the noisier views of a tilted camera, every candidate is often
    blocked within the clearance; counting those points alone took grazes for collisions (docs/experiments.md).
    ``object_points``: the mask's base-frame points (``geometric.ObjectPoints``), when the caller has them."""
    from ogrg_robot.grasp.geometric import CLEARANCE, PANDA_HAND, ObjectPoints, hand_collision_counts, neighbour_cloud

    cloud = neighbour_cloud(frame, mask, PANDA_HAND, table_z)
    if object_points is None:
        object_points = ObjectPoints(frame, mask).points
    tried, met = [], []  # met: (points met without the clearance, within it)
    for g in grasps:
        for turn in (0.0, *nudges_deg):
            turned = dataclasses.replace(g, angle=g.angle + np.radians(turn)) if turn else g
            within, without = hand_collision_counts(turned, frame, cloud, object_points, PANDA_HAND, table_z,
                                                    clearances=(CLEARANCE, 0.0))
            if within == 0:
                return turned
            tried.append(turned)
            met.append((without, within))
    return tried[min(range(len(tried)), key=met.__getitem__)]


def load_predictor(path: str | Path, device: str | torch.device = "cpu", expect: str | None = None, *,
                   inference: InferenceConfig = DEFAULT_INFERENCE, table_z: float = 0.0,
                   backend: str = "torch") -> MGNGraspPredictor:
    """An MGNGraspPredictor from a checkpoint holding an MGN (its pick rule from ``inference``; ``table_z``: the
    rig's table height, which the hand-collision check ignores; ``backend``: "torch", "torch-bf16" or "onnx")."""
    from ogrg_robot.model.checkpoint import load_mgn

    model, config = load_mgn(path, expect=expect, device=device)
    return MGNGraspPredictor(model, config, device=device, inference=inference, table_z=table_z, backend=backend)
