"""Rig files: every section is checked against the dataclass that describes it, in one read."""

from __future__ import annotations

from pathlib import Path

import pytest

from calibration.board import BoardSpec
from calibration.cli import rig_board
from drivers.dhas import ModbusDhasConfig
from drivers.franka import FrankyArmConfig
from drivers.realsense import RealSenseConfig
from ogrg_robot.errors import OgrgError
from ogrg_robot.rig import CalibrationBoard, load_config, open_rig

EXAMPLE = Path(__file__).resolve().parents[1] / "rigs" / "example-panda.toml"

RIG = """\
name = "lab-panda"
[arm]
driver = "franky"
host = "172.16.0.2"
[gripper]
driver = "dhas-modbus"
host = "192.168.1.20"
coil = 0
[camera]
driver = "realsense"
[safety]
speed_scale = 0.2
"""


def rig_file(tmp_path: Path, text: str = RIG) -> Path:
    path = tmp_path / "lab.toml"
    path.write_text(text)
    return path


def test_the_example_rig_file_loads_into_each_drivers_config():
    config = load_config(EXAMPLE)
    assert config.name == "lab-panda" and config.is_real and config.source == EXAMPLE
    assert config.calibration == (EXAMPLE.parent / "calibrations" / "lab-panda").resolve()  # a folder of dated files
    assert (config.arm.driver, config.gripper.driver, config.camera.driver) == ("franky", "dhas-modbus", "realsense")
    assert config.arm.config == FrankyArmConfig(host="172.16.0.2", model="panda", speed_scale=0.1, realtime="enforce")
    gripper = config.gripper.config
    assert isinstance(gripper, ModbusDhasConfig)
    assert (gripper.host, gripper.port, gripper.coil, gripper.pressure_switch) == ("192.168.1.20", 502, 0, 0)
    assert (gripper.close_settle_s, gripper.open_settle_s) == (0.5, 0.4)
    assert config.camera.config == RealSenseConfig(serial="123456789012", width=640, height=480, fps=30, timeout_s=2.0)
    assert config.workspace.lo == (0.25, -0.35, 0.0) and config.workspace.hi == (0.8, 0.35, 0.7)
    assert config.speed_scale == 0.1 and config.calibration_board == CalibrationBoard()


def test_an_unknown_key_is_refused_by_name_with_the_allowed_keys(tmp_path):
    path = rig_file(tmp_path, RIG.replace("coil = 0", "coil = 0\nvalve_adress = 3"))
    with pytest.raises(OgrgError) as exc:
        load_config(path)
    message = str(exc.value)
    assert message.startswith(f"rig file {path}: [gripper] has unknown key 'valve_adress'; allowed: driver, ")
    allowed = message.split("allowed: ")[1].split(", ")
    assert {"host", "port", "device_id", "coil", "register", "pressure_switch", "close_settle_s"} <= set(allowed)
    assert "\n" not in message


@pytest.mark.parametrize(
    "old, new, message",
    [
        ('name = "lab-panda"', 'name = "lab-panda"\ncalibraton = "cal.toml"', r"lab.toml has unknown key 'calibraton'; allowed: name, "),
        ("speed_scale = 0.2", "speed_scal = 0.2", r": \[safety\] has unknown key 'speed_scal'; allowed: workspace_min, "),
        ("[camera]\n", "[camera]\nexposure = 3\n", r": \[camera\] has unknown key 'exposure'; allowed: driver, serial, "),
    ],
)
def test_unknown_keys_are_refused_in_every_table(tmp_path, old, new, message):
    with pytest.raises(OgrgError, match=message):
        load_config(rig_file(tmp_path, RIG.replace(old, new)))


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("coil = 0", 'port = "502"\ncoil = 0', r"\[gripper\] port must be an integer, got '502'$"),
        ('host = "172.16.0.2"', "host = 172", r"\[arm\] host must be a string, got 172$"),
        ('[arm]\ndriver = "franky"', '[arm]\ndriver = "franky"\nrealtime = "off"',
         r'\[arm\] realtime must be one of "enforce", "ignore", got "off"$'),
        ("speed_scale = 0.2", "speed_scale = true", r"\[safety\] speed_scale must be a number, got True$"),
        ("speed_scale = 0.2", "workspace_min = [0.2, 0.0]", r"workspace_min must be a list of 3 numbers, got \[0.2, 0.0\]$"),
        ('name = "lab-panda"', 'name = "lab-panda"\nhome_q = "home"', r"home_q must be a list of numbers, got 'home'$"),
    ],
)
def test_a_value_of_the_wrong_type_is_refused_by_its_key(tmp_path, old, new, message):
    with pytest.raises(OgrgError, match=message) as exc:
        load_config(rig_file(tmp_path, RIG.replace(old, new)))
    assert str(exc.value).startswith(f"rig file {tmp_path / 'lab.toml'}")


def test_a_missing_key_or_driver_is_named(tmp_path):
    with pytest.raises(OgrgError, match=r"\[arm\] needs host \(a string\)$"):
        load_config(rig_file(tmp_path, RIG.replace('host = "172.16.0.2"\n', "")))
    with pytest.raises(OgrgError, match=r"\[camera\] needs a 'driver' entry"):
        load_config(rig_file(tmp_path, RIG.replace('driver = "realsense"\n', "")))
    with pytest.raises(OgrgError, match=r"needs name \(a string\)$"):
        load_config(rig_file(tmp_path, RIG.replace('name = "lab-panda"\n', "")))


def test_the_arm_takes_the_rigs_speed_scale_unless_it_sets_its_own(tmp_path):
    assert load_config(rig_file(tmp_path)).arm.config.speed_scale == 0.2
    own = RIG.replace('host = "172.16.0.2"', 'host = "172.16.0.2"\nspeed_scale = 0.05')
    assert load_config(rig_file(tmp_path, own)).arm.config.speed_scale == 0.05


def test_the_calibration_board_is_read_with_the_rig_file(tmp_path):
    path = rig_file(tmp_path, RIG + "[calibration_board]\nsquares_x = 6\nsquare_length = 0.025\nmarker_length = 0.018\n")
    config = load_config(path)
    assert config.calibration_board == CalibrationBoard(squares_x=6, square_length=0.025, marker_length=0.018)
    path.unlink()  # the calibration command reads no file of its own
    board = rig_board(config)
    assert isinstance(board, BoardSpec)
    assert (board.squares_x, board.squares_y, board.square_length, board.marker_length) == (6, 7, 0.025, 0.018)
    assert rig_board(load_config(rig_file(tmp_path))) == BoardSpec()


def test_a_bad_calibration_board_is_refused_with_the_file_named(tmp_path):
    with pytest.raises(OgrgError, match=r"\[calibration_board\] has unknown key 'squares'; allowed: squares_x, "):
        load_config(rig_file(tmp_path, RIG + "[calibration_board]\nsquares = 6\n"))
    with pytest.raises(OgrgError, match=r"\[calibration_board\]: board marker_length 0.04 m must be positive and "
                                        r"below square_length 0.03 m$"):
        load_config(rig_file(tmp_path, RIG + "[calibration_board]\nmarker_length = 0.04\n"))


def test_a_whole_rig_driver_takes_only_its_own_sections(tmp_path):
    with pytest.raises(OgrgError, match=r'driver = "sim" drives the whole rig; remove \[arm\], \[gripper\] '
                                        r'\(its own: \[camera\]\)$'):
        load_config(rig_file(tmp_path, 'driver = "sim"\n' + RIG))


def test_a_rig_of_device_drivers_takes_no_options(tmp_path):
    with pytest.raises(OgrgError, match=r"rig 'lab-panda' has one driver per device, which take no options \(given: seed\)"):
        open_rig(load_config(rig_file(tmp_path)), seed=1)


@pytest.mark.parametrize("path", sorted((EXAMPLE.parent).rglob("*.toml")), ids=lambda p: p.stem)
def test_every_rig_file_in_the_repository_loads_and_a_simulated_one_sees_the_workspace(path):
    from ogrg_robot.sim.camera import SimCameraConfig, sees_workspace

    config = load_config(path)
    camera = config.driver_sections.get("camera")
    if not config.is_real:
        camera = camera or SimCameraConfig()
        assert isinstance(camera, SimCameraConfig)
        assert sees_workspace(camera.intrinsics(), camera.pose()), path.name


def test_the_tool_obstacles_and_place_pose_are_read_with_the_rig_file(tmp_path):
    text = "place_q = [0.3, 0.2, 0.0, -2.2, 0.0, 2.4, 0.785]\n" + RIG + """
[tool]
flange_to_tcp_xyz = [0.0, 0.0, 0.19]
finger_length = 0.09
mass = 1.2
[[obstacles]]
name = "camera_stand"
shape = "cylinder"
position = [0.3, 0.55, 0.6]
radius = 0.03
length = 1.2
[[obstacles]]
name = "wall"
shape = "box"
position = [0.0, -0.7, 0.5]
size = [2.0, 0.05, 1.0]
"""
    config = load_config(rig_file(tmp_path, text.replace("[safety]\n", "[safety]\nclearance = 0.02\n")))
    assert config.tool is not None and config.tool.flange_to_tcp_xyz == (0.0, 0.0, 0.19)
    assert config.tool.mass == 1.2 and config.tool.opening == 0.08  # unset keys keep the Franka Hand's
    assert [o.name for o in config.obstacles] == ["camera_stand", "wall"]
    assert config.obstacles[1].size == (2.0, 0.05, 1.0)
    assert config.place_q == (0.3, 0.2, 0.0, -2.2, 0.0, 2.4, 0.785)
    assert config.workspace.clearance == 0.02
    assert load_config(rig_file(tmp_path)).tool is None  # no [tool]: the URDF's Franka Hand


@pytest.mark.parametrize("section, message", [
    ("[tool]\nlength = 0.2\n", "[tool] has unknown key 'length'"),
    ("[tool]\nfinger_length = 0.5\n", "finger_length 0.5 m is longer than the tool reaches"),
    ('[[obstacles]]\nname = "stand"\nshape = "cylinder"\nposition = [0.3, 0.5, 0.5]\nradius = 0.03\n',
     "a cylinder needs radius and length"),
    ('[[obstacles]]\nname = "stand"\nshape = "cone"\nposition = [0.3, 0.5, 0.5]\n', "shape must be"),
])
def test_a_bad_tool_or_obstacle_is_refused_by_name(tmp_path, section, message):
    with pytest.raises(OgrgError) as exc:
        load_config(rig_file(tmp_path, RIG + section))
    assert message in str(exc.value)
