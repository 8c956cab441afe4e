"""The Bi-Aligner (paper eqs 1-4) and its feature gates.

Visual features are NHWC (timm Swin's layout); a 1x1 convolution on NHWC is a Linear over
the channel axis, which is how the projections are written here.

    f_cross_v = softmax((Wq_V f_vd)(Wk_V f_l)^T / sqrt(C_i)) (Wv_V f_l)      eq 1, keys = words
    f_cross_l = softmax((Wq_L f_l)(Wk_L f_vd)^T / sqrt(C_t)) (Wv_L f_vd)     eq 2, keys = pixels
    f_back_v = ReLU(Conv1x1(f_cross_v)),  f_back_l = ReLU(Conv1x1(f_cross_l))
    f_v = f_in_v + g_v(f_back_v),  f_l = f_in_l + g_l(f_back_l)                eqs 3, 4

Padding words are masked as keys in eq 1 and their rows of eq 2 / eq 4 are zeroed, so they
change nothing. The gates start at exactly zero, so an untrained model is the plain backbones.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def attend(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, attn_mask: torch.Tensor | None = None,
           scale: float | None = None) -> torch.Tensor:
    """One-head SDPA on (B, N, C) tensors, run as (B, 1, N, C): the same numbers on CPU, and the form the ONNX
    exporter translates (ogrg_robot.model.onnx_backend)."""
    mask = None if attn_mask is None else attn_mask[:, None]
    return F.scaled_dot_product_attention(q[:, None], k[:, None], v[:, None], attn_mask=mask, scale=scale)[:, 0]


class FeatureGate(nn.Module):
    """g(x) = x * tanh(W2 ReLU(W1 x)), the gate of LAVT's language pathway; W2 = 0 at init so g(x) = 0."""

    def __init__(self, dim: int):
        super().__init__()
        self.fc1 = nn.Linear(dim, dim)
        self.fc2 = nn.Linear(dim, dim)
        nn.init.zeros_(self.fc2.weight)
        nn.init.zeros_(self.fc2.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * torch.tanh(self.fc2(F.relu(self.fc1(x))))


class BiAligner(nn.Module):
    """One stage's aligner. ``update_text=False`` gives LAVT's unidirectional aligner (no eq 2 / eq 4);
    ``gate_visual=False`` leaves out eq 3's gate where nothing reads f_v (the last stage of RGA)."""

    def __init__(self, vis_dim: int, text_dim: int, update_text: bool = True, gate_visual: bool = True):
        super().__init__()
        self.update_text = update_text
        self.norm_v = nn.LayerNorm(vis_dim)  # Swin's stage outputs are un-normalised residual streams
        # visual -> language (eq 1): queries from pixels, keys/values from words, all in C_i
        self.q_v = nn.Linear(vis_dim, vis_dim)
        self.k_v = nn.Linear(text_dim, vis_dim)
        self.v_v = nn.Linear(text_dim, vis_dim)
        self.out_v = nn.Linear(vis_dim, vis_dim)  # the 1x1 conv
        self.gate_v: FeatureGate | None = FeatureGate(vis_dim) if gate_visual else None
        if update_text:
            # language -> visual (eq 2): queries from words, keys/values from pixels, all in C_t
            self.q_l = nn.Linear(text_dim, text_dim)
            # No key bias: it adds the same amount to every score of a query, which softmax ignores.
            self.k_l = nn.Linear(vis_dim, text_dim, bias=False)
            self.v_l = nn.Linear(vis_dim, text_dim)
            self.out_l = nn.Linear(text_dim, text_dim)
            self.gate_l = FeatureGate(text_dim)

    def fuse(
        self, f_in_vd: torch.Tensor, f_in_l: torch.Tensor, text_mask: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """f_back_v (B, H, W, C_i) and f_back_l (B, L, C_t) or None: eqs 1-2 and the 1x1 conv + ReLU."""
        B, H, W, C = f_in_vd.shape
        pixels = self.norm_v(f_in_vd).reshape(B, H * W, C)
        keep = text_mask.bool()
        # eq 1; SDPA's default scale is 1/sqrt(query dim) = 1/sqrt(C_i)
        cross_v = attend(self.q_v(pixels), self.k_v(f_in_l), self.v_v(f_in_l), attn_mask=keep[:, None, :])
        # As LAVT's pixel-word attention, the language-attended features gate the pixels' own
        # features (element-wise) before the 1x1 conv: without the product f_back_v is a mix of word
        # vectors only, and the RGA head, which reads f_back_v, would see no visual detail.
        f_back_v = F.relu(self.out_v(pixels * cross_v)).reshape(B, H, W, C)
        if not self.update_text:
            return f_back_v, None
        # eq 2; scale 1/sqrt(C_t). Every pixel is a valid key; padding words' rows are zeroed.
        f_back_l = F.relu(self.out_l(self._cross_l(f_in_l, pixels))) * keep[..., None]
        return f_back_v, f_back_l

    def _cross_l(self, f_in_l: torch.Tensor, pixels: torch.Tensor) -> torch.Tensor:
        """Eq 2 without projecting every pixel to C_t (the same numbers, a fraction of the work).

        q . (Wk x + bk) = (Wk^T q) . x + q . bk, and q . bk is the same for every key, which softmax
        ignores; softmax(.)(Wv x + bv) = Wv (softmax(.) x) + bv since the weights sum to one. So the
        queries move to C_i, the attention averages pixels in C_i, and only L averages go through Wv.
        """
        q = self.q_l(f_in_l) @ self.k_l.weight  # (B, L, C_i)
        mixed = attend(q, pixels, pixels, scale=self.k_l.out_features ** -0.5)
        return self.v_l(mixed)

    def cross_l_reference(self, f_in_l: torch.Tensor, pixels: torch.Tensor) -> torch.Tensor:
        """Eq 2 as written (for tests): project pixels to keys and values in C_t, then attend."""
        return F.scaled_dot_product_attention(self.q_l(f_in_l), self.k_l(pixels), self.v_l(pixels))

    def gated_v(self, f_back_v: torch.Tensor) -> torch.Tensor:
        assert self.gate_v is not None, "this aligner has no visual gate (the last RGA stage's feeds nothing)"
        return self.gate_v(f_back_v)

    def gated_l(self, f_back_l: torch.Tensor, text_mask: torch.Tensor) -> torch.Tensor:
        return self.gate_l(f_back_l) * text_mask[..., None].to(f_back_l.dtype)
