"""An optional ONNX Runtime CPU backend for the grounder's and the MGN's networks (``backend="onnx"``).

``OnnxOGRG(model)`` and ``OnnxMGN(model)`` stand in for an eval-mode ``OGRG`` / ``MGN`` where the inference calls
them (``forward`` / ``text_prefix``, ``affordance``), with the same inputs and outputs as torch tensors. The
networks are exported once with ``torch.onnx.export`` (dynamic rows and words for the grounder) and kept in a cache
folder (``OGRG_ONNX_CACHE``, else ``~/.cache/ogrg_robot/onnx``) under a hash of the weights, the config and the
versions, so a later start loads the file. The grounder runs as two graphs: the text prefix (embedding and the
BERT layers before the first aligner, on the distinct texts) and the rest. ONNX Runtime fuses what eager PyTorch
runs op by op (attention, layer norms, GELU, convolutions with their batch norms), so its numbers differ from
eager's in the last digits: masks and grasps agree within the tolerance tests/test_inference_equivalence.py states.
Install with ``pip install 'ogrg-robot[onnx]'``.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import warnings
from collections.abc import Iterator
from contextlib import redirect_stdout
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import nn

from ogrg_robot.errors import OgrgError
from ogrg_robot.model.heads import upsample
from ogrg_robot.model.inference_config import BACKENDS

if TYPE_CHECKING:
    from ogrg_robot.model.mgn import MGN
    from ogrg_robot.model.ogrg import OGRG

FORMAT = 1  # bump when what is exported changes: old cache files are then not read
MAX_ROWS, MAX_WORDS = 512, 512  # export bounds of the grounder's dynamic axes


def check_backend(backend: str) -> None:
    if backend not in BACKENDS:
        raise OgrgError(f"unknown backend '{backend}'; choose one of {', '.join(BACKENDS)}")


def _ort() -> Any:
    try:
        import onnxruntime
    except ImportError as exc:
        raise OgrgError("the onnx backend needs onnxruntime: `pip install 'ogrg-robot[onnx]'`, "
                        "or use the default torch backend") from exc
    return onnxruntime


def cache_dir() -> Path:
    return Path(os.environ.get("OGRG_ONNX_CACHE") or Path.home() / ".cache" / "ogrg_robot" / "onnx")


def model_key(model: nn.Module, config: Any, part: str) -> str:
    """A hash of what decides the exported graph: the weights, the config, the versions."""
    h = hashlib.sha256(f"{part}/{FORMAT}/{torch.__version__}/{_ort().__version__}".encode())
    h.update(json.dumps(asdict(config), sort_keys=True, default=str).encode())
    for name, tensor in model.state_dict().items():
        h.update(name.encode())
        h.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:24]


def session(path: Path, threads: int) -> Any:
    ort = _ort()
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    # No spin-waiting between ops: on a shared machine (and beside torch's own threads) spinning steals the cores.
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


def exported(module: nn.Module, args: tuple[torch.Tensor, ...], names: list[str], dynamic: dict[str, dict[int, Any]],
             path: Path) -> Path:
    """``module`` exported to ``path`` (written once, atomically; an existing file is reused)."""
    if path.is_file():
        return path
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OgrgError(f"cannot write the ONNX cache {path.parent} ({exc.strerror}): set OGRG_ONNX_CACHE to a "
                        "writable folder, or use the torch backend") from exc
    partial = path.with_suffix(f".{os.getpid()}.part")
    with warnings.catch_warnings(), redirect_stdout(io.StringIO()), torch.no_grad():
        warnings.simplefilter("ignore")  # the exporter's notices about its own internals
        torch.onnx.export(module.eval(), args, str(partial), input_names=names, output_names=["out"],
                          dynamic_shapes=dynamic or None, dynamo=True, optimize=True, verbose=False,
                          external_data=False)  # one file: the rename below moves all of it
    partial.replace(path)
    return path


def _numpy(t: torch.Tensor) -> np.ndarray:
    return t.detach().cpu().contiguous().numpy()


class _Prefix(nn.Module):
    def __init__(self, model: OGRG) -> None:
        super().__init__()
        self.model = model

    def forward(self, input_ids: torch.Tensor, attention_mask: torch.Tensor) -> torch.Tensor:
        m = self.model
        hidden = m.text.embed(input_ids)
        return m.text.run_layers(hidden, m.text.layer_mask(hidden, attention_mask), 0, m.text_groups()[0])


class _Fused(nn.Module):
    """Everything after the text prefix; texts per image = rows of ``hidden`` / images."""

    def __init__(self, model: OGRG) -> None:
        super().__init__()
        self.model = model

    def forward(self, image: torch.Tensor, depth: torch.Tensor | None, hidden: torch.Tensor,
                attention_mask: torch.Tensor) -> torch.Tensor:
        m = self.model
        feats = m.fused_features(image, depth, hidden, attention_mask, hidden.shape[0] // image.shape[0])
        return upsample(m.head.predict(m.head.decode(m.head_inputs(feats))), image.shape[-2:])


class OnnxOGRG:
    """An eval-mode OGRG's ``forward`` and ``text_prefix`` on ONNX Runtime (CPU)."""

    def __init__(self, model: OGRG, threads: int | None = None) -> None:
        self.model = model.eval()
        self.config = model.config
        self.outputs = model.outputs
        threads = threads or torch.get_num_threads()
        key = model_key(model, self.config, "ogrg")
        folder = cache_dir()
        size, rows, words = self.config.image_size, torch.export.Dim("rows", min=1, max=MAX_ROWS), \
            torch.export.Dim("words", min=1, max=MAX_WORDS)
        ids = torch.tensor([[101, 2000, 2001, 102], [101, 2002, 102, 0]])
        attn = (ids > 0).long()
        self.prefix = session(exported(_Prefix(model), (ids, attn), ["input_ids", "attention_mask"],
                                       {"input_ids": {0: rows, 1: words}, "attention_mask": {0: rows, 1: words}},
                                       folder / f"ogrg-prefix-{key}.onnx"), threads)
        images = torch.export.Dim("images", min=1, max=MAX_ROWS)
        image, depth = torch.zeros(2, 3, size, size), torch.zeros(2, 1, size, size)
        hidden = torch.zeros(4, 4, self.config.text.hidden_size)
        mask = torch.ones(4, 4, dtype=torch.long)
        self.use_depth = model.depth is not None
        names = ["image", "depth", "hidden", "attention_mask"] if self.use_depth else ["image", "hidden",
                                                                                       "attention_mask"]
        dynamic: dict[str, dict[int, Any]] = {"image": {0: images}, "depth": {0: images},
                                              "hidden": {0: rows, 1: words}, "attention_mask": {0: rows, 1: words}}
        if not self.use_depth:
            dynamic.pop("depth")
        fused = _Fused(model) if self.use_depth else _NoDepth(model)
        args = (image, depth, hidden, mask) if self.use_depth else (image, hidden, mask)
        self.fused = session(exported(fused, args, names, dynamic, folder / f"ogrg-fused-{key}.onnx"), threads)

    def parameters(self) -> Iterator[nn.Parameter]:
        return self.model.parameters()

    def text_prefix(self, input_ids: torch.Tensor, attention_mask: torch.Tensor) -> torch.Tensor:
        """As ``OGRG.text_prefix``: the prefix of each distinct text once, one row per text."""
        ids, attn = _numpy(input_ids), _numpy(attention_mask)
        words, row_of = np.unique(np.concatenate([ids, attn.astype(ids.dtype)], axis=1), axis=0, return_inverse=True)
        width = ids.shape[1]
        (hidden,) = self.prefix.run(None, {"input_ids": np.ascontiguousarray(words[:, :width]),
                                           "attention_mask": np.ascontiguousarray(words[:, width:])})
        return torch.from_numpy(hidden[row_of.reshape(-1)])

    def forward(self, image: torch.Tensor, depth: torch.Tensor | None, input_ids: torch.Tensor,
                attention_mask: torch.Tensor, texts_per_image: int = 1,
                text_prefix: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        if image.shape[0] * texts_per_image != input_ids.shape[0]:
            raise OgrgError(f"OGRG got {image.shape[0]} images for {input_ids.shape[0]} texts "
                            f"at {texts_per_image} texts per image")
        if self.use_depth and depth is None:
            raise OgrgError("this OGRG model uses depth but none was given (use a '-nodepth' preset for RGB only)")
        hidden = self.text_prefix(input_ids, attention_mask) if text_prefix is None else text_prefix
        feeds = {"image": _numpy(image), "hidden": _numpy(hidden), "attention_mask": _numpy(attention_mask)}
        if self.use_depth:
            assert depth is not None
            feeds["depth"] = _numpy(depth)
        (y,) = self.fused.run(None, feeds)
        out = torch.from_numpy(y)
        return {name: out[:, i : i + 1] for i, name in enumerate(self.outputs)}

    def __call__(self, *args: Any, **kwargs: Any) -> dict[str, torch.Tensor]:
        return self.forward(*args, **kwargs)  # looked up on the instance: a timer wrapping forward sees the calls


class _NoDepth(_Fused):
    def forward(self, image: torch.Tensor, hidden: torch.Tensor,  # type: ignore[override]
                attention_mask: torch.Tensor) -> torch.Tensor:
        return super().forward(image, None, hidden, attention_mask)


class _Affordance(nn.Module):
    def __init__(self, model: MGN) -> None:
        super().__init__()
        self.model = model

    def forward(self, image: torch.Tensor, depth: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return self.model.affordance(image, depth, mask)


class OnnxMGN:
    """An eval-mode MGN's ``affordance`` on ONNX Runtime (CPU), for one frame at the model's input size."""

    def __init__(self, model: MGN, image_size: int, threads: int | None = None) -> None:
        self.model = model.eval()
        self.size = image_size
        key = model_key(model, model.config, f"mgn{image_size}")
        s = image_size
        args = (torch.zeros(1, 3, s, s), torch.zeros(1, 1, s, s), torch.zeros(1, 1, s, s))
        self.session = session(exported(_Affordance(model), args, ["image", "depth", "mask"], {},
                                        cache_dir() / f"mgn-{key}.onnx"), threads or torch.get_num_threads())

    def parameters(self) -> Iterator[nn.Parameter]:
        return self.model.parameters()

    def affordance(self, image: torch.Tensor, depth: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        if tuple(image.shape) != (1, 3, self.size, self.size):
            raise OgrgError(f"the onnx MGN takes one {self.size}x{self.size} frame, got {tuple(image.shape)}")
        (a,) = self.session.run(None, {"image": _numpy(image), "depth": _numpy(depth),
                                       "mask": _numpy(mask.to(image.dtype))})
        return torch.from_numpy(a)
