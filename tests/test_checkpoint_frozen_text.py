"""A frozen pretrained text encoder is not copied into checkpoints, and loads back identical."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from ogrg_robot.model.checkpoint import load_ogrg, read_checkpoint, save_checkpoint
from ogrg_robot.model.config import resolve_config
from ogrg_robot.model.ogrg import OGRG


@pytest.mark.slow
def test_frozen_text_checkpoint_is_small_and_round_trips(tmp_path):
    torch.manual_seed(0)
    config = dataclasses.replace(resolve_config("tiny", "rga"), image_size=64)
    model = OGRG(config).eval()
    model.text.requires_grad_(False)
    with torch.no_grad():  # stand-in for training: change a non-text weight
        next(model.head.parameters()).add_(0.5)
    path = save_checkpoint(tmp_path / "g.safetensors", config, ogrg=model)
    _, meta, tensors = read_checkpoint(path)
    assert meta["text_weights"] == "source"
    assert not any(k.startswith("ogrg.text.") for k in tensors)
    assert path.stat().st_size < 30e6  # the full model with BERT would be over 100 MB

    loaded, _ = load_ogrg(path)
    x, d = torch.randn(1, 3, 64, 64), torch.randn(1, 1, 64, 64)
    ids, attn = torch.randint(1000, 2000, (1, 25)), torch.ones(1, 25, dtype=torch.long)
    with torch.no_grad():
        a, b = model(x, d, ids, attn)["mask"], loaded(x, d, ids, attn)["mask"]
    torch.testing.assert_close(a, b)
