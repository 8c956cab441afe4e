"""The `ogrg` command line. Thin: parse, build objects, call the library.

Heavy imports (torch, pybullet, rerun, drivers) happen inside the commands so that
`ogrg --help` stays instant.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import List, Optional

import typer

from ogrg_robot.errors import OgrgError

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Language-guided grasping with OGRG on a Franka arm with a soft gripper, or its simulation.")
model_app = typer.Typer(no_args_is_help=True, help="Inspect OGRG model presets; export a training run.")
rig_app = typer.Typer(no_args_is_help=True, help="Check a rig's devices.")
app.add_typer(model_app, name="model")
app.add_typer(rig_app, name="rig")

DataDir = typer.Option(None, "--data-dir", help="Where ledger, recordings and calibrations go (default: $OGRG_DATA_DIR, else ~/.local/share/ogrg).")


def _yes_no(value: Optional[str], name: str) -> Optional[bool]:
    if value is None:
        return None
    if value.lower() in ("yes", "y", "true", "1"):
        return True
    if value.lower() in ("no", "n", "false", "0"):
        return False
    raise OgrgError(f"--{name} takes yes or no, got '{value}'")


@app.command()
def trial(
    instruction: str = typer.Option(..., "--instruction", "-i", help='What to pick, e.g. "pass the mustard bottle below the sponge".'),
    rig: str = typer.Option("sim", "--rig", help="'sim' for the built-in simulated Panda, or a rig TOML file."),
    scene: str = typer.Option("demo", help="Simulated rig only: 'demo' (mustard bottles and a sponge) or 'random'."),
    seed: int = typer.Option(0, help="Simulated rig only: scene seed."),
    task: str = typer.Option("rga", help="rga (mask, then the MGN) or rgs (grasp from the Q/Theta/P maps)."),
    grounder: str = typer.Option("auto", help="auto (the shipped model), model, or oracle (simulated rig only: its ground truth)."),
    grasp: str = typer.Option("auto", help="auto, mgn, geometric or rgs."),
    checkpoint: Optional[Path] = typer.Option(None, help="Grounding checkpoint (.safetensors); default: the shipped one."),
    mgn_checkpoint: Optional[Path] = typer.Option(None, help="MGN checkpoint; default: the shipped one."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Perceive, ground, plan and record; do not move."),
    yes: bool = typer.Option(False, "--yes", "-y", help="Real rigs: skip the confirmation before the first motion."),
    view: bool = typer.Option(False, "--view", help="Also stream to a live rerun viewer."),
    operator: str = typer.Option("", help="Who runs the trial (for the ledger)."),
    grounded: Optional[str] = typer.Option(None, help="Real rigs: label 'was the right object targeted?' (yes/no)."),
    grasped: Optional[str] = typer.Option(None, help="Real rigs: label 'was it grasped?' (yes/no)."),
    data_dir: Optional[Path] = DataDir,
) -> None:
    """Run one perceive -> ground -> grasp -> verify trial and record it."""
    from ogrg_robot.trial_cli import run_trial_command

    code = run_trial_command(
        instruction=instruction, rig_spec=rig, scene=scene, seed=seed, task=task, grounder=grounder, grasp=grasp,
        checkpoint=checkpoint, mgn_checkpoint=mgn_checkpoint, dry_run=dry_run, assume_yes=yes, view=view,
        operator=operator, grounded=_yes_no(grounded, "grounded"), grasped=_yes_no(grasped, "grasped"),
        data_dir=data_dir,
    )
    raise typer.Exit(code)


@app.command()
def collect(
    out: Path = typer.Option(..., "--out", help="Folder for scene_NNNNNN.npz files (resumable: existing ones are kept)."),
    scenes: int = typer.Option(1000, help="Number of scenes in the whole data set (all shards)."),
    seed: int = typer.Option(0, help="Data set seed; a scene is a pure function of (seed, index)."),
    grasps_per_scene: int = typer.Option(4, help="Executed grasp attempts per scene (single-pixel labels)."),
    backgrounds: str = typer.Option("train", help="train or heldout background textures."),
    workers: int = typer.Option(1, help="Worker processes."),
    shard: str = typer.Option("0/1", help="i/n: collect only scenes with index % n == i."),
    instructions_per_kind: int = typer.Option(1, help="Instructions generated per kind (abs, rel, attr_cls, attr_base) per scene."),
    protocol_share: float = typer.Option(0.0, help="Share of scenes laid out as the grasp protocol: three identical instances among distractors."),
    repeated_target_share: float = typer.Option(0.8, help="Share of spatial instructions that name one of a repeated object's instances (0: as collections before it existed)."),
) -> None:
    """Collect simulated visual-language-grasp triplets for RGA training and evaluation."""
    from ogrg_robot.sim.collect import CollectConfig, parse_shard
    from ogrg_robot.sim.collect import collect as run_collect

    if backgrounds not in ("train", "heldout"):
        raise OgrgError(f"--backgrounds takes train or heldout, got '{backgrounds}'")
    for name, share in (("protocol-share", protocol_share), ("repeated-target-share", repeated_target_share)):
        if not 0.0 <= share <= 1.0:
            raise OgrgError(f"--{name} is a fraction from 0 to 1, got {share}")
    cfg = CollectConfig(out_dir=out, scenes=scenes, seed=seed, grasps_per_scene=grasps_per_scene,
                        backgrounds=backgrounds, workers=workers, shard=parse_shard(shard),
                        instructions_per_kind=instructions_per_kind, protocol_share=protocol_share,
                        repeated_target_share=repeated_target_share)
    written = run_collect(cfg)
    typer.echo(f"wrote {written} scenes to {out}")


@app.command()
def train(
    task: str = typer.Option(..., help="rga (OGRG grounding), mgn (grasp affordances) or rgs (OCID-VLG)."),
    data: List[Path] = typer.Option(..., "--data", help="rga/mgn: collected scenes (ogrg collect; repeat for several folders); rgs: OCID-VLG root."),
    preset: str = typer.Option("tiny", help="Model preset, e.g. tiny, tiny-nodepth, paper, paper-db."),
    out: Path = typer.Option(..., "--out", help="Run folder: resumable checkpoints and the training log."),
    steps: Optional[int] = typer.Option(None, help="Optimizer steps (overrides --epochs)."),
    epochs: Optional[int] = typer.Option(None, help="Epochs. Default: the paper's (50 rga/mgn, 26 rgs)."),
    batch_size: Optional[int] = typer.Option(None, help="Per process. Default: the paper's (12 rga, 32 mgn, 4 rgs)."),
    lr: Optional[float] = typer.Option(None, help="AdamW learning rate. Default 5e-5 (paper), 2e-4 (tiny)."),
    image_size: Optional[int] = typer.Option(None, help="Input size override (multiple of 32)."),
    threads: Optional[int] = typer.Option(None, help="CPU threads for torch."),
    resume: bool = typer.Option(False, "--resume", help="Continue from OUT/checkpoint."),
    export: Optional[Path] = typer.Option(None, help="Also write the final model as a checkpoint file."),
    freeze_text: bool = typer.Option(False, "--freeze-text", help="rga: keep the pretrained BERT fixed."),
    init: Optional[Path] = typer.Option(None, "--init", help="rga: start from the tensors of this checkpoint that fit."),
    reference_loss: float = typer.Option(0.0, help="rga: weight of an auxiliary loss grounding Rel instructions' reference object (0: off, as the paper)."),
    flip_augment: bool = typer.Option(False, "--flip-augment", help="rga: draw each sample mirrored and/or upside down at random, the instruction's sides swapped to match."),
) -> None:
    """Train OGRG-RGA, the MGN, or OGRG-RGS; runs under torchrun for several processes (DDP)."""
    if task == "rgs":
        from ogrg_robot.train.rgs_cli import rgs_train_command

        if len(data) != 1:
            raise OgrgError("--task rgs trains on one OCID-VLG root: give --data once")
        raise typer.Exit(rgs_train_command(data[0], preset, "multiple", out, epochs, steps,
                                           batch_size, lr, None, None, image_size, 2, 0, resume, 500, 20,
                                           None, None, None, None, None))
    if task not in ("rga", "mgn"):
        raise OgrgError(f"unknown task '{task}'; choose rga, mgn or rgs")
    import torch

    from ogrg_robot.train.engine import TrainConfig
    from ogrg_robot.train.rga import train_grounding, train_mgn

    if threads:
        torch.set_num_threads(threads)
    paper = preset.startswith("paper")
    cfg = TrainConfig(out_dir=out, epochs=epochs or 50, steps=steps,
                      batch_size=batch_size or (12 if task == "rga" else 32),
                      lr=lr or (5e-5 if paper else (2e-4 if task == "rga" else 1e-3)),
                      resume=resume, checkpoint_every=200, max_grad_norm=1.0)
    if task == "rga":
        result = train_grounding(data, preset, cfg, export=export, image_size=image_size, freeze_text=freeze_text,
                                 init=init, reference_weight=reference_loss, flip_augment=flip_augment)
    else:
        result = train_mgn(data, preset, cfg, export=export)
    typer.echo(f"trained {result.step} steps in {result.seconds:.0f} s; final loss {result.final_loss}")
    if export:
        typer.echo(f"exported {export}")


@app.command("eval")
def evaluate(
    protocol: str = typer.Option("paper", help="paper (the paper's grasp table), mixed, or grounding."),
    cases: int = typer.Option(1600, help="Grasp cases (split evenly over the protocol's settings)."),
    seed: int = typer.Option(1000, help="Evaluation seed (scenes differ from the training seeds)."),
    scenes_dir: Optional[Path] = typer.Option(None, "--scenes", "--data",
                                              help="grounding: collected test scenes; --task rgs: the OCID-VLG root."),
    task: str = typer.Option("rga", help="rga or rgs."),
    grounder: str = typer.Option("auto", help="auto, model or oracle."),
    grasp: str = typer.Option("auto", help="auto, mgn, geometric or rgs."),
    checkpoint: Optional[Path] = typer.Option(None, help="Grounding checkpoint; default: the shipped one."),
    mgn_checkpoint: Optional[Path] = typer.Option(None, help="MGN checkpoint; default: the shipped one."),
    all_regions: bool = typer.Option(False, "--all-regions",
                                     help="Keep every region of the model's mask (default: the likeliest one)."),
    views: Optional[str] = typer.Option(None, help="Average the model's masks over flipped views of the image and "
                                                   "instruction: flips (mirrored and upside down), mirror or none "
                                                   "(default: flips for RGA models, none for RGS)."),
    mask_threshold: Optional[float] = typer.Option(None, help="Mask probability threshold; default: the checkpoint's (0.4 for the shipped one)."),
    region_rule: Optional[str] = typer.Option(None, help="Which mask region is kept: mean (the surest on average, "
                                                         "default) or mass (the most probability, shipped before)."),
    relations: Optional[str] = typer.Option(None, help="Rel instructions: geometric (the network grounds the reference "
                                                       "and the target's noun, the relation is applied to their "
                                                       "positions; default for RGA) or network (the paper's)."),
    mgn_pick: str = typer.Option("checked", help="MGN grasp: checked (the best free grasp on the mask's interior) "
                                                 "or argmax (the paper's rule: the best anywhere on the mask)."),
    workers: Optional[int] = typer.Option(None, help="Grasp protocols: processes, one simulated rig each "
                                                     "(default: 2, or 1 on a one-core machine; same results)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Also write the results as JSON."),
) -> None:
    """Evaluate on the simulated rig (grasp success per setting, grounding oIoU per kind), or RGS on OCID-VLG."""
    from ogrg_robot import evaluate as ev
    from ogrg_robot import services as svc

    if task == "rgs":
        if scenes_dir is None or checkpoint is None:
            raise OgrgError("--task rgs needs --scenes OCID_VLG_ROOT and --checkpoint RGS.safetensors")
        from ogrg_robot.train.rgs_cli import rgs_eval_command

        raise typer.Exit(rgs_eval_command(checkpoint, scenes_dir, "test", "multiple", 8, 2, None, None, json_out))

    if protocol == "grounding":
        if scenes_dir is None:
            raise OgrgError("--protocol grounding needs --scenes DIR (collect one with `ogrg collect`)")
        model = svc.make_grounder("model", None, checkpoint, task, one_region=not all_regions,
                                 views=views, mask_threshold=mask_threshold, region_rule=region_rule,
                                 relations=relations)
        scores = ev.eval_grounding(model, scenes_dir)
        typer.echo(ev.grounding_table({model.name: scores.oiou}))
        typer.echo("named object picked: " + ", ".join(f"{k} {v:.1f}%" for k, v in scores.named.items()))
        if json_out:
            json_out.write_text(scores.to_json())
        return

    import functools

    # A partial of a module-level function, so that worker processes can build their own services.
    make_services = functools.partial(svc.eval_services, choice=svc.resolve_choice(grounder, grasp, task),
                                      checkpoint=checkpoint, mgn_checkpoint=mgn_checkpoint,
                                      one_region=not all_regions, views=views, mask_threshold=mask_threshold,
                                      mgn_pick=mgn_pick, region_rule=region_rule, relations=relations)
    if workers is None:
        workers = min(2, os.cpu_count() or 1)  # 2 halves the time on two cores; each rig is ~1 GB
    report = ev.eval_grasp(make_services, protocol=protocol, cases=cases, seed=seed, workers=workers)
    typer.echo(f"method: {report.method}")
    typer.echo(report.table())
    if json_out:
        json_out.write_text(report.to_json())


@app.command()
def replay(
    refs: list[str] = typer.Argument(..., help="Trial ids (or unique prefixes) or .rrd files."),
    headless: bool = typer.Option(False, "--headless", help="Print a summary instead of opening the viewer."),
    checkpoint: Optional[Path] = typer.Option(None, help="Re-run grounding with this checkpoint on the recorded frames."),
    mgn_checkpoint: Optional[Path] = typer.Option(None, help="With --checkpoint: the MGN to re-run (default: shipped)."),
    grasp: str = typer.Option("mgn", help="With --checkpoint: mgn, geometric or rgs."),
    repair: bool = typer.Option(False, help="Complete a recording whose writer was killed."),
    json_out: bool = typer.Option(False, "--json", help="Machine-readable output."),
    data_dir: Optional[Path] = DataDir,
) -> None:
    """Open a trial's recording, summarise it, or compare another model on its recorded frames."""
    from ogrg_robot import paths
    from ogrg_robot import services as svc
    from ogrg_robot.replay import run_replay_command

    grounder_obj = predictor = None
    if checkpoint is not None:
        task = "rgs" if grasp == "rgs" else "rga"
        grounder_obj = svc.make_grounder("model", None, checkpoint, task)
        predictor = svc.make_predictor(grasp, mgn_checkpoint)
    raise typer.Exit(run_replay_command(refs, headless=headless, data_dir=paths.data_dir(data_dir),
                                        grounder=grounder_obj, predictor=predictor, repair=repair,
                                        as_json=json_out, echo=typer.echo))


@model_app.command("info")
def model_info(preset: str = typer.Option("tiny", help="Preset name, e.g. tiny, paper, tiny-nodepth."),
               task: str = typer.Option("rga", help="rga or rgs (the RGS head has four outputs).")) -> None:
    """Parameter count per part and multiply-accumulates at the preset's resolution."""
    from ogrg_robot.model.info import model_info as info

    typer.echo(info(preset, task))


@model_app.command("export")
def model_export(run: Path = typer.Argument(..., help="The --out folder of an `ogrg train --task rga|mgn` run."),
                 out: Path = typer.Argument(..., help="The checkpoint file to write (.safetensors)."),
                 mask_threshold: Optional[float] = typer.Option(
                     None, help="Grounding: the mask threshold to store (default: the run's, 0.5).")) -> None:
    """The run's latest checkpoint as a file `ogrg trial` and `ogrg eval` load, while it still trains."""
    from ogrg_robot.train.rga import export_run

    part, step = export_run(run, out, mask_threshold)
    typer.echo(f"wrote {out} ({'MGN' if part == 'mgn' else 'OGRG grounding model'} at step {step})")


@rig_app.command("check")
def rig_check(rig_file: Path = typer.Argument(..., help="A rig TOML file.")) -> None:
    """Connect to each device of a rig, read one state from each, report fixes for failures."""
    from ogrg_robot.rig import load_config
    from ogrg_robot.rig_check import check_rig, format_report

    config = load_config(rig_file)
    results = check_rig(config)
    typer.echo(format_report(results, config))
    raise typer.Exit(0 if all(r.ok for r in results) else 1)


def _add_subapps() -> None:
    from calibration.cli import app as calibrate_app
    from trials.cli import app as trials_app

    app.add_typer(trials_app, name="trials", help="The trial ledger: list, label, report.")
    app.add_typer(calibrate_app, name="calibrate", help="Hand-eye calibration of the fixed camera.")
    from ogrg_robot.train.rgs_cli import rgs_app

    app.add_typer(rgs_app, name="rgs", help="RGS on OCID-VLG: train, eval, and a simulated fixture in its layout.")


def main() -> None:
    _add_subapps()
    try:
        code = app(standalone_mode=False)
    except OgrgError as exc:
        typer.secho(f"error: {exc}", err=True, fg="red")
        sys.exit(2)
    except KeyboardInterrupt:
        typer.secho("aborted: the arm was stopped and the trial marked aborted", err=True, fg="yellow")
        sys.exit(130)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except Exception as exc:  # click usage errors and the like
        import click

        if isinstance(exc, click.exceptions.ClickException):
            exc.show()
            sys.exit(exc.exit_code)
        if isinstance(exc, click.exceptions.Abort):
            sys.exit(130)
        raise
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()
