"""The tiny model learns: it overfits eight image-sentence-mask samples to mask IoU > 0.9 on the CPU.

Two synthetic scenes hold the same four blocks in different places; each sample names one
block by colour or by position, so the same sentence ("the red block") means different pixels
in the two scenes and the same scene gets different masks for different sentences: only a
model that fuses language with vision can fit all eight.
"""

import os

import numpy as np
import pytest
import torch

from ogrg_robot.model.backbones import load_tokenizer
from ogrg_robot.model.config import preset_config
from ogrg_robot.model.losses import rga_loss
from ogrg_robot.model.ogrg import build_ogrg, optimizer_groups
from ogrg_robot.model.preprocess import prepare_frame, tokenize

S = 96
MAX_STEPS = 150
COLOURS = {"red": (220, 30, 30), "green": (30, 180, 40), "blue": (30, 60, 220), "yellow": (240, 220, 20)}
PLACES = {"top left": (12, 12), "top right": (12, 60), "bottom left": (60, 12), "bottom right": (60, 60)}


def _scene(colours):
    rgb = np.full((S, S, 3), 120, np.uint8)
    depth = np.full((S, S), 0.8, np.float32)
    masks = {}
    for (place, (r, c)), colour in zip(PLACES.items(), colours):
        rgb[r : r + 24, c : c + 24] = COLOURS[colour]
        depth[r : r + 24, c : c + 24] = 0.74
        m = np.zeros((S, S), bool)
        m[r : r + 24, c : c + 24] = True
        masks[place] = masks[colour] = m
    return rgb, depth, masks


def _samples():
    a = _scene(["red", "green", "blue", "yellow"])
    b = _scene(["yellow", "red", "green", "blue"])
    return [
        (a, "the red block", "red"), (a, "the blue block", "blue"),
        (a, "the block on the top right", "top right"), (a, "the block on the bottom left", "bottom left"),
        (b, "the red block", "red"), (b, "the green block", "green"),
        (b, "the block on the top left", "top left"), (b, "the block on the bottom right", "bottom right"),
    ]


@pytest.fixture
def one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)  # the goal is one core; also avoids OpenMP spinning on a shared machine
    yield
    torch.set_num_threads(n)


@pytest.mark.slow
def test_tiny_overfits_eight_grounding_samples(one_thread):
    torch.manual_seed(int(os.environ.get("OGRG_TEST_SEED", "0")))
    config = preset_config("tiny", "rga", image_size=S)
    model = build_ogrg(config).train()
    samples = _samples()
    frames = [prepare_frame(scene[0], scene[1], S) for scene, _, _ in samples]
    image = torch.stack([f.image for f in frames])
    depth = torch.stack([f.depth for f in frames])
    ids, attn = tokenize(load_tokenizer(config.text), [s for _, s, _ in samples], config.max_tokens)
    target = torch.from_numpy(np.stack([scene[2][key] for scene, _, key in samples])[:, None].astype(np.float32))
    opt = torch.optim.AdamW(optimizer_groups(model, lr=1e-3, pretrained_lr=1e-4, freeze_word_embeddings=True),
                            fused=True)

    def eval_iou():
        model.eval()
        with torch.no_grad():
            pred = model(image, depth, ids, attn)["mask"] > 0
        model.train()
        t = target > 0.5
        return (pred & t).sum((1, 2, 3)).float() / (pred | t).sum((1, 2, 3)).clamp_min(1)

    history = []
    for step in range(1, MAX_STEPS + 1):
        loss, _ = rga_loss(model(image, depth, ids, attn), target)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)  # without it, runs sometimes swing back to IoU 0
        opt.step()
        if step % 10 == 0:
            iou = eval_iou()
            history.append((step, round(float(iou.min()), 3)))
            if iou.min() > 0.9:
                break
    assert history[-1][1] > 0.9, f"min IoU over the 8 samples by step: {history}"
