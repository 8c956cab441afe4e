"""Command-line entry points for RGS on OCID-VLG: train, evaluate, and write a simulated fixture.

Plain functions (``rgs_train_command``, ``rgs_eval_command``, ``rgs_fixture_command``) that
``ogrg train --task rgs`` / ``ogrg eval --task rgs`` call, and a Typer sub-app (``rgs_app``)
exposing the same as ``train`` / ``eval`` / ``fixture``. Defaults follow the preset: at
``paper`` they are the paper's settings (AdamW, lr 5e-5, polynomial decay, 416x416, batch 4
per GPU, 26 epochs). Several GPUs or machines: launch under torchrun, e.g.

    torchrun --nproc_per_node=8 $(which ogrg) train --task rgs --data /data/OCID-VLG --preset paper

Only rank 0 prints and writes. Importing this module imports neither torch nor the model.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import typer

from ogrg_robot.errors import OgrgError


@dataclass(frozen=True)
class RgsDefaults:
    epochs: int
    batch_size: int  # per process / GPU
    lr: float
    weight_decay: float
    poly_power: float
    image_size: int


# paper: Sec. IV-A (26 epochs, batch 4 per GPU on 8 V100s, AdamW 5e-5, poly decay, 416x416). Weight
# decay and the poly power are not given in the paper; 0.01 and 0.9 are LAVT's, which OGRG builds on.
# tiny: what trains on a laptop CPU in minutes on the simulated fixture.
DEFAULTS = {
    "paper": RgsDefaults(epochs=26, batch_size=4, lr=5e-5, weight_decay=0.01, poly_power=0.9, image_size=416),
    "tiny": RgsDefaults(epochs=30, batch_size=8, lr=1e-3, weight_decay=0.01, poly_power=0.9, image_size=224),
}


def defaults_for(preset: str) -> RgsDefaults:
    base = preset.split("-")[0]
    if base not in DEFAULTS:
        raise OgrgError(f"unknown model preset '{preset}': use paper or tiny, optionally with -nodepth, "
                        "-unidirectional or -db")
    return DEFAULTS[base]


def _echo(text: str) -> None:
    from ogrg_robot.train.engine import dist_info

    if dist_info().is_main:
        typer.echo(text)


def rgs_train_command(
    data: Path,
    preset: str = "paper",
    version: str = "multiple",
    out: Optional[Path] = None,
    epochs: Optional[int] = None,
    steps: Optional[int] = None,
    batch_size: Optional[int] = None,
    lr: Optional[float] = None,
    weight_decay: Optional[float] = None,
    poly_power: Optional[float] = None,
    image_size: Optional[int] = None,
    workers: int = 4,
    seed: int = 0,
    resume: bool = False,
    checkpoint_every: int = 1000,
    log_interval: int = 20,
    init: Optional[Path] = None,
    visual_weights: Optional[Path] = None,
    text_weights: Optional[Path] = None,
    limit: Optional[int] = None,
    data_dir: Optional[Path] = None,
    progress: bool = True,
) -> int:
    """`ogrg train --task rgs`: train OGRG-RGS on the train split; returns the exit code."""
    from ogrg_robot.paths import data_dir as resolve_data_dir
    from ogrg_robot.train.engine import TrainConfig, shutdown_distributed
    from ogrg_robot.train.rgs import train_rgs

    d = defaults_for(preset)
    out = Path(out) if out is not None else resolve_data_dir(data_dir) / "runs" / f"rgs-{preset}"
    if preset.startswith("paper") and init is None and not (visual_weights and text_weights):
        _echo("note: the paper preset starts from random Swin-B / bert-base weights unless --visual-weights "
              "and --text-weights give local pretrained ones (nothing is downloaded)")
    cfg = TrainConfig(
        out_dir=out, epochs=epochs if epochs is not None else d.epochs, steps=steps,
        batch_size=batch_size or d.batch_size, lr=lr if lr is not None else d.lr,
        weight_decay=weight_decay if weight_decay is not None else d.weight_decay,
        poly_power=poly_power if poly_power is not None else d.poly_power,
        workers=workers, seed=seed, resume=resume, checkpoint_every=checkpoint_every,
        log_interval=log_interval, progress=progress,
    )
    try:
        outcome = train_rgs(data, cfg, preset=preset, version=version, image_size=image_size or d.image_size,
                            init=init, visual_weights=str(visual_weights) if visual_weights else None,
                            text_weights=str(text_weights) if text_weights else None, limit=limit)
    finally:
        shutdown_distributed()
    r = outcome.result
    loss = f"; last loss {r.final_loss:.4f}" if r.final_loss is not None else ""
    _echo(f"trained to step {r.step} ({r.epochs_done:.2f} epochs) on {r.world_size} process(es) in {r.seconds:.0f} s{loss}")
    if outcome.checkpoint is not None:
        _echo(f"checkpoint: {outcome.checkpoint}  (resume state: {out / 'checkpoint'})")
    return 0


def rgs_eval_command(
    checkpoint: Path,
    data: Path,
    split: str = "test",
    version: str = "multiple",
    batch_size: int = 8,
    workers: int = 2,
    limit: Optional[int] = None,
    name: Optional[str] = None,
    out_json: Optional[Path] = None,
    device: Optional[str] = None,
    progress: bool = True,
) -> int:
    """`ogrg eval --task rgs`: mIoU, J@1, J@Any on a split, printed in the paper's table layout."""
    from ogrg_robot.train.engine import shutdown_distributed
    from ogrg_robot.train.rgs import eval_rgs, rgs_table, write_report

    try:
        report = eval_rgs(checkpoint, data, split=split, version=version, batch_size=batch_size, workers=workers,
                          device=device, limit=limit, progress=progress, keep_per_sample=out_json is not None)
    finally:
        shutdown_distributed()
    label = name or Path(checkpoint).stem
    _echo(rgs_table([(label, report.scores), (f"{label} (CROG's reference angle test)", report.reference_scores)]))
    s = report.scores
    _echo(f"{int(s['samples'])} expressions of {version}/{split}; oIoU {100 * s['oIoU']:.2f}; J@N: IoU > 0.25 and "
          "angle difference < 30 deg (wrap-around at 180 deg)")
    if out_json is not None:
        from ogrg_robot.train.engine import dist_info

        if dist_info().is_main:
            write_report(report, out_json)
            _echo(f"report: {out_json}")
    return 0


def rgs_fixture_command(out: Path, scenes: int = 24, seed: int = 0, renderer: str = "auto",
                        version: str = "multiple", grasp_labels: str = "auto", attempts_per_target: int = 6) -> int:
    """Write a small SIMULATED data set in the OCID-VLG layout (for trying the pipeline without the data set)."""
    from ogrg_robot.sim.ocid_fixture import write_fixture

    summary = write_fixture(out, scenes=scenes, seed=seed, renderer=renderer, version=version,
                            grasp_labels=grasp_labels, attempts_per_target=attempts_per_target)
    typer.echo(f"wrote {summary.scenes} simulated scenes ({summary.renderer} renderer, {summary.grasp_labels} grasp "
               f"labels) to {summary.root}: {json.dumps(summary.counts)} expressions per split. "
               "These are simulated data, not OCID-VLG.")
    return 0


# --- the Typer sub-app ---------------------------------------------------------------------

rgs_app = typer.Typer(no_args_is_help=True, help="Referring Grasp Synthesis on OCID-VLG: train, eval, fixture.")


@rgs_app.command("train")
def _train(
    data: Path = typer.Option(..., "--data", help="OCID-VLG root (holds refer/<version>/...)."),
    preset: str = typer.Option("paper", help="Model preset: paper or tiny, optionally -nodepth/-unidirectional/-db."),
    version: str = typer.Option("multiple", help="The refer/<version> folder."),
    out: Optional[Path] = typer.Option(None, help="Run folder; default <data dir>/runs/rgs-<preset>."),
    epochs: Optional[int] = typer.Option(None, help="Default: 26 (paper) / 30 (tiny)."),
    steps: Optional[int] = typer.Option(None, help="Total optimizer steps; overrides --epochs."),
    batch_size: Optional[int] = typer.Option(None, help="Per GPU/process. Default: 4 (paper) / 8 (tiny)."),
    lr: Optional[float] = typer.Option(None, help="AdamW learning rate. Default: 5e-5 (paper) / 1e-3 (tiny)."),
    weight_decay: Optional[float] = typer.Option(None, help="Default 0.01."),
    poly_power: Optional[float] = typer.Option(None, help="Polynomial decay power. Default 0.9."),
    image_size: Optional[int] = typer.Option(None, help="Input size. Default: 416 (paper) / 224 (tiny)."),
    workers: int = typer.Option(4, help="Data loader workers per process."),
    seed: int = typer.Option(0),
    resume: bool = typer.Option(False, "--resume", help="Continue from <out>/checkpoint."),
    checkpoint_every: int = typer.Option(1000, help="Steps between resumable checkpoints."),
    init: Optional[Path] = typer.Option(None, help="Start from this RGS checkpoint's weights."),
    visual_weights: Optional[Path] = typer.Option(None, help="Local timm Swin checkpoint for the visual backbone."),
    text_weights: Optional[Path] = typer.Option(None, help="Local transformers BERT folder for the text encoder."),
    data_dir: Optional[Path] = typer.Option(None, "--data-dir", help="[env: OGRG_DATA_DIR]"),
) -> None:
    """Train OGRG-RGS (the paper's settings at --preset paper)."""
    raise typer.Exit(rgs_train_command(data, preset, version, out, epochs, steps, batch_size, lr, weight_decay,
                                       poly_power, image_size, workers, seed, resume, checkpoint_every, 20, init,
                                       visual_weights, text_weights, None, data_dir))


@rgs_app.command("eval")
def _eval(
    checkpoint: Path = typer.Option(..., "--checkpoint", help="An RGS checkpoint (.safetensors)."),
    data: Path = typer.Option(..., "--data", help="OCID-VLG root."),
    split: str = typer.Option("test", help="train, val or test."),
    version: str = typer.Option("multiple", help="The refer/<version> folder."),
    batch_size: int = typer.Option(8),
    workers: int = typer.Option(2),
    limit: Optional[int] = typer.Option(None, help="Evaluate only the first N expressions."),
    name: Optional[str] = typer.Option(None, help="Row label in the table."),
    out_json: Optional[Path] = typer.Option(None, "--json", help="Also write the scores (and per-sample results)."),
) -> None:
    """Evaluate an RGS checkpoint: mIoU, J@1, J@Any (paper's table layout)."""
    raise typer.Exit(rgs_eval_command(checkpoint, data, split, version, batch_size, workers, limit, name, out_json))


@rgs_app.command("fixture")
def _fixture(
    out: Path = typer.Option(..., "--out", help="Folder to write the data set into."),
    scenes: int = typer.Option(24, help="Simulated scenes (each gives up to 3 expressions)."),
    seed: int = typer.Option(0),
    renderer: str = typer.Option("auto", help="auto (the simulated rig if it loads), sim or procedural."),
    grasp_labels: str = typer.Option("auto", help="executed (simulated picks; sim only), geometric, or auto."),
    attempts_per_target: int = typer.Option(6, help="Executed labels: candidate grasps tried per target."),
) -> None:
    """Write a small simulated data set in the OCID-VLG layout."""
    raise typer.Exit(rgs_fixture_command(out, scenes, seed, renderer, "multiple", grasp_labels, attempts_per_target))
