"""`ogrg calibrate`: eye-to-hand calibration of the fixed camera, and the printable board.

    ogrg calibrate [--rig sim|FILE] [--poses 15] [--out FILE] [--verify] [--manual]
    ogrg calibrate board --out board.png

The library function ``run_calibration`` does the work; the Typer app only parses.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Optional

import numpy as np
import typer

from ogrg_robot.errors import OgrgError

if TYPE_CHECKING:
    from calibration.board import BoardSpec
    from calibration.collect import Collection, Sampler
    from calibration.file import Calibration
    from calibration.safety import CalibrationMotion
    from calibration.sim_board import SimBoard
    from calibration.solve import HandEyeResult
    from ogrg_robot.motion.kinematics import ArmKinematics
    from ogrg_robot.motion.limits import ArmLimits
    from ogrg_robot.rig import Rig, RigConfig

app = typer.Typer(
    invoke_without_command=True,
    no_args_is_help=False,
    help="Hand-eye calibration of the fixed camera (a ChArUco board on a rigid plate on the flange).",
)

SIM_CAMERA_SIZE = (1280, 960)  # the simulated camera's default 320x240 is too coarse for 0.2 degrees
SIM_START_DISTANCE = 0.45  # m from the simulated camera to the board at the start pose


@dataclass
class CalibrationRun:
    """What `ogrg calibrate` found, for printing and for tests."""

    calibration: Calibration
    path: Path | None
    collection: Collection
    result: HandEyeResult
    seconds: float
    truth_error: tuple[float, float] | None = None  # sim only: (mm, deg) from the true camera pose
    verify: dict | None = None
    notes: list[str] = field(default_factory=list)


def _parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise OgrgError(f"--camera-size takes WIDTHxHEIGHT, e.g. 1280x960; got '{text}'") from None
    if w < 64 or h < 48:
        raise OgrgError(f"--camera-size {text} is too small to see a ChArUco board")
    return w, h


def rig_board(config: RigConfig) -> BoardSpec:
    """The board a real rig uses: the rig file's [calibration_board] (the default board when it has none)."""
    from calibration.board import BoardSpec

    return BoardSpec.of(config.calibration_board)


def sim_start_configuration(rig: Rig, board_mount: SimBoard, kinematics: ArmKinematics, limits: ArmLimits,
                            distance: float = SIM_START_DISTANCE) -> np.ndarray:
    """A configuration that shows the simulated board in the middle of the camera's view.

    It plays the operator who puts the board in view before an automatic run, so it may
    look at the simulated camera's true pose; the solve never does.
    """
    from calibration.solve import inv

    T_base_camera = rig.camera.T_base_camera
    q_home = np.asarray(rig.config.home_q, dtype=float)
    T_tool_home = kinematics.fk(q_home)
    T_tool_board = inv(T_tool_home) @ kinematics.frame_pose(q_home, board_mount.link) @ board_mount.T_link_board
    R_tool = T_tool_home[:3, :3]  # keep the home orientation: tool pointing down
    centre_tool = T_tool_board[:3, :3] @ board_mount.board.centre + T_tool_board[:3, 3]
    target_centre = T_base_camera[:3, 3] + distance * T_base_camera[:3, 2]
    T = np.eye(4)
    T[:3, :3] = R_tool
    T[:3, 3] = target_centre - R_tool @ centre_tool
    ik = kinematics.ik(T, q_home, limits.with_margin(0.1))
    if not ik.success:
        raise OgrgError("the simulated arm cannot put the board under the camera; the camera pose is out of reach")
    return ik.q


def run_calibration(
    rig_spec: str = "sim",
    poses: int = 15,
    out: Path | None = None,
    verify: int = 0,
    manual: bool = False,
    seed: int = 0,
    camera_size: tuple[int, int] = SIM_CAMERA_SIZE,
    sim_T_base_camera: np.ndarray | None = None,
    data_dir: Path | None = None,
    log: Callable[[str], None] = print,
    input: Callable[[str], str] = input,  # noqa: A002
    assume_yes: bool = False,
) -> CalibrationRun:
    """Open the rig, collect samples, solve, keep the calibration (dated, never overwriting one), optionally verify.

    On a real rig the operator is asked (``input``) before the first automatic motion in every mode: the
    automatic collection, or the verification after a manual one; ``assume_yes`` skips the question. Every
    motion's path gets the trial's checks (calibration/safety.py). Declining the automatic collection raises
    OgrgError before anything moved; declining the verification keeps the calibration unverified, with a note.
    """
    from calibration.collect import Sampler, collect_automatic, collect_manual, move_to
    from calibration.detect import BoardDetector
    from calibration.file import (
        Calibration,
        Residuals,
        default_calibration_path,
        is_calibration_folder,
        keep_calibration,
        save_calibration,
    )
    from calibration.safety import CalibrationMotion, MotionDeclined
    from calibration.solve import pose_error, solve_hand_eye
    from ogrg_robot.hardware import RGBDFrame
    from ogrg_robot.motion.kinematics import ArmKinematics
    from ogrg_robot.motion.limits import limits_for
    from ogrg_robot.rig import load_config, open_rig
    from ogrg_robot.sim.rig import SimRig

    t0 = time.perf_counter()
    config = load_config(rig_spec)
    # Opened without a calibration: making one is the point.
    if config.is_real:
        rig = open_rig(config)
    else:
        rig = open_rig(config, seed=seed, camera_size=camera_size, T_base_camera=sim_T_base_camera)
    notes: list[str] = []
    try:
        kin = ArmKinematics.for_rig(config.tool, config.is_real)  # the gripper as mounted, as trials plan with
        limits = limits_for(rig.arm.model)

        def ask(question: str) -> bool:
            return input(f"{question} [y/N] ").strip().lower() in ("y", "yes")

        motion = CalibrationMotion.for_rig(config, kin, ask if config.is_real and not assume_yes else None)
        capture: Callable[[], RGBDFrame] | None = None
        clock: Callable[[], float] = time.monotonic  # the simulated rig's own time below: its arm moves only as it steps
        wait: Callable[[float], None] = time.sleep
        if isinstance(rig, SimRig):
            from calibration.sim_board import SimBoard

            sim_board = SimBoard(rig.world)
            board = sim_board.board

            def capture() -> RGBDFrame:
                sim_board.sync()
                return rig.camera.capture()

            world = rig.world

            def step_for(seconds: float) -> None:  # the simulated arm settles only while the world steps
                world.step(max(1, round(seconds / world.time_step)))

            clock, wait = (lambda: world.time), step_for

            move_to(rig, sim_start_configuration(rig, sim_board, kin, limits), limits, motion,
                    label="to the calibration start pose")
        else:
            board = rig_board(config)
        detector = BoardDetector(board, rig.camera.intrinsics)
        sampler = Sampler(rig, detector, kin, capture=capture, settle_s=0.5 if config.is_real else 0.1,
                          clock=clock, wait=wait)
        log(f"calibrating rig '{config.name}' with {board.describe()}")
        if manual:
            collection = collect_manual(rig, sampler, poses, input=input, log=log)
        else:
            motion.question = (f"The arm will move by itself through about {poses + 7 + verify} poses around where it "
                               f"stands now (speed scale {config.speed_scale:g}); keep clear and keep the stop button "
                               "at hand. Start?")
            collection, _planner = collect_automatic(rig, sampler, limits, motion, poses, seed=seed, log=log)
        for s in collection.rejected:
            notes.append(f"sample {s.label} rejected: {s.reason}")
        result = solve_hand_eye(collection.accepted, board, rig.camera.intrinsics)
        accepted_labels = [s.label for s in collection.samples if s.ok]
        for index, reason in result.dropped:
            notes.append(f"sample {accepted_labels[index]} dropped as an outlier: {reason}")
        cal = Calibration(
            rig=config.name,
            T_base_camera=result.T_base_camera,
            intrinsics=rig.camera.intrinsics,
            board=board,
            method=result.method,
            refined=result.refined,
            residuals=Residuals(
                reprojection_px=result.reprojection_px,
                pnp_reprojection_px=result.pnp_reprojection_px,
                spread_mm=result.spread_mm,
                spread_deg=result.spread_deg,
                dropped=len(result.dropped),
                rejected=len(collection.rejected),
            ),
            sample_count=result.sample_count,
            T_gripper_board=result.T_gripper_board,
            gripper_frame=kin.tool_frame,
            camera_serial=str(getattr(rig.camera, "serial", None) or ("sim" if not config.is_real else "")),
            methods=[
                {"method": m.method, "score_mm": m.score_mm, "spread_mm": m.spread_mm, "spread_deg": m.spread_deg}
                for m in result.methods
            ],
        )
        truth_error = None
        if not config.is_real:
            truth_error = pose_error(result.T_base_camera, rig.camera.T_base_camera)
        target = Path(out) if out is not None else (Path(config.calibration) if config.calibration is not None
                                                     else default_calibration_path(config.name, data_dir))
        # Before verifying: a failed verification must not lose the result. An earlier calibration is kept.
        path = keep_calibration(cal, target)
        verify_report = None
        if verify > 0:
            if manual:
                motion.question = (f"The arm will now move by itself to {verify} fresh poses around where it stands "
                                   f"(speed scale {config.speed_scale:g}) to verify the calibration; let go of it, "
                                   "keep clear and keep the stop button at hand. Start?")
            try:
                verify_report = verify_calibration(rig, sampler, limits, motion, result.T_base_camera,
                                                   result.T_gripper_board, verify, seed=seed + 1, log=log)
            except MotionDeclined:
                notes.append("verification skipped: the operator declined the motion (the calibration is unverified)")
            if verify_report is not None:
                cal.verify = verify_report
                save_calibration(cal, path)
        problems = cal.above_acceptable()
        if problems:
            notes.append(f"NOT ACCEPTABLE: {'; '.join(problems)}; check that the board plate is rigid and tightly "
                         "mounted and the camera stand does not move, then recalibrate")
        folder = path.parent if is_calibration_folder(target) else path
        if config.is_real and (config.calibration is None or Path(config.calibration).resolve() != folder.resolve()):
            notes.append(f"add  calibration = \"{folder}\"  to {config.source} so trials use this calibration")
    finally:
        rig.close()
    return CalibrationRun(cal, path, collection, result, time.perf_counter() - t0, truth_error, verify_report, notes)


def verify_calibration(rig: Rig, sampler: Sampler, limits: ArmLimits, motion: CalibrationMotion,
                       T_base_camera: np.ndarray, T_gripper_board: np.ndarray, n: int, seed: int = 1,
                       log: Callable[[str], None] = print) -> dict[str, float]:
    """Move to ``n`` fresh poses; compare the board pose predicted by the calibration with the one seen.

    ``motion`` asks before the first move (MotionDeclined: nothing moved) and checks every path, the board's
    corners included."""
    from calibration.collect import ViewPlanner, move_to
    from calibration.detect import BoardObservation
    from calibration.solve import inv, pose_error

    kin = sampler.kinematics
    planner = ViewPlanner(kin, limits, sampler.detector.board, sampler.detector.intrinsics, T_base_camera,
                          T_gripper_board, workspace=rig.config.workspace)
    q_start = np.asarray(rig.arm.joint_state().q, dtype=float)
    table_z = rig.config.workspace.table_z
    motion.board, motion.T_gripper_board = sampler.detector.board, T_gripper_board
    errors = []
    for i, q in enumerate(planner.plan(q_start, n, np.random.default_rng(seed + 1000), table_z=table_z)):
        move_to(rig, q, limits, motion, label=f"verification pose {i + 1}")
        s = sampler.sample(f"verify {i + 1}")
        if not isinstance(s.result, BoardObservation):
            log(f"verify {i + 1}: rejected: {s.reason}")
            continue
        predicted = inv(T_base_camera) @ s.T_base_gripper @ T_gripper_board
        centre = sampler.detector.board.centre
        seen = s.result.T_camera_board
        mm = float(np.linalg.norm((predicted[:3, :3] - seen[:3, :3]) @ centre + predicted[:3, 3] - seen[:3, 3]) * 1000)
        deg = pose_error(predicted, seen)[1]
        errors.append((mm, deg))
        log(f"verify {i + 1}: predicted board centre off by {mm:.2f} mm, orientation by {deg:.3f} deg")
    move_to(rig, q_start, limits, motion, label="back from verification")
    if not errors:
        raise OgrgError("no verification pose saw the board; the calibration may be wrong: recalibrate")
    e = np.array(errors)
    return {"poses": len(errors), "mean_mm": float(e[:, 0].mean()), "max_mm": float(e[:, 0].max()),
            "mean_deg": float(e[:, 1].mean()), "max_deg": float(e[:, 1].max())}


def format_run(run: CalibrationRun) -> str:
    r = run.result
    lines = [
        f"wrote {run.path}",
        run.calibration.summary(),
        f"samples: {len(run.collection.samples)} captured, {len(run.collection.rejected)} rejected, "
        f"{len(r.dropped)} dropped as outliers, {r.sample_count} used",
        "methods (board spread in the gripper frame; lower is more consistent):",
    ]
    for m in r.methods:
        lines.append(f"  {m.method:<11} {m.score_mm:7.2f} mm   ({m.spread_mm:.2f} mm, {m.spread_deg:.3f} deg)"
                     + ("   <- kept" if m.method == r.method else ""))
    from calibration.file import ACCEPTABLE_REPROJECTION_PX, ACCEPTABLE_SPREAD_MM, ACCEPTABLE_VERIFY_MM

    lines.append(f"acceptable: reprojection <= {ACCEPTABLE_REPROJECTION_PX:g} px, board spread <= "
                 f"{ACCEPTABLE_SPREAD_MM:g} mm, verify error <= {ACCEPTABLE_VERIFY_MM:g} mm (mean on fresh poses): "
                 + ("NOT MET" if run.calibration.above_acceptable() else "met"))
    lines.extend(run.notes)
    if run.verify:
        v = run.verify
        lines.append(f"verify on {v['poses']} fresh poses: board centre off by {v['mean_mm']:.2f} mm mean "
                     f"({v['max_mm']:.2f} max), orientation {v['mean_deg']:.3f} deg mean ({v['max_deg']:.3f} max)")
    if run.truth_error is not None:
        lines.append(f"simulation: camera pose off the truth by {run.truth_error[0]:.2f} mm, {run.truth_error[1]:.3f} deg")
    lines.append(f"took {run.seconds:.1f} s")
    return "\n".join(lines)


@app.callback()
def calibrate(
    ctx: typer.Context,
    rig: str = typer.Option("sim", "--rig", help="'sim' for the simulated Panda, or a rig TOML file."),
    poses: int = typer.Option(15, "--poses", min=4, help="Calibration poses (automatic) or captures (manual)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Calibration file (.toml, .json) or folder to write into; "
                                       "default: the rig file's calibration entry, else <data dir>/calibrations/<rig>/. "
                                       "Earlier calibrations are kept by date."),
    verify: bool = typer.Option(False, "--verify", help="Then move to fresh poses and report the predicted-board error "
                                "(part of the procedure: docs/real-rig.md)."),
    verify_poses: int = typer.Option(3, "--verify-poses", min=1, help="How many fresh poses --verify uses."),
    manual: bool = typer.Option(False, "--manual", help="Place the arm by hand (guiding mode) and press Enter to capture."),
    seed: int = typer.Option(0, help="Seed of the pose planner (and of the simulated rig)."),
    camera_size: str = typer.Option("1280x960", "--camera-size", help="Simulated rig only: camera resolution."),
    yes: bool = typer.Option(False, "--yes", "-y", help="Real rigs: skip the confirmation before the first motion."),
    data_dir: Optional[Path] = typer.Option(None, "--data-dir", help="Where calibrations go (default: $OGRG_DATA_DIR, else ~/.local/share/ogrg)."),
) -> None:
    """Calibrate the fixed camera against the robot (eye-to-hand) and write the calibration file."""
    if ctx.invoked_subcommand is not None:
        return
    run = run_calibration(rig, poses=poses, out=out, verify=verify_poses if verify else 0, manual=manual, seed=seed,
                          camera_size=_parse_size(camera_size), data_dir=data_dir, log=typer.echo, assume_yes=yes)
    typer.echo(format_run(run))


@app.command("board")
def board_command(
    out: Path = typer.Option(Path("board.png"), "--out", help="PNG to write."),
    squares_x: int = typer.Option(5, help="Squares along the board's width."),
    squares_y: int = typer.Option(7, help="Squares along its height."),
    square_mm: float = typer.Option(30.0, help="Square side, mm."),
    marker_mm: float = typer.Option(22.0, help="ArUco marker side, mm."),
    dictionary: str = typer.Option("DICT_5X5_100", help="ArUco dictionary."),
    dpi: int = typer.Option(300, help="Print resolution written into the PNG."),
) -> None:
    """Write a printable ChArUco board with its true size stated (print at 100%)."""
    from calibration.board import BoardSpec, write_board_png

    board = BoardSpec(squares_x, squares_y, square_mm / 1000.0, marker_mm / 1000.0, dictionary)
    path = write_board_png(board, out, dpi=dpi)
    typer.echo(f"wrote {path}: {board.describe()}; print at 100% scale ({dpi} dpi) and check a square with a ruler")
    typer.echo("describe it in the rig file under [calibration_board] if it differs from the default "
               f"(squares_x = {squares_x}, squares_y = {squares_y}, square_length = {square_mm / 1000.0}, "
               f"marker_length = {marker_mm / 1000.0}, dictionary = \"{dictionary}\")")
