"""With the gates at their initial value, the fused model's backbone features are the plain backbones'."""

import pytest
import torch

from ogrg_robot.model.backbones import load_tokenizer
from ogrg_robot.model.config import preset_config
from ogrg_robot.model.ogrg import build_ogrg
from ogrg_robot.model.preprocess import tokenize

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _inputs(config):
    torch.manual_seed(0)
    s = config.image_size
    tok = load_tokenizer(config.text)
    ids, attn = tokenize(tok, ["the yellow lemon next to the mug", "the red block"], config.max_tokens)
    return torch.randn(2, 3, s, s), torch.randn(2, 1, s, s), ids, attn


def _plain_features(model, image, ids, attn):
    with torch.no_grad():
        _, visual = model.visual.forward_intermediates(image)  # the plain timm Swin, NCHW
        text = model.text.bert(input_ids=ids, attention_mask=attn, output_hidden_states=True).hidden_states
    return [v.permute(0, 2, 3, 1) for v in visual], text


@pytest.mark.parametrize("task", ["rgs", "rga"])
def test_initial_gates_leave_the_backbones_plain(task):
    config = preset_config("tiny", task, image_size=64)
    model = build_ogrg(config).eval()
    image, depth, ids, attn = _inputs(config)
    with torch.no_grad():
        feats = model.features(image, depth, ids, attn)
    visual, text = _plain_features(model, image, ids, attn)
    for ours, plain in zip(feats.visual, visual):
        torch.testing.assert_close(ours, plain, atol=1e-6, rtol=1e-6)
    done = 0
    valid = attn.bool()
    for ours, n in zip(feats.text_in, config.text.layers_per_stage()):
        done += n
        torch.testing.assert_close(ours[valid], text[done][valid], atol=1e-5, rtol=1e-5)


def test_open_gates_do_change_the_backbone_features():
    config = preset_config("tiny", "rgs", image_size=64)
    model = build_ogrg(config).eval()
    with torch.no_grad():
        for name, p in model.named_parameters():
            if "gate_" in name and "fc2" in name:
                p.normal_(0, 0.2)
    image, depth, ids, attn = _inputs(config)
    with torch.no_grad():
        feats = model.features(image, depth, ids, attn)
    visual, _ = _plain_features(model, image, ids, attn)
    assert (feats.visual[0] - visual[0]).abs().max() > 1e-3
    assert (feats.visual[3] - visual[3]).abs().max() > 1e-3


def test_depth_reaches_the_aligner_of_stage_one_only_through_the_fusion():
    config = preset_config("tiny", "rga", image_size=64)
    model = build_ogrg(config).eval()
    image, depth, ids, attn = _inputs(config)
    with torch.no_grad():
        a = model.features(image, depth, ids, attn)
        b = model.features(image, depth * 3 + 1, ids, attn)
    torch.testing.assert_close(a.visual_in[0], b.visual_in[0])  # the Swin stage does not see depth
    assert (a.visual_back[0] - b.visual_back[0]).abs().max() > 1e-4  # the aligner does


def test_position_features_start_as_the_plain_model_and_say_where_each_patch_is(tmp_path):
    """`tiny` adds zero-initialised position features: fine-tuning a model without them starts where it was."""
    from ogrg_robot.model.checkpoint import load_fitting, save_checkpoint
    from ogrg_robot.model.ogrg import position_grid

    config = preset_config("tiny", "rga", image_size=64)
    plain_config = preset_config("tiny-nopos", "rga", image_size=64)  # the ablation without them
    assert config.position_features and not plain_config.position_features
    assert not preset_config("paper").position_features  # the paper's model stays as published
    plain = build_ogrg(plain_config).eval()
    path = save_checkpoint(tmp_path / "plain.safetensors", plain_config, ogrg=plain)
    model = build_ogrg(config).eval()
    load_fitting(model, path)
    image, depth, ids, attn = _inputs(config)
    with torch.no_grad():
        torch.testing.assert_close(model(image, depth, ids, attn)["mask"], plain(image, depth, ids, attn)["mask"])
    grid = position_grid(16)  # (y, x, features): feature 0 is x, 1 is y, both in [-1, 1]
    assert (grid[:, 0, 0] < 0).all() and (grid[:, -1, 0] > 0).all()  # left of the image is negative x
    assert (grid[0, :, 1] < 0).all() and (grid[-1, :, 1] > 0).all()  # the top row is negative y
