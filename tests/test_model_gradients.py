"""Training reaches every part: after one step has opened the gates, every trainable tensor gets a gradient."""

import pytest
import torch

from ogrg_robot.model.config import preset_config
from ogrg_robot.model.info import example_inputs
from ogrg_robot.model.losses import mgn_loss, rga_loss, rgs_loss
from ogrg_robot.model.mgn import build_mgn
from ogrg_robot.model.ogrg import build_ogrg

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _loss(model, config, inputs, target):
    out = model(*inputs)
    if config.task == "rga":
        return rga_loss(out, target)[0]
    s = config.image_size
    g = torch.Generator().manual_seed(3)
    maps = [torch.rand(target.shape[0], 1, s, s, generator=g) for _ in range(4)]
    return rgs_loss(out, target, *maps)[0]


def _without_gradient(module):
    return [n for n, p in module.named_parameters()
            if p.requires_grad and (p.grad is None or not p.grad.abs().sum() > 0)]


@pytest.mark.parametrize("name,task", [("tiny", "rga"), ("tiny", "rgs"), ("tiny-db", "rga"), ("tiny-db", "rgs"),
                                       ("tiny-unidirectional", "rga"), ("tiny-nodepth", "rgs")])
@pytest.mark.slow
def test_every_trainable_part_gets_a_gradient(name, task):
    torch.manual_seed(0)
    config = preset_config(name, task, image_size=64)
    model = build_ogrg(config).train()
    (image, depth, ids, attn), _ = example_inputs(config, batch=2)
    image, depth = torch.randn_like(image), (torch.randn_like(depth) if depth is not None else None)
    ids = torch.randint(1000, 5000, ids.shape)
    attn[:, 9:] = 0
    target = (torch.rand(2, 1, 64, 64) > 0.7).float()
    opt = torch.optim.SGD(model.parameters(), lr=0.5)
    # The gates start at zero, so what lies behind a closed gate gets no gradient yet. Each step
    # opens the gates one hop further: the visual gates first, then the language gates behind them.
    for _ in range(2):
        _loss(model, config, (image, depth, ids, attn), target).backward()
        opt.step()
        opt.zero_grad()
    _loss(model, config, (image, depth, ids, attn), target).backward()
    assert _without_gradient(model) == []


def test_every_mgn_part_gets_a_gradient():
    torch.manual_seed(0)
    mgn = build_mgn("tiny").train()
    s = 64
    logits = mgn(torch.randn(2, 3, s, s), torch.randn(2, 1, s, s), (torch.rand(2, 1, s, s) > 0.5).float())
    mgn_loss(logits, torch.tensor([10, 40]), torch.tensor([20, 30]), torch.tensor([0, 4]),
             torch.tensor([1.0, 0.0])).backward()
    assert _without_gradient(mgn) == []
