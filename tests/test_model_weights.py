"""Pretrained weights load from local files only: a timm Swin checkpoint, a transformers folder, a resnet18 file."""

import pytest
import torch
from safetensors.torch import save_file

from ogrg_robot.errors import OgrgError
from ogrg_robot.model.backbones import DepthBranch, TextEncoder, build_swin, minilm_folder
from ogrg_robot.model.config import DepthConfig, SwinConfig, preset_config

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_a_timm_swin_checkpoint_loads_into_the_staged_backbone(tmp_path):
    from timm.models.swin_transformer import SwinTransformer

    cfg = SwinConfig(embed_dim=32, depths=(1, 1, 2, 1), num_heads=(1, 2, 4, 8), window_size=7)
    torch.manual_seed(1)
    # A classifier checkpoint as timm saves it (head and final norm included) at a different window.
    source = SwinTransformer(img_size=224, embed_dim=32, depths=(1, 1, 2, 1), num_heads=(1, 2, 4, 8),
                             window_size=7, num_classes=10)
    path = tmp_path / "swin.pth"
    torch.save(source.state_dict(), path)
    swin = build_swin(cfg, 224, weights=str(path))
    theirs = source.state_dict()
    for name, value in swin.state_dict().items():
        assert torch.equal(value, theirs[name]), name
    # The paper's 416 input uses 13x13 windows: timm resizes the 7x7 relative-position tables.
    from dataclasses import replace

    swin13 = build_swin(replace(cfg, window_size=13), 416, weights=str(path))
    block = swin13.layers[2].blocks[1]
    assert block.attn.relative_position_bias_table.shape == (25 * 25, 4)
    assert torch.equal(block.attn.qkv.weight, theirs["layers.2.blocks.1.attn.qkv.weight"])
    with pytest.raises(OgrgError, match="patch_embed.proj.weight is 32x3x4x4 in the file, 64x3x4x4 in the preset"):
        build_swin(SwinConfig(embed_dim=64, depths=(1, 1, 2, 1), num_heads=(2, 4, 8, 16)), 224, weights=str(path))
    with pytest.raises(OgrgError, match="does not exist"):
        build_swin(cfg, 224, weights=str(tmp_path / "nope.pth"))


def test_a_transformers_folder_is_a_text_source(tmp_path):
    minilm = TextEncoder(preset_config("tiny").text)
    minilm.bert.save_pretrained(tmp_path / "bert")
    cfg = preset_config("tiny").text
    from dataclasses import replace

    copy = TextEncoder(replace(cfg, source=str(tmp_path / "bert")))
    ids, attn = torch.tensor([[101, 2417, 102]]), torch.ones(1, 3, dtype=torch.long)
    with torch.no_grad():
        torch.testing.assert_close(copy.eval()(ids, attn), minilm.eval()(ids, attn))
    assert (minilm_folder() / "model.safetensors").is_file()
    with pytest.raises(OgrgError, match="768"):  # the paper's bert-base dimensions do not fit MiniLM's folder
        TextEncoder(replace(preset_config("paper").text, source=str(tmp_path / "bert")))


def test_a_torchvision_resnet18_loads_into_the_depth_branch(tmp_path):
    from torchvision.models import resnet18

    sd = resnet18(weights=None).state_dict()
    path = tmp_path / "resnet18.safetensors"
    save_file({k: v.contiguous() for k, v in sd.items()}, str(path))
    branch = DepthBranch(DepthConfig(weights=str(path)), out_channels=128)
    assert torch.equal(branch.trunk.layer3[1].conv2.weight, sd["layer3.1.conv2.weight"])
    # The RGB stem becomes a one-channel stem that responds to a grey image as the RGB one did.
    torch.testing.assert_close(branch.trunk.conv1.weight[:, 0], sd["conv1.weight"].sum(dim=1))
    with pytest.raises(OgrgError, match="tensor conv1.weight is 64x1x7x7 in the file, 16x1x7x7 in the preset"):
        DepthBranch(DepthConfig(widths=(16, 32, 64, 128), weights=str(path)), out_channels=32)
