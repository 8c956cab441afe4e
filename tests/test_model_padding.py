"""Padding tokens change nothing: not their ids, not how many there are."""

import pytest
import torch

from ogrg_robot.model.backbones import load_tokenizer
from ogrg_robot.model.config import preset_config
from ogrg_robot.model.ogrg import build_ogrg
from ogrg_robot.model.preprocess import tokenize

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _perturb_gates(model):
    # Untrained gates are exactly zero, which would hide a leak through the fusion: open them.
    g = torch.Generator().manual_seed(1)
    with torch.no_grad():
        for name, p in model.named_parameters():
            if ".gate_" in name and "fc2" in name:
                p.copy_(torch.randn(p.shape, generator=g) * 0.2)


@pytest.mark.parametrize("name,task", [("tiny", "rga"), ("tiny", "rgs"), ("tiny-unidirectional", "rga"),
                                       ("tiny-db", "rgs")])
@pytest.mark.slow
def test_padding_tokens_do_not_change_the_output(name, task):
    torch.manual_seed(0)
    config = preset_config(name, task, image_size=64)
    model = build_ogrg(config).eval()
    _perturb_gates(model)
    tok = load_tokenizer(config.text)
    image, depth = torch.randn(2, 3, 64, 64), torch.randn(2, 1, 64, 64)
    sentences = ["the red cup on the left", "pick up the banana"]
    ids, attn = tokenize(tok, sentences, 25)
    assert (attn == 0).any(), "the test needs padding"
    junk = ids.clone()
    junk[attn == 0] = torch.randint(1000, 20000, (int((attn == 0).sum()),))
    short_ids, short_attn = tokenize(tok, sentences, 12)
    with torch.no_grad():
        ref = model(image, depth, ids, attn)
        with_junk = model(image, depth, junk, attn)
        shorter = model(image, depth, short_ids, short_attn)
        other_sentence = model(image, depth, *tokenize(tok, ["the blue bowl", "pick up the banana"], 25))
    for key in ref:
        torch.testing.assert_close(with_junk[key], ref[key], atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(shorter[key], ref[key], atol=1e-5, rtol=1e-5)
    # ...while the words themselves do matter (the first sample changed, the second did not).
    assert (other_sentence["mask"][0] - ref["mask"][0]).abs().max() > 1e-3
    torch.testing.assert_close(other_sentence["mask"][1], ref["mask"][1], atol=1e-5, rtol=1e-5)
