"""The ``torch-bf16`` backend: the torch networks under bfloat16 autocast on the CPU.

Matrix products and convolutions run in bf16 (about 1.7x faster on a CPU with bf16 instructions, such as
AVX512-BF16), normalisations and softmax stay in fp32. The outputs differ from fp32 in the third digit, so
masks and grasps can differ at their edges: tests/test_inference_equivalence.py states how much.
"""

from __future__ import annotations

import contextlib
from typing import Any

import torch

from ogrg_robot.errors import OgrgError
from ogrg_robot.model.inference_config import BF16_BACKEND as BACKEND


def precision(backend: str, device: torch.device) -> Any:
    """The context a torch backend runs a network in: bf16 autocast for ``torch-bf16``, else nothing."""
    if backend != BACKEND:
        return contextlib.nullcontext()
    if device.type != "cpu":
        raise OgrgError(f"the {BACKEND} backend runs on the CPU, not on {device}: use the torch backend")
    return torch.autocast("cpu", dtype=torch.bfloat16)
