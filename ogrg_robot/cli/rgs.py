"""`ogrg rgs eval|fixture|train`: RGS on OCID-VLG, and a simulated fixture in its layout.

``ogrg rgs train`` is ``ogrg train --task rgs`` (the same command: its options and defaults); ``ogrg eval
--task rgs`` calls ``rgs_eval_command`` with this command's defaults.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

rgs_app = typer.Typer(no_args_is_help=True, help="Referring Grasp Synthesis on OCID-VLG: train, eval, fixture.")


def _echo(text: str) -> None:
    from ogrg_robot.train.engine import dist_info

    if dist_info().is_main:
        typer.echo(text)


def rgs_eval_command(checkpoint: Path, data: Path, *, split: str = "test", version: str = "multiple",
                     batch_size: int = 8, workers: int = 2, limit: int | None = None, name: str | None = None,
                     out_json: Path | None = None, device: str | None = None, progress: bool = True,
                     metric: str = "paper") -> int:
    """mIoU, J@1, J@Any of an RGS checkpoint on a split, printed in the paper's table layout; the exit code."""
    from ogrg_robot.errors import OgrgError
    from ogrg_robot.train.engine import dist_info, shutdown_distributed
    from ogrg_robot.train.rgs import METRICS, eval_rgs, rgs_table, write_report

    if metric not in METRICS:
        raise OgrgError(f"unknown --metric '{metric}'; choose one of {', '.join(METRICS)}")
    try:
        report = eval_rgs(checkpoint, data, split=split, version=version, batch_size=batch_size, workers=workers,
                          device=device, limit=limit, progress=progress, keep_per_sample=out_json is not None,
                          metric=metric)
    finally:
        shutdown_distributed()
    label = name or Path(checkpoint).stem
    s = report.scores
    if metric == "crog":
        _echo(rgs_table([(f"{label} (CROG's evaluation)", s)]))
        _echo(f"{int(s['samples'])} expressions of {version}/{split}; oIoU {100 * s['oIoU']:.2f}; CROG's rules: "
              "rasterized 640x480 rectangles (x >= 480 dropped), reject only |a-b| > 30 and |a+b| > 30 deg, "
              "sigmoid Q and width, mask > 0.35")
    else:
        _echo(rgs_table([(label, s), (f"{label} (CROG's reference angle test)", report.reference_scores)]))
        _echo(f"{int(s['samples'])} expressions of {version}/{split}; oIoU {100 * s['oIoU']:.2f}; J@N: IoU > 0.25 "
              "and angle difference < 30 deg (wrap-around at 180 deg)")
    if out_json is not None and dist_info().is_main:
        write_report(report, out_json)
        _echo(f"report: {out_json}")
    return 0


def rgs_fixture_command(out: Path, *, scenes: int = 24, seed: int = 0, renderer: str = "auto",
                        version: str = "multiple", grasp_labels: str = "auto", attempts_per_target: int = 6) -> int:
    """Write a small SIMULATED data set in the OCID-VLG layout (for trying the pipeline without the data set)."""
    from ogrg_robot.sim.ocid_fixture import write_fixture

    summary = write_fixture(out, scenes=scenes, seed=seed, renderer=renderer, version=version,
                            grasp_labels=grasp_labels, attempts_per_target=attempts_per_target)
    typer.echo(f"wrote {summary.scenes} simulated scenes ({summary.renderer} renderer, {summary.grasp_labels} grasp "
               f"labels) to {summary.root}: {json.dumps(summary.counts)} expressions per split. "
               "These are simulated data, not OCID-VLG.")
    return 0


@rgs_app.command("train", add_help_option=False,
                 context_settings={"allow_extra_args": True, "ignore_unknown_options": True})
def train(ctx: typer.Context) -> None:
    """Train OGRG-RGS: the same command as `ogrg train --task rgs` (its options and defaults; --help lists them)."""
    from ogrg_robot.cli import app

    command = typer.main.get_command(app)
    code = command.main(["train", "--task", "rgs", *ctx.args], prog_name="ogrg", standalone_mode=False)
    raise typer.Exit(code if isinstance(code, int) else 0)


@rgs_app.command("eval")
def evaluate(
    checkpoint: Annotated[Path, typer.Option("--checkpoint", help="An RGS checkpoint (.safetensors).")],
    data: Annotated[Path, typer.Option("--data", help="OCID-VLG root.")],
    split: Annotated[str, typer.Option(help="train, val or test.")] = "test",
    version: Annotated[str, typer.Option(help="The refer/<version> folder.")] = "multiple",
    batch_size: Annotated[int, typer.Option(help="Expressions per batch.")] = 8,
    workers: Annotated[int, typer.Option(help="Data loader worker processes.")] = 2,
    limit: Annotated[int | None, typer.Option(help="Evaluate only the first N expressions.")] = None,
    name: Annotated[str | None, typer.Option(help="Row label in the table (default: the checkpoint's name).")] = None,
    out_json: Annotated[Path | None, typer.Option("--json", help="Also write the scores (and per-sample "
                                                                 "results).")] = None,
    metric: Annotated[str, typer.Option(
        help="paper: exact rectangle IoU and angle difference (wrap-around at 180 deg), the checkpoint's mask "
             "threshold, plus a row with CROG's angle test; crog: CROG's evaluation code's rules (rasterized "
             "640x480 rectangles that drop x >= 480, its angle test, sigmoid on Q and width, mask > 0.35), to "
             "compare with its published numbers.")] = "paper",
) -> None:
    """Evaluate an RGS checkpoint: mIoU, J@1, J@Any (paper's table layout)."""
    raise typer.Exit(rgs_eval_command(checkpoint, data, split=split, version=version, batch_size=batch_size,
                                      workers=workers, limit=limit, name=name, out_json=out_json, metric=metric))


@rgs_app.command("fixture")
def fixture(
    out: Annotated[Path, typer.Option("--out", help="Folder to write the data set into.")],
    scenes: Annotated[int, typer.Option(help="Simulated scenes (each gives up to 3 expressions).")] = 24,
    seed: Annotated[int, typer.Option(help="Seed of the scenes and their expressions.")] = 0,
    renderer: Annotated[str, typer.Option(help="auto or sim: both render with the simulated rig.")] = "auto",
    grasp_labels: Annotated[str, typer.Option(
        help="executed (simulated picks; sim only), geometric, or auto.")] = "auto",
    attempts_per_target: Annotated[int, typer.Option(
        help="Executed labels: candidate grasps tried per target.")] = 6,
) -> None:
    """Write a small simulated data set in the OCID-VLG layout."""
    raise typer.Exit(rgs_fixture_command(out, scenes=scenes, seed=seed, renderer=renderer,
                                         grasp_labels=grasp_labels, attempts_per_target=attempts_per_target))
