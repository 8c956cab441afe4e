"""The shipped inference after the speed work answers as before: the same masks and grasps on 100 frames.

tests/data/inference_reference.npz holds the masks and grasps of the shipped inference (the shipped weights, four
flipped views, geometric relations, the checked MGN pick) on 100 frames of the simulated rig, recorded by
benchmarks/make_inference_reference.py from the code before the speed work (commit 0d35308), and recorded again at
b804d72 after two intended changes of the grasp step (the masks the same; of the 99 grasps, 17 moved with the finger
depth of ab66ac8, whose hand check looks 1.5 cm down instead of 2.5, and 45 more with the checked pick's turns of
b804d72), at f8ce289 (5 grasps moved with the checked pick's least-blocked fallback), at 4bfe335 (one mask, an
instruction that was refused and is now picked among the noun's regions) and at 92f04e8 (the masks the same; 73 of
the 100 grasps moved, 40 by more than 2 px, 23 to another angle, each candidate centred on the object's top). The frames are drawn
again here by the same seeded code, and their digests are checked first, so a frame rendered differently is told
apart from an inference that answers differently. The torch backend must give exactly the recorded outputs; the
ONNX Runtime backend, whose fused kernels round differently, must agree within the tolerance stated below, and the
bfloat16 backend (torch-bf16: about three significant digits) within its own, looser one.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

import make_inference_reference as reference  # noqa: E402  (benchmarks/ is not a package)

# The ONNX backend's tolerance against the recorded (eager) outputs, on every frame: the mask's IoU with the
# recorded one, the grasp's pixel distance (px), its angle and depth, its affordance.
ONNX_MASK_IOU = 0.99
ONNX_GRASP_PX = 2.0
ONNX_DEPTH_M = 1e-3
ONNX_QUALITY = 1e-3
ONNX_FRAMES = 30  # of the 100: the export and a second pass over all would double the test's time

# The bf16 backend's tolerance (measured on all 100 frames at its introduction: mask IoU 0.972 at worst, median
# 0.999; 90 of 99 grasps within 2 px and at the same angle, the others moved to another near-tied candidate,
# every one on the recorded mask).
BF16_MASK_IOU = 0.97  # on every frame
BF16_MEDIAN_IOU = 0.99
BF16_SAME_GRASP_SHARE = 0.8  # grasps within ONNX_GRASP_PX and at the recorded angle
BF16_FRAMES = 30


@pytest.fixture(scope="module")
def recorded():
    data = np.load(reference.DEFAULT_OUT)
    shape = tuple(int(n) for n in data["mask_shape"])
    masks = np.unpackbits(data["masks"], axis=1)[:, : shape[0] * shape[1]].reshape(-1, *shape).astype(bool)
    assert len(masks) == 100 and tuple(data["grasp_fields"]) == reference.GRASP_FIELDS
    return data, masks


@pytest.fixture
def reference_threads(recorded):
    """torch's thread count as the reference was recorded: the MGN's last digits depend on it."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(int(recorded[0]["threads"]))
    yield
    torch.set_num_threads(n)


def outputs(count: int, seed: int, backend: str, data) -> list[tuple[np.ndarray, np.ndarray]]:
    """(mask, grasp fields) per frame, after checking each frame is the recorded one."""
    got = []
    for i, (instruction, digest, mask, grasp) in enumerate(reference.shipped_outputs(count, seed, backend)):
        assert instruction == data["instructions"][i], f"frame {i}: the scene draws another instruction"
        assert digest == data["digests"][i], (f"frame {i} renders differently from the recorded one: the simulated "
                                              "rig changed, not the inference")
        fields = np.full(len(reference.GRASP_FIELDS), np.nan) if grasp is None else \
            np.array([getattr(grasp, f) for f in reference.GRASP_FIELDS], dtype=np.float64)
        got.append((mask, fields))
    return got


@pytest.mark.slow
def test_the_torch_pipeline_gives_the_recorded_masks_and_grasps_on_100_frames(recorded, reference_threads):
    data, masks = recorded
    got = outputs(100, int(data["seed"]), "torch", data)
    assert len(got) == 100
    for i, (mask, grasp) in enumerate(got):
        assert np.array_equal(mask, masks[i]), f"frame {i} ('{data['instructions'][i]}'): the mask differs in " \
                                               f"{int((mask != masks[i]).sum())} pixels"
        np.testing.assert_array_equal(grasp, data["grasps"][i], err_msg=f"frame {i}: the grasp differs")
    assert sum(m.any() for m, _ in got) >= 90 and sum(not np.isnan(g[0]) for _, g in got) >= 90  # not vacuous


@pytest.mark.slow
def test_the_onnx_backend_gives_the_recorded_masks_and_grasps_within_its_tolerance(recorded, reference_threads):
    data, masks = recorded
    got = outputs(ONNX_FRAMES, int(data["seed"]), "onnx", data)
    fields = {f: k for k, f in enumerate(reference.GRASP_FIELDS)}
    for i, (mask, grasp) in enumerate(got):
        union = (mask | masks[i]).sum()
        iou = (mask & masks[i]).sum() / union if union else 1.0
        assert iou >= ONNX_MASK_IOU, f"frame {i}: mask IoU {iou:.4f} with the torch backend's"
        want = data["grasps"][i]
        assert np.isnan(grasp[0]) == np.isnan(want[0]), f"frame {i}: a grasp on one backend only"
        if np.isnan(want[0]):
            continue
        u, v, angle, depth, quality = (fields[f] for f in ("u", "v", "angle", "depth", "quality"))
        assert np.hypot(grasp[u] - want[u], grasp[v] - want[v]) <= ONNX_GRASP_PX, f"frame {i}: grasp moved"
        assert grasp[angle] == pytest.approx(want[angle]), f"frame {i}: another grasp angle"
        assert abs(grasp[depth] - want[depth]) <= ONNX_DEPTH_M and abs(grasp[quality] - want[quality]) <= ONNX_QUALITY


@pytest.mark.slow
def test_the_bf16_backend_gives_the_recorded_masks_and_grasps_within_its_tolerance(recorded, reference_threads):
    data, masks = recorded
    got = outputs(BF16_FRAMES, int(data["seed"]), "torch-bf16", data)
    fields = {f: k for k, f in enumerate(reference.GRASP_FIELDS)}
    u, v, angle = (fields[f] for f in ("u", "v", "angle"))
    ious, same, grasps = [], 0, 0
    for i, (mask, grasp) in enumerate(got):
        union = (mask | masks[i]).sum()
        ious.append((mask & masks[i]).sum() / union if union else 1.0)
        assert ious[-1] >= BF16_MASK_IOU, f"frame {i}: mask IoU {ious[-1]:.4f} with the fp32 mask"
        want = data["grasps"][i]
        assert np.isnan(grasp[0]) == np.isnan(want[0]), f"frame {i}: a grasp in one precision only"
        if np.isnan(want[0]):
            continue
        grasps += 1
        assert masks[i][int(round(grasp[v])), int(round(grasp[u]))], f"frame {i}: the grasp left the object"
        same += np.hypot(grasp[u] - want[u], grasp[v] - want[v]) <= ONNX_GRASP_PX and \
            grasp[angle] == pytest.approx(want[angle])
    assert np.median(ious) >= BF16_MEDIAN_IOU
    assert grasps >= 25 and same >= BF16_SAME_GRASP_SHARE * grasps, f"{same} of {grasps} grasps as in fp32"


def test_the_bf16_backend_is_refused_off_the_cpu():
    import torch

    from ogrg_robot.errors import OgrgError
    from ogrg_robot.model.bf16 import precision

    with pytest.raises(OgrgError, match="the torch-bf16 backend runs on the CPU, not on cuda"):
        precision("torch-bf16", torch.device("cuda"))


def test_an_instruction_asked_again_reuses_its_text_features_and_answers_the_same():
    from ogrg_robot import services
    from ogrg_robot.model.inference import load_grounder
    from ogrg_robot.model.views import with_views
    from ogrg_robot.rig import sim_config
    from ogrg_robot.sim import scenes
    from ogrg_robot.sim.rig import open_sim_rig

    rig = open_sim_rig(sim_config(), seed=0, scene=scenes.demo_scene())
    try:
        frame = rig.camera.capture()
    finally:
        rig.close()
    inner = load_grounder(services.SHIPPED_GROUNDER)
    grounder = with_views(inner)
    calls = []
    prefix = inner.network.text_prefix
    inner.network.text_prefix = lambda *a: calls.append(1) or prefix(*a)
    first = grounder.ground(frame, "pick up the green sponge")
    again = grounder.ground(frame, "pick up the green sponge")
    other = grounder.ground(frame, "pick up the mustard bottle on the left")
    assert len(calls) == 2  # the repeated instruction's text features came from the grounder's store
    np.testing.assert_array_equal(again.score, first.score)
    np.testing.assert_array_equal(again.mask, first.mask)
    assert not np.array_equal(other.mask, first.mask)


def test_an_unknown_backend_is_refused_by_name():
    from ogrg_robot import services
    from ogrg_robot.errors import OgrgError
    from ogrg_robot.model.inference import load_grounder
    from ogrg_robot.model.mgn_grasp import load_predictor

    with pytest.raises(OgrgError, match="unknown backend 'tensorrt'; choose one of torch, torch-bf16, onnx"):
        load_grounder(services.SHIPPED_GROUNDER, backend="tensorrt")
    with pytest.raises(OgrgError, match="unknown backend 'gpu'"):
        load_predictor(services.SHIPPED_MGN, backend="gpu")


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["onnx", "torch-bf16"])
def test_a_trial_runs_on_another_backend_from_the_command_line(tmp_path, backend):
    from typer.testing import CliRunner

    from ogrg_robot.cli import app

    result = CliRunner().invoke(app, ["trial", "--backend", backend, "--instruction",
                                      "pass the mustard bottle below the sponge", "--data-dir", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert "grounded: mustard_bottle (instance 2)" in result.output
    assert "right object; grasped" in result.output

