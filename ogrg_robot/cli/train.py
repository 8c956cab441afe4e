"""`ogrg train`: OGRG-RGA and the MGN on collected scenes, OGRG-RGS on OCID-VLG; DDP under torchrun.

Every default comes from ``ogrg_robot.train.defaults`` (per task and preset family), and the help below is
written from that table. Several GPUs or machines: launch under torchrun, e.g.

    torchrun --nproc_per_node=8 $(which ogrg) train --task rgs --data /data/OCID-VLG --preset paper

Only rank 0 prints and writes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, TypeVar

import typer

from ogrg_robot.cli.options import DataDir
from ogrg_robot.errors import OgrgError
from ogrg_robot.train.defaults import describe, short_float

if TYPE_CHECKING:
    from ogrg_robot.model.config import OGRGConfig
    from ogrg_robot.train.engine import TrainConfig

RGS_VERSION = "multiple"  # the refer/<version> folder of OCID-VLG
T = TypeVar("T")


@dataclass(frozen=True)
class TrainRequest:
    """Everything `ogrg train` was asked to do; None: the default of the task and preset (train.defaults)."""

    task: str  # rga, mgn or rgs
    data: list[Path]
    preset: str
    out: Path | None  # None: <data dir>/runs/<task>-<preset>
    steps: int | None
    epochs: int | None
    batch_size: int | None
    lr: float | None
    weight_decay: float | None
    poly_power: float | None
    workers: int | None
    checkpoint_every: int | None
    seed: int
    image_size: int | None
    threads: int | None
    resume: bool
    export: Path | None  # rga, mgn
    init: Path | None  # rga, rgs
    freeze_text: bool  # rga
    reference_loss: float  # rga
    flip_augment: bool  # rga
    version: str | None  # rgs
    visual_weights: Path | None  # rga, rgs
    text_weights: Path | None  # rga, rgs
    depth_weights: Path | None  # rga, rgs: the depth branch; mgn: the MGN's trunk
    data_dir: Path | None
    mix_sim: list[Path] | None = None  # rga, mgn: simulated scenes mixed into --data (e.g. exported trials)
    mix_ratio: float | None = None  # their share of each epoch (default MIX_RATIO)
    mgn_window: float | None = None  # mgn: the window around the mask, metres (model/crop.py); None: --init's


MIX_RATIO = 0.5


def train(
    task: Annotated[str, typer.Option(help="rga (OGRG grounding), mgn (grasp affordances) or rgs (OCID-VLG).")],
    data: Annotated[list[Path], typer.Option(
        "--data", help="rga/mgn: collected scenes (ogrg collect; repeat for several folders); rgs: the OCID-VLG "
                       "root (holds refer/<version>/...).")],
    preset: Annotated[str, typer.Option(help="Model preset: tiny or paper, optionally with -nodepth, -unidirectional, "
                                             "-db or -nopos (e.g. tiny-nodepth).")] = "tiny",
    out: Annotated[Path | None, typer.Option(
        "--out", help="Run folder: resumable checkpoints and the training log (rgs also writes "
                      "ogrg-rgs.safetensors there). Default: <data dir>/runs/<task>-<preset>.")] = None,
    steps: Annotated[int | None, typer.Option(help="Optimizer steps (overrides --epochs).")] = None,
    epochs: Annotated[int | None, typer.Option(help=f"Epochs. Default: {describe('epochs')}.")] = None,
    batch_size: Annotated[int | None, typer.Option(
        help=f"Per process (per GPU under torchrun). Default: {describe('batch_size')}.")] = None,
    lr: Annotated[float | None, typer.Option(
        help=f"AdamW learning rate, decayed polynomially. Default: {describe('lr')}.")] = None,
    weight_decay: Annotated[float | None, typer.Option(
        help=f"AdamW weight decay. Default: {describe('weight_decay')}.")] = None,
    poly_power: Annotated[float | None, typer.Option(
        help=f"Power of the polynomial decay. Default: {describe('poly_power')}.")] = None,
    workers: Annotated[int | None, typer.Option(
        help=f"Data loader worker processes per process. Default: {describe('workers')}.")] = None,
    checkpoint_every: Annotated[int | None, typer.Option(
        help=f"Steps between resumable checkpoints. Default: {describe('checkpoint_every')}.")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the data order and the random ops of each step.")] = 0,
    image_size: Annotated[int | None, typer.Option(
        help="rga/rgs: input size (a multiple of 32). Default: the preset's (416 paper, 224 tiny).")] = None,
    threads: Annotated[int | None, typer.Option(help="CPU threads for torch (default: torch's).")] = None,
    resume: Annotated[bool, typer.Option("--resume", help="Continue from OUT/checkpoint.")] = False,
    export: Annotated[Path | None, typer.Option(
        help="rga/mgn: also write the final model as a checkpoint file.")] = None,
    init: Annotated[Path | None, typer.Option(
        "--init", help="rga: start from the tensors of this checkpoint that fit; mgn: from this checkpoint's MGN; "
                       "rgs: from this RGS checkpoint, or an RGA one to fine-tune.")] = None,
    freeze_text: Annotated[bool, typer.Option("--freeze-text", help="rga: keep the pretrained BERT fixed.")] = False,
    reference_loss: Annotated[float, typer.Option(
        help="rga: weight of an auxiliary loss grounding Rel instructions' reference object (0: off, as the "
             "paper).")] = 0.0,
    flip_augment: Annotated[bool, typer.Option(
        "--flip-augment", help="rga: draw each sample mirrored and/or upside down at random, the instruction's "
                               "sides swapped to match.")] = False,
    version: Annotated[str | None, typer.Option(
        help=f"rgs: the refer/<version> folder of OCID-VLG. Default: {RGS_VERSION}.")] = None,
    visual_weights: Annotated[Path | None, typer.Option(
        help="rga/rgs: the visual backbone's pretrained weights, a local timm Swin state dict (.pth, .bin) or "
             ".safetensors file of the preset's variant (paper: Swin-B).")] = None,
    text_weights: Annotated[Path | None, typer.Option(
        help="rga/rgs: the text encoder's, a local transformers BERT folder (config.json, weights, tokenizer; "
             "paper: bert-base-uncased). Default: the preset's (tiny: the packaged all-MiniLM-L6-v2).")] = None,
    depth_weights: Annotated[Path | None, typer.Option(
        help="A local torchvision ResNet-18 state dict: rga/rgs: for the depth branch; mgn: for the MGN's trunk "
             "(the stem averaged over the input channels). Needs ResNet-18 widths (paper presets).")] = None,
    data_dir: DataDir = None,
    mix_sim: Annotated[list[Path] | None, typer.Option(
        "--mix-sim", help="rga/mgn: simulated scenes (ogrg collect) mixed into --data (e.g. an `ogrg trials "
                          "export`), so fine-tuning does not forget them (repeatable).")] = None,
    mix_ratio: Annotated[float | None, typer.Option(
        "--mix-ratio", help=f"rga/mgn: the share of each epoch drawn from --mix-sim, in [0, 1). Default: "
                            f"{MIX_RATIO}.")] = None,
    mgn_window: Annotated[float | None, typer.Option(
        "--mgn-window", help="mgn: show the MGN a square window of this many metres around the mask instead of the "
                             "whole frame (0: the whole frame, the paper's). Default: --init's, else 0.")] = None,
) -> None:
    """Train OGRG-RGA, the MGN, or OGRG-RGS; runs under torchrun for several processes (DDP)."""
    request = TrainRequest(
        task=task, data=data, preset=preset, out=out, steps=steps, epochs=epochs, batch_size=batch_size, lr=lr,
        weight_decay=weight_decay, poly_power=poly_power, workers=workers, checkpoint_every=checkpoint_every,
        seed=seed, image_size=image_size, threads=threads, resume=resume, export=export, init=init,
        freeze_text=freeze_text, reference_loss=reference_loss, flip_augment=flip_augment, version=version,
        visual_weights=visual_weights, text_weights=text_weights, depth_weights=depth_weights, data_dir=data_dir,
        mix_sim=mix_sim or None, mix_ratio=mix_ratio, mgn_window=mgn_window)
    raise typer.Exit(run_training(request))


def _refuse_options_of_other_tasks(request: TrainRequest) -> None:
    only_for = [  # (flag, given, the tasks it is for)
        ("--export", request.export is not None, ("rga", "mgn")),
        ("--init", request.init is not None, ("rga", "mgn", "rgs")),
        ("--image-size", request.image_size is not None, ("rga", "rgs")),
        ("--freeze-text", request.freeze_text, ("rga",)),
        ("--reference-loss", request.reference_loss != 0.0, ("rga",)),
        ("--flip-augment", request.flip_augment, ("rga",)),
        ("--version", request.version is not None, ("rgs",)),
        ("--visual-weights", request.visual_weights is not None, ("rga", "rgs")),  # the MGN has no Swin, no BERT
        ("--text-weights", request.text_weights is not None, ("rga", "rgs")),
        ("--mix-sim", bool(request.mix_sim), ("rga", "mgn")),
        ("--mix-ratio", request.mix_ratio is not None, ("rga", "mgn")),
        ("--mgn-window", request.mgn_window is not None, ("mgn",)),
    ]
    for flag, given, tasks in only_for:
        if given and request.task not in tasks:
            raise OgrgError(f"{flag} is for --task {' or '.join(tasks)}, not {request.task}")
    for flag, value in (("--steps", request.steps), ("--epochs", request.epochs), ("--batch-size", request.batch_size),
                        ("--checkpoint-every", request.checkpoint_every), ("--lr", request.lr)):
        if value is not None and value <= 0:
            raise OgrgError(f"{flag} must be positive, got {short_float(value)}")
    if request.mgn_window is not None and request.mgn_window < 0:
        raise OgrgError(f"--mgn-window is a width in metres (0: the whole frame), got {short_float(request.mgn_window)}")
    if request.mix_ratio is not None and not request.mix_sim:
        raise OgrgError("--mix-ratio is the share of --mix-sim's scenes: give --mix-sim DIR too")
    if request.task == "rgs" and len(request.data) != 1:
        raise OgrgError("--task rgs trains on one OCID-VLG root: give --data once")


def _or(value: T | None, default: T) -> T:
    return default if value is None else value


def _echo(text: str) -> None:
    from ogrg_robot.train.engine import dist_info

    if dist_info().is_main:
        typer.echo(text)


def run_training(request: TrainRequest) -> int:
    """What `ogrg train` does; returns the exit code."""
    from ogrg_robot import paths
    from ogrg_robot.train.defaults import defaults_for
    from ogrg_robot.train.engine import TrainConfig, shutdown_distributed

    d = defaults_for(request.task, request.preset)
    _refuse_options_of_other_tasks(request)
    if request.threads:
        import torch

        torch.set_num_threads(request.threads)
    out = request.out or paths.data_dir(request.data_dir) / "runs" / f"{request.task}-{request.preset}"
    cfg = TrainConfig(
        out_dir=out, epochs=_or(request.epochs, d.epochs), steps=request.steps,
        batch_size=_or(request.batch_size, d.batch_size), lr=_or(request.lr, d.lr),
        weight_decay=_or(request.weight_decay, d.weight_decay), poly_power=_or(request.poly_power, d.poly_power),
        workers=_or(request.workers, d.workers), seed=request.seed, resume=request.resume,
        checkpoint_every=_or(request.checkpoint_every, d.checkpoint_every), log_interval=d.log_interval,
        max_grad_norm=d.max_grad_norm)
    try:
        if request.task == "rgs":
            _train_rgs(request, cfg)
        else:
            _train_rga_or_mgn(request, cfg)
    finally:
        shutdown_distributed()
    return 0


def _with_pretrained(request: TrainRequest) -> str | OGRGConfig:
    """The preset, as the config it names with the pretrained weights given (loaded, and their shapes checked,
    when the model is built); the name itself when none is given."""
    from ogrg_robot.model.config import preset_config, with_weights

    given = (request.visual_weights, request.text_weights, request.depth_weights)
    if all(path is None for path in given):
        return request.preset
    visual, text, depth = (None if path is None else str(path) for path in given)
    config = preset_config(request.preset, "rgs" if request.task == "rgs" else "rga", image_size=request.image_size)
    if request.task == "mgn":
        return with_weights(config, mgn=depth)
    return with_weights(config, visual=visual, text=text, depth=depth)


def _note_random_backbones(request: TrainRequest) -> None:
    if request.preset.startswith("paper") and request.init is None and not (
            request.visual_weights and request.text_weights):
        _echo("note: the paper preset starts from random Swin-B / bert-base weights unless --visual-weights "
              "and --text-weights give local pretrained ones (nothing is downloaded)")


def _train_rga_or_mgn(request: TrainRequest, cfg: TrainConfig) -> None:
    from ogrg_robot.train.mix import Mix
    from ogrg_robot.train.rga import train_grounding, train_mgn

    preset = _with_pretrained(request)
    mix = None if not request.mix_sim else Mix(list(request.mix_sim), _or(request.mix_ratio, MIX_RATIO))
    if request.task == "rga":
        _note_random_backbones(request)
        # train_grounding and train_mgn resolve their preset with resolve_config, which takes a config as well as
        # a name; their annotation says only str.
        result = train_grounding(request.data, preset, cfg, export=request.export,  # type: ignore[arg-type]
                                 image_size=request.image_size, freeze_text=request.freeze_text, init=request.init,
                                 reference_weight=request.reference_loss, flip_augment=request.flip_augment,
                                 mix=mix)
    else:
        result = train_mgn(request.data, preset, cfg,  # type: ignore[arg-type]
                           export=request.export, init=request.init, mix=mix, crop_m=request.mgn_window)
    _echo(f"trained {result.step} steps in {result.seconds:.0f} s; final loss {result.final_loss}")
    if request.export:
        _echo(f"exported {request.export}")


def _train_rgs(request: TrainRequest, cfg: TrainConfig) -> None:
    from ogrg_robot.train.rgs import train_rgs

    _note_random_backbones(request)
    outcome = train_rgs(request.data[0], cfg, preset=_with_pretrained(request),
                        version=request.version or RGS_VERSION, image_size=request.image_size, init=request.init)
    r = outcome.result
    loss = f"; last loss {r.final_loss:.4f}" if r.final_loss is not None else ""
    _echo(f"trained to step {r.step} ({r.epochs_done:.2f} epochs) on {r.world_size} process(es) in {r.seconds:.0f} s"
          f"{loss}")
    if outcome.checkpoint is not None:
        _echo(f"checkpoint: {outcome.checkpoint}  (resume state: {cfg.out_dir / 'checkpoint'})")
