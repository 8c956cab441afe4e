"""Checkpoints: one safetensors file (no pickle) that carries its own config, plus a JSON copy beside it.

A file holds the OGRG model (tensors ``ogrg.*``), the MGN (``mgn.*``) or both; its metadata
holds the OGRGConfig as JSON (the MGN's config is its ``mgn`` field). ``X.safetensors`` is
written with ``X.json`` (the same config, for people and tools); loading reads the metadata.
A checkpoint is refused, with one line saying why, when it lacks the part asked for, when its
architecture differs from an expected preset, or when its tensors do not fit the model built
from its config.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import TYPE_CHECKING

import torch
from torch import nn

from ogrg_robot.errors import OgrgError
from ogrg_robot.model.config import OGRGConfig, resolve_config

if TYPE_CHECKING:
    from ogrg_robot.model.mgn import MGN
    from ogrg_robot.model.ogrg import OGRG

FORMAT = "ogrg-checkpoint/1"
PARTS = ("ogrg", "mgn")


TEXT_PREFIX = "ogrg.text."


def save_checkpoint(path: str | Path, config: OGRGConfig, ogrg: OGRG | None = None,
                    mgn: MGN | None = None, extra: dict[str, str] | None = None) -> Path:
    """Write ``path`` (.safetensors) and its ``.json`` config; returns the safetensors path.

    A text encoder that was kept frozen at its pretrained weights (``config.text.source``) is
    not copied into the file: loading reads it from that source again, which keeps the shipped
    ``tiny`` checkpoint small. The metadata says so (``text_weights = "source"``).
    """
    from safetensors.torch import save_file

    if ogrg is None and mgn is None:
        raise ValueError("save_checkpoint needs an OGRG model, an MGN, or both")
    path = Path(path)
    if path.suffix != ".safetensors":
        path = path.with_suffix(".safetensors")
    path.parent.mkdir(parents=True, exist_ok=True)
    tensors = {}
    parts = []
    for part, module in (("ogrg", ogrg), ("mgn", mgn)):
        if module is None:
            continue
        parts.append(part)
        for key, value in module.state_dict().items():
            tensors[f"{part}.{key}"] = value.detach().cpu().contiguous()
    extra = dict(extra or {})
    if ogrg is not None and config.text.source and not any(p.requires_grad for p in ogrg.text.parameters()):
        tensors = {k: v for k, v in tensors.items() if not k.startswith(TEXT_PREFIX)}
        extra["text_weights"] = "source"
    meta = {"format": FORMAT, "parts": ",".join(parts), "config": config.to_json(), **extra}
    save_file(tensors, str(path), metadata=meta)
    path.with_suffix(".json").write_text(json.dumps({"format": FORMAT, "parts": parts, "config": config.to_dict(),
                                                     **extra}, indent=2, sort_keys=True))
    return path


def read_checkpoint(path: str | Path) -> tuple[OGRGConfig, dict[str, str], dict[str, torch.Tensor]]:
    """(config, metadata, tensors) of a checkpoint file, without building any model."""
    from safetensors import SafetensorError, safe_open

    path = Path(path).expanduser()
    if not path.is_file():
        raise OgrgError(f"checkpoint {path} does not exist: train one (`ogrg train ...`) or give the right path")
    try:
        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata() or {}
            tensors = {k: f.get_tensor(k) for k in f.keys()}
    except (SafetensorError, OSError, ValueError) as exc:
        raise OgrgError(f"{path} is not a readable safetensors checkpoint ({exc})") from exc
    if meta.get("format") != FORMAT or "config" not in meta:
        raise OgrgError(f"{path} is not an OGRG checkpoint (no '{FORMAT}' metadata): save it with save_checkpoint")
    return OGRGConfig.from_dict(json.loads(meta["config"])), meta, tensors


def _check_expected(path: Path, config: OGRGConfig, expect: str | OGRGConfig | None) -> None:
    if expect is None:
        return
    if isinstance(expect, str):
        # A preset name fixes the architecture, not the resolution it was trained at.
        want = dataclasses.replace(resolve_config(expect, task=config.task), image_size=config.image_size)
    else:
        want = expect
    diffs = want.differences(config)
    if diffs:
        raise OgrgError(
            f"checkpoint {path} is '{config.name}' ({config.task}, {config.image_size}px), not '{want.name}' "
            f"({want.task}): differs in {'; '.join(diffs[:3])}{' ...' if len(diffs) > 3 else ''}; "
            "use the matching preset or checkpoint"
        )


def _load_part(path: Path, module: nn.Module, part: str, tensors: dict[str, torch.Tensor]) -> None:
    prefix = part + "."
    sd = {k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)}
    own = module.state_dict()
    missing = sorted(set(own) - set(sd))
    unexpected = sorted(set(sd) - set(own))
    wrong = [k for k in set(own) & set(sd) if own[k].shape != sd[k].shape]
    if missing or unexpected or wrong:
        if missing:
            detail = f"missing {missing[:2]}"
        elif unexpected:
            detail = f"unexpected {unexpected[:2]}"
        else:
            key = wrong[0]
            detail = f"shape of {key} is {tuple(sd[key].shape)}, the model has {tuple(own[key].shape)}"
        raise OgrgError(f"checkpoint {path} does not fit the {part} model its config describes ({detail}): "
                        "it is damaged or from another version; retrain or use another checkpoint")
    module.load_state_dict(sd, strict=True)


def load_ogrg(path: str | Path, expect: str | OGRGConfig | None = None, device: str | torch.device = "cpu"):
    """(OGRG model in eval mode, its config) from a checkpoint; ``expect`` refuses other architectures."""
    from ogrg_robot.model.ogrg import OGRG

    path = Path(path)
    config, meta, tensors = read_checkpoint(path)
    if "ogrg" not in meta.get("parts", "").split(","):
        raise OgrgError(f"checkpoint {path} holds no OGRG grounding model (parts: {meta.get('parts')}): "
                        "give an OGRG checkpoint")
    _check_expected(path, config, expect)
    model = OGRG(config, load_pretrained=False)
    _load_part(path, model, "ogrg", _with_source_text(model, meta, tensors))
    return model.to(device).eval(), config


def _with_source_text(model: OGRG, meta: dict[str, str],
                      tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """``tensors`` completed with the text encoder a file omits (frozen at its source): loaded from there."""
    if meta.get("text_weights") != "source":
        return tensors
    from ogrg_robot.model.backbones import TextEncoder

    model.text = TextEncoder(model.config.text, load_weights=True)
    return {**tensors, **{TEXT_PREFIX + k: v for k, v in model.text.state_dict().items()}}


def load_fitting(model: OGRG, path: str | Path) -> bool:
    """Start an OGRG ``model`` from every tensor of ``path``'s OGRG part that fits it (by name and shape).

    For fine-tuning into another task or architecture (RGA -> RGS, a part added); the parts that do
    not fit keep their fresh values. Returns whether the file's text encoder was frozen at its source
    (loaded from there), so the caller can keep it frozen.
    """
    _, meta, tensors = read_checkpoint(path)
    tensors = _with_source_text(model, meta, tensors)
    own = model.state_dict()
    fitting = {k[len("ogrg."):]: v for k, v in tensors.items()
               if k.startswith("ogrg.") and k[len("ogrg."):] in own and own[k[len("ogrg."):]].shape == v.shape}
    if len(fitting) < len(own) // 2:
        raise OgrgError(f"checkpoint {path} does not fit this model ({len(fitting)} of {len(own)} tensors): "
                        "start from a preset instead")
    with torch.no_grad():
        model.load_state_dict(fitting, strict=False)
    return meta.get("text_weights") == "source"


def load_mgn(path: str | Path, expect: str | OGRGConfig | None = None, device: str | torch.device = "cpu"):
    """(MGN in eval mode, the checkpoint's OGRGConfig) from a checkpoint holding an MGN."""
    from ogrg_robot.model.mgn import MGN

    path = Path(path)
    config, meta, tensors = read_checkpoint(path)
    if "mgn" not in meta.get("parts", "").split(","):
        raise OgrgError(f"checkpoint {path} holds no MGN grasp model (parts: {meta.get('parts')}): "
                        "give a checkpoint trained with the MGN")
    if expect is not None:
        want = resolve_config(expect)
        mgn_diff = [d for d in want.differences(config) if d.startswith("mgn.")]
        if mgn_diff:
            raise OgrgError(f"checkpoint {path} has an MGN unlike '{want.name}': differs in {'; '.join(mgn_diff[:3])}; "
                            "use the matching preset or checkpoint")
    model = MGN(config.mgn, load_pretrained=False)
    _load_part(path, model, "mgn", tensors)
    return model.to(device).eval(), config
