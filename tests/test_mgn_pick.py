"""The MGN's "checked" pick: the best grasp on the mask's interior whose open hand meets nothing going down."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from torch import nn

from ogrg_robot.grasp.geometric import CLEARANCE, ObjectPoints, hand_collisions, neighbour_cloud
from ogrg_robot.hardware import CameraIntrinsics, RGBDFrame
from ogrg_robot.model.config import preset_config
from ogrg_robot.model.inference_config import InferenceConfig
from ogrg_robot.model.mgn_grasp import (
    INTERIOR_M,
    INTERIOR_SHARE,
    MGNGraspPredictor,
    first_free,
    mask_interior,
    ranked_grasps,
)
from ogrg_robot.model.preprocess import Letterbox
from ogrg_robot.perception import Grounding, PixelGrasp

pytestmark = pytest.mark.usefixtures("one_torch_thread")

FX = 600.0
TABLE_Z = 0.70  # the table, metres from the camera
INTR = CameraIntrinsics(FX, FX, 160.0, 120.0, 320, 240)
# Looking straight down from 0.7 m over (0.55, 0): image right = base -y, image down = base -x.
T_BASE_CAMERA = np.array([[0.0, -1.0, 0.0, 0.55], [-1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, TABLE_Z], [0, 0, 0, 1.0]])
CONFIG = preset_config("tiny")
ARGMAX = InferenceConfig(mgn_pick="argmax")


def block_frame(neighbour: bool) -> tuple[RGBDFrame, np.ndarray]:
    """A 40 x 40 px block, 3 cm tall, at the image centre; ``neighbour``: a 5 cm box 4-6 cm to its right,
    where the fingers of a grasp closing along the image x axis would land."""
    depth = np.full((INTR.height, INTR.width), TABLE_Z, np.float32)
    mask = np.zeros(depth.shape, bool)
    mask[100:140, 140:180] = True
    depth[mask] = TABLE_Z - 0.03
    if neighbour:
        z = TABLE_Z - 0.05
        u0, u1 = (int(round(160 + d * FX / z)) for d in (0.04, 0.06))
        half = int(round(0.02 * FX / z))
        depth[120 - half : 120 + half, u0:u1] = z
    frame = RGBDFrame(rgb=np.zeros((*depth.shape, 3), np.uint8), depth=depth, intrinsics=INTR,
                      T_base_camera=T_BASE_CAMERA, timestamp=0.0)
    return frame, mask


class Peaks(nn.Module):
    """A stand-in MGN: affordance bumps {(u, v, k): height} at frame pixels, 0.05 elsewhere."""

    def __init__(self, peaks: dict[tuple[float, float, int], float]):
        super().__init__()
        box = Letterbox.fit(INTR.height, INTR.width, CONFIG.mgn.image_size)
        self.peaks = {(*box.to_input(u, v), k): h for (u, v, k), h in peaks.items()}

    def affordance(self, image, depth, mask):
        s = image.shape[-1]
        yy, xx = torch.meshgrid(torch.arange(s, dtype=torch.float32), torch.arange(s, dtype=torch.float32),
                                indexing="ij")
        a = torch.full((1, 6, s, s), 0.05)
        for (u, v, k), height in self.peaks.items():
            a[0, k] = torch.maximum(a[0, k], 0.05 + height * torch.exp(-((xx - u) ** 2 + (yy - v) ** 2) / 8.0))
        return a


def test_a_grasp_whose_fingers_would_land_on_a_neighbour_gives_way_to_the_next_best_free_one():
    frame, mask = block_frame(neighbour=True)
    model = Peaks({(160, 120, 0): 0.9, (160, 120, 3): 0.6})  # best: closing along x, into the box
    best = MGNGraspPredictor(model, CONFIG, inference=ARGMAX).predict(frame, Grounding(mask=mask))
    assert best.angle == 0.0
    checked = MGNGraspPredictor(model, CONFIG).predict(frame, Grounding(mask=mask))
    assert checked.angle == pytest.approx(math.radians(90)) and abs(checked.u - 160) <= 2
    # Without the box, the best grasp is free: the check keeps it.
    frame, mask = block_frame(neighbour=False)
    assert MGNGraspPredictor(model, CONFIG).predict(frame, Grounding(mask=mask)).angle == 0.0


def test_a_grasp_on_the_mask_edge_gives_way_to_one_inside():
    frame, mask = block_frame(neighbour=False)
    model = Peaks({(141, 120, 2): 0.9, (160, 118, 2): 0.5})  # best on the block's left edge
    edge = MGNGraspPredictor(model, CONFIG, inference=ARGMAX).predict(frame, Grounding(mask=mask))
    assert edge.u < 145
    inside = MGNGraspPredictor(model, CONFIG).predict(frame, Grounding(mask=mask))
    assert abs(inside.u - 160) <= 2 and abs(inside.v - 118) <= 2
    # Centred on the block's top (grasp.centring), the open fingers clear its corners at 60 degrees.
    assert inside.angle == pytest.approx(math.radians(60))
    # 2 px off its middle they graze a corner: the check turns the grasp towards the block's side.
    off_middle = dataclasses.replace(inside, u=159.0, v=117.0, depth=float(frame.depth[117, 159]))
    assert first_free([off_middle], frame, mask).angle == pytest.approx(math.radians(60 + 7.5))


def test_the_interior_is_a_distance_inside_the_edge_or_the_middle_of_a_thin_object():
    depth = np.full((240, 320), 0.67, np.float32)
    wide = np.zeros((240, 320), bool)
    wide[40:200, 40:280] = True  # 160 px across: the interior is INTERIOR_M (18 px here) inside the edge
    inner = mask_interior(wide, depth, FX)
    margin = INTERIOR_M * FX / 0.67
    rows = np.flatnonzero(inner.any(axis=1))
    assert rows[0] - 40 == pytest.approx(margin, abs=1.5) and 199 - rows[-1] == pytest.approx(margin, abs=1.5)
    thin = np.zeros((240, 320), bool)
    thin[100:106, 20:300] = True  # 6 px across: its middle rows, never nothing
    inner = mask_interior(thin, depth, FX)
    assert inner.any() and set(np.flatnonzero(inner.any(axis=1))) <= {102, 103}
    assert not (inner & ~thin).any()


def test_the_interior_of_any_mask_is_that_of_the_distance_transform_of_the_whole_image():
    """mask_interior transforms only the mask's box: the same pixels, holes and image borders included."""
    from scipy import ndimage

    rng = np.random.default_rng(5)
    depth = np.full((240, 320), 0.67, np.float32)
    for trial in range(12):
        mask = np.zeros((240, 320), bool)
        for _ in range(rng.integers(1, 4)):  # blobs of several sizes, some cut by the image border
            v, u = rng.integers(-20, 260), rng.integers(-20, 340)
            h, w = rng.integers(5, 90, size=2)
            mask[max(v, 0):max(v + h, 0), max(u, 0):max(u + w, 0)] = True
        mask &= rng.random(mask.shape) > 0.02  # speckled holes
        whole = ndimage.distance_transform_edt(np.pad(mask, 1))[1:-1, 1:-1]
        valid = depth[mask]
        z = float(np.median(valid)) if valid.size else 1.0
        expected = whole >= min(INTERIOR_M * FX / z, INTERIOR_SHARE * float(whole.max()))
        np.testing.assert_array_equal(mask_interior(mask, depth, FX), expected, err_msg=f"mask {trial}")


def test_ranked_grasps_are_best_first_inside_the_region_and_spaced_per_rotation():
    rng = np.random.default_rng(0)
    a = rng.random((6, 60, 80))
    region = np.zeros((60, 80), bool)
    region[10:30, 20:50] = True
    picks = ranked_grasps(a, region, 25, spacing=4)
    assert len(picks) == 25
    scores = [a[k, v, u] for k, v, u in picks]
    assert scores == sorted(scores, reverse=True) and scores[0] == a[:, region].max()
    assert all(region[v, u] for _, v, u in picks)
    for i, (k, v, u) in enumerate(picks):
        assert all(k != k2 or abs(v - v2) + abs(u - u2) >= 4 for k2, v2, u2 in picks[:i])
    assert ranked_grasps(a, np.zeros_like(region), 5) == []


def test_the_check_ignores_the_table_at_the_rigs_height():
    """A table 10 cm above the base frame's z = 0 is still the table: with the rig's table_z only the box is in the way."""
    frame, mask = block_frame(neighbour=True)
    raised = frame.T_base_camera.copy()
    raised[2, 3] += 0.10
    frame = RGBDFrame(rgb=frame.rgb, depth=frame.depth, intrinsics=INTR, T_base_camera=raised, timestamp=0.0)
    box_pixels = int((frame.depth < TABLE_Z - 0.04).sum())
    assert len(neighbour_cloud(frame, mask, table_z=0.10)) == box_pixels
    assert len(neighbour_cloud(frame, mask, table_z=0.0)) > 10 * box_pixels  # the table itself, as obstacles
    predictor = MGNGraspPredictor(Peaks({(160, 120, 0): 0.9, (160, 120, 3): 0.6}), CONFIG, table_z=0.10)
    assert predictor.predict(frame, Grounding(mask=mask)).angle == pytest.approx(math.radians(90))


def _box(depth: np.ndarray, x: tuple[float, float], y: tuple[float, float], height: float) -> None:
    """A box standing on the table, ``x`` and ``y`` its extent in metres from the image centre along u and v."""
    z = TABLE_Z - height
    u0, u1 = (int(round(INTR.cx + d * FX / z)) for d in x)
    v0, v1 = (int(round(INTR.cy + d * FX / z)) for d in y)
    depth[v0:v1, u0:u1] = z


def test_when_every_grasp_is_blocked_the_one_that_only_grazes_beats_the_one_that_lands_on_something():
    frame, mask = block_frame(neighbour=False)
    depth = frame.depth.copy()
    _box(depth, (0.045, 0.055), (-0.005, 0.005), 0.04)  # a 1 cm post where a finger closing along u lands
    for side in (1, -1):  # two 4 cm walls just past the outer faces of fingers closing along v (7.0 cm out)
        _box(depth, (-0.03, 0.03), tuple(sorted((side * 0.0705, side * 0.0745))), 0.04)
    frame = RGBDFrame(rgb=frame.rgb, depth=depth, intrinsics=INTR, T_base_camera=T_BASE_CAMERA, timestamp=0.0)
    cloud, block = neighbour_cloud(frame, mask), ObjectPoints(frame, mask).points
    onto_post = PixelGrasp(u=160.0, v=120.0, angle=0.0, width=0.08, depth=TABLE_Z - 0.03)
    between_walls = dataclasses.replace(onto_post, angle=math.pi / 2)

    def met(grasp: PixelGrasp, clearance: float = CLEARANCE) -> int:
        return hand_collisions(grasp, frame, cloud, block, clearance=clearance)

    # Both blocked within the clearance, the grazing one by more points; only the other would collide.
    assert met(between_walls) > met(onto_post) > 0
    assert met(between_walls, clearance=0.0) == 0 and met(onto_post, clearance=0.0) > 0
    assert first_free([onto_post, between_walls], frame, mask, nudges_deg=()) is between_walls
    picked = first_free([onto_post, between_walls], frame, mask)  # the turned ones come down on the walls or post
    assert picked is between_walls
