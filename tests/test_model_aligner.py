"""The Bi-Aligner computes the paper's equations 1-4."""

import math

import pytest
import torch

from ogrg_robot.model.aligner import BiAligner, FeatureGate

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_language_attention_equals_equation_2_as_written():
    torch.manual_seed(0)
    aligner = BiAligner(vis_dim=32, text_dim=48)
    f_l, pixels = torch.randn(2, 7, 48), torch.randn(2, 50, 32)
    torch.testing.assert_close(aligner._cross_l(f_l, pixels), aligner.cross_l_reference(f_l, pixels),
                               atol=1e-5, rtol=1e-4)


def test_visual_attention_is_equation_1_times_the_pixels_with_padding_keys_masked():
    torch.manual_seed(0)
    aligner = BiAligner(vis_dim=16, text_dim=24, update_text=False)
    f_vd, f_l = torch.randn(1, 3, 4, 16), torch.randn(1, 5, 24)
    mask = torch.tensor([[1, 1, 1, 0, 0]])
    f_back_v, f_back_l = aligner.fuse(f_vd, f_l, mask)
    assert f_back_l is None and f_back_v.shape == (1, 3, 4, 16)
    x = aligner.norm_v(f_vd).reshape(1, 12, 16)
    q, k, v = aligner.q_v(x), aligner.k_v(f_l[:, :3]), aligner.v_v(f_l[:, :3])  # only the real words
    cross = torch.softmax(q @ k.transpose(1, 2) / math.sqrt(16), dim=-1) @ v
    expected = torch.relu(aligner.out_v(x * cross)).reshape(1, 3, 4, 16)  # LAVT's pixel-word product
    torch.testing.assert_close(f_back_v, expected, atol=1e-5, rtol=1e-5)


def test_gates_start_closed_and_open_when_trained():
    gate = FeatureGate(8)
    x = torch.randn(4, 8)
    assert torch.equal(gate(x), torch.zeros_like(x))
    with torch.no_grad():
        gate.fc2.bias.fill_(1.0)
    torch.testing.assert_close(gate(x), x * math.tanh(1.0))
