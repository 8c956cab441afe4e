"""The MGN's window around the mask (model/crop.py): where it lies, what it shows, and the way back to the frame."""

import numpy as np
import pytest

from ogrg_robot.model.crop import MARGIN, CropBox, crop_inputs
from ogrg_robot.model.preprocess import normalise_depth

H, W, FX = 240, 320, 369.3


def _disc(cx, cy, r):
    yy, xx = np.mgrid[:H, :W]
    return (xx - cx) ** 2 + (yy - cy) ** 2 <= r * r


def test_the_window_is_its_size_in_metres_at_the_objects_depth_and_centred_on_it():
    mask = _disc(100, 80, 20)
    depth = np.full((H, W), 0.75, np.float32)
    depth[mask] = 0.68
    box = CropBox.around(mask, depth, FX, 112, 0.22)
    assert box.side == pytest.approx(0.22 * FX / 0.68)
    assert box.x0 + box.side / 2 == pytest.approx(100.5) and box.y0 + box.side / 2 == pytest.approx(80.5)
    # A long object keeps its ends: the window grows past its metric size.
    bar = np.zeros((H, W), bool)
    bar[100:110, 20:300] = True
    assert CropBox.around(bar, depth, FX, 112, 0.22).side == pytest.approx(MARGIN * 280)


def test_a_pixel_lands_where_to_input_says_and_maps_come_back_onto_the_mask():
    depth = np.full((H, W), 0.75, np.float32)
    mask = _disc(250, 60, 25)
    box = CropBox.around(mask, depth, FX, 112, 0.22, jitter=(0.08, -0.05))
    for u, v in ((240, 55), (262, 70), (250, 60)):
        dot = np.zeros((H, W), np.float32)
        dot[v, u] = 1.0
        # A dot shrinks to nothing at scale < 1, so a 3x3 one; its centre is where to_input puts the pixel.
        dot[v - 1:v + 2, u - 1:u + 2] = 1.0
        shown = box.sample(dot)
        ys, xs = np.nonzero(shown > 0.5)
        ui, vi = box.to_input(u, v)
        assert abs(xs.mean() - ui) < 0.6 and abs(ys.mean() - vi) < 0.6
    back = box.to_frame_maps(box.sample(mask.astype(np.float32))[None])[0] > 0.5
    assert (back & mask).sum() / (back | mask).sum() > 0.95
    # Outside the window the maps are zero: no grasp can be placed where the MGN did not look.
    far = np.zeros((H, W), bool)
    far[:, :100] = True
    assert not back[far].any()


def test_the_inputs_keep_the_frames_depth_normalisation_and_pad_outside_the_frame_with_zero():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
    depth = np.full((H, W), 0.75, np.float32)
    mask = _disc(8, 8, 6)  # at the frame's corner: half the window is outside it
    depth[mask] = 0.70
    box = CropBox.around(mask, depth, FX, 112, 0.22)
    image, d, m = crop_inputs(rgb, depth, mask, box)
    assert image.shape == (3, 112, 112) and d.shape == m.shape == (1, 112, 112)
    # Relative to the whole frame's median depth (0.75), not the window's: the object reads as 5 cm up.
    assert d[0][m[0] > 0].min() == pytest.approx(float(normalise_depth(depth)[mask].min()))
    assert (image[:, :20, :20] == 0).all() and (d[0, :20, :20] == 0).all() and m.sum() > 0
