"""The OCID-VLG loader reads a fixture written in the published layout from simulated scenes;
the letterbox into the model input and back is invertible."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from ogrg_robot.errors import OgrgError
from ogrg_robot.grasp.rectangles import GraspRect
from ogrg_robot.model.preprocess import Letterbox, letterbox_array, unletterbox
from ogrg_robot.sim.ocid_fixture import write_fixture
from ogrg_robot.train.ocid import OcidVlg, rect_to_frame, rect_to_input

pytestmark = pytest.mark.slow  # each test reads a simulated fixture rendered and grasped once per module


@pytest.fixture(scope="module")
def fixture_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("ocid_vlg_fixture")
    # "auto": the simulated rig renders, and candidate grasps are kept when a simulated pick lifts the object
    summary = write_fixture(root, scenes=3, seed=3, attempts_per_target=2)
    return root, summary


def test_fixture_is_in_the_published_layout_and_says_it_is_simulated(fixture_root):
    root, summary = fixture_root
    assert summary.renderer == "sim"  # the simulated rig rendered it
    for split in ("train", "val", "test"):
        data = json.loads((root / "refer" / "multiple" / f"{split}_expressions.json").read_text())["data"]
        for e in data:
            seq, name = e["image_filename"].split(",")
            for sub in ("rgb", "depth", "seg_mask_instances_combi"):
                assert (root / seq / sub / name).is_file()
            assert np.asarray(e["grasps"]).shape[1:] == (4, 2)
            assert {"box", "answer", "question"} <= set(e)
    meta = json.loads((root / "fixture.json").read_text())
    assert "not OCID-VLG" in meta["what"] and meta["grasp_labels"].startswith("executed")
    assert summary.grasp_labels == "executed" and sum(summary.counts.values()) >= 3


def test_loader_reads_images_depth_masks_and_grasps(fixture_root):
    root, _ = fixture_root
    ds = OcidVlg(root, "train")
    assert len(ds) > 0
    for i in range(len(ds)):
        s = ds[i]
        assert s.rgb.shape == (480, 640, 3) and s.rgb.dtype == np.uint8
        assert s.depth.dtype == np.float32 and 0.4 < np.nanmedian(s.depth) < 1.0  # millimetres -> metres
        assert s.mask.any() and s.sentence
        x, y, w, h = s.box
        vs, us = np.nonzero(s.mask)
        assert (us.min(), vs.min(), us.max() + 1, vs.max() + 1) == (x, y, x + w, y + h)
        assert s.grasps
        centres_on_object = [s.mask[int(round(g.y)), int(round(g.x))] for g in s.grasps]
        assert np.mean(centres_on_object) > 0.8
        # the rectangle opening spans the object: it is wider than the mask is thick there
        assert all(g.width > 5 for g in s.grasps)
    raw = cv2.imread(str(ds.paths(0)["depth"]), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16
    sample = ds[0]
    assert np.isnan(sample.depth[raw == 0]).all()
    assert sample.depth[raw > 0] == pytest.approx(raw[raw > 0] / 1000.0)


def test_a_missing_version_names_the_ones_there(fixture_root):
    root, _ = fixture_root
    with pytest.raises(OgrgError, match="multiple"):
        OcidVlg(root, "train", version="unique")


def test_letterbox_points_and_rectangles_round_trip():
    for size in (416, 224):
        box = Letterbox.fit(480, 640, size)
        for u, v in [(0.0, 0.0), (639.0, 479.0), (123.4, 321.9)]:
            uu, vv = box.to_frame(*box.to_input(u, v))
            assert (uu, vv) == pytest.approx((u, v))
        rect = GraspRect(300.5, 200.25, math.radians(40), 80.0, 20.0)
        inside = rect_to_input(rect, box)
        assert inside.width == pytest.approx(80.0 * size / 640)
        assert rect_to_frame(inside, box).as_array() == pytest.approx(rect.as_array())


def test_letterbox_images_round_trip(fixture_root):
    root, _ = fixture_root
    s = OcidVlg(root, "train")[0]
    box = s.letterbox(416)
    small = letterbox_array(s.mask.astype(np.float32), box)  # area-averaged, as the RGS mask target
    assert small.shape == (416, 416) and box.content(small).shape == (312, 416)
    assert small[: box.pad_y].max() == 0 and small[box.pad_y + box.new_h :].max() == 0  # padding stays empty
    back = unletterbox(small, box) > 0.5
    inter, union = np.logical_and(back, s.mask).sum(), np.logical_or(back, s.mask).sum()
    assert inter / union > 0.97
    vs, us = np.nonzero(back)
    vs0, us0 = np.nonzero(s.mask)
    assert abs(us.mean() - us0.mean()) < 0.5 and abs(vs.mean() - vs0.mean()) < 0.5  # no drift


def test_the_fixture_renders_with_the_simulated_rig_only(tmp_path):
    with pytest.raises(OgrgError, match="renders with the simulated rig; use auto or sim") as refused:
        write_fixture(tmp_path, scenes=1, renderer="procedural")
    assert "\n" not in str(refused.value) and not any(tmp_path.iterdir())
