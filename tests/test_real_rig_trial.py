"""A whole `ogrg trial` on a real-driver rig file, every device a real protocol peer on loopback.

* arm: the franky driver against franky-sim (FR3, robot server 10);
* gripper: the DHAS driver on a pymodbus valve terminal (coil 4);
* camera: the RealSense driver replaying, through librealsense's software device, a frame
  recorded from the simulated rig's camera, whose true pose is the rig's calibration file.

A real rig has no ground truth, and the learned grounder is another component's concern:
the grounding step replays the mask recorded with the frame (``RecordedGrounder``), so the
test is about the drivers, the rig file, the safety checks and the trial's bookkeeping.
The outcome is labelled on the command line (--grounded / --grasped), as an operator would.
"""

from __future__ import annotations

import threading
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pytest
from loopback_peers import FrankySim, ModbusServer
from typer.testing import CliRunner

from calibration.board import BoardSpec
from calibration.file import Calibration, Residuals, save_calibration
from drivers.franka import FrankyArm, FrankyArmConfig
from drivers.realsense import save_frame_npz
from ogrg_robot.perception import Grounding
from ogrg_robot.rig import PANDA_HOME_Q, load_config, open_rig, sim_config

INSTRUCTION = "pass the mustard bottle below the sponge"
VALVE_COIL = 4
RIG_NAME = "loopback-fr3"


class RecordedGrounder:
    """The grounding recorded with the frame, returned for that frame only."""

    name = "recorded"

    def __init__(self, rgb: np.ndarray, mask: np.ndarray) -> None:
        self.rgb, self.mask = rgb, mask

    def ground(self, frame, instruction: str) -> Grounding:
        assert instruction == INSTRUCTION
        np.testing.assert_array_equal(frame.rgb, self.rgb)  # the camera replayed the recorded frame
        return Grounding(mask=self.mask.copy(), score=self.mask.astype(np.float32))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A frame of the demo scene from the simulated camera, its oracle mask, and the camera's true pose."""
    from ogrg_robot.grounders.oracle import OracleGrounder
    from ogrg_robot.sim import scenes

    folder = tmp_path_factory.mktemp("recorded")
    rig = open_rig(sim_config(), seed=0, scene=scenes.demo_scene())
    try:
        frame = rig.camera.capture()
        mask = OracleGrounder(rig.truth).ground(frame, INSTRUCTION).mask
    finally:
        rig.close()
    frame_path = save_frame_npz(frame, folder / "demo-frame.npz")
    cal = Calibration(
        rig=RIG_NAME, T_base_camera=frame.T_base_camera, intrinsics=frame.intrinsics, board=BoardSpec(),
        method="PARK", residuals=Residuals(reprojection_px=0.2, pnp_reprojection_px=0.1, spread_mm=0.3, spread_deg=0.03),
        sample_count=15, created=datetime.now(timezone.utc),
    )
    cal_path = save_calibration(cal, folder / "calibration.toml")
    return {"frame": frame_path, "calibration": cal_path, "rgb": frame.rgb, "mask": mask}




# Where the object is put down, 20 cm over the table in front: the gripper opens there without asking.
PLACE_Q = [0.0, 0.1, 0.0, -2.3, 0.0, 2.4, 0.785]


def _rig_file(folder: Path, recorded: dict, arm_host: str, modbus_port: int, place: bool = True) -> Path:
    path = folder / "rig.toml"
    path.write_text("\n".join([
        f'name = "{RIG_NAME}"',
        f'calibration = "{recorded["calibration"]}"',
        f"home_q = {list(PANDA_HOME_Q)}",
        *([f"place_q = {PLACE_Q}"] if place else []),
        "[arm]", 'driver = "franky"', f'host = "{arm_host}"', 'model = "fr3"', 'realtime = "ignore"',
        "speed_scale = 0.8",
        "[gripper]", 'driver = "dhas-modbus"', 'host = "127.0.0.1"', f"port = {modbus_port}", f"coil = {VALVE_COIL}",
        "close_settle_s = 0.1", "open_settle_s = 0.1",
        "[camera]", 'driver = "realsense"', f'software = "{recorded["frame"]}"', "timeout_s = 2.0",
        "[safety]", "workspace_min = [0.2, -0.45, 0.0]", "workspace_max = [0.85, 0.45, 0.75]", "table_z = 0.0",
        "speed_scale = 0.8",
    ]) + "\n")
    return path


def _trial_runner(folder: Path, recorded: dict, arm_host: str, modbus: ModbusServer, monkeypatch, place: bool = True):
    from ogrg_robot import services
    from ogrg_robot.cli import app

    monkeypatch.setattr(services, "make_grounder", lambda *args, **kwargs: RecordedGrounder(recorded["rgb"], recorded["mask"]))
    rig_file = _rig_file(folder, recorded, arm_host, modbus.port, place)
    data_dir = folder / "data"

    def run(*extra: str):
        args = ["trial", "--rig", str(rig_file), "--instruction", INSTRUCTION, "--grounder", "model",
                "--grasp", "geometric", "--data-dir", str(data_dir), *extra]
        return CliRunner().invoke(app, args)

    return run, data_dir, load_config(rig_file)


@pytest.fixture
def trial(tmp_path, recorded, sim, modbus, monkeypatch):
    """Run `ogrg trial` on the loopback rig; returns (run, arm to read the simulator with, data_dir, config)."""
    run, data_dir, config = _trial_runner(tmp_path, recorded, sim.host, modbus, monkeypatch)
    arm = FrankyArm.from_config(FrankyArmConfig(host=sim.host, model="fr3", realtime="ignore"))
    yield run, arm, data_dir, config
    arm.disconnect()


def _ledger_rows(data_dir: Path) -> list[dict]:
    from ogrg_robot import paths
    from trials.ledger import Ledger

    return Ledger(paths.ledger_path(data_dir)).rows()


@pytest.mark.slow
def test_dry_run_perceives_grounds_and_plans_without_moving(trial, modbus):
    run, arm, data_dir, _ = trial
    arm.connect()
    q_before = arm.joint_state().q
    arm.disconnect()  # one client at a time: the trial connects its own
    result = run("--dry-run")
    assert result.exit_code == 0, result.output
    assert "DRY RUN: no motion" in result.output
    assert "dry run: planned, not executed" in result.output
    arm.connect()
    assert np.abs(arm.joint_state().q - q_before).max() < 2e-3
    assert modbus.coil_writes == []  # the valve was never switched
    (row,) = _ledger_rows(data_dir)
    assert row["status"] == "done" and row["rig"] == RIG_NAME


@pytest.mark.slow
def test_trial_with_motion_runs_the_pick_and_records_the_operators_labels(trial, modbus):
    run, arm, data_dir, config = trial
    result = run("--yes", "--grounded", "yes", "--grasped", "no")
    assert result.exit_code == 0, result.output
    assert "speed scale 0.80" in result.output
    # The gripper closed on the grasp and opened again at the hand-over; the arm ended at home.
    assert (VALVE_COIL, True) in modbus.coil_writes
    assert modbus.coil_writes[-1] == (VALVE_COIL, False)
    arm.connect()
    assert np.abs(arm.joint_state().q - np.asarray(config.home_q)).max() < arm.goal_tolerance
    (row,) = _ledger_rows(data_dir)
    assert row["status"] == "done"
    assert row["grounding_correct"] is True and row["grasp_success"] is False  # as labelled
    assert row["recording_path"] and Path(row["recording_path"]).is_file()


def watch_move(monkeypatch, label: str, moved_rad: float) -> tuple[threading.Event, list[np.ndarray]]:
    """An event set once the arm, following the plan's move ``label``, reports a joint ``moved_rad`` from where the
    move began (the driver's own joint readings, which its follow loop polls); and the move's (start, end)."""
    moving = threading.Event()
    ends: list[np.ndarray] = []
    follow, joint_state = FrankyArm.follow, FrankyArm.joint_state

    def watched_follow(self, trajectory):
        if trajectory.label == label:
            ends[:] = [np.asarray(trajectory.q[0], dtype=float), np.asarray(trajectory.q[-1], dtype=float)]
        return follow(self, trajectory)

    def watched_joint_state(self):
        state = joint_state(self)
        if ends and np.abs(state.q - ends[0]).max() > moved_rad:
            moving.set()
        return state

    monkeypatch.setattr(FrankyArm, "follow", watched_follow)
    monkeypatch.setattr(FrankyArm, "joint_state", watched_joint_state)
    return moving, ends


@pytest.mark.slow
def test_arm_controller_gone_mid_pick_aborts_the_trial_and_keeps_the_grip(tmp_path, recorded, modbus, monkeypatch):
    from ogrg_robot.errors import DriverError

    lifting = watch_move(monkeypatch, "lift", 0.01)[0]
    finished = threading.Event()
    with FrankySim() as own:
        run, data_dir, _ = _trial_runner(tmp_path, recorded, own.host, modbus, monkeypatch)

        def kill_during_the_lift() -> None:
            while not finished.is_set():
                if lifting.wait(timeout=0.05):
                    own.kill()
                    return

        killer = threading.Thread(target=kill_during_the_lift, daemon=True)
        killer.start()
        try:
            result = run("--yes")
        finally:
            finished.set()
            killer.join(timeout=10)
    assert lifting.is_set(), result.output
    assert isinstance(result.exception, DriverError), result.output
    assert "lost the connection to the arm" in str(result.exception)
    (row,) = _ledger_rows(data_dir)
    assert row["status"] == "aborted"
    assert row["failure_reason"].startswith("driver error: lost the connection to the arm")
    assert modbus.coil_writes[-1] == (VALVE_COIL, True)  # still closed: opening would drop the object


@pytest.mark.slow
def test_a_gripper_that_reads_closed_is_not_opened_unless_confirmed(trial, modbus, monkeypatch):
    run, arm, data_dir, _ = trial
    modbus.set_coil(VALVE_COIL, True)  # a trial before was aborted while holding: the valve is still energised
    arm.connect()
    q_before = arm.joint_state().q
    arm.disconnect()

    result = run("--yes")  # no one confirms: the trial must not start by opening it
    assert result.exit_code == 1, result.output
    assert "reads closed and may hold something" in result.output and "it was not opened" in result.output
    assert modbus.coil_writes == []
    arm.connect()
    assert np.abs(arm.joint_state().q - q_before).max() < 2e-3
    arm.disconnect()

    from ogrg_robot.cli import trial as trial_command

    asked: list[str] = []
    monkeypatch.setattr(trial_command, "confirm_motion", lambda question: asked.append(question) or True)
    result = run("--grounded", "yes", "--grasped", "yes")  # confirmed: the gripper opens, then the pick runs
    assert result.exit_code == 0, result.output
    assert any("reads closed" in q for q in asked)
    assert modbus.coil_writes[0] == (VALVE_COIL, False)


@pytest.mark.slow
def test_the_hand_over_waits_for_the_operator_before_opening(tmp_path, recorded, sim, modbus, monkeypatch):
    from ogrg_robot.cli import trial as trial_command

    run, data_dir, _ = _trial_runner(tmp_path, recorded, sim.host, modbus, monkeypatch, place=False)
    result = run("--yes")  # no terminal, no place_q: nobody could be asked, so nothing moves
    assert result.exit_code == 1, result.output
    assert "no one to hand the object to" in result.output
    assert modbus.coil_writes == []

    valve_at_the_wait: list[bool] = []
    monkeypatch.setattr(trial_command, "handover_wait",
                        lambda: lambda message: valve_at_the_wait.append(modbus.coil(VALVE_COIL)))
    result = run("--yes", "--grounded", "yes", "--grasped", "yes")
    assert result.exit_code == 0, result.output
    assert valve_at_the_wait == [True]  # asked once, still holding
    assert modbus.coil_writes[-1] == (VALVE_COIL, False)  # opened after the operator's Enter
