"""Options several commands share, declared once: the model choice, the inference options, the data directory.

Each ``Annotated`` alias is a typed parameter with its flag and help; a command lists the ones it takes.
``inference_config`` turns the inference options into the one ``InferenceConfig`` that `trial`, `eval` and
`replay` hand to the models, so the same flags give the same masks and grasps in each.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from ogrg_robot.errors import OgrgError
from ogrg_robot.model.inference_config import DEFAULT_INFERENCE, TASK_DEFAULTS, VIEWS, InferenceConfig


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

Views = Annotated[str | None, typer.Option(
    help=f"Average the model's masks over flipped views of the image and instruction: {', '.join(VIEWS)} "
         f"(flips: mirrored and upside down). Default: {_per_task(0)}.")]
Relations = Annotated[str | None, typer.Option(
    help="Rel instructions: geometric (the network grounds the reference and the target's noun, the relation "
         f"is applied to their positions) or network (the paper's: the whole instruction). Default: {_per_task(1)}.")]
AllRegions = Annotated[bool, typer.Option(
    "--all-regions", help="Keep every region of the model's mask (default: the likeliest one).")]
RegionRule = Annotated[str, typer.Option(
    help="Which mask region is kept: mean (the surest on average) or mass (the one holding the most probability).")]
MaskThreshold = Annotated[float | None, typer.Option(
    help="Mask probability threshold; default: the checkpoint's (0.4 for the shipped grounding model).")]
InputView = Annotated[str, typer.Option(
    help="What the models see: canonical (the frame re-drawn from the look-down camera they learned from, through "
         "depth and the camera's pose; a frame from that camera stays as it is) or camera (the camera's own frame).")]
MgnPick = Annotated[str, typer.Option(
    help="MGN grasp: checked (the best free grasp on the mask's interior) or argmax (the paper's rule: the best "
         "anywhere on the mask).")]

# The defaults the commands give these options: the shipped inference's.
REGION_RULE = DEFAULT_INFERENCE.region_rule
MGN_PICK = DEFAULT_INFERENCE.mgn_pick
INPUT_VIEW = DEFAULT_INFERENCE.input_view


def inference_config(*, views: str | None, relations: str | None, all_regions: bool, region_rule: str,
                     mask_threshold: float | None, mgn_pick: str, input_view: str) -> InferenceConfig:
    """The inference options as one config (an unknown value is refused by name)."""
    return InferenceConfig(views=views, relations=relations, one_region=not all_regions, region_rule=region_rule,
                           mask_threshold=mask_threshold, mgn_pick=mgn_pick, input_view=input_view)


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
