"""`ogrg rig check` on real-driver rig files whose devices are real protocol peers on loopback."""

from __future__ import annotations

from datetime import datetime, timedelta, timezone
from functools import partial

import numpy as np
import pytest
from loopback_peers import free_port
from typer.testing import CliRunner

from calibration.board import BoardSpec
from calibration.file import Calibration, Residuals, calibrated_pose, save_calibration
from drivers.realsense import save_frame_npz
from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import CameraIntrinsics, RGBDFrame
from ogrg_robot.rig import RigConfig, load_config, sim_config
from ogrg_robot.rig_check import CheckResult, Host, check_realtime, check_rig, format_report

K = CameraIntrinsics(fx=80.0, fy=80.0, cx=48.0, cy=36.0, width=96, height=72)
T_BASE_CAMERA = np.array([[0.0, -1.0, 0.0, 0.5], [-1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.9], [0, 0, 0, 1.0]])
FR3_HOME = (0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785)


def rt_host(folder, flag: str | None = "1", rtprio: int = 99, version: str = "#1 SMP PREEMPT_DYNAMIC") -> Host:
    """A computer whose /sys/kernel/realtime says ``flag`` (None: no such file) and whose rtprio limit is ``rtprio``."""
    path = folder / "realtime"
    if flag is not None:
        path.write_text(flag + "\n")
    return Host(realtime_file=path, kernel_version=lambda: version, rtprio_limit=lambda: rtprio,
                is_root=lambda: False)


def check(config: RigConfig, host: Host | None = None) -> list[CheckResult]:
    """The check as `ogrg rig check` runs it: with the calibration the rig's trials would use (on a computer set
    up for real time unless ``host`` says otherwise)."""
    if host is None:
        host = rt_host(config.source.parent) if config.source is not None else None
    return check_rig(config, calibration=partial(calibrated_pose, config), host=host)


def _frame_file(tmp_path) -> str:
    depth = np.full((K.height, K.width), 0.9, np.float32)
    depth[:5] = np.nan
    rgb = np.full((K.height, K.width, 3), 120, np.uint8)
    frame = RGBDFrame(rgb=rgb, depth=depth, intrinsics=K, T_base_camera=np.eye(4), timestamp=0.0)
    return str(save_frame_npz(frame, tmp_path / "frame.npz"))


def _calibration_file(tmp_path, rig: str = "loopback-fr3", age_days: float = 1.0) -> str:
    cal = Calibration(
        rig=rig, T_base_camera=T_BASE_CAMERA, intrinsics=K, board=BoardSpec(), method="PARK",
        residuals=Residuals(reprojection_px=0.3, pnp_reprojection_px=0.2, spread_mm=0.5, spread_deg=0.05),
        sample_count=15, created=datetime.now(timezone.utc) - timedelta(days=age_days),
    )
    return str(save_calibration(cal, tmp_path / "calibration.toml"))


def _rig_file(tmp_path, *, arm_host: str, modbus_port: int, camera: str, calibration: str | None,
              arm_driver: str = "franky", home_q=FR3_HOME) -> str:
    lines = ['name = "loopback-fr3"']
    if calibration is not None:
        lines.append(f'calibration = "{calibration}"')
    lines += [
        f"home_q = {list(home_q)}",
        "[arm]", f'driver = "{arm_driver}"', f'host = "{arm_host}"', 'model = "fr3"', 'realtime = "ignore"',
        "[gripper]", 'driver = "dhas-modbus"', 'host = "127.0.0.1"', f"port = {modbus_port}", "coil = 2",
        "pressure_switch = 1", "timeout_s = 0.5",
        "[camera]", 'driver = "realsense"', f'software = "{camera}"', "timeout_s = 1.0",
        "[safety]", "speed_scale = 0.1",
    ]
    path = tmp_path / "rig.toml"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


@pytest.mark.slow
def test_a_working_rig_reads_every_device_and_moves_nothing(tmp_path, sim, modbus):
    modbus.set_coil(2, True)  # the gripper is closed ...
    modbus.set_input(1, True)  # ... on something
    config = load_config(_rig_file(tmp_path, arm_host=sim.host, modbus_port=modbus.port,
                                   camera=_frame_file(tmp_path), calibration=_calibration_file(tmp_path)))
    results = check(config)
    by_name = {r.name: r for r in results}
    assert [r.name for r in results] == ["safety", "realtime", "arm", "gripper", "camera", "end-effector", "camera-usb",
                                         "calibration"]
    assert all(r.ok for r in results), format_report(results, config)
    assert [r.name for r in results if r.warning] == ["camera-usb"], format_report(results, config)
    assert by_name["realtime"].detail.startswith(f"PREEMPT_RT kernel ({tmp_path / 'realtime'} = 1;")
    # franky-sim reports the Franka Hand's end-effector, as Desk does for it: a rig without [tool] plans with that
    assert by_name["end-effector"].detail == ("Desk: 0.730 kg, flange to end-effector z 0.1034 m: matches the Franka "
                                              "Hand (no [tool] in the rig file)")
    assert by_name["camera-usb"].detail == "not checked: the device reports no USB type (a software device)"
    assert by_name["arm"].detail.startswith("franky: fr3 at q = [")
    assert "closed" in by_name["gripper"].detail and "holding something" in by_name["gripper"].detail
    assert "96x72" in by_name["camera"].detail and "93% of pixels with depth (median 0.90 m)" in by_name["camera"].detail
    assert by_name["calibration"].detail == f"camera pose from {tmp_path / 'calibration.toml'}, made at 96x72"
    assert modbus.coil(2) is True  # a check never switches the valve
    report = format_report(results, config)
    assert report.splitlines()[0].startswith("rig 'loopback-fr3'")
    assert report.splitlines()[-1] == "all 8 checks passed"


def test_unreachable_devices_fail_each_with_a_fix(tmp_path):
    config = load_config(_rig_file(tmp_path, arm_host="127.250.250.250", modbus_port=free_port(),
                                   camera=str(tmp_path / "missing.npz"), calibration=None))
    results = check(config)
    by_name = {r.name: r for r in results}
    for name in ("arm", "gripper", "camera", "calibration"):
        assert not by_name[name].ok and by_name[name].fix, name
    assert "could not connect to the fr3 at 127.250.250.250" in by_name["arm"].detail
    assert "FCI is activated in Desk" in by_name["arm"].fix
    assert "no Modbus TCP server answers at 127.0.0.1" in by_name["gripper"].detail
    assert "missing.npz" in by_name["camera"].detail
    assert "has no calibration file" in by_name["calibration"].detail
    assert "ogrg calibrate --rig" in by_name["calibration"].fix
    report = format_report(results, config)
    assert report.count("fix: ") == 4
    assert by_name["end-effector"].detail == "not checked: the arm did not connect"
    assert by_name["camera-usb"].detail == "not checked: the camera did not connect"
    assert report.splitlines()[-1].startswith("4 of 8 checks passed; fix arm, gripper, camera, calibration")


def test_an_unknown_driver_names_the_installed_ones(tmp_path):
    path = _rig_file(tmp_path, arm_host="127.0.0.1", arm_driver="kuka", modbus_port=free_port(),
                     camera=_frame_file(tmp_path), calibration=None)
    with pytest.raises(OgrgError, match=r"^no arm driver named 'kuka' \(installed: franky\); check the rig file's "):
        load_config(path)


def test_a_section_the_driver_cannot_build_fails_its_check(tmp_path):
    path = _rig_file(tmp_path, arm_host="127.0.0.1", modbus_port=free_port(), camera=_frame_file(tmp_path),
                     calibration=None)
    with open(path) as f:
        text = f.read()
    with open(path, "w") as f:
        f.write(text.replace("coil = 2", "coil = 2\nregister = 3"))  # a valve has one address, not two
    config = load_config(path)
    gripper = {r.name: r for r in check(config)}["gripper"]
    assert not gripper.ok and "exactly one of coil = N or register = N" in gripper.detail
    assert gripper.fix == f"fix [gripper] in {path}"


def test_a_home_pose_outside_the_arm_models_limits_fails(tmp_path, sim, modbus):
    panda_only_home = (0.0, -0.3, 0.0, -2.2, 0.0, 0.3, 0.785)  # joint 6 at 0.3 rad: fine on a Panda, not an FR3
    config = load_config(_rig_file(tmp_path, arm_host=sim.host, modbus_port=modbus.port, camera=_frame_file(tmp_path),
                                   calibration=_calibration_file(tmp_path), home_q=panda_only_home))
    arm = {r.name: r for r in check(config)}["arm"]
    assert not arm.ok and "home_q joint 6 (0.300 rad) is outside the fr3 limits" in arm.detail
    assert "set home_q" in arm.fix


def test_a_calibration_for_another_rig_is_a_warning(tmp_path, sim, modbus):
    config = load_config(_rig_file(tmp_path, arm_host=sim.host, modbus_port=modbus.port, camera=_frame_file(tmp_path),
                                   calibration=_calibration_file(tmp_path, rig="other-rig", age_days=40)))
    cal = {r.name: r for r in check(config)}["calibration"]
    assert cal.ok and cal.status == "warn"
    assert "40 days old" in cal.warning and "made for rig 'other-rig'" in cal.warning


def test_the_simulated_rig_checks_out():
    results = check(sim_config())
    assert all(r.ok and not r.warning for r in results), format_report(results)
    assert [r.name for r in results] == ["safety", "arm", "gripper", "camera", "calibration"]


def test_without_a_calibration_source_the_calibration_is_not_checked():
    cal = check_rig(sim_config())[-1]
    assert (cal.name, cal.ok, cal.detail) == ("calibration", True, "not checked") and cal.warning


def test_cli_exit_code_says_whether_the_rig_is_ready(tmp_path, sim, modbus):
    from ogrg_robot.cli import app

    good = _rig_file(tmp_path, arm_host=sim.host, modbus_port=modbus.port, camera=_frame_file(tmp_path),
                     calibration=_calibration_file(tmp_path))
    result = CliRunner().invoke(app, ["rig", "check", good])
    assert result.exit_code == 0, result.output
    assert "all 8 checks passed" in result.output
    bad_dir = tmp_path / "bad"
    bad_dir.mkdir()
    bad = _rig_file(bad_dir, arm_host=sim.host, modbus_port=free_port(), camera=_frame_file(bad_dir),
                    calibration=_calibration_file(bad_dir))
    result = CliRunner().invoke(app, ["rig", "check", bad])
    assert result.exit_code == 1
    assert "FAIL  gripper" in result.output and "fix: " in result.output


def _example_rig_on_loopback(tmp_path, arm_host: str, modbus_port: int) -> RigConfig:
    """rigs/example-panda.toml as shipped, its devices pointed at loopback peers (franky-sim, pymodbus, a replayed
    frame): its [tool], [[obstacles]], [safety] and the rest as a lab would copy them."""
    from dataclasses import replace
    from pathlib import Path

    from ogrg_robot.rig import DeviceSpec

    config = load_config(Path(__file__).parents[1] / "rigs" / "example-panda.toml")
    # franky-sim is an FR3 on a computer without real time: only the addresses, the model and realtime change
    config.arm = DeviceSpec("franky", replace(config.arm.config, host=arm_host, model="fr3", realtime="ignore"))
    config.home_q = FR3_HOME
    config.gripper = DeviceSpec("dhas-modbus", replace(config.gripper.config, host="127.0.0.1", port=modbus_port))
    config.camera = DeviceSpec("realsense", replace(config.camera.config, serial=None, software=_frame_file(tmp_path)))
    return config


@pytest.mark.slow
def test_the_example_rig_reports_the_realtime_kernel_and_refuses_a_desk_end_effector_unlike_its_tool(
        tmp_path, sim, modbus):
    config = _example_rig_on_loopback(tmp_path, sim.host, modbus.port)
    results = check(config, rt_host(tmp_path, flag="0", rtprio=0))
    by_name = {r.name: r for r in results}
    report = format_report(results, config)
    realtime = by_name["realtime"]
    assert realtime.ok and realtime.status == "warn", report  # realtime = "ignore" here: said, not refused
    assert realtime.detail.startswith("not a real-time (PREEMPT_RT) kernel; the real-time priority limit is 0, "
                                      f"libfranka needs 99 ({tmp_path / 'realtime'} = 0;")
    assert "rtprio 99" in realtime.warning
    ee = by_name["end-effector"]
    assert not ee.ok, report
    assert ee.detail == ("Desk's end-effector differs from [tool]: mass: Desk 0.730 kg, [tool] 1.200 kg; centre of "
                         "mass: Desk [-0.01, 0.0, 0.03] m, [tool] [0.0, 0.0, 0.06] m; flange to end-effector: Desk "
                         "[0.0, 0.0, 0.1034] m, [tool] [0.0, 0.0, 0.19] m")
    assert "Settings > End effector" in ee.fix
    assert by_name["camera-usb"].detail.startswith("not checked:")
    assert "FAIL  end-effector" in report


def test_the_realtime_check_reads_the_kernel_flag_and_the_priority_limit(tmp_path):
    config = load_config(_rig_file(tmp_path, arm_host="127.0.0.1", modbus_port=free_port(), camera="x.npz",
                                   calibration=None))
    from dataclasses import replace

    from ogrg_robot.rig import DeviceSpec

    assert check_realtime(config, rt_host(tmp_path, "1", 99)).status == "ok"
    assert check_realtime(config, rt_host(tmp_path, None, 99, version="#1 SMP PREEMPT_RT Mon")).status == "ok"
    config.arm = DeviceSpec("franky", replace(config.arm.config, realtime="enforce"))
    refused = check_realtime(config, rt_host(tmp_path, "0", 99))
    assert not refused.ok and refused.detail.startswith("not a real-time (PREEMPT_RT) kernel (")
    assert refused.fix.startswith("boot a PREEMPT_RT kernel")
    low = check_realtime(config, rt_host(tmp_path, "1", 0))
    assert not low.ok and "the real-time priority limit is 0, libfranka needs 99" in low.detail
    assert "limits.conf" in low.fix
