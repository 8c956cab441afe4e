"""`ogrg rig check FILE`: connect to each device of a rig, read one state from each, say what to fix.

Every check runs whatever the others found, and nothing here moves the robot or switches
the gripper: the arm's joints, the gripper's last state (and pressure switch) and one
camera frame are read, and the calibration file and safety settings are checked.

For a franky arm it also checks this computer's real-time setup itself (libfranka 0.9.x
only finds a missing one at the first motion) and compares the rig file's ``[tool]`` with
the end-effector configured in Desk, as the robot reports it (mass, centre of mass,
flange-to-end-effector transform); for a RealSense camera, its USB type and firmware. A
check that cannot be made says so and why.
"""

from __future__ import annotations

import os
import resource
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, TypeVar

import numpy as np

from ogrg_robot.errors import DriverError, OgrgError
from ogrg_robot.hardware import Arm, Camera, Gripper
from ogrg_robot.rig import CameraCalibration, DeviceKind, Rig, RigConfig, build_device, device_spec, open_rig

# Where the calibration comes from: given a warn function, the calibrated pose (None: the
# camera's own), or OgrgError saying why there is none. The command layer passes
# ``functools.partial(calibration.file.calibrated_pose, config)``.
CalibrationSource = Callable[[Callable[[str], None]], CameraCalibration | None]
D = TypeVar("D", Arm, Gripper, Camera)

# What to look at when a device cannot be reached, by kind: after the hint in the error itself.
DEVICE_FIXES = {
    "arm": "do what the message says; else check that the robot is powered, its brakes are open, FCI is activated "
           "in Desk and [arm] host is the robot's FCI address (ping it)",
    "gripper": "do what the message says; else check the valve terminal's power and network (or the relay board's "
               "USB port) and the addresses in [gripper] (docs/real-rig.md, 'Wiring the valve')",
    "camera": "do what the message says; else check the camera's USB 3 cable and port and [camera] serial "
              "(rs-enumerate-devices lists cameras), and close other programs that use it",
}
MIN_VALID_DEPTH = 0.5  # fraction of pixels with a depth reading below which a frame is suspect
HIGH_SPEED_SCALE = 0.3  # a real rig's first runs should stay below this
RT_PRIORITY = 99  # libfranka runs its control thread at SCHED_FIFO's highest priority: the rtprio limit must allow it
# How far Desk's end-effector may differ from [tool] before the check refuses (Desk rounds what it is given).
EE_MASS_TOLERANCE = 0.05  # kg
EE_POSITION_TOLERANCE = 0.005  # m: the flange-to-end-effector translation, and the centre of mass
EE_ROTATION_TOLERANCE_DEG = 2.0


def _rtprio_limit() -> int:
    soft, _hard = resource.getrlimit(resource.RLIMIT_RTPRIO)
    return RT_PRIORITY if soft == resource.RLIM_INFINITY else int(soft)


@dataclass(frozen=True)
class Host:
    """Where the real-time checks look; tests point them at files of their own."""

    realtime_file: Path = Path("/sys/kernel/realtime")  # "1" on a PREEMPT_RT kernel
    kernel_version: Callable[[], str] = field(default=lambda: os.uname().version)
    rtprio_limit: Callable[[], int] = _rtprio_limit  # RLIMIT_RTPRIO of this process
    is_root: Callable[[], bool] = field(default=lambda: os.geteuid() == 0)


@dataclass
class CheckResult:
    """One line of the report. ``ok`` False is a failure (with a ``fix``); ``warning`` flags a doubt."""

    name: str
    ok: bool
    detail: str
    fix: str = ""
    warning: str = ""

    @property
    def status(self) -> str:
        if not self.ok:
            return "FAIL"
        return "warn" if self.warning else "ok"


def check_rig(config: RigConfig, calibration: CalibrationSource | None = None,
              host: Host | None = None) -> list[CheckResult]:
    """Check every device and setting of ``config``, and the calibration ``calibration`` gives; never raises
    for what it finds. Without ``calibration`` the calibration is reported as not checked."""
    results = [_check_safety(config)]
    franky_arm = config.arm is not None and config.arm.driver == "franky"
    if franky_arm:
        results.append(check_realtime(config, host or Host()))
    rig: Rig | None = None
    devices: list[Arm | Gripper | Camera] = []
    camera: Camera | None = None
    if config.driver is not None:
        rig, whole = _check_whole_rig(config)
        results += whole
        camera = None if rig is None else rig.camera
    else:
        arm_result, arm = _check_device("arm", config, lambda: build_device("arm", device_spec(config, "arm")),
                                        _read_arm)
        gripper_result, gripper = _check_device(
            "gripper", config, lambda: build_device("gripper", device_spec(config, "gripper")), _read_gripper)
        camera_result, camera = _check_device(
            "camera", config, lambda: build_device("camera", device_spec(config, "camera")), _read_camera)
        results += [arm_result, gripper_result, camera_result]
        devices = [d for d in (arm, gripper, camera) if d is not None]
        if franky_arm:
            results.append(check_end_effector(config, arm))
        if config.camera is not None and config.camera.driver == "realsense":
            results.append(check_realsense_usb(camera))
    try:
        results.append(_check_calibration(config, calibration, camera))
    finally:
        if rig is not None:
            rig.close()
        for device in devices:
            _disconnect(device)
    return results


def _disconnect(device: Arm | Gripper | Camera) -> None:
    try:
        device.disconnect()
    except Exception:  # noqa: BLE001 - closing must reach every device
        pass


def _check_device(kind: DeviceKind, config: RigConfig, build: Callable[[], D],
                  read: Callable[[D, RigConfig], CheckResult]) -> tuple[CheckResult, D | None]:
    """Build the device, connect, read one state. Returns the connected device, or None."""
    name = device_spec(config, kind).driver
    try:
        device = build()
    except OgrgError as exc:
        return CheckResult(kind, False, f"{name}: {exc}", f"fix [{kind}] in {config.source}"), None
    except Exception as exc:  # noqa: BLE001 - a driver's own bug, reported not raised
        return CheckResult(kind, False, f"{name}: could not build the device ({type(exc).__name__}: {exc})",
                           f"fix [{kind}] in {config.source}"), None
    try:
        device.connect()
    except Exception as exc:  # noqa: BLE001 - DriverError mostly, but report anything
        _disconnect(device)
        return CheckResult(kind, False, f"{name}: {_one_line(exc)}", DEVICE_FIXES[kind]), None
    try:
        result = read(device, config)
    except Exception as exc:  # noqa: BLE001
        _disconnect(device)
        return CheckResult(kind, False, f"{name}: connected, but reading its state failed: {_one_line(exc)}",
                           DEVICE_FIXES[kind]), None
    result.detail = f"{name}: {result.detail}"
    return result, device


def _check_whole_rig(config: RigConfig) -> tuple[Rig | None, list[CheckResult]]:
    try:
        rig = open_rig(config)
    except Exception as exc:  # noqa: BLE001
        return None, [CheckResult("rig", False, f"{config.driver}: {_one_line(exc)}",
                                  f"check the rig driver '{config.driver}'")]
    out = []
    reads: list[tuple[str, Callable[[], CheckResult]]] = [
        ("arm", lambda: _read_arm(rig.arm, config)),
        ("gripper", lambda: _read_gripper(rig.gripper, config)),
        ("camera", lambda: _read_camera(rig.camera, config)),
    ]
    for kind, read in reads:
        try:
            result = read()
            result.detail = f"{config.driver}: {result.detail}"
        except Exception as exc:  # noqa: BLE001
            result = CheckResult(kind, False, f"{config.driver}: reading its state failed: {_one_line(exc)}",
                                 DEVICE_FIXES[kind])
        out.append(result)
    return rig, out


def _read_arm(arm: Arm, config: RigConfig) -> CheckResult:
    from ogrg_robot.motion.limits import limits_for

    state = arm.joint_state()
    q = np.asarray(state.q, dtype=float)
    detail = f"{arm.model} at q = [{', '.join(f'{x:.3f}' for x in q)}] rad"
    limits = limits_for(arm.model)
    if not limits.contains(q, tol=1e-3):
        j = int(np.argmax(np.maximum(limits.q_lo - q, q - limits.q_hi)))
        return CheckResult("arm", False, f"{detail}: joint {j + 1} is outside the {arm.model} limits",
                           "is [arm] model right? (panda or fr3); move the arm into its limits in Desk")
    home = np.asarray(config.home_q, dtype=float)
    if not limits.contains(home):
        j = int(np.argmax(np.maximum(limits.q_lo - home, home - limits.q_hi)))
        return CheckResult("arm", False, f"{detail}; home_q joint {j + 1} ({home[j]:.3f} rad) is outside the "
                           f"{arm.model} limits [{limits.q_lo[j]:.3f}, {limits.q_hi[j]:.3f}]",
                           f"set home_q in {config.source} within the {arm.model}'s joint limits")
    distance = float(np.abs(q - home).max())
    return CheckResult("arm", True, f"{detail}, {distance:.2f} rad from home")


def _read_gripper(gripper: Gripper, config: RigConfig) -> CheckResult:
    name = gripper.describe()
    holding = gripper.holding()
    width = gripper.width()
    parts = [name, "closed" if gripper.is_closed else "open"]
    if width is not None:
        parts.append(f"width {width * 1000:.1f} mm")
    parts.append("no holding sensor" if holding is None else ("holding something" if holding else "holding nothing"))
    return CheckResult("gripper", True, ", ".join(parts))


def _read_camera(camera: Camera, config: RigConfig) -> CheckResult:
    frame = camera.capture()
    k = frame.intrinsics
    valid = np.isfinite(frame.depth)
    fraction = float(valid.mean())
    median = float(np.median(frame.depth[valid])) if valid.any() else float("nan")
    detail = (f"{k.width}x{k.height}, fx {k.fx:.1f} px, {fraction:.0%} of pixels with depth"
              + (f" (median {median:.2f} m)" if valid.any() else ""))
    if frame.rgb.shape != (k.height, k.width, 3) or frame.depth.shape != (k.height, k.width):
        return CheckResult("camera", False, f"{detail}; frame sizes {frame.rgb.shape} / {frame.depth.shape} do not "
                           "match the intrinsics", DEVICE_FIXES["camera"])
    if fraction < MIN_VALID_DEPTH:
        return CheckResult("camera", True, detail, warning="little valid depth: is the lens covered, or the table "
                           "closer than the camera's minimum range?")
    return CheckResult("camera", True, detail)


def check_realtime(config: RigConfig, host: Host) -> CheckResult:
    """A PREEMPT_RT kernel and a real-time priority limit that lets libfranka's control thread run."""
    enforce = bool(getattr(config.arm.config, "realtime", "enforce") == "enforce") if config.arm else True
    try:
        flag = host.realtime_file.read_text().strip()
    except OSError:
        flag = ""
    version = host.kernel_version()
    rt_kernel = flag == "1" or "PREEMPT_RT" in version
    detail = (f"{host.realtime_file} = {flag}" if flag else f"no {host.realtime_file}") + f"; kernel version {' '.join(version.split()[:3])}"
    problems, fixes = [], []
    if not rt_kernel:
        problems.append("not a real-time (PREEMPT_RT) kernel")
        fixes.append("boot a PREEMPT_RT kernel (docs/real-rig.md, 'Install')")
    limit = host.rtprio_limit()
    detail += f"; real-time priority limit {limit}"
    if limit < RT_PRIORITY and not host.is_root():
        problems.append(f"the real-time priority limit is {limit}, libfranka needs {RT_PRIORITY}")
        fixes.append(f"add your user to a 'realtime' group with '@realtime - rtprio {RT_PRIORITY}' in "
                     "/etc/security/limits.conf, then log in again")
    if not problems:
        return CheckResult("realtime", True, f"PREEMPT_RT kernel ({detail})")
    text = f"{'; '.join(problems)} ({detail})"
    if enforce:
        return CheckResult("realtime", False, text, "; ".join(fixes) + " (or, to look around without moving fast, "
                           "set [arm] realtime = \"ignore\")")
    return CheckResult("realtime", True, text, warning="[arm] realtime = \"ignore\": motions may stutter or abort "
                       "on this computer; " + "; ".join(fixes))


def _franky_state(arm: Arm | None) -> Any:
    """The franky robot state of a connected FrankyArm (None for any other arm)."""
    robot = getattr(arm, "_robot", None)  # FrankyArm's session; it has no public accessor for the whole state
    return None if robot is None else robot.state


def check_end_effector(config: RigConfig, arm: Arm | None) -> CheckResult:
    """The end-effector configured in Desk (the robot state's m_ee, F_x_Cee, F_T_EE) against the rig's [tool]."""
    from scipy.spatial.transform import Rotation

    from ogrg_robot.motion.geometry import FRANKA_HAND

    tool = config.tool or FRANKA_HAND
    ours = "[tool]" if config.tool is not None else "the Franka Hand (no [tool] in the rig file)"
    if arm is None:
        return CheckResult("end-effector", True, "not checked: the arm did not connect",
                           warning="run the check again once the arm connects")
    try:
        state = _franky_state(arm)
        if state is None:
            return CheckResult("end-effector", True, "not checked: the arm does not report its end-effector",
                               warning="compare Desk's end-effector settings with [tool] by hand")
        mass = float(state.m_ee)
        com = np.asarray(state.F_x_Cee, dtype=float)[:3]
        F_T_EE = np.asarray(state.F_T_EE.matrix, dtype=float)
    except (AttributeError, RuntimeError) as exc:
        return CheckResult("end-effector", True, f"not checked: reading the robot state failed ({exc})",
                           warning="compare Desk's end-effector settings with [tool] by hand")
    T_tool = tool.T_flange_tcp
    mismatches = []
    if abs(mass - tool.mass) > EE_MASS_TOLERANCE:
        mismatches.append(f"mass: Desk {mass:.3f} kg, {ours} {tool.mass:.3f} kg")
    if np.abs(com - np.asarray(tool.com)).max() > EE_POSITION_TOLERANCE:
        mismatches.append(f"centre of mass: Desk {np.round(com, 3).tolist()} m, {ours} {list(tool.com)} m")
    if np.abs(F_T_EE[:3, 3] - T_tool[:3, 3]).max() > EE_POSITION_TOLERANCE:
        mismatches.append(f"flange to end-effector: Desk {np.round(F_T_EE[:3, 3], 4).tolist()} m, "
                          f"{ours} {np.round(T_tool[:3, 3], 4).tolist()} m")
    angle = float(np.degrees(Rotation.from_matrix(F_T_EE[:3, :3].T @ T_tool[:3, :3]).magnitude()))
    if angle > EE_ROTATION_TOLERANCE_DEG:
        mismatches.append(f"flange-to-end-effector rotation differs by {angle:.1f} deg")
    detail = f"Desk: {mass:.3f} kg, flange to end-effector z {F_T_EE[2, 3]:.4f} m"
    if mismatches:
        return CheckResult("end-effector", False, f"Desk's end-effector differs from {ours}: " + "; ".join(mismatches),
                           "enter the rig file's [tool] (mass, centre of mass, flange-to-tool transform) in Desk under "
                           "Settings > End effector, or correct [tool] if Desk is right (docs/real-rig.md)")
    return CheckResult("end-effector", True, f"{detail}: matches {ours}")


def check_realsense_usb(camera: Camera | None) -> CheckResult:
    """The RealSense's USB link (3.x needed for depth and colour at 30 fps) and firmware against librealsense's."""
    if camera is None:
        return CheckResult("camera-usb", True, "not checked: the camera did not connect",
                           warning="run the check again once the camera connects")
    try:
        import pyrealsense2 as rs
    except ImportError:
        return CheckResult("camera-usb", True, "not checked: pyrealsense2 is not installed")
    device = getattr(camera, "_device", None)  # given or software devices; else find it by serial
    if device is None:
        serial = getattr(camera, "serial", None)
        found = [d for d in rs.context().query_devices() if d.get_info(rs.camera_info.serial_number) == serial]
        device = found[0] if found else None
    if device is None:
        return CheckResult("camera-usb", True, "not checked: the camera is not on this computer's USB")

    def info(key: Any) -> str | None:
        return str(device.get_info(key)) if device.supports(key) else None

    usb = info(rs.camera_info.usb_type_descriptor)
    firmware = info(rs.camera_info.firmware_version)
    recommended = info(rs.camera_info.recommended_firmware_version)
    if usb is None:
        return CheckResult("camera-usb", True, "not checked: the device reports no USB type (a software device)",
                           warning="on the real camera, `rs-enumerate-devices` shows 'Usb Type Descriptor': it must "
                           "be 3.x")
    detail = f"USB {usb}, firmware {firmware or 'unknown'}"
    if not usb.startswith("3"):
        return CheckResult("camera-usb", False, f"{detail}: a USB 2 link gives too little bandwidth for depth and colour",
                           "plug the camera into a USB 3 port with a USB 3 cable (blue port, short cable, no hub)")
    if firmware and recommended and _version(firmware) < _version(recommended):
        return CheckResult("camera-usb", True, detail, warning=f"librealsense recommends firmware {recommended}: "
                           "update it with `rs-fw-update`")
    return CheckResult("camera-usb", True, detail)


def _version(text: str) -> tuple[int, ...]:
    return tuple(int(part) for part in text.split(".") if part.isdigit())


def _check_safety(config: RigConfig) -> CheckResult:
    ws = config.workspace
    lo, hi = np.asarray(ws.lo, dtype=float), np.asarray(ws.hi, dtype=float)
    detail = (f"speed scale {config.speed_scale:.2f}, workspace [{', '.join(f'{x:.2f}' for x in lo)}] .. "
              f"[{', '.join(f'{x:.2f}' for x in hi)}] m, table at z = {ws.table_z:.3f} m")
    if np.any(lo >= hi):
        return CheckResult("safety", False, detail, "[safety] workspace_min must be below workspace_max on x, y and z")
    if ws.table_z > hi[2]:
        return CheckResult("safety", False, detail, "[safety] table_z lies above the workspace box: fix table_z")
    if config.is_real and config.speed_scale > HIGH_SPEED_SCALE:
        return CheckResult("safety", True, detail, warning=f"speed scale above {HIGH_SPEED_SCALE} on a real rig: "
                           "keep it low for the first runs")
    return CheckResult("safety", True, detail)


def _check_calibration(config: RigConfig, calibration: CalibrationSource | None, camera: Camera | None) -> CheckResult:
    if calibration is None:
        return CheckResult("calibration", True, "not checked", warning="no calibration source was given to the check")
    warnings: list[str] = []
    try:
        cal = calibration(warnings.append)
    except OgrgError as exc:
        source = config.source or "RIG.toml"
        return CheckResult("calibration", False, str(exc), f"run `ogrg calibrate --rig {source}`")
    if cal is None:
        return CheckResult("calibration", True, "none (the simulated camera's own pose)")
    detail = f"camera pose from {cal.source}" if cal.source is not None else "camera pose given"
    if cal.width is not None and cal.height is not None:
        detail += f", made at {cal.width}x{cal.height}"
        if camera is not None:
            try:
                k = camera.intrinsics
            except DriverError:  # a camera that did not connect: reported by the camera's own check
                k = None
            if k is not None and (k.width, k.height) != (cal.width, cal.height):
                warnings.append(f"made at {cal.width}x{cal.height}, the camera streams {k.width}x{k.height}: same "
                                "camera? recalibrate if not")
    return CheckResult("calibration", True, detail, warning="; ".join(warnings))


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if isinstance(exc, OgrgError) else f"{type(exc).__name__}: {text}"


def format_report(results: list[CheckResult], config: RigConfig | None = None) -> str:
    """A short, printable report: one line per check, a fix under each failure, a verdict."""
    lines = []
    if config is not None:
        lines.append(f"rig '{config.name}'" + (f" ({config.source})" if config.source else ""))
    width = max((len(r.name) for r in results), default=0)
    for r in results:
        lines.append(f"  {r.status:<4}  {r.name:<{width}}  {r.detail}")
        if not r.ok and r.fix:
            lines.append(f"  {'':<4}  {'':<{width}}  fix: {r.fix}")
        if r.warning:
            lines.append(f"  {'':<4}  {'':<{width}}  note: {r.warning}")
    failed = [r.name for r in results if not r.ok]
    if failed:
        lines.append(f"{len(results) - len(failed)} of {len(results)} checks passed; fix {', '.join(failed)} and run "
                     "`ogrg rig check` again")
    else:
        lines.append(f"all {len(results)} checks passed")
    return "\n".join(lines)
