"""End to end on the simulated rig: a board on the simulated hand, collected, solved, compared with the truth."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calibration.cli import run_calibration, sim_start_configuration
from calibration.collect import Sampler, collect_manual
from calibration.detect import BoardDetector, BoardObservation
from calibration.file import load_calibration
from calibration.sim_board import SimBoard
from calibration.solve import inv, pose_error
from ogrg_robot.motion.kinematics import ArmKinematics
from ogrg_robot.motion.limits import limits_for
from ogrg_robot.rig import sim_config
from ogrg_robot.sim.rig import open_sim_rig

SIZE = (640, 480)  # smaller than the command's default, to keep the suite quick


@pytest.fixture()
def rig():
    rig = open_sim_rig(sim_config(), camera_size=SIZE)
    yield rig
    rig.close()


def tilted_start(rig, board, kin, limits, deg=(12.0, -10.0, 15.0)):
    q = sim_start_configuration(rig, board, kin, limits)
    T = kin.fk(q)
    T[:3, :3] = T[:3, :3] @ Rotation.from_euler("xyz", deg, degrees=True).as_matrix()
    ik = kin.ik(T, q, limits)
    assert ik.success
    return ik.q


def test_board_on_the_simulated_hand_is_seen_at_its_true_pose(rig):
    world = rig.world
    board = SimBoard(world)
    kin, limits = ArmKinematics(), limits_for("panda")
    detector = BoardDetector(board.board, rig.camera.intrinsics)
    for deg in ((12.0, -10.0, 15.0), (-15.0, 8.0, -20.0)):
        world.reset_robot(tilted_start(rig, board, kin, limits, deg))
        board.sync()
        obs = detector.detect(rig.camera.capture().rgb)
        assert isinstance(obs, BoardObservation), obs
        assert obs.corner_count == board.board.corner_count
        truth = inv(rig.camera.T_base_camera) @ board.T_base_board()
        mm, deg_err = pose_error(obs.T_camera_board, truth)
        assert mm < 1.5 and deg_err < 0.5, (mm, deg_err)
        # The plate sits exactly at the hand's pose times its mount.
        q = world.arm_q()
        assert np.allclose(board.T_base_board(), kin.frame_pose(q, "panda_hand") @ board.T_link_board, atol=1e-5)


@pytest.mark.slow
def test_calibrate_recovers_the_simulated_camera_pose(tmp_path):
    out = tmp_path / "sim.toml"
    run = run_calibration("sim", poses=6, out=out, verify=1, camera_size=SIZE, log=lambda m: None)
    mm, deg = run.truth_error
    assert mm < 2.0 and deg < 0.2, (mm, deg)
    assert run.verify["poses"] == 1 and run.verify["mean_mm"] < 2.0
    cal = load_calibration(out)
    assert cal.rig == "sim" and cal.sample_count == run.result.sample_count >= 6
    assert cal.intrinsics.width == SIZE[0] and cal.residuals.reprojection_px < 1.0
    truth = open_sim_rig(sim_config(), camera_size=SIZE)
    try:
        assert pose_error(cal.T_base_camera, truth.camera.T_base_camera)[0] < 2.0
    finally:
        truth.close()


def test_manual_collection_rejects_a_pose_without_the_board_in_view(rig):
    world = rig.world
    board = SimBoard(world)
    kin, limits = ArmKinematics(), limits_for("panda")
    start = tilted_start(rig, board, kin, limits)
    away = np.array(rig.config.home_q)  # the board is far outside the camera's view at home
    placements = [start, away, tilted_start(rig, board, kin, limits, (-12.0, 10.0, -15.0))]
    prompts = []

    def operator(prompt):  # places the arm as a person in guiding mode would, then presses Enter
        prompts.append(prompt)
        if not placements:
            return "q"
        world.reset_robot(placements.pop(0))
        return ""

    def capture():
        board.sync()
        return rig.camera.capture()

    sampler = Sampler(rig, BoardDetector(board.board, rig.camera.intrinsics), kin, capture=capture)
    collection = collect_manual(rig, sampler, n_poses=5, input=operator, log=lambda m: None)
    assert [s.ok for s in collection.samples] == [True, False, True]
    assert collection.samples[1].reason.startswith("board not found")
    assert len(collection.accepted) == 2 and prompts[0] == "pose 1/5> "
