"""Training losses for OGRG-RGS, OGRG-RGA and the MGN.

- RGS (as CROG): binary cross-entropy on the mask logit (the 2-class cross-entropy written with
  one logit) with foreground pixels weighted 1.5, plus smooth L1 on Q, sin 2θ, cos 2θ and P. The
  grasp targets are zero outside the grasp rectangles' centre regions, so the regression also
  pushes Q to 0 elsewhere; ``valid`` (optional) excludes pixels such as letterbox padding.
- RGA: dice + sigmoid focal loss on the mask logit.
- MGN: weak supervision. Each sample has exactly one labelled entry: the pixel (u, v) and
  rotation k of the grasp that was tried, with label 1 (it lifted the object) or 0 (it did not).
  The loss is the binary cross-entropy of A[b, k, v, u] against that label, averaged over the
  batch; every other pixel and rotation is unlabelled and gets no gradient. (This is the
  "motion loss" of Attribute-Grasp / VPG restricted to the executed action.)
"""

from __future__ import annotations

from typing import cast

import torch
import torch.nn.functional as F


def _valid_mean(per_pixel: torch.Tensor, valid: torch.Tensor | None) -> torch.Tensor:
    if valid is None:
        return per_pixel.mean()
    w = valid.to(per_pixel.dtype).expand_as(per_pixel)
    return (per_pixel * w).sum() / w.sum().clamp_min(1.0)


def rgs_loss(
    outputs: dict[str, torch.Tensor],
    mask: torch.Tensor,
    quality: torch.Tensor,
    sin2: torch.Tensor,
    cos2: torch.Tensor,
    width: torch.Tensor,
    valid: torch.Tensor | None = None,
) -> tuple[torch.Tensor, dict[str, float]]:
    """Targets are (B, 1, S, S) at the input size; ``width`` is in input pixels / config.width_scale_px."""
    mask = mask.to(outputs["mask"].dtype)
    weight = 1.0 + 0.5 * mask  # CROG's foreground weighting
    bce = F.binary_cross_entropy_with_logits(outputs["mask"], mask, weight=weight, reduction="none")
    parts = {"mask": _valid_mean(bce, valid)}
    for name, target in (("quality", quality), ("sin2", sin2), ("cos2", cos2), ("width", width)):
        parts[name] = _valid_mean(F.smooth_l1_loss(outputs[name], target.to(outputs[name].dtype), reduction="none"),
                                  valid)
    total = cast(torch.Tensor, sum(parts.values()))
    return total, {k: float(v.detach()) for k, v in parts.items()}


def dice_loss(logits: torch.Tensor, target: torch.Tensor, eps: float = 1.0) -> torch.Tensor:
    prob = torch.sigmoid(logits).flatten(1)
    target = target.flatten(1).to(prob.dtype)
    inter = (prob * target).sum(1)
    return (1.0 - (2.0 * inter + eps) / (prob.sum(1) + target.sum(1) + eps)).mean()


def focal_loss(logits: torch.Tensor, target: torch.Tensor, alpha: float = 0.25, gamma: float = 2.0) -> torch.Tensor:
    """Sigmoid focal loss (Lin et al.), mean over pixels."""
    target = target.to(logits.dtype)
    ce = F.binary_cross_entropy_with_logits(logits, target, reduction="none")
    p = torch.sigmoid(logits)
    p_t = p * target + (1 - p) * (1 - target)
    a_t = alpha * target + (1 - alpha) * (1 - target)
    return (a_t * (1 - p_t) ** gamma * ce).mean()


def rga_loss(
    outputs: dict[str, torch.Tensor], mask: torch.Tensor, focal_weight: float = 20.0
) -> tuple[torch.Tensor, dict[str, float]]:
    """Dice + focal on the mask. The focal term is tiny per pixel, hence its weight (as in DETR-style setups)."""
    logits = outputs["mask"]
    dice = dice_loss(logits, mask)
    focal = focal_loss(logits, mask) * focal_weight
    return dice + focal, {"dice": float(dice.detach()), "focal": float(focal.detach())}


def mgn_loss(
    logits: torch.Tensor, u: torch.Tensor, v: torch.Tensor, rotation: torch.Tensor, label: torch.Tensor
) -> torch.Tensor:
    """BCE on the single labelled entry A[b, rotation[b], v[b], u[b]] of each sample (logits (B, N, H, W))."""
    b = torch.arange(logits.shape[0], device=logits.device)
    picked = logits[b, rotation.long(), v.long(), u.long()]
    return F.binary_cross_entropy_with_logits(picked, label.to(picked.dtype))
