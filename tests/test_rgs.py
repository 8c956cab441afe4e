"""RGS on an OCID-VLG-layout fixture: targets, the evaluation decode path, training + evaluation
with the real OGRG code at a toy size, and a two-process torchrun training step on the CPU."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch

from ogrg_robot.cli.rgs import rgs_eval_command, rgs_fixture_command
from ogrg_robot.grasp.codec import decode_grasp_maps
from ogrg_robot.grasp.metrics import jaccard_hit, mask_iou
from ogrg_robot.model.config import DepthConfig, SwinConfig, TextConfig, preset_config
from ogrg_robot.train.engine import TrainConfig
from ogrg_robot.train.ocid import OcidVlg, rect_to_frame
from ogrg_robot.train.rgs import (
    RgsDataConfig,
    RgsDataset,
    eval_rgs,
    predict_sample,
    rgs_table,
    train_rgs,
)

torch.set_num_threads(1)


def toy_config():
    """The OGRG architecture at a toy size (64 px, 2-wide heads): the real code path, fast on a CPU."""
    base = preset_config("tiny", task="rgs", image_size=64)
    return dataclasses.replace(
        base,
        name="toy",
        swin=SwinConfig(embed_dim=8, depths=(1, 1, 1, 1), num_heads=(1, 1, 2, 2), window_size=4, drop_path_rate=0.0),
        text=TextConfig(hidden_size=16, num_layers=4, num_heads=2, intermediate_size=32, source=None,
                        stage_layers=(1, 1, 1, 1)),
        depth=DepthConfig(widths=(4, 4, 8, 8), blocks=(1, 1, 1, 1)),
        head_channels=(8, 8, 8),
    )


def make_fixture(root: Path) -> Path:
    assert rgs_fixture_command(root, scenes=3, seed=5, grasp_labels="geometric") == 0  # the CLI's writer
    return root


@pytest.fixture(scope="module")
def fixture_root(tmp_path_factory):
    return make_fixture(tmp_path_factory.mktemp("rgs_fixture"))


@pytest.fixture(scope="module")
def tokenizer():
    from ogrg_robot.model.backbones import load_tokenizer

    return load_tokenizer(toy_config().text)


@pytest.mark.slow
def test_targets_decode_back_to_the_ground_truth(fixture_root, tokenizer):
    ocid = OcidVlg(fixture_root, "train")
    ds = RgsDataset(ocid, RgsDataConfig(image_size=224, max_tokens=20), tokenizer)
    item = ds[0]
    for key in ("image", "depth", "mask", "quality", "sin2", "cos2", "width", "valid"):
        assert item[key].shape[-2:] == (224, 224)
    assert item["input_ids"].shape == (20,) and item["attention_mask"].sum() > 2
    assert item["valid"][0, 0, 0] == 0 and item["valid"][0, 112, 112] == 1  # padding rows are not valid
    sample = ocid[0]
    box = sample.letterbox(224)
    found = decode_grasp_maps(*(item[k][0].numpy() for k in ("quality", "sin2", "cos2", "width")), top_k=5,
                              width_norm=100.0)
    assert found
    preds = [rect_to_frame(r, box) for r, _ in found]
    assert jaccard_hit(preds, sample.grasps, 1)


def test_the_evaluation_decode_scores_perfect_maps_as_correct(fixture_root, tokenizer):
    """Targets used as predictions go back through unletterboxing, peak finding and J@1."""
    ocid = OcidVlg(fixture_root, "val")
    ds = RgsDataset(ocid, RgsDataConfig(image_size=224, max_tokens=20), tokenizer)
    for i in range(len(ds)):
        item, sample = ds[i], ocid[i]
        outputs = {k: item[k][0].numpy() for k in ("quality", "sin2", "cos2", "width")}
        outputs["mask"] = np.where(item["mask"][0].numpy() > 0.5, 20.0, -20.0)
        mask, grasps = predict_sample(outputs, sample.size, 224, 100.0, 0.5)
        assert mask_iou(mask, sample.mask) > 0.9
        assert jaccard_hit([r for r, _ in grasps], sample.grasps, 1)


@pytest.mark.slow
def test_train_then_evaluate_writes_a_loadable_checkpoint_and_the_table(fixture_root, tmp_path, capsys):
    cfg = TrainConfig(out_dir=tmp_path / "run", steps=2, batch_size=2, lr=1e-3, progress=False, checkpoint_every=None)
    outcome = train_rgs(fixture_root, cfg, preset=toy_config(), load_pretrained=False)
    assert outcome.result.step == 2 and outcome.checkpoint.is_file()
    from ogrg_robot.model.inference import load_grounder

    grounder = load_grounder(outcome.checkpoint)  # the robot side loads it as it is
    assert grounder.config.task == "rgs"
    report = eval_rgs(outcome.checkpoint, fixture_root, split="test", batch_size=2, progress=False, keep_per_sample=True)
    assert report.scores["samples"] == len(OcidVlg(fixture_root, "test"))
    for scores in (report.scores, report.reference_scores):
        assert 0.0 <= scores["mIoU"] <= 1.0 and 0.0 <= scores["J@1"] <= scores["J@Any"] <= 1.0
    assert len(report.per_sample) == report.scores["samples"]
    table = rgs_table([("toy (simulated fixture)", report.scores)])
    assert table.splitlines()[0] == "| Model | mIoU | J@1 | J@Any |"
    assert table.splitlines()[2].startswith("| toy (simulated fixture) | ")

    # the command-line path prints the same table (both angle tests) and writes the JSON report
    assert rgs_eval_command(outcome.checkpoint, fixture_root, split="test", batch_size=2, workers=0, name="toy",
                            out_json=tmp_path / "scores.json", progress=False) == 0
    printed = capsys.readouterr().out
    assert "| toy | " in printed and "| toy (CROG's reference angle test) | " in printed
    assert json.loads((tmp_path / "scores.json").read_text())["scores"]["samples"] == report.scores["samples"]


def test_rgs_fine_tunes_from_an_rga_checkpoint(tmp_path):
    from ogrg_robot.model.checkpoint import save_checkpoint
    from ogrg_robot.model.config import resolve_config
    from ogrg_robot.model.ogrg import OGRG
    from ogrg_robot.train.rgs import build_rgs_model

    rga_config = resolve_config(toy_config(), task="rga")
    torch.manual_seed(3)
    rga = OGRG(rga_config, load_pretrained=False)
    path = save_checkpoint(tmp_path / "rga.safetensors", rga_config, ogrg=rga)
    model, config = build_rgs_model("tiny", init=path)
    assert config.task == "rgs" and model.outputs == ("mask", "quality", "sin2", "cos2", "width")
    for name, value in rga.state_dict().items():
        if name.startswith(("visual.", "text.", "depth.")):
            assert torch.equal(model.state_dict()[name], value), name


@pytest.mark.slow
def test_rgs_from_a_frozen_text_rga_checkpoint_keeps_the_pretrained_text_encoder_frozen(tmp_path):
    """The shipped RGA file omits its frozen MiniLM: fine-tuning must reload it, not start from random text."""
    from ogrg_robot.model.backbones import TextEncoder
    from ogrg_robot.model.checkpoint import read_checkpoint, save_checkpoint
    from ogrg_robot.model.config import resolve_config
    from ogrg_robot.model.ogrg import OGRG
    from ogrg_robot.train.rgs import build_rgs_model

    rga_config = resolve_config(dataclasses.replace(toy_config(), text=preset_config("tiny").text), task="rga")
    rga = OGRG(rga_config, load_pretrained=False)
    rga.text = TextEncoder(rga_config.text, load_weights=True).requires_grad_(False)
    path = save_checkpoint(tmp_path / "rga.safetensors", rga_config, ogrg=rga)
    assert not any(k.startswith("ogrg.text.") for k in read_checkpoint(path)[2])
    model, _ = build_rgs_model("tiny", init=path)
    for name, value in rga.text.state_dict().items():
        assert torch.equal(model.text.state_dict()[name], value), name
    assert not any(p.requires_grad for p in model.text.parameters())
    rgs_path = save_checkpoint(tmp_path / "rgs.safetensors", model.config, ogrg=model)
    assert read_checkpoint(rgs_path)[1]["text_weights"] == "source"  # still small


DDP_SCRIPT = textwrap.dedent("""
    import sys, torch
    sys.path.insert(0, {tests!r})
    from test_rgs import toy_config
    from ogrg_robot.train.engine import TrainConfig, dist_info, shutdown_distributed
    from ogrg_robot.train.rgs import train_rgs
    torch.set_num_threads(1)
    cfg = TrainConfig(out_dir=sys.argv[2], steps=2, batch_size=1, lr=1e-3, progress=False, checkpoint_every=None,
                      log_interval=1)
    outcome = train_rgs(sys.argv[1], cfg, preset=toy_config(), load_pretrained=False)
    checksum = sum(float(p.detach().double().sum()) for p in outcome.model.parameters())
    print(f"RESULT rank={{dist_info().rank}} world={{outcome.result.world_size}} step={{outcome.result.step}} "
          f"loss={{outcome.result.final_loss:.6f}} checksum={{checksum:.10f}}", flush=True)
    shutdown_distributed()
""")


@pytest.mark.slow
def test_torchrun_two_processes_run_an_rgs_training_step_on_cpu(fixture_root, tmp_path):
    script = tmp_path / "ddp_rgs.py"
    script.write_text(DDP_SCRIPT.format(tests=str(Path(__file__).parent)))
    torchrun = Path(sys.executable).parent / "torchrun"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "CUDA_VISIBLE_DEVICES": "", "TOKENIZERS_PARALLELISM": "false"}
    proc = subprocess.run([str(torchrun), "--standalone", "--nproc_per_node=2", str(script), str(fixture_root),
                           str(tmp_path / "out")], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = [dict(kv.split("=") for kv in line.split()[1:]) for line in proc.stdout.splitlines()
            if line.startswith("RESULT")]
    assert sorted(r["rank"] for r in rows) == ["0", "1"]
    assert all(r["world"] == "2" and r["step"] == "2" for r in rows)
    assert rows[0]["loss"] == rows[1]["loss"]  # the logged loss is the mean over both ranks
    assert rows[0]["checksum"] == rows[1]["checksum"]  # gradients were averaged: the replicas agree
    assert (tmp_path / "out" / "ogrg-rgs.safetensors").is_file()  # written once, by rank 0
    assert len((tmp_path / "out" / "train_log.jsonl").read_text().splitlines()) == 2


class MapsFromGroundTruth:
    """A grounder that knows the answer: the target's mask and RGS maps drawn from its mask grasps.

    It stands in for a trained RGS model, so that the maps -> PixelGrasp -> pick path is tested
    on its own: the loop must lift the object with the grasp decoded from Q / angle / width.
    """

    name = "truth-rgs"

    def __init__(self, rig) -> None:
        self.rig = rig

    def ground(self, frame, instruction):
        from ogrg_robot.grasp.codec import angle_map, encode_grasp_maps
        from ogrg_robot.language import resolve
        from ogrg_robot.perception import Grounding
        from ogrg_robot.sim.ocid_fixture import geometric_grasps

        target = resolve(instruction, self.rig.truth.objects())
        mask = frame.segmentation == target
        z = float(np.nanmedian(frame.depth[mask]))
        rects = geometric_grasps(frame.segmentation, target, frame.intrinsics.fx / z, np.random.default_rng(0),
                                 background=-1)
        assert rects
        m = encode_grasp_maps(rects[:1], mask.shape)
        return Grounding(mask=mask, maps={"quality": m.quality, "angle": angle_map(m.sin2, m.cos2),
                                          "width_px": m.width * 100.0})


def test_rgs_maps_drive_a_simulated_pick_through_the_loop():
    from ogrg_robot.loop import Services, run_trial
    from ogrg_robot.motion.kinematics import ArmKinematics
    from ogrg_robot.rig import open_rig, sim_config
    from ogrg_robot.sim.scenes import demo_scene

    rig = open_rig(sim_config(), scene=demo_scene())
    try:
        services = Services(grounder=MapsFromGroundTruth(rig), predictor=None, kinematics=ArmKinematics())
        outcome = run_trial(rig, services, "pick up the sponge", until_verify=True)
    finally:
        rig.close()
    assert outcome.status == "done", outcome.summary
    assert outcome.grounding_correct and outcome.grasp_success, outcome.summary
