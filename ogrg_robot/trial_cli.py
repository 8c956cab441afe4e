"""`ogrg trial`: open the rig, build the services, run one trial, label it, print the verdict."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import typer

from ogrg_robot import paths
from ogrg_robot.errors import OgrgError
from ogrg_robot.rig import Rig, RigConfig, load_config, open_rig


def warn(message: str) -> None:
    typer.secho(f"warning: {message}", err=True, fg="yellow")


def open_trial_rig(rig_spec: str, scene: str, seed: int) -> Rig:
    config = load_config(rig_spec)
    if not config.is_real:
        return open_rig(config, warn=warn, seed=seed, scene=_sim_scene(scene, seed))
    return open_rig(config, warn=warn)


def _sim_scene(scene: str, seed: int):
    from ogrg_robot.sim import scenes

    if scene == "demo":
        return scenes.demo_scene()
    if scene == "random":
        return scenes.random_scene(np.random.default_rng(seed), n_objects=5, duplicates=True)
    raise OgrgError(f"unknown scene '{scene}'; choose demo or random")


def build_services(rig: Rig, *, task: str, grounder: str, grasp: str, checkpoint: Path | None,
                   mgn_checkpoint: Path | None, data_root: Path | None, view: bool, operator: str,
                   assume_yes: bool):
    from ogrg_robot import services as svc
    from ogrg_robot.loop import Services
    from ogrg_robot.motion.kinematics import ArmKinematics

    choice = svc.resolve_choice(grounder, grasp, task, simulated=not rig.is_real)
    ground = svc.make_grounder(choice.grounder, rig, checkpoint, choice.task)
    predictor = svc.make_predictor(choice.grasp, mgn_checkpoint, table_z=rig.config.workspace.table_z)
    kinematics = ArmKinematics()
    ledger = recorder_factory = None
    if data_root is not None:
        from ogrg_robot.assets import panda_urdf_path
        from ogrg_robot.record import TrialRecorder
        from trials.ledger import Ledger

        ledger = Ledger(paths.ledger_path(data_root))
        recordings = paths.recordings_dir(data_root)

        def recorder_factory(trial_id: str, metadata: dict):
            return TrialRecorder(recordings / f"{trial_id}.rrd", trial_id, metadata,
                                 urdf_path=panda_urdf_path(), fk=kinematics.fk, spawn_viewer=view)

    shipped = svc.SHIPPED_RGS if choice.task == "rgs" else svc.SHIPPED_GROUNDER
    ckpt_hash = svc.file_hash(checkpoint or (shipped if choice.grounder == "model" else None))
    return Services(grounder=ground, predictor=predictor, kinematics=kinematics, ledger=ledger,
                    recorder_factory=recorder_factory, confirm=None if assume_yes else _confirm,
                    operator=operator, checkpoint_hash=ckpt_hash)


def _confirm(question: str) -> bool:
    if not sys.stdin.isatty():
        raise OgrgError("a real trial needs a confirmation before the first motion and there is no terminal: "
                        "pass --yes if someone is watching the robot with the stop button in hand")
    return typer.confirm(question, default=False)


def _label_real_trial(ledger, trial_id: str, grounded: bool | None, grasped: bool | None) -> None:
    if (grounded is None or grasped is None) and sys.stdin.isatty():
        if grounded is None:
            grounded = typer.confirm("Was the right object targeted?")
        if grasped is None:
            grasped = typer.confirm("Was it grasped?")
    if grounded is None and grasped is None:
        typer.echo(f"label it later: ogrg trials label {trial_id} --grounded yes|no --grasped yes|no")
        return
    ledger.label(trial_id, grounded=grounded, grasped=grasped)


def describe_rig(config: RigConfig) -> str:
    return "simulated Panda with a soft gripper" if not config.is_real else f"real rig from {config.source}"


def run_trial_command(*, instruction: str, rig_spec: str, scene: str, seed: int, task: str, grounder: str,
                      grasp: str, checkpoint: Path | None, mgn_checkpoint: Path | None, dry_run: bool,
                      assume_yes: bool, view: bool, operator: str, grounded: bool | None, grasped: bool | None,
                      data_dir: Path | None) -> int:
    from ogrg_robot.loop import method_name, run_trial

    if not instruction.strip():
        raise OgrgError('the instruction is empty: say which object to pick, e.g. --instruction "pass the red cup"')
    if task not in ("rga", "rgs"):
        raise OgrgError(f"unknown task '{task}'; choose rga or rgs")
    root = paths.data_dir(data_dir)
    rig = open_trial_rig(rig_spec, scene, seed)
    try:
        services = build_services(rig, task=task, grounder=grounder, grasp=grasp, checkpoint=checkpoint,
                                  mgn_checkpoint=mgn_checkpoint, data_root=root, view=view, operator=operator,
                                  assume_yes=assume_yes)
        typer.echo(f"rig: {rig.name} ({describe_rig(rig.config)}); method: {method_name(services)}")
        if rig.is_real:
            typer.echo(f"speed scale {rig.config.speed_scale:.2f}; workspace {rig.config.workspace.lo} .. "
                       f"{rig.config.workspace.hi} m" + ("; DRY RUN: no motion" if dry_run else ""))
        outcome = run_trial(rig, services, instruction, dry_run=dry_run, scene_id=f"{scene}:{seed}")
        if rig.truth is not None and outcome.target is not None:
            names = {o.instance_id: o.name for o in rig.truth.objects()}
            typer.echo(f"grounded: {names.get(outcome.target, outcome.target)} (instance {outcome.target})")
    finally:
        rig.close()
    typer.echo(outcome.summary)
    if outcome.recording_path:
        typer.echo(f"recording: {outcome.recording_path}  (replay: ogrg replay {outcome.trial_id})")
    if rig.is_real and services.ledger is not None and outcome.status == "done" and not dry_run:
        _label_real_trial(services.ledger, outcome.trial_id, grounded, grasped)
    return 0 if outcome.status == "done" else 1
