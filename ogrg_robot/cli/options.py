"""Options several commands share, declared once: the model choice, the inference options, the data directory.

Each ``Annotated`` alias is a typed parameter with its flag and help; a command lists the ones it takes.
``inference_config`` turns the inference options into the one ``InferenceConfig`` that `trial`, `eval` and
`replay` hand to the models, so the same flags give the same masks and grasps in each: ``--inference`` names a
whole setting (shipped or paper) and each single option given beside it overrides that step.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ogrg_robot.errors import OgrgError
from ogrg_robot.model.inference_config import (
    TASK_DEFAULTS,
    VIEWS,
    InferenceConfig,
    named_inference,
)


def _per_task(index: int) -> str:
    return ", ".join(f"{defaults[index]} for {task.upper()} models" for task, defaults in TASK_DEFAULTS.items())


DataDir = Annotated[Path | None, typer.Option(
    "--data-dir", help="Where ledger, recordings, calibrations and runs go (default: $OGRG_DATA_DIR, "
                       "else ~/.local/share/ogrg).")]

Task = Annotated[str, typer.Option(help="rga (mask, then the grasp predictor) or rgs (grasp from an RGS model's "
                                        "quality/angle/width maps).")]
GrounderName = Annotated[str, typer.Option(
    "--grounder", help="auto (the shipped model), model, or oracle (simulated rig only: its ground truth).")]
GraspName = Annotated[str, typer.Option("--grasp", help="auto (mgn after the model, geometric after the oracle), "
                                                        "mgn, geometric or rgs.")]
Checkpoint = Annotated[Path | None, typer.Option(
    "--checkpoint", help="Grounding checkpoint (.safetensors); default: the shipped one for the task.")]
MgnCheckpoint = Annotated[Path | None, typer.Option(
    "--mgn-checkpoint", help="MGN checkpoint; default: the shipped one.")]

_OF_SETTING = "Default: the --inference setting's"

Inference = Annotated[str, typer.Option(
    help="The inference as a whole: shipped (ours: geometric relations, four flipped views, one kept region, the "
         "checked MGN pick) or paper (the paper's: --relations network --views none --all-regions --mgn-pick "
         "argmax). Any inference option below given beside it overrides that one step.")]
Views = Annotated[str | None, typer.Option(
    help=f"Average the model's masks over flipped views of the image and instruction: {', '.join(VIEWS)} "
         f"(flips: mirrored and upside down). {_OF_SETTING} (shipped: {_per_task(0)}).")]
Relations = Annotated[str | None, typer.Option(
    help="Rel instructions: geometric (the network grounds the reference and the target's noun, the relation "
         f"is applied to their positions) or network (the paper's: the whole instruction). {_OF_SETTING} "
         f"(shipped: {_per_task(1)}).")]
AllRegions = Annotated[bool | None, typer.Option(
    "--all-regions/--one-region", show_default=False,
    help=f"Keep every region of the model's mask, or only the likeliest one. {_OF_SETTING} (shipped: one).")]
RegionRule = Annotated[str | None, typer.Option(
    help="Which mask region is kept: mean (the surest on average) or mass (the one holding the most probability). "
         f"{_OF_SETTING} (mean).")]
MaskThreshold = Annotated[float | None, typer.Option(
    help="Mask probability threshold; default: the checkpoint's (0.4 for the shipped grounding model).")]
InputView = Annotated[str | None, typer.Option(
    help="What the models see: canonical (the frame re-drawn from the look-down camera they learned from, through "
         "depth and the camera's pose; a frame from that camera stays as it is) or camera (the camera's own frame). "
         f"{_OF_SETTING} (canonical in both).")]
MgnPick = Annotated[str | None, typer.Option(
    help="MGN grasp: checked (the best free grasp on the mask's interior) or argmax (the paper's rule: the best "
         f"anywhere on the mask). {_OF_SETTING} (shipped: checked).")]

Backend = Annotated[str | None, typer.Option(
    help="What runs the networks: torch (PyTorch), torch-bf16 (PyTorch in bfloat16 on a CPU with bf16 instructions: "
         "about 1.7x faster forwards for the paper preset, masks that can differ at their edges), or onnx (ONNX "
         "Runtime: `pip install 'ogrg-robot[onnx]'`; the same masks and grasps, about 1.5x faster network forwards "
         "on a CPU; the first run exports the graphs, ~30 s each, cached under ~/.cache/ogrg_robot/onnx). "
         "Default: torch.")]

INFERENCE = "shipped"  # the commands' default --inference


def inference_config(*, inference: str = INFERENCE, views: str | None = None, relations: str | None = None,
                     all_regions: bool | None = None, region_rule: str | None = None,
                     mask_threshold: float | None = None, mgn_pick: str | None = None,
                     input_view: str | None = None, backend: str | None = None) -> InferenceConfig:
    """The named setting ``inference`` with each option that was given (not None) in its place; an unknown
    name or value is refused by name."""
    base = named_inference(inference)
    return InferenceConfig(
        views=base.views if views is None else views,
        relations=base.relations if relations is None else relations,
        one_region=base.one_region if all_regions is None else not all_regions,
        region_rule=base.region_rule if region_rule is None else region_rule,
        mask_threshold=base.mask_threshold if mask_threshold is None else mask_threshold,
        mgn_pick=base.mgn_pick if mgn_pick is None else mgn_pick,
        input_view=base.input_view if input_view is None else input_view,
        backend=base.backend if backend is None else backend)


def yes_no(value: str | None, name: str) -> bool | None:
    if value is None:
        return None
    if value.lower() in ("yes", "y", "true", "1"):
        return True
    if value.lower() in ("no", "n", "false", "0"):
        return False
    raise OgrgError(f"--{name} takes yes or no, got '{value}'")


def warn(message: str) -> None:
    typer.secho(f"warning: {message}", err=True, fg="yellow")
