"""`ogrg trial`: open the rig, build the services, run one trial, label it, print the verdict.

The command layer's side of a trial: it reads the rig's calibration and opens the ledger (``calibration``
and ``trials`` are used here, never by the core) and hands both down.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Callable

import typer

from ogrg_robot.cli.options import (
    INFERENCE,
    AllRegions,
    Backend,
    Checkpoint,
    DataDir,
    GraspName,
    GrounderName,
    Inference,
    InputView,
    MaskThreshold,
    MgnCheckpoint,
    MgnPick,
    RegionRule,
    Relations,
    Task,
    Views,
    inference_config,
    warn,
    yes_no,
)
from ogrg_robot.cli.serve import SERVE_PORT, Serve, ServePort, serving
from ogrg_robot.errors import DriverError, OgrgError
from ogrg_robot.model.inference_config import InferenceConfig

if TYPE_CHECKING:
    from collections.abc import Sequence

    from ogrg_robot.hardware import RGBDFrame
    from ogrg_robot.loop import Services
    from ogrg_robot.perception import SceneObject
    from ogrg_robot.rig import Rig, RigConfig
    from ogrg_robot.services import Choice
    from ogrg_robot.sim.spec import SceneSpec
    from trials.ledger import Ledger


@dataclass(frozen=True)
class TrialRequest:
    """Everything `ogrg trial` was asked to do."""

    instruction: str
    rig: str  # "sim" or a rig TOML file
    scene: str  # simulated rig: "demo" or "random"
    seed: int  # simulated rig: the scene's seed
    task: str
    grounder: str
    grasp: str
    checkpoint: Path | None
    mgn_checkpoint: Path | None
    inference: InferenceConfig
    dry_run: bool
    assume_yes: bool
    view: bool
    operator: str
    grounded: bool | None  # real rigs: the labels given on the command line
    grasped: bool | None
    data_dir: Path | None
    sim: bool = False  # a real rig's file run in simulation (its calibrated camera pose)
    no_input: bool = False  # never ask (which object, where several match): refuse instead
    quiet: bool = False  # no live output of the phases
    serve_url: str | None = None  # --serve: the live view's gRPC server the recording also streams to


def trial(
    instruction: Annotated[str, typer.Option(
        "--instruction", "-i", help='What to pick, e.g. "pass the mustard bottle below the sponge".')],
    rig: Annotated[str, typer.Option(
        "--rig", help="'sim' for the built-in simulated Panda, or a rig TOML file.")] = "sim",
    scene: Annotated[str, typer.Option(
        help="Simulated rig only: 'demo' (mustard bottles and a sponge) or 'random'.")] = "demo",
    seed: Annotated[int, typer.Option(help="Simulated rig only: scene seed.")] = 0,
    task: Task = "rga",
    grounder: GrounderName = "auto",
    grasp: GraspName = "auto",
    checkpoint: Checkpoint = None,
    mgn_checkpoint: MgnCheckpoint = None,
    inference: Inference = INFERENCE,
    views: Views = None,
    relations: Relations = None,
    all_regions: AllRegions = None,
    region_rule: RegionRule = None,
    mask_threshold: MaskThreshold = None,
    mgn_pick: MgnPick = None,
    input_view: InputView = None,
    backend: Backend = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Perceive, ground, plan and record; do not move.")] = False,
    yes: Annotated[bool, typer.Option(
        "--yes", "-y", help="Real rigs: skip the confirmation before the first motion (a gripper that reads "
                            "closed is still not opened, and the hand-over still waits for Enter unless the "
                            "rig file sets place_q).")] = False,
    no_input: Annotated[bool, typer.Option(
        "--no-input", help="Never ask which object where several match the instruction: refuse instead.")] = False,
    view: Annotated[bool, typer.Option("--view", help="Also stream to a live rerun viewer.")] = False,
    operator: Annotated[str, typer.Option(help="Who runs the trial (for the ledger).")] = "",
    grounded: Annotated[str | None, typer.Option(
        help="Real rigs: label 'was the right object targeted?' (yes/no).")] = None,
    grasped: Annotated[str | None, typer.Option(help="Real rigs: label 'was it grasped?' (yes/no).")] = None,
    data_dir: DataDir = None,
    sim: Annotated[bool, typer.Option(
        "--sim", help="Run a real rig's file in simulation: the simulated rig with the camera where its "
                      "calibration puts it (try a camera placement before the robot).")] = False,
    quiet: Annotated[bool, typer.Option(
        "--quiet", "-q", help="Print no line per phase as the trial runs (for scripts); the verdict still.")] = False,
    serve: Serve = False,
    serve_port: ServePort = SERVE_PORT,
) -> None:
    """Run one perceive -> ground -> grasp -> verify trial and record it (the inference options as `ogrg eval`'s).

    Exit codes: 0 done, 1 ran but not done (failed or aborted), 2 could not run (bad input, an unusable ledger),
    130 Ctrl-C, 143 SIGTERM, 129 SIGHUP (each stops the arm and marks the trial aborted)."""
    request = TrialRequest(
        instruction=instruction, rig=rig, scene=scene, seed=seed, task=task, grounder=grounder, grasp=grasp,
        checkpoint=checkpoint, mgn_checkpoint=mgn_checkpoint,
        inference=inference_config(inference=inference, views=views, relations=relations, all_regions=all_regions,
                                   region_rule=region_rule, mask_threshold=mask_threshold, mgn_pick=mgn_pick,
                                   input_view=input_view, backend=backend),
        dry_run=dry_run, assume_yes=yes, view=view, operator=operator, grounded=yes_no(grounded, "grounded"),
        grasped=yes_no(grasped, "grasped"), data_dir=data_dir, sim=sim, no_input=no_input, quiet=quiet)
    with serving(serve, serve_port) as live:
        try:
            code = run_trial_command(replace(request, serve_url=live))
        except DriverError as exc:  # an abort after a reflex: offer franky's recovery (as sessions do); then the error
            from ogrg_robot.cli.arm import offer_recovery
            from ogrg_robot.rig import load_config

            offer_recovery(load_config(request.rig), exc)
            raise
        except KeyboardInterrupt as exc:
            raise interrupted_exit(exc) from exc
    raise typer.Exit(code)


def interrupted_exit(exc: KeyboardInterrupt) -> typer.Exit:
    """What an interrupted trial prints and exits with (Typer would turn the interrupt into a silent 130)."""
    from ogrg_robot.signals import exit_code, interruption_reason

    typer.secho(f"aborted ({interruption_reason(exc)}): the arm was stopped and the trial marked aborted",
                err=True, fg="yellow")
    return typer.Exit(exit_code(exc))


def sim_scene(scene: str, seed: int) -> SceneSpec:
    from ogrg_robot.sim import scenes

    if scene == "demo":
        return scenes.demo_scene()
    if scene == "random":
        import numpy as np

        return scenes.random_scene(np.random.default_rng(seed), n_objects=5, duplicates=True)
    raise OgrgError(f"unknown scene '{scene}'; choose demo or random")


def open_trial_rig(config: RigConfig, scene: str, seed: int) -> Rig:
    """The rig of ``config`` with its calibrated camera pose; a simulated one with ``scene`` (seeded by ``seed``)."""
    from calibration.file import calibrated_pose
    from ogrg_robot.rig import open_rig

    calibration = calibrated_pose(config, warn=warn)
    if config.is_real:
        return open_rig(config, calibration=calibration, warn=warn)
    return open_rig(config, calibration=calibration, warn=warn, seed=seed, scene=sim_scene(scene, seed))


def trial_services(rig: Rig, choice: Choice, request: TrialRequest, ledger: Ledger, data_root: Path) -> Services:
    """The loop's services for one recorded trial: ``build_services`` with the ledger and a recorder."""
    from ogrg_robot import paths
    from ogrg_robot import services as svc
    from ogrg_robot.assets import panda_urdf_path
    from ogrg_robot.motion.kinematics import ArmKinematics
    from ogrg_robot.record import TrialRecorder

    kinematics = ArmKinematics.for_rig(rig.config.tool, rig.is_real)  # a real rig plans with its own [tool]
    recordings = paths.recordings_dir(data_root)

    def recorder_factory(trial_id: str, metadata: dict) -> TrialRecorder:
        return TrialRecorder(recordings / f"{trial_id}.rrd", trial_id, metadata, urdf_path=panda_urdf_path(),
                             fk=kinematics.fk, spawn_viewer=request.view, serve_url=request.serve_url)

    services = svc.build_services(rig, choice, checkpoint=request.checkpoint, mgn_checkpoint=request.mgn_checkpoint,
                                  inference=request.inference, kinematics=kinematics, ledger=ledger,
                                  recorder_factory=recorder_factory,
                                  confirm=None if request.assume_yes else confirm_motion, operator=request.operator)
    # --yes never opens a closed gripper nor skips the hand-over's wait: that needs someone at the terminal.
    services.await_handover = handover_wait()
    if not request.quiet:
        from ogrg_robot.live import phase_printer

        names = {o.instance_id: o.name for o in rig.truth.objects()} if rig.truth is not None else {}
        services.on_phase = phase_printer(names)
    return services


def handover_wait() -> Callable[[str], None] | None:
    """How a real trial waits at the hand-over: for Enter on a terminal; without one it cannot (None)."""
    return wait_for_enter if sys.stdin.isatty() else None


def confirm_motion(question: str) -> bool:
    if not sys.stdin.isatty():
        raise OgrgError("a real trial needs a confirmation before the first motion and there is no terminal: "
                        "pass --yes if someone is watching the robot with the stop button in hand")
    return typer.confirm(question, default=False)


def wait_for_enter(message: str) -> None:
    typer.prompt(message, default="", show_default=False, prompt_suffix=" ")


def label_real_trial(ledger: Ledger, trial_id: str, grounded: bool | None, grasped: bool | None) -> None:
    if (grounded is None or grasped is None) and sys.stdin.isatty():
        if grounded is None:
            grounded = typer.confirm("Was the right object targeted?")
        if grasped is None:
            grasped = typer.confirm("Was it grasped?")
    if grounded is None and grasped is None:
        typer.echo(f"label it later: ogrg trials label {trial_id} --grounded yes|no --grasped yes|no")
        return
    ledger.label(trial_id, grounded=grounded, grasped=grasped)


def ignored_words(instruction: str) -> tuple[str, ...]:
    """The words the parser read and dropped ("directly", "please"); none for a text it cannot read (a model
    given free text grounds it on its own)."""
    from ogrg_robot import language

    try:
        return language.parse(instruction).ignored
    except OgrgError:
        return ()


def numbered_picture(frame: RGBDFrame, candidates: Sequence[SceneObject], path: Path) -> Path:
    """``frame`` saved as a PNG at ``path`` with each candidate's number (1, 2, ...) drawn on it: at the centre of its
    pixels where the frame has a segmentation (simulation), else where its centre projects."""
    import numpy as np

    from ogrg_robot.pictures import draw_number, save_picture

    image = np.ascontiguousarray(frame.rgb[:, :, ::-1])  # OpenCV draws and writes BGR
    T_camera_base = np.linalg.inv(frame.T_base_camera)
    k = frame.intrinsics
    for number, o in enumerate(candidates, 1):
        rows, cols = (np.nonzero(frame.segmentation == o.instance_id) if frame.segmentation is not None
                      else (np.zeros(0), np.zeros(0)))
        if len(rows):
            v, u = int(round(float(rows.mean()))), int(round(float(cols.mean())))
        else:
            p = T_camera_base @ np.array([*o.position, 1.0])
            u, v = int(round(k.fx * p[0] / p[2] + k.cx)), int(round(k.fy * p[1] / p[2] + k.cy))
        draw_number(image, u, v, number)
    return save_picture(image, path)


def clarified(instruction: str, rig: Rig, ask: bool, picture_dir: Path | None = None) -> str:
    """Where ``instruction`` names several objects of a simulated scene and ``ask``: words for the one the user picks
    from a numbered list (and, with ``picture_dir``, a picture of the frame with the numbers on it); else
    ``instruction`` (the trial then refuses an ambiguous one in one line)."""
    if not ask or rig.truth is None:  # real rigs: the candidates would have to come from perception
        return instruction
    from ogrg_robot.language import clarify
    from ogrg_robot.sim import catalog

    objects = rig.truth.objects()
    try:
        found = clarify.matching(instruction, objects)
    except OgrgError:
        return instruction  # the trial refuses it with the parser's own message
    if len(found) < 2:
        return instruction
    typer.echo(f"'{instruction}' matches {len(found)} objects:")
    for number, o in enumerate(found, 1):
        typer.echo(f"  {number}: the {catalog.get(o.name).category} ({clarify.where_said(o.position)})")
    if picture_dir is not None:
        import time

        path = numbered_picture(rig.camera.capture(), found, picture_dir / f"clarify-{time.strftime('%Y%m%d-%H%M%S')}.png")
        typer.echo(f"picture with the numbers: {path}")
    number = 0
    while not 1 <= number <= len(found):
        number = typer.prompt(f"which one? (1-{len(found)})", type=int)
    text = clarify.naming(objects, found[number - 1].instance_id)
    if text is None:
        raise OgrgError(f"no instruction names object {number} alone; add a colour or a reference object")
    typer.echo(f"clarified: {text}")
    return text


def describe_rig(config: RigConfig) -> str:
    return "simulated Panda with a soft gripper" if not config.is_real else f"real rig from {config.source}"


def run_trial_command(request: TrialRequest, ledger: Ledger | None = None) -> int:
    """What `ogrg trial` does; returns the exit code (0: the trial is done). ``ledger``: a session's (default: the
    data directory's, opened before the rig, so that nothing moves when the trial could not be recorded)."""
    from ogrg_robot import paths
    from ogrg_robot import services as svc
    from ogrg_robot.rig import load_config
    from ogrg_robot.signals import stop_signals_as_interrupt
    from trials.ledger import Ledger

    if not request.instruction.strip():
        raise OgrgError('the instruction is empty: say which object to pick, e.g. --instruction "pass the red cup"')
    config = load_config(request.rig)
    if request.sim and config.is_real:
        from calibration.file import calibrated_pose
        from ogrg_robot.sim.rig import sim_twin

        config = sim_twin(config, calibrated_pose(config, warn=warn))
    choice = svc.resolve_choice(request.grounder, request.grasp, request.task, simulated=not config.is_real)
    root = paths.data_dir(request.data_dir)
    if ledger is None:
        ledger = Ledger(paths.ledger_path(root))
    with stop_signals_as_interrupt():
        return _run_on_rig(request, config, choice, ledger, root)


def _run_on_rig(request: TrialRequest, config: RigConfig, choice: Choice, ledger: Ledger, root: Path) -> int:
    from ogrg_robot.loop import method_name, run_trial

    rig = open_trial_rig(config, request.scene, request.seed)
    try:
        services = trial_services(rig, choice, request, ledger, root)
        typer.echo(f"rig: {rig.name} ({describe_rig(rig.config)}); method: {method_name(services)}")
        if ignored := ignored_words(request.instruction):
            typer.echo(f"ignored words (they do not change the object): {', '.join(ignored)}")
        if rig.is_real:
            typer.echo(f"speed scale {rig.config.speed_scale:.2f}; workspace {rig.config.workspace.lo} .. "
                       f"{rig.config.workspace.hi} m" + ("; DRY RUN: no motion" if request.dry_run else ""))
        instruction = clarified(request.instruction, rig, ask=not request.no_input and sys.stdin.isatty(),
                                picture_dir=root / "clarify")
        outcome = run_trial(rig, services, instruction, dry_run=request.dry_run,
                            scene_id=f"{request.scene}:{request.seed}")
        if rig.truth is not None and outcome.target is not None:
            names = {o.instance_id: o.name for o in rig.truth.objects()}
            typer.echo(f"grounded: {names.get(outcome.target, outcome.target)} (instance {outcome.target})")
    finally:
        rig.close()
    typer.echo(outcome.summary)
    if outcome.recording_path:
        typer.echo(f"recording: {outcome.recording_path}  (replay: ogrg replay {outcome.trial_id})")
    if rig.is_real and outcome.status == "done" and not request.dry_run:
        label_real_trial(ledger, outcome.trial_id, request.grounded, request.grasped)
    return 0 if outcome.status == "done" else 1
