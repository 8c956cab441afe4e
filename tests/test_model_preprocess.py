"""Frame -> tensors: the letterbox geometry, RGB and depth normalisation, tokenisation."""

import numpy as np
import pytest

from ogrg_robot.model.backbones import load_tokenizer
from ogrg_robot.model.config import preset_config
from ogrg_robot.model.preprocess import (
    Letterbox,
    letterbox_array,
    normalise_depth,
    prepare_frame,
    tokenize,
    unletterbox,
)


def _frame(h=120, w=160):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    depth = rng.uniform(0.6, 0.9, (h, w)).astype(np.float32)
    depth[10:20, 30:60] = np.nan
    return rgb, depth


def test_letterbox_maps_pixels_both_ways():
    box = Letterbox.fit(480, 640, 224)
    assert (box.new_w, box.new_h, box.pad_x, box.pad_y) == (224, 168, 0, 28)
    for u, v in [(0, 0), (639, 479), (320.5, 100.25)]:
        assert np.allclose(box.to_frame(*box.to_input(u, v)), (u, v))
    assert np.allclose(box.to_input(319.5, 239.5), (111.5, 111.5))  # the centres coincide


def test_prepare_frame_letterboxes_and_normalises():
    rgb, depth = _frame()
    x = prepare_frame(rgb, depth, 64)
    assert x.image.shape == (3, 64, 64) and x.depth.shape == (1, 64, 64)
    assert x.box.pad_y == 8 and x.box.new_h == 48
    img = x.image.numpy()
    assert np.all(img[:, :8] == 0) and np.all(img[:, -8:] == 0)  # padding is the mean colour
    assert np.isfinite(x.depth.numpy()).all()
    assert np.all(x.depth.numpy()[0, :8] == 0)


def test_depth_is_relative_and_holes_are_zero():
    _, depth = _frame()
    d = normalise_depth(depth)
    assert np.all(d[10:20, 30:60] == 0) and np.isfinite(d).all()
    assert abs(float(np.median(d[np.isfinite(depth)]))) < 1e-6
    np.testing.assert_allclose(normalise_depth(depth + 0.4), d, atol=1e-5)  # same scene, camera 40 cm higher
    assert np.all(normalise_depth(np.full((4, 4), np.nan, np.float32)) == 0)


def test_masks_survive_letterbox_and_back():
    mask = np.zeros((120, 160), np.float32)
    mask[40:80, 50:110] = 1
    box = Letterbox.fit(120, 160, 64)
    back = unletterbox(letterbox_array(mask, box, nearest=True), box) > 0.5
    iou = (back & (mask > 0)).sum() / (back | (mask > 0)).sum()
    assert iou > 0.9


@pytest.mark.parametrize("task,n", [("rgs", 20), ("rga", 25)])
def test_tokenize_pads_and_truncates_to_the_task_budget(task, n):
    config = preset_config("tiny", task)
    tok = load_tokenizer(config.text)
    ids, attn = tokenize(tok, ["the red cup", " ".join(["very"] * 40) + " long"], config.max_tokens)
    assert ids.shape == attn.shape == (2, n)
    assert int(attn[0].sum()) == 5 and int(attn[1].sum()) == n
    short_ids, short_attn = tokenize(tok, ["the red cup"], config.max_tokens, pad_to_max=False)
    assert short_ids.shape == (1, 5) and bool(short_attn.all())
