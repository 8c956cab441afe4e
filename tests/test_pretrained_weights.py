"""`ogrg train --visual-weights/--text-weights/--depth-weights`: local pretrained files, written here from randomly
initialised timm / transformers / torchvision models saved as the official files are, loaded and shape-checked."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file, save_file
from typer.testing import CliRunner

from ogrg_robot.cli import app
from ogrg_robot.errors import OgrgError
from ogrg_robot.model.config import preset_config

TINY = preset_config("tiny")


def swin_state_dict(embed_dim: int = TINY.swin.embed_dim) -> dict[str, torch.Tensor]:
    """A timm Swin as its published checkpoints hold it: 224 px, window 7, the classifier and final norm."""
    from timm.models.swin_transformer import SwinTransformer

    torch.manual_seed(1)
    swin = SwinTransformer(img_size=224, patch_size=4, embed_dim=embed_dim, depths=TINY.swin.depths,
                           num_heads=TINY.swin.num_heads, window_size=7, num_classes=1000)
    return swin.state_dict()


def bert_folder(folder: Path, hidden: int = TINY.text.hidden_size, layers: int = TINY.text.num_layers) -> Path:
    """A transformers BERT folder as bert-base-uncased's: BertForPreTraining ("bert." prefix, MLM/NSP heads),
    its config and a WordPiece tokenizer (the packaged MiniLM's, which is bert-base-uncased's vocabulary)."""
    from transformers import BertConfig, BertForPreTraining

    from ogrg_robot.model.backbones import minilm_folder

    torch.manual_seed(2)
    config = BertConfig(hidden_size=hidden, num_hidden_layers=layers, num_attention_heads=TINY.text.num_heads,
                        intermediate_size=TINY.text.intermediate_size)
    BertForPreTraining(config).save_pretrained(folder)
    for name in ("vocab.txt", "tokenizer.json", "tokenizer_config.json", "special_tokens_map.json"):
        shutil.copy(minilm_folder() / name, folder / name)
    return folder


def resnet18_file(path: Path) -> Path:
    """torchvision's resnet18 state dict, as torch.save writes its published weights."""
    import torchvision

    torch.manual_seed(3)
    torch.save(torchvision.models.resnet18(weights=None).state_dict(), path)
    return path


def _train(*args: str):
    return CliRunner().invoke(app, ["train", "--steps", "2", "--batch-size", "2", "--workers", "0", "--lr", "1e-9",
                                    "--threads", "1", *args])


def _one_line_error(result, *words: str) -> None:
    assert isinstance(result.exception, OgrgError), result.output
    message = str(result.exception)
    assert "\n" not in message and all(w in message for w in words), message


@pytest.fixture(scope="module")
def scenes(tmp_path_factory) -> Path:
    from ogrg_robot.sim.collect import CollectConfig, collect

    out = tmp_path_factory.mktemp("scenes")
    collect(CollectConfig(out_dir=out, scenes=2, seed=7, grasps_per_scene=2, min_objects=3, max_objects=4),
            progress=False)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("swin_format", ["pth", "safetensors"])
def test_rga_trains_two_steps_from_a_timm_swin_and_a_bert_folder(scenes, tmp_path, swin_format):
    sd = swin_state_dict()
    swin = tmp_path / f"swin.{swin_format}"
    if swin_format == "pth":
        torch.save({"model": sd}, swin)  # the original Microsoft files wrap the state dict
    else:
        save_file(sd, str(swin))
    text = bert_folder(tmp_path / "bert")
    result = _train("--task", "rga", "--preset", "tiny", "--image-size", "64", "--data", str(scenes),
                    "--out", str(tmp_path / "run"), "--export", str(tmp_path / "rga.safetensors"),
                    "--visual-weights", str(swin), "--text-weights", str(text))
    assert result.exit_code == 0, result.output
    assert "trained 2 steps" in result.output
    trained = load_file(str(tmp_path / "rga.safetensors"))
    # At lr 1e-9 two steps leave the loaded tensors where the files put them (a fresh model's differ by ~0.02).
    torch.testing.assert_close(trained["ogrg.visual.patch_embed.proj.weight"], sd["patch_embed.proj.weight"],
                               atol=1e-6, rtol=0)
    bert = load_file(str(text / "model.safetensors"))
    torch.testing.assert_close(trained["ogrg.text.bert.encoder.layer.0.attention.self.query.weight"],
                               bert["bert.encoder.layer.0.attention.self.query.weight"], atol=1e-6, rtol=0)


@pytest.mark.slow
def test_mgn_trains_two_steps_from_a_torchvision_resnet18(scenes, tmp_path):
    resnet = resnet18_file(tmp_path / "resnet18.pth")
    # paper's MGN is ResNet-18 wide; tiny's is narrower and refuses it (below)
    result = _train("--task", "mgn", "--preset", "paper", "--data", str(scenes), "--out", str(tmp_path / "run"),
                    "--export", str(tmp_path / "mgn.safetensors"), "--depth-weights", str(resnet))
    assert result.exit_code == 0, result.output
    trained, official = load_file(str(tmp_path / "mgn.safetensors")), torch.load(resnet, weights_only=True)
    torch.testing.assert_close(trained["mgn.trunk.layer4.1.conv2.weight"], official["layer4.1.conv2.weight"],
                               atol=1e-6, rtol=0)


@pytest.mark.slow
def test_rgs_trains_two_steps_from_pretrained_files(tmp_path):
    from ogrg_robot.cli.rgs import rgs_fixture_command

    root = tmp_path / "ocid"
    assert rgs_fixture_command(root, scenes=2, seed=5, grasp_labels="geometric") == 0
    swin = tmp_path / "swin.safetensors"
    save_file(swin_state_dict(), str(swin))
    result = _train("--task", "rgs", "--preset", "tiny", "--image-size", "64", "--data", str(root),
                    "--out", str(tmp_path / "run"), "--visual-weights", str(swin),
                    "--text-weights", str(bert_folder(tmp_path / "bert")))
    assert result.exit_code == 0, result.output
    trained = load_file(str(tmp_path / "run" / "ogrg-rgs.safetensors"))
    torch.testing.assert_close(trained["ogrg.visual.layers.2.blocks.1.mlp.fc1.weight"],
                               load_file(str(swin))["layers.2.blocks.1.mlp.fc1.weight"], atol=1e-6, rtol=0)


@pytest.mark.slow
def test_a_swin_of_another_size_is_refused_naming_the_file_and_tensor(tmp_path):
    from ogrg_robot.model.backbones import build_swin

    path = tmp_path / "swin-wide.safetensors"
    save_file(swin_state_dict(embed_dim=48), str(path))
    with pytest.raises(OgrgError) as caught:
        build_swin(TINY.swin, 64, str(path))
    message = str(caught.value)
    assert "\n" not in message
    assert f"Swin weights {path}: tensor patch_embed.proj.weight is 48x3x4x4 in the file, 32x3x4x4" in message


@pytest.mark.slow
def test_a_bert_folder_of_another_width_is_refused_naming_the_tensor(tmp_path):
    from ogrg_robot.model.backbones import TextEncoder

    folder = bert_folder(tmp_path / "bert-small", hidden=96, layers=TINY.text.num_layers)
    with pytest.raises(OgrgError) as caught:
        TextEncoder(dataclasses.replace(TINY.text, source=str(folder)))
    message = str(caught.value)
    assert "\n" not in message
    assert f"text weights {folder}: tensor embeddings.word_embeddings.weight is 30522x96 in the file" in message


def test_a_bert_folder_missing_a_tensor_is_refused(tmp_path):
    from ogrg_robot.model.backbones import TextEncoder

    folder = bert_folder(tmp_path / "bert")
    tensors = load_file(str(folder / "model.safetensors"))
    del tensors["bert.encoder.layer.3.output.dense.weight"]
    save_file(tensors, str(folder / "model.safetensors"), metadata={"format": "pt"})
    with pytest.raises(OgrgError, match="tensor encoder.layer.3.output.dense.weight is missing from the file"):
        TextEncoder(dataclasses.replace(TINY.text, source=str(folder)))


def test_resnet18_loads_into_a_resnet18_wide_depth_branch_and_tiny_refuses_it(tmp_path):
    from ogrg_robot.model.backbones import DepthBranch
    from ogrg_robot.model.config import DepthConfig

    path = resnet18_file(tmp_path / "resnet18.pth")
    official = torch.load(path, weights_only=True)
    branch = DepthBranch(DepthConfig(weights=str(path)), out_channels=128)
    torch.testing.assert_close(branch.trunk.state_dict()["layer3.0.downsample.0.weight"],
                               official["layer3.0.downsample.0.weight"])
    # The one-channel stem is the RGB stem's mean, scaled to keep the response.
    torch.testing.assert_close(branch.trunk.conv1.weight, official["conv1.weight"].mean(1, keepdim=True) * 3.0)
    with pytest.raises(OgrgError) as caught:
        DepthBranch(DepthConfig(widths=TINY.depth.widths, blocks=TINY.depth.blocks, weights=str(path)), 32)
    assert f"ResNet weights {path}: tensor conv1.weight is 64x1x7x7 in the file, 16x1x7x7" in str(caught.value)


def test_the_cli_refuses_a_resnet18_for_tiny_in_one_line(tmp_path):
    result = _train("--task", "rga", "--preset", "tiny", "--data", str(tmp_path), "--out", str(tmp_path / "run"),
                    "--depth-weights", str(resnet18_file(tmp_path / "resnet18.pth")))
    _one_line_error(result, str(tmp_path / "resnet18.pth"), "tensor conv1.weight")


def test_mgn_takes_no_swin_or_bert_weights(tmp_path):
    result = _train("--task", "mgn", "--data", str(tmp_path), "--visual-weights", str(tmp_path / "x.pth"))
    _one_line_error(result, "--visual-weights is for --task rga or rgs, not mgn")


def test_train_help_lists_the_weights_options():
    output = CliRunner().invoke(app, ["train", "--help"], env={"TERMINAL_WIDTH": "300"}).output
    for option in ("--visual-weights", "--text-weights", "--depth-weights"):
        assert option in output
