"""`ogrg model info|export`: a preset's size and cost; a training run's latest checkpoint as a model file."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, cast

import typer

from ogrg_robot.errors import OgrgError

if TYPE_CHECKING:
    from ogrg_robot.model.config import Task

model_app = typer.Typer(no_args_is_help=True, help="Inspect OGRG model presets; export a training run.")


@model_app.command("info")
def model_info(
    preset: Annotated[str, typer.Option(help="Preset name, e.g. tiny, paper, tiny-nodepth.")] = "tiny",
    task: Annotated[str, typer.Option(help="rga or rgs (the RGS head has four outputs).")] = "rga",
) -> None:
    """Parameter count per part and multiply-accumulates at the preset's resolution."""
    from ogrg_robot.model.info import model_info as info

    if task not in ("rga", "rgs"):
        raise OgrgError(f"unknown task '{task}'; choose rga or rgs")
    typer.echo(info(preset, cast("Task", task)))


@model_app.command("export")
def model_export(
    run: Annotated[Path, typer.Argument(help="The --out folder of an `ogrg train --task rga|mgn` run.")],
    out: Annotated[Path, typer.Argument(help="The checkpoint file to write (.safetensors).")],
    mask_threshold: Annotated[float | None, typer.Option(
        help="Grounding: the mask threshold to store (default: the run's, 0.5).")] = None,
) -> None:
    """The run's latest checkpoint as a file `ogrg trial` and `ogrg eval` load, while it still trains."""
    from ogrg_robot.train.rga import export_run

    part, step = export_run(run, out, mask_threshold)
    typer.echo(f"wrote {out} ({'MGN' if part == 'mgn' else 'OGRG grounding model'} at step {step})")
