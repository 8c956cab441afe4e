"""Calibration moves like trials move: it asks before the first automatic motion, checks every path, and
samples only a still arm."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from calibration.board import BoardSpec, board_image
from calibration.cli import run_calibration, sim_start_configuration, verify_calibration
from calibration.collect import Sampler, move_to
from calibration.detect import BoardDetector
from calibration.safety import CalibrationMotion, MotionDeclined
from calibration.sim_board import SimBoard
from drivers.realsense import save_frame_npz
from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import CameraIntrinsics, RGBDFrame
from ogrg_robot.motion.geometry import Obstacle
from ogrg_robot.motion.kinematics import ArmKinematics
from ogrg_robot.motion.limits import limits_for
from ogrg_robot.motion.trajectory import plan_joint_move
from ogrg_robot.rig import Workspace, sim_config
from ogrg_robot.sim.rig import open_sim_rig

SIZE = (640, 480)


@pytest.fixture()
def rig():
    rig = open_sim_rig(sim_config(), camera_size=SIZE)
    yield rig
    rig.close()


def _board_frame(tmp_path: Path) -> str:
    """A camera frame with the default board filling its middle, as the software camera replays it."""
    k = CameraIntrinsics(fx=600.0, fy=600.0, cx=320.0, cy=240.0, width=640, height=480)
    board = board_image(BoardSpec(), pixels_per_square=50, margin_squares=0.5)
    rgb = np.full((k.height, k.width, 3), 255, np.uint8)
    h, w = board.shape
    top, left = (k.height - h) // 2, (k.width - w) // 2
    rgb[top:top + h, left:left + w] = board[..., None]
    frame = RGBDFrame(rgb=rgb, depth=np.full((k.height, k.width), 0.6, np.float32), intrinsics=k,
                      T_base_camera=np.eye(4), timestamp=0.0)
    return str(save_frame_npz(frame, tmp_path / "board-frame.npz"))


def _real_rig_file(tmp_path: Path, arm_host: str, modbus_port: int) -> str:
    path = tmp_path / "rig.toml"
    path.write_text("\n".join([
        'name = "loopback-fr3"', f'calibration = "{tmp_path / "calibrations"}"',
        "[arm]", 'driver = "franky"', f'host = "{arm_host}"', 'model = "fr3"', 'realtime = "ignore"',
        "[gripper]", 'driver = "dhas-modbus"', 'host = "127.0.0.1"', f"port = {modbus_port}", "coil = 0",
        "[camera]", 'driver = "realsense"', f'software = "{_board_frame(tmp_path)}"', "timeout_s = 2.0",
        "[safety]", "workspace_min = [-0.9, -0.9, 0.0]", "workspace_max = [0.9, 0.9, 1.2]", "speed_scale = 0.1",
    ]) + "\n")
    return str(path)


@pytest.mark.slow
def test_calibration_asks_before_moving_and_declining_moves_nothing(tmp_path, sim, modbus):
    from drivers.franka import FrankyArm

    arm = FrankyArm(sim.host, model="fr3", realtime=False)
    arm.connect()
    q_before = arm.joint_state().q
    arm.disconnect()  # franky-sim serves one client at a time: the calibration connects its own

    asked: list[str] = []

    def operator(prompt: str) -> str:
        asked.append(prompt)
        return "n"

    with pytest.raises(OgrgError, match="^calibration cancelled before the first motion: the arm did not move$"):
        run_calibration(_real_rig_file(tmp_path, sim.host, modbus.port), poses=6, log=lambda m: None, input=operator)
    assert len(asked) == 1 and asked[0].startswith("The arm will move by itself through about 13 poses")
    assert asked[0].endswith("Start? [y/N] ")
    arm.connect()
    try:
        assert np.abs(arm.joint_state().q - q_before).max() < 2e-3  # nothing moved
    finally:
        arm.disconnect()
    assert modbus.coil_writes == []
    assert not (tmp_path / "calibrations").exists()  # and nothing was written


def test_verify_asks_before_its_first_motion_and_declining_moves_nothing(rig):
    kin, limits = ArmKinematics(), limits_for("panda")
    board = SimBoard(rig.world)
    rig.world.reset_robot(sim_start_configuration(rig, board, kin, limits))
    q_before = rig.arm.joint_state().q
    asked: list[str] = []
    motion = CalibrationMotion.for_rig(rig.config, kin, lambda q: asked.append(q) or False)
    sampler = Sampler(rig, BoardDetector(board.board, rig.camera.intrinsics), kin)
    T_gripper_board = np.linalg.inv(kin.fk(q_before)) @ board.T_base_board()
    with pytest.raises(MotionDeclined):
        verify_calibration(rig, sampler, limits, motion, rig.camera.T_base_camera, T_gripper_board, 2,
                           log=lambda m: None)
    assert len(asked) == 1
    np.testing.assert_array_equal(rig.arm.joint_state().q, q_before)


def test_a_calibration_path_through_the_camera_stand_is_refused_with_the_link(rig):
    kin, limits = ArmKinematics(), limits_for("panda")
    q_a = np.asarray(rig.config.home_q, dtype=float)
    q_b = q_a.copy()
    q_b[0] += 2.0  # swing the arm about its base
    middle = kin.frame_pose(0.5 * (q_a + q_b), "panda_link6")[:3, 3]  # the wrist, half-way round
    stand = Obstacle(name="camera_stand", shape="cylinder", position=tuple(middle), radius=0.04, length=0.6)
    config = sim_config(obstacles=(stand,), workspace=Workspace(lo=(-0.9, -0.9, 0.0), hi=(0.9, 0.9, 1.2)))
    motion = CalibrationMotion.for_rig(config, kin, None)
    trajectory = plan_joint_move(q_a, q_b, limits, speed_scale=0.5, label="calibration pose 1")
    with pytest.raises(OgrgError, match=r"^calibration pose 1: (panda|tool)_\S+ would hit obstacle 'camera_stand'"):
        motion.check(trajectory, "calibration pose 1")
    motion.check(plan_joint_move(q_a, q_a + 0.05, limits, speed_scale=0.5), "small move")  # clear: no error


def test_a_calibration_path_outside_the_workspace_is_refused_before_asking(rig):
    kin, limits = ArmKinematics(), limits_for("panda")
    asked: list[str] = []
    config = sim_config(workspace=Workspace(lo=(0.25, -0.05, 0.0), hi=(0.80, 0.05, 0.70)))
    rig.config = config
    motion = CalibrationMotion.for_rig(config, kin, lambda q: asked.append(q) or True)
    q_goal = np.asarray(config.home_q, dtype=float)
    q_goal[0] += 0.6
    q_before = rig.arm.joint_state().q
    with pytest.raises(OgrgError, match=r"^swing: the tool would leave the workspace box at y="):
        move_to(rig, q_goal, limits, motion, label="swing")
    assert asked == []  # a refused path is not even offered to the operator
    np.testing.assert_array_equal(rig.arm.joint_state().q, q_before)


def test_a_sample_waits_for_the_arm_to_rest_and_refuses_a_moving_one(rig):
    kin = ArmKinematics()
    board = SimBoard(rig.world)
    world = rig.world
    q = np.asarray(rig.config.home_q, dtype=float)
    world.reset_robot(q)
    q_drift = q.copy()
    q_drift[0] += 0.5
    world.command_arm(q_drift)  # the arm heads off (a hand still guiding it) while the sampler waits
    world.step(10)
    detector = BoardDetector(board.board, rig.camera.intrinsics)
    moving = Sampler(rig, detector, kin, clock=lambda: world.time, wait=lambda s: world.step(1),
                     still_timeout_s=0.05)
    s = moving.sample("moving")
    assert not s.ok and s.reason.startswith("the arm did not come to rest")
    world.hold_arm()  # let go: it comes to rest, and the sample is taken
    settling = Sampler(rig, detector, kin, settle_s=0.1, clock=lambda: world.time,
                       wait=lambda s: world.step(max(1, round(s / world.time_step))))
    s = settling.sample("still")
    assert s.reason is None or not s.reason.startswith("the arm did not come to rest")
    assert np.abs(rig.arm.joint_state().dq).max() < settling.still_dq
