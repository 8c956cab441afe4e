"""`ogrg rgs eval --metric crog`: CROG's evaluation rules, against the exact ones (`--metric paper`), on worked
vectors in a 640x480 frame (pixels; angles counter-clockwise as seen)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ogrg_robot.grasp.crog_metrics import CrogScores, crog_jaccard_hit, crog_rect_iou
from ogrg_robot.grasp.metrics import jaccard_hit
from ogrg_robot.grasp.rectangles import GraspRect, rect_iou


def rect(x: float, y: float, degrees: float, width: float, height: float = 20.0) -> GraspRect:
    return GraspRect(x, y, math.radians(degrees), width, height)


def verdicts(pred: GraspRect, gt: GraspRect) -> tuple[bool, bool]:
    """(CROG's J@1, the exact J@1) for one prediction and one ground truth."""
    return crog_jaccard_hit([pred], [gt], 1), jaccard_hit([pred], [gt], 1)


def test_plus_45_against_minus_45_crog_accepts_the_exact_rule_rejects():
    # Perpendicular 30x20 grasps on one centre: IoU 400 / 800 = 0.5 by either IoU; 90 degrees apart.
    pred, gt = rect(200, 200, 45, 30), rect(200, 200, -45, 30)
    assert rect_iou(pred, gt) == pytest.approx(0.5)
    assert crog_rect_iou(pred, gt) == pytest.approx(0.5, abs=0.03)
    assert verdicts(pred, gt) == (True, False)


def test_plus_80_against_minus_80_both_accept():
    # 20 degrees apart across the wrap-around: |a+b| = 0 passes CROG's test, the exact difference is 20.
    pred, gt = rect(300, 240, 80, 30), rect(300, 240, -80, 30)
    assert verdicts(pred, gt) == (True, True)


def test_a_rectangle_crossing_x_480_is_cut_there_by_crog():
    # pred spans x 450..480, the ground truth 465..525: exactly 15 / 75 = 0.2 (rejected); CROG keeps x < 480
    # only, so the ground truth is its 465..479 part, inside the prediction: 15 / 30 = 0.5 (accepted).
    pred, gt = rect(465, 200, 0, 30), rect(495, 200, 0, 60)
    assert rect_iou(pred, gt) == pytest.approx(0.2)
    assert crog_rect_iou(pred, gt) == pytest.approx(0.5, abs=0.03)
    assert verdicts(pred, gt) == (True, False)


def test_a_rectangle_entirely_past_x_480_scores_nothing_under_crog():
    pred = gt = rect(560, 200, 10, 40)
    assert rect_iou(pred, gt) == pytest.approx(1.0)
    assert crog_rect_iou(pred, gt) == 0.0
    assert verdicts(pred, gt) == (False, True)


def test_crog_sets_the_ground_truths_height_and_clips_its_width():
    # A ground truth 60 px high and 300 px wide becomes 20 x 100: the same as the prediction.
    pred, gt = rect(240, 240, 0, 100), rect(240, 240, 0, 300, height=60)
    assert crog_jaccard_hit([pred], [gt], 1)
    assert not crog_jaccard_hit([pred], [rect(240, 240, 0, 300, height=60).replace(x=400)], 1)


def test_j1_is_the_top_peak_and_j_any_the_top_five():
    gt = rect(200, 200, 0, 40)
    miss = rect(100, 100, 0, 40)
    preds = [miss, miss, miss, miss, gt, gt]  # the hit is fifth
    scores = CrogScores()
    empty = np.zeros((4, 4), dtype=bool)
    scores.add(empty, empty, preds, [gt])
    scores.add(empty, empty, preds[:4] + [miss, gt], [gt])  # the hit is sixth: past J@Any's five
    summary = scores.summary()
    assert (summary["J@1"], summary["J@Any"]) == (0.0, 0.5)
    assert summary["mIoU"] == 0.0  # CROG's intersection / (union + 1e-6): an empty pair scores 0


def test_crog_decoding_takes_a_sigmoid_of_q_and_thresholds_the_mask_at_035():
    from ogrg_robot.train.rgs import predict_sample

    size = 64
    quality = np.full((size, size), -4.0)
    quality[30:33, 30:33] = 0.3  # raw: below the 0.4 peak threshold; sigmoid(0.3) = 0.57, above it
    mask_logit = np.full((size, size), math.log(0.38 / 0.62))  # probability 0.38
    outputs = {"mask": mask_logit, "quality": quality, "sin2": np.zeros((size, size)),
               "cos2": np.ones((size, size)), "width": np.zeros((size, size))}
    paper_mask, paper_grasps = predict_sample(outputs, (size, size), size, 100.0, 0.5)
    crog_mask, crog_grasps = predict_sample(outputs, (size, size), size, 100.0, 0.5, metric="crog")
    assert not paper_mask.any() and paper_grasps == []
    assert crog_mask.all() and len(crog_grasps) == 1
    (grasp, q), = crog_grasps
    assert (round(grasp.x), round(grasp.y)) == (31, 31) and grasp.width == pytest.approx(50.0)  # sigmoid(0) * 100


def test_an_unknown_metric_is_a_one_line_error(tmp_path):
    from ogrg_robot.cli.rgs import rgs_eval_command
    from ogrg_robot.errors import OgrgError

    with pytest.raises(OgrgError, match=r"^unknown --metric 'cornell'; choose one of paper, crog$"):
        rgs_eval_command(tmp_path / "x.safetensors", tmp_path, metric="cornell")


@pytest.mark.slow
def test_rgs_eval_prints_crogs_row_with_metric_crog_and_todays_rows_with_paper(tmp_path, capsys):
    from test_rgs import make_fixture, toy_config

    from ogrg_robot.cli.rgs import rgs_eval_command
    from ogrg_robot.train.engine import TrainConfig
    from ogrg_robot.train.rgs import train_rgs

    root = make_fixture(tmp_path / "ocid")
    cfg = TrainConfig(out_dir=tmp_path / "run", steps=1, batch_size=2, workers=0, progress=False,
                      checkpoint_every=None)
    checkpoint = train_rgs(root, cfg, preset=toy_config(), load_pretrained=False).checkpoint
    capsys.readouterr()
    for metric, rows in (("crog", ["| toy (CROG's evaluation) |"]),
                         ("paper", ["| toy |", "| toy (CROG's reference angle test) |"])):
        assert rgs_eval_command(checkpoint, root, batch_size=2, workers=0, name="toy", progress=False,
                                metric=metric, out_json=tmp_path / f"{metric}.json") == 0
        table = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| toy")]
        assert [line[:len(r)] for line, r in zip(table, rows)] == rows and len(table) == len(rows)
        assert f'"metric": "{metric}"' in (tmp_path / f"{metric}.json").read_text()
