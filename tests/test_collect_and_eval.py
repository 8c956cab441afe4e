"""Simulated data collection (deterministic, resumable, shardable), RGA training, and evaluation metrics."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ogrg_robot import language
from ogrg_robot.evaluate import CaseResult, GraspReport, eval_grounding, load_scene_frame
from ogrg_robot.perception import Grounding, SceneObject
from ogrg_robot.sim.collect import CollectConfig, collect, pending_indices, scene_path


@pytest.fixture(scope="module")
def collected(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("scenes")
    collect(CollectConfig(out_dir=out, scenes=3, seed=7, grasps_per_scene=2, min_objects=3, max_objects=5),
            progress=False)
    return out


def _objects(data) -> list[SceneObject]:
    return [SceneObject(o["instance_id"], o["name"], tuple(o["position"])) for o in json.loads(str(data["objects"]))]


@pytest.mark.slow
def test_collection_writes_triplets_with_labels(collected):
    frame, data = load_scene_frame(scene_path(collected, 0))
    assert frame.rgb.shape == (240, 320, 3) and frame.depth.shape == (240, 320)
    instructions = json.loads(str(data["instructions"]))
    assert {ins["kind"] for ins in instructions} <= {"abs", "rel", "attr_cls", "attr_base"} and instructions
    grasps = data["grasps"]
    assert grasps.shape == (2, 5)
    for u, v, k, label, target in grasps:
        assert data["segmentation"][int(v), int(u)] == int(target)  # the labelled pixel lies on its target
        assert 0 <= k < 6 and label in (0.0, 1.0)


def test_every_collected_instruction_resolves_to_its_target(collected):
    for path in sorted(collected.glob("scene_*.npz")):
        data = np.load(path)
        objects = _objects(data)
        for ins in json.loads(str(data["instructions"])):
            assert language.resolve(ins["text"], objects) == ins["target"], ins["text"]


def test_collection_is_deterministic_and_resumable(collected, tmp_path):
    cfg = CollectConfig(out_dir=tmp_path, scenes=3, seed=7, grasps_per_scene=2, min_objects=3, max_objects=5,
                        shard=(1, 2))
    assert pending_indices(cfg) == [1]
    assert collect(cfg, progress=False) == 1
    assert collect(cfg, progress=False) == 0  # resumed: nothing left to do
    a, b = np.load(scene_path(collected, 1)), np.load(scene_path(tmp_path, 1))
    for key in ("rgb", "depth", "segmentation", "grasps"):
        np.testing.assert_array_equal(a[key], b[key])
    assert str(a["instructions"]) == str(b["instructions"])


def test_protocol_scenes_need_the_spatial_words(tmp_path):
    """Protocol-share scenes hold three identical instances, and spatial instructions name one of them."""
    cfg = CollectConfig(out_dir=tmp_path, scenes=2, seed=5, grasps_per_scene=0, protocol_share=1.0,
                        repeated_target_share=1.0, instructions_per_kind=2)
    collect(cfg, progress=False)
    for path in sorted(tmp_path.glob("scene_*.npz")):
        data = np.load(path)
        objects = _objects(data)
        names = [o.name for o in objects]
        triple = [n for n in set(names) if names.count(n) == 3]
        assert len(objects) in (4, 7) and len(triple) == 1
        spatial = [ins for ins in json.loads(str(data["instructions"])) if ins["kind"] in ("abs", "rel")]
        assert spatial
        for ins in spatial:
            assert names[ins["target"] - 1] == triple[0], ins["text"]
            assert language.resolve(ins["text"], objects) == ins["target"], ins["text"]


@pytest.mark.slow
def test_collection_and_evaluation_draw_backgrounds_from_their_side_of_the_split(collected, tmp_path):
    """The split in ogrg_robot.sim.textures, as `ogrg collect --backgrounds` and `ogrg eval`'s seen/unseen use it."""
    from ogrg_robot.evaluate import PAPER_SETTINGS, paper_case
    from ogrg_robot.sim.collect import sample_spec
    from ogrg_robot.sim.textures import HELDOUT_BACKGROUNDS, TRAIN_BACKGROUNDS

    train, heldout = set(TRAIN_BACKGROUNDS), set(HELDOUT_BACKGROUNDS)
    assert train and heldout and not train & heldout
    assert {int(np.load(p)["background"]) for p in collected.glob("scene_*.npz")} <= train  # the default: train
    out = tmp_path / "heldout"  # what `ogrg collect --backgrounds heldout` runs
    assert collect(CollectConfig(out_dir=out, scenes=2, grasps_per_scene=0, backgrounds="heldout", protocol_share=0.5),
                   progress=False) == 2
    assert {int(np.load(p)["background"]) for p in out.glob("scene_*.npz")} <= heldout
    for backgrounds, pool in (("train", train), ("heldout", heldout)):  # many draws of the collector's sampler
        cfg = CollectConfig(out_dir=tmp_path, backgrounds=backgrounds, protocol_share=0.5)
        drawn = {sample_spec(cfg, np.random.default_rng([3, index])).background for index in range(30)}
        assert drawn <= pool and len(drawn) > 3, (backgrounds, drawn)
    for index in range(3 * len(PAPER_SETTINGS)):  # the paper protocol: seen on training, unseen on held-out ones
        case = paper_case(index, seed=4242)
        assert case.spec.background in (heldout if case.setting.startswith("unseen/") else train), case.setting


@pytest.fixture
def collector(tmp_path):
    from ogrg_robot.sim.collect import SceneCollector

    c = SceneCollector(CollectConfig(out_dir=tmp_path, scenes=3, seed=7, grasps_per_scene=2, min_objects=3,
                                     max_objects=5))
    yield c
    c.rig.close()


SCENE_WITH_TWO_PICKS = 1  # seed 7: both of its grasp attempts plan, and the arm moves in each


def test_a_blocked_arm_during_an_attempt_is_a_failed_grasp(collector, monkeypatch):
    from ogrg_robot.errors import DriverError

    moves = []

    def blocked(trajectory):
        moves.append(trajectory.label)
        raise DriverError(f"joint 4 lags its target during '{trajectory.label}': the arm is blocked (collision)")

    monkeypatch.setattr(collector.rig.arm, "follow", blocked)
    grasps = collector.collect_scene(SCENE_WITH_TWO_PICKS)["grasps"]
    assert moves == ["descend", "descend"]  # the approach is a teleport; each attempt stopped at its first move
    assert grasps.shape == (2, 5) and (grasps[:, 3] == 0).all()


def test_a_bug_during_an_attempt_propagates_instead_of_becoming_a_negative_label(collector, monkeypatch):
    from ogrg_robot.motion import pick

    def broken(trajectory):
        raise ValueError("trajectory has NaN joint targets")

    with monkeypatch.context() as m:
        m.setattr(collector.rig.arm, "follow", broken)
        with pytest.raises(ValueError, match="NaN joint targets"):
            collector.collect_scene(SCENE_WITH_TWO_PICKS)

    real_plan_pick = pick.plan_pick

    def plan_with_an_unknown_step(*args, **kwargs):
        plan = real_plan_pick(*args, **kwargs)
        if isinstance(plan, pick.PickPlan):
            plan.steps.insert(3, "wiggle")  # a step no executor knows
        return plan

    monkeypatch.setattr(pick, "plan_pick", plan_with_an_unknown_step)
    with pytest.raises(TypeError, match="unknown pick plan step 'wiggle'"):
        collector.collect_scene(SCENE_WITH_TWO_PICKS)


class _GroundTruthGrounder:
    """Returns the true mask (read from the file, as a perfect model would), or a shifted/empty one."""

    name = "truth"

    def __init__(self, scene_dir: Path, mode: str):
        self.masks = {}
        for path in scene_dir.glob("scene_*.npz"):
            data = np.load(path)
            for ins in json.loads(str(data["instructions"])):
                self.masks[ins["text"]] = data["segmentation"] == ins["target"]
        self.mode = mode

    def ground(self, frame, instruction):
        mask = self.masks[instruction]
        if self.mode == "empty":
            mask = np.zeros_like(mask)
        elif self.mode == "doubled":  # the truth plus as many wrong pixels: IoU exactly 1/2
            extra = np.zeros_like(mask)
            extra.flat[np.flatnonzero(~mask)[: mask.sum()]] = True
            mask = mask | extra
        return Grounding(mask=mask)


@pytest.mark.parametrize("mode, expected", [("truth", 100.0), ("empty", 0.0), ("doubled", 50.0)])
def test_grounding_oiou_has_known_values(collected, mode, expected):
    scores = eval_grounding(_GroundTruthGrounder(collected, mode), collected, progress=False)
    assert scores.oiou["Avg"] == pytest.approx(expected)
    for kind in ("Abs", "Rel", "Attr-cls", "Attr-base"):
        if kind in scores.oiou:
            assert scores.oiou[kind] == pytest.approx(expected)
            # the doubled masks add background pixels only, so they still mostly cover the named object
            assert scores.named[kind] == (0.0 if mode == "empty" else 100.0)


def test_grasp_report_rates():
    results = [CaseResult("seen/4-obj/abs", "x", True, True, None)] * 3 + \
              [CaseResult("seen/4-obj/abs", "x", True, False, "dropped")] + \
              [CaseResult("unseen/7-obj/rel", "x", False, False, "wrong object")] * 2
    report = GraspReport("paper", "m", results)
    rates = report.rates()
    assert rates["seen/4-obj/abs"]["grasp_success"] == pytest.approx(75.0)
    assert rates["unseen/7-obj/rel"]["grounding"] == pytest.approx(0.0)
    assert report.overall() == pytest.approx(50.0)
    assert json.loads(report.to_json())["overall_grasp_success"] == pytest.approx(50.0)
    assert json.loads(report.to_json())["overall_grounding"] == pytest.approx(100.0 * 4 / 6)
    cases = json.loads(report.to_json())["cases"]
    assert [c["failure"] for c in cases].count("wrong object") == 2 and cases[3]["lifted"] is False
    assert report.failures() == [("wrong object", 0, 2), ("dropped", 1, 0)]


def test_like_failures_count_together_whatever_their_numbers():
    from ogrg_robot.evaluate import failure_kind

    lag = ("joint 6 lags its target by 0.034 rad at t=0.23 s of 'descend': the arm is blocked (collision); move it "
           "clear and plan again")
    short = ("the arm did not reach the end of 'descend' (joint 2 is 0.015 rad short): it is blocked (collision); "
             "move it clear and plan again")
    assert failure_kind(lag) == failure_kind(short) == "the arm was blocked in 'descend'"
    assert failure_kind("no safe plan: joint 4 at 2.91 rad") == failure_kind("no safe plan: joint 4 at 2.87 rad")
    assert failure_kind(None) == "the named object was not lifted"
    results = [CaseResult("s", "x", True, False, lag), CaseResult("s", "x", False, False, short),
               CaseResult("s", "x", True, False, None), CaseResult("s", "x", True, True, None)]
    assert GraspReport("paper", "m", results).failures() == [("the arm was blocked in 'descend'", 1, 1),
                                                              ("the named object was not lifted", 1, 0)]


@pytest.mark.slow
def test_a_few_training_steps_lower_the_grounding_and_mgn_losses(collected, tmp_path):
    import torch

    from ogrg_robot.train.engine import TrainConfig
    from ogrg_robot.train.rga import train_grounding, train_mgn

    torch.manual_seed(0)
    cfg = dict(batch_size=4, progress=False, checkpoint_every=None, log_interval=1)
    g = train_grounding(collected, "tiny", TrainConfig(out_dir=tmp_path / "g", steps=12, lr=3e-4, **cfg),
                        image_size=96, export=tmp_path / "g.safetensors")
    first, last = np.mean([l for _, l in g.losses[:3]]), np.mean([l for _, l in g.losses[-3:]])
    assert last < first, g.losses
    m = train_mgn(collected, "tiny", TrainConfig(out_dir=tmp_path / "m", steps=12, lr=1e-3, **cfg),
                  export=tmp_path / "m.safetensors")
    first, last = np.mean([l for _, l in m.losses[:3]]), np.mean([l for _, l in m.losses[-3:]])
    assert last < first, m.losses
    # The exported files are what `ogrg trial --checkpoint/--mgn-checkpoint` load.
    from ogrg_robot.model.inference import load_grounder
    from ogrg_robot.model.mgn_grasp import load_predictor

    frame, _ = load_scene_frame(scene_path(collected, 0))
    grounding = load_grounder(tmp_path / "g.safetensors").ground(frame, "pick up the red cup")
    assert grounding.mask.shape == frame.depth.shape
    grounding.mask[100:110, 150:160] = True
    grasp = load_predictor(tmp_path / "m.safetensors").predict(frame, grounding)
    assert grasp is not None and grounding.mask[int(round(grasp.v)), int(round(grasp.u))]
    # `ogrg model export` turns a run's latest checkpoint into the same model, to evaluate a run while it trains.
    from ogrg_robot.train.rga import export_run

    assert export_run(tmp_path / "g", tmp_path / "g-run.safetensors") == ("ogrg", 12)
    exported = load_grounder(tmp_path / "g-run.safetensors").ground(frame, "pick up the red cup")
    np.testing.assert_array_equal(exported.score, load_grounder(tmp_path / "g.safetensors").ground(
        frame, "pick up the red cup").score)
    # A mask threshold chosen on validation scenes is stored with the exported model; a bad one is refused.
    from ogrg_robot.errors import OgrgError
    from ogrg_robot.model.checkpoint import read_checkpoint

    export_run(tmp_path / "g", tmp_path / "g-04.safetensors", mask_threshold=0.4)
    assert read_checkpoint(tmp_path / "g-04.safetensors")[0].mask_threshold == 0.4
    assert load_grounder(tmp_path / "g-04.safetensors").config.mask_threshold == 0.4
    with pytest.raises(OgrgError, match="not a probability"):
        export_run(tmp_path / "g", tmp_path / "bad.safetensors", mask_threshold=1.5)
    assert export_run(tmp_path / "m", tmp_path / "m-run.safetensors") == ("mgn", 12)
    np.testing.assert_array_equal(load_predictor(tmp_path / "m-run.safetensors").affordances(frame, grounding.mask),
                                  load_predictor(tmp_path / "m.safetensors").affordances(frame, grounding.mask))


@pytest.mark.slow
def test_an_mgn_trained_on_windows_keeps_its_window_and_grasps_inside_the_mask(collected, tmp_path):
    import torch

    from ogrg_robot.model.crop import CropBox
    from ogrg_robot.model.mgn_grasp import load_predictor
    from ogrg_robot.perception import Grounding
    from ogrg_robot.train.engine import TrainConfig
    from ogrg_robot.train.rga import train_mgn

    torch.manual_seed(0)
    cfg = TrainConfig(out_dir=tmp_path / "w", steps=12, lr=1e-3, batch_size=4, progress=False,
                      checkpoint_every=None, log_interval=1)
    shipped = Path(__file__).parents[1] / "ogrg_robot" / "weights" / "mgn-tiny.safetensors"
    m = train_mgn(collected, "tiny", cfg, export=tmp_path / "w.safetensors", init=shipped, crop_m=0.3)
    assert np.mean([l for _, l in m.losses[-3:]]) < np.mean([l for _, l in m.losses[:3]]), m.losses
    predictor = load_predictor(tmp_path / "w.safetensors")
    assert predictor.config.mgn.crop_m == 0.3  # the window travels with the checkpoint
    frame, _ = load_scene_frame(scene_path(collected, 0))
    mask = np.zeros(frame.depth.shape, bool)
    mask[100:120, 150:170] = True
    a = predictor.affordances(frame, mask)
    assert a.shape[1:] == frame.depth.shape
    # Nothing outside the window: the MGN did not look there.
    box = CropBox.around(mask, frame.depth, frame.intrinsics.fx, predictor.config.mgn.image_size, 0.3)
    assert not a[:, :, : max(0, int(box.x0) - 2)].any() and not a[:, : max(0, int(box.y0) - 2)].any()
    grasp = predictor.predict(frame, Grounding(mask=mask))
    assert grasp is not None and mask[int(round(grasp.v)), int(round(grasp.u))]
    # Fine-tuning it further keeps its window unless told otherwise.
    again = train_mgn(collected, "tiny", TrainConfig(out_dir=tmp_path / "w2", steps=2, batch_size=4, progress=False,
                                                     checkpoint_every=None), export=tmp_path / "w2.safetensors",
                      init=tmp_path / "w.safetensors")
    assert again.step == 2 and load_predictor(tmp_path / "w2.safetensors").config.mgn.crop_m == 0.3


@pytest.mark.slow
def test_torchrun_two_processes_train_the_mgn(collected, tmp_path):
    torchrun = Path(sys.executable).parent / "torchrun"
    ogrg = Path(sys.executable).parent / "ogrg"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([str(torchrun), "--nproc_per_node=2", "--master_port=29533", str(ogrg), "train",
                           "--task", "mgn", "--data", str(collected), "--out", str(tmp_path / "ddp"),
                           "--steps", "2", "--batch-size", "2"],
                          capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "trained 2 steps" in proc.stdout
    assert (tmp_path / "ddp" / "checkpoint" / "model.safetensors").is_file()


@pytest.mark.slow
def test_a_protocol_case_with_three_big_boxes_draws_distractors_that_fit():
    """Case 986 of the default 1600 (three tissue boxes, a cracker box among 7) did not fit at the first draw."""
    from ogrg_robot.evaluate import paper_case

    case = paper_case(986, seed=1000)
    names = [p.name for p in case.spec.objects]
    assert case.setting == "seen/7-obj/rel" and len(names) == 7 and names.count("tissue_box") == 3


@pytest.mark.slow
def test_the_reference_loss_trains_a_reference_output_that_inference_ignores(collected, tmp_path):
    import torch

    from ogrg_robot.model.backbones import load_tokenizer
    from ogrg_robot.model.checkpoint import read_checkpoint
    from ogrg_robot.model.config import preset_config
    from ogrg_robot.model.inference import load_grounder
    from ogrg_robot.train.engine import TrainConfig
    from ogrg_robot.train.rga import GroundingDataset, train_grounding

    config = preset_config("tiny", "rga", image_size=96)
    data = GroundingDataset(collected, config, load_tokenizer(config.text))
    rel = [i for i, (_, ins) in enumerate(data.items) if ins["kind"] == "rel"]
    assert rel
    for i in range(len(data)):
        s, ins = data.items[i]
        item = data[i]
        seg = data.cache.frames[s].segmentation
        assert bool(item["has_reference"]) == (ins["kind"] == "rel")
        expected = seg == ins["reference"] if ins["kind"] == "rel" else np.zeros_like(seg, bool)
        np.testing.assert_array_equal(item["reference"][0].numpy() > 0, expected)

    torch.manual_seed(0)
    cfg = TrainConfig(out_dir=tmp_path / "r", steps=12, lr=3e-4, batch_size=4, progress=False,
                      checkpoint_every=None, log_interval=1)
    result = train_grounding(collected, "tiny", cfg, image_size=96, export=tmp_path / "r.safetensors",
                             reference_weight=0.5)
    first, last = np.mean([l for _, l in result.losses[:3]]), np.mean([l for _, l in result.losses[-3:]])
    assert last < first, result.losses
    assert read_checkpoint(tmp_path / "r.safetensors")[0].reference_head
    grounder = load_grounder(tmp_path / "r.safetensors")
    assert grounder.model.reference is not None and torch.count_nonzero(grounder.model.reference.weight) > 0
    frame, _ = load_scene_frame(scene_path(collected, 0))
    assert grounder.ground(frame, "pick up the red cup").mask.shape == frame.depth.shape


@pytest.mark.slow
def test_two_worker_processes_give_the_same_grasp_report_as_one():
    """With the oracle and the geometric grasp (no network whose float sums vary with threads), exactly the same."""
    import functools

    from ogrg_robot import services
    from ogrg_robot.evaluate import eval_grasp

    make = functools.partial(services.build_services, choice=services.Choice("oracle", "geometric", "rga"))
    one = eval_grasp(make, protocol="mixed", cases=12, seed=3, progress=False)
    two = eval_grasp(make, protocol="mixed", cases=12, seed=3, progress=False, workers=2)
    assert one.method == two.method == "oracle+geometric"
    assert len(one.results) == 12 and one.results == two.results
    assert one.rates() == two.rates()


def test_flip_augmentation_draws_each_view_with_its_flipped_words_and_masks(collected):
    """A flipped item is the flipped scene: its words still name the target there, its masks are flipped."""
    import torch

    from ogrg_robot.model.backbones import load_tokenizer
    from ogrg_robot.model.config import preset_config
    from ogrg_robot.model.preprocess import tokenize
    from ogrg_robot.model.views import flipped_instruction
    from ogrg_robot.sim.spec import WORKSPACE_X, WORKSPACE_Y
    from ogrg_robot.train.rga import GroundingDataset

    config = preset_config("tiny", "rga", image_size=96)
    tokenizer = load_tokenizer(config.text)
    data = GroundingDataset(collected, config, tokenizer, flip_augment=True)
    assert data.views == ("", "h", "v", "hv")
    cx, cy = np.mean(WORKSPACE_X), np.mean(WORKSPACE_Y)  # the camera looks down at the workspace's centre
    flipped_words = 0
    for i, (s, ins) in enumerate(data.items):
        plain = data.item(i, 0)
        objects = _objects(np.load(sorted(collected.glob("scene_*.npz"))[s]))
        for v, view in enumerate(data.views):
            item = data.item(i, v)
            dims = [d for axis, d in (("v", -2), ("h", -1)) if axis in view]
            for key in ("image", "depth", "mask", "reference"):
                expected = plain[key].flip(dims) if dims else plain[key]
                assert torch.equal(item[key], expected), (key, view)
            text = flipped_instruction(ins["text"], view)
            flipped_words += text != ins["text"]
            ids, _ = tokenize(tokenizer, [text], config.max_tokens)
            assert torch.equal(item["input_ids"], ids[0])
            # Mirroring swaps the image's left and right (base y), upside down its top and bottom (base x).
            moved = [SceneObject(o.instance_id, o.name, (2 * cx - o.position[0] if "v" in view else o.position[0],
                                                         2 * cy - o.position[1] if "h" in view else o.position[1],
                                                         o.position[2])) for o in objects]
            assert language.resolve(text, moved) == ins["target"], (ins["text"], view, text)
    assert flipped_words > 0  # the fixture has spatial words to swap
    torch.manual_seed(0)
    views = [data.item(0, v)["image"] for v in range(len(data.views))]
    drawn = set()
    for _ in range(40):
        image = data[0]["image"]
        drawn.add(next(v for v, view in enumerate(views) if torch.equal(image, view)))
    assert drawn == {0, 1, 2, 3}  # training draws every view


def test_mgn_fine_tuning_starts_from_the_given_checkpoint(collected, tmp_path):
    import torch

    from ogrg_robot.model.checkpoint import load_mgn
    from ogrg_robot.services import SHIPPED_MGN as shipped
    from ogrg_robot.train.engine import TrainConfig
    from ogrg_robot.train.rga import train_mgn

    # With a zero learning rate the one step moves no weight (batch norm's running statistics do move): what
    # is exported is what --init loaded, and a run without --init starts elsewhere.
    def weights_after_one_still_step(name: str, init):
        cfg = TrainConfig(out_dir=tmp_path / name, steps=1, lr=0.0, batch_size=2, progress=False,
                          checkpoint_every=None)
        train_mgn(collected, "tiny", cfg, export=tmp_path / f"{name}.safetensors", init=init)
        return dict(load_mgn(tmp_path / f"{name}.safetensors")[0].named_parameters())

    start = dict(load_mgn(shipped)[0].named_parameters())
    tuned = weights_after_one_still_step("tuned", shipped)
    assert all(torch.equal(start[name], tuned[name]) for name in start)
    fresh = weights_after_one_still_step("fresh", None)
    assert not all(torch.equal(start[name], fresh[name]) for name in start)


def test_scenes_of_the_shifted_domain_are_refused_by_training(tmp_path):
    from ogrg_robot.errors import OgrgError
    from ogrg_robot.model.backbones import load_tokenizer
    from ogrg_robot.model.config import resolve_config
    from ogrg_robot.train.rga import GroundingDataset

    collect(CollectConfig(out_dir=tmp_path, scenes=1, seed=3, grasps_per_scene=0, min_objects=3, max_objects=3,
                          domain="shifted"), progress=False)
    assert str(np.load(scene_path(tmp_path, 0))["domain"]) == "shifted"
    config = resolve_config("tiny", "rga")
    with pytest.raises(OgrgError, match="shifted domain, which is for evaluation only"):
        GroundingDataset(tmp_path, config, load_tokenizer(config.text))


def _hidden_target_services(rig):
    """The oracle and the geometric grasp, with a grounder that cannot see the first case's target."""
    from ogrg_robot import services
    from ogrg_robot.grounders.oracle import TargetHidden

    built = services.build_services(rig, services.Choice("oracle", "geometric", "rga"))
    seen = built.grounder.ground
    calls = []

    def ground(frame, instruction):
        calls.append(instruction)
        if len(calls) == 1:
            raise TargetHidden("the cup that 'pass the cup' names (instance 3) is not visible in the camera frame")
        return seen(frame, instruction)

    built.grounder.ground = ground
    return built


def test_a_case_whose_target_the_camera_cannot_see_fails_and_the_evaluation_goes_on():
    from ogrg_robot.evaluate import eval_grasp

    report = eval_grasp(_hidden_target_services, protocol="paper", cases=3, seed=3, progress=False)
    assert len(report.results) == 3
    first = report.results[0]
    assert (first.grounding_correct, first.grasp_success) == (False, False)
    assert "is not visible in the camera frame" in first.failure_reason
    assert all(r.grounding_correct for r in report.results[1:])  # the cases after it ran as usual
    assert json.loads(report.to_json())["cases"][0]["failure"] == first.failure_reason
