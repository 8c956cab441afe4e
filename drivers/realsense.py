"""Intel RealSense RGB-D camera through pyrealsense2 (PyPI ``pyrealsense2``; needs libusb-1.0).

The driver opens the camera's depth and colour sensors directly (the same path for a USB
camera and for librealsense's ``software_device``), syncs their frames, aligns depth to
the colour image with ``rs.align`` and returns ``RGBDFrame``s in the colour camera's
geometry: intrinsics from the colour stream, metric depth from the device's depth scale,
and NaN where the sensor saw nothing (librealsense marks those 0). Every capture waits for
a frame newer than the call, up to ``timeout_s``, and says what to check when none comes.

``SoftwareRealSense`` is a software device that streams given images through the real
SDK, for tests and for replaying a recorded frame (``software = "frame.npz"`` in the rig
file's [camera] section).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from ogrg_robot.errors import DriverError, OgrgError
from ogrg_robot.hardware import Camera, CameraIntrinsics, RGBDFrame

MAX_DISTORTION = 0.05  # largest |coefficient| treated as an undistorted image (RGBDFrame has no distortion model)


def _import_rs():
    try:
        import pyrealsense2 as rs
    except ImportError as exc:
        raise OgrgError(
            f"the RealSense driver needs pyrealsense2 and the system library libusb-1.0 ({exc}): "
            "pip install 'ogrg-robot[realsense]' and apt-get install libusb-1.0-0"
        ) from None
    return rs


def _short(enum_value) -> str:
    return str(enum_value).rsplit(".", 1)[-1]  # format.rgb8 -> rgb8, stream.color -> color


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


@dataclass(frozen=True)
class RealSenseConfig:
    """``[camera]`` with ``driver = "realsense"``. ``software = "frame.npz"`` replays a recorded
    frame (``save_frame_npz``) through a software device instead of opening a camera; the size
    then defaults to the frame's and no warm-up frames are dropped."""

    serial: str | None = None  # rs-enumerate-devices lists it; None: the only camera plugged in
    width: int | None = None  # colour stream, default 640 x 480
    height: int | None = None
    fps: int = 30
    depth_width: int | None = None  # default: the colour stream's size
    depth_height: int | None = None
    timeout_s: float = 2.0
    warmup_frames: int | None = None  # default 10
    software: str | None = None


class RealSenseCamera(Camera):
    """A RealSense camera (found by ``serial``) or a given pyrealsense2 device.

    ``width`` x ``height`` @ ``fps`` is the colour stream, and the frame size returned;
    depth streams at ``depth_width`` x ``depth_height`` (default the same) and is aligned
    to colour. ``warmup_frames`` are dropped after connecting, while auto-exposure settles.
    """

    config_class: ClassVar[type[RealSenseConfig]] = RealSenseConfig

    def __init__(
        self,
        serial: str | None = None,
        width: int = 640,
        height: int = 480,
        fps: int = 30,
        depth_width: int | None = None,
        depth_height: int | None = None,
        timeout_s: float = 2.0,
        warmup_frames: int = 10,
        device: Any = None,
        software: "SoftwareRealSense | None" = None,
    ) -> None:
        self.serial = None if serial is None else str(serial)
        self.width, self.height, self.fps = int(width), int(height), int(fps)
        self.depth_width = int(depth_width) if depth_width else self.width
        self.depth_height = int(depth_height) if depth_height else self.height
        self.timeout_s = float(timeout_s)
        self.warmup_frames = int(warmup_frames)
        self.software = software
        self._device = software.device if software is not None else device
        self._rs = None
        self._sensors: list = []
        self._syncer = None
        self._align = None
        self._intrinsics: CameraIntrinsics | None = None
        self.depth_scale: float | None = None  # metres per depth unit, from the device
        self.distortion: list[float] = []

    @classmethod
    def from_config(cls, config: RealSenseConfig) -> RealSenseCamera:
        """The camera a rig file's [camera] describes; not yet connected."""
        replay = None if config.software is None else SoftwareRealSense.from_npz(config.software, fps=config.fps)
        width, height, warmup = (640, 480, 10) if replay is None else (replay.width, replay.height, 0)
        return cls(
            serial=config.serial,
            width=width if config.width is None else config.width,
            height=height if config.height is None else config.height,
            fps=config.fps,
            depth_width=config.depth_width,
            depth_height=config.depth_height,
            timeout_s=config.timeout_s,
            warmup_frames=warmup if config.warmup_frames is None else config.warmup_frames,
            software=replay,
        )

    @property
    def name(self) -> str:
        return f"RealSense {self.serial}" if self.serial else "RealSense camera"

    # ---- session ------------------------------------------------------------------------
    def connect(self) -> None:
        if self._syncer is not None:
            return
        rs = self._rs = _import_rs()
        device = self._device if self._device is not None else self._find_device(rs)
        try:
            serial = device.get_info(rs.camera_info.serial_number)
        except Exception:  # noqa: BLE001 - a software device may not register one
            serial = None
        self.serial = self.serial or serial
        depth_sensor, depth_profile = self._profile(rs, device, rs.stream.depth, rs.format.z16,
                                                    self.depth_width, self.depth_height)
        color_sensor, color_profile = self._profile(rs, device, rs.stream.color, rs.format.rgb8,
                                                    self.width, self.height)
        self.depth_scale = self._depth_scale(rs, depth_sensor)
        intr = color_profile.as_video_stream_profile().get_intrinsics()
        self.distortion = [float(c) for c in intr.coeffs]
        if intr.model != rs.distortion.none and max(abs(c) for c in self.distortion) > MAX_DISTORTION:
            raise DriverError(
                f"{self.name}'s colour stream is distorted ({intr.model}, {self.distortion}); this driver returns "
                "undistorted pinhole frames only; use a camera or stream without lens distortion"
            )
        self._intrinsics = CameraIntrinsics(
            fx=float(intr.fx), fy=float(intr.fy), cx=float(intr.ppx), cy=float(intr.ppy),
            width=int(intr.width), height=int(intr.height),
        )
        syncer = rs.syncer()
        try:
            if depth_sensor == color_sensor:
                depth_sensor.open([depth_profile, color_profile])
                self._sensors = [depth_sensor]
            else:
                depth_sensor.open(depth_profile)
                color_sensor.open(color_profile)
                self._sensors = [depth_sensor, color_sensor]
            for sensor in self._sensors:
                sensor.start(syncer)
        except Exception as exc:  # noqa: BLE001
            self._close_sensors()
            raise DriverError(f"could not start {self.name}'s streams ({_one_line(exc)}); is another program using it?") from None
        self._syncer = syncer
        # Depth already in the colour camera's geometry (a replayed frame) needs no alignment;
        # rs.align would only add rounding gaps to it.
        self._align = None if _same_geometry(depth_profile, color_profile) else rs.align(rs.stream.color)
        if self.software is not None:
            self.software.start_streaming()
        try:
            for _ in range(self.warmup_frames):
                self._next_frameset()
        except BaseException:
            self.disconnect()
            raise

    def _find_device(self, rs):
        try:
            devices = list(rs.context().query_devices())
        except Exception as exc:  # noqa: BLE001
            raise DriverError(f"librealsense could not list cameras ({_one_line(exc)}); check libusb and udev rules") from None
        serials = [d.get_info(rs.camera_info.serial_number) for d in devices]
        if self.serial is not None:
            if self.serial in serials:
                return devices[serials.index(self.serial)]
            raise DriverError(
                f"no RealSense camera with serial {self.serial} (found: {', '.join(serials) or 'none'}); check the USB 3 "
                "cable, or set [camera] serial to one found (rs-enumerate-devices lists them)"
            )
        if len(devices) == 1:
            return devices[0]
        if not devices:
            raise DriverError("no RealSense camera found; plug it into a USB 3 port (rs-enumerate-devices lists cameras)")
        raise DriverError(f"several RealSense cameras found ({', '.join(serials)}); set [camera] serial to one of them")

    def _profile(self, rs, device, stream, fmt, width: int, height: int):
        offered = []
        for sensor in device.query_sensors():
            for profile in sensor.get_stream_profiles():
                if profile.stream_type() != stream or not profile.is_video_stream_profile():
                    continue
                video = profile.as_video_stream_profile()
                offered.append(f"{video.width()}x{video.height()}@{profile.fps()} {_short(profile.format())}")
                if (profile.format() == fmt and video.width() == width and video.height() == height
                        and profile.fps() == self.fps):
                    return sensor, profile
        raise DriverError(
            f"{self.name} offers no {width}x{height}@{self.fps} {_short(fmt)} {_short(stream)} stream (offered: "
            f"{', '.join(sorted(set(offered))) or 'none'}); change width/height/fps in [camera]"
        )

    def _depth_scale(self, rs, depth_sensor) -> float:
        try:
            scale = float(depth_sensor.as_depth_sensor().get_depth_scale())
        except Exception:  # noqa: BLE001 - fall back to the option, which every depth sensor has
            scale = float(depth_sensor.get_option(rs.option.depth_units))
        if not scale > 0:
            raise DriverError(f"{self.name} reports a depth scale of {scale}; it cannot be used")
        return scale

    def disconnect(self) -> None:
        if self.software is not None:
            self.software.stop_streaming()
        self._close_sensors()
        self._syncer = None
        self._align = None

    def _close_sensors(self) -> None:
        for sensor in self._sensors:
            for action in (sensor.stop, sensor.close):
                try:
                    action()
                except Exception:  # noqa: BLE001 - a sensor that never started cannot stop
                    pass
        self._sensors = []

    # ---- frames -------------------------------------------------------------------------
    @property
    def intrinsics(self) -> CameraIntrinsics:
        if self._intrinsics is None:
            raise DriverError(f"{self.name} is not connected; its intrinsics come from the device (call connect())")
        return self._intrinsics

    def _next_frameset(self, deadline: float | None = None):
        """The next frameset holding both depth and colour, or DriverError when none comes in time."""
        if self._syncer is None:
            raise DriverError(f"{self.name} is not connected; call connect() first")
        deadline = deadline if deadline is not None else time.monotonic() + self.timeout_s
        while True:
            remaining_ms = int(max(0.0, deadline - time.monotonic()) * 1000)
            ok, frames = self._syncer.try_wait_for_frames(remaining_ms) if remaining_ms > 0 else (False, None)
            if not ok:
                raise DriverError(
                    f"{self.name} sent no frames for {self.timeout_s:g} s; check the USB 3 cable and port, that no "
                    "other program uses the camera, then reconnect (unplug and replug if it persists)"
                )
            fs = frames.as_frameset()
            if fs.get_depth_frame() and fs.get_color_frame():
                return fs
            # a lone depth or colour frame: its partner was dropped; wait for the next pair

    def capture(self) -> RGBDFrame:
        """A frame taken after this call began: aligned depth (NaN = no reading) and colour."""
        if self._syncer is None:
            raise DriverError(f"{self.name} is not connected; call connect() first")
        while self._syncer.poll_for_frames():  # drop what queued up before the call
            pass
        fs = self._next_frameset()
        aligned = self._align.process(fs).as_frameset() if self._align is not None else fs
        depth_frame, color_frame = aligned.get_depth_frame(), aligned.get_color_frame()
        depth_raw = np.asanyarray(depth_frame.get_data())
        rgb = np.array(color_frame.get_data(), dtype=np.uint8, copy=True)
        expected = (self.intrinsics.height, self.intrinsics.width)
        if depth_raw.shape != expected or rgb.shape != (*expected, 3):
            raise DriverError(f"{self.name} returned frames of {depth_raw.shape} and {rgb.shape}, expected {expected}")
        depth = depth_raw.astype(np.float32) * np.float32(self.depth_scale)
        depth[depth_raw == 0] = np.nan  # no reading, and pixels the depth camera does not see
        return RGBDFrame(rgb=rgb, depth=depth, intrinsics=self.intrinsics, T_base_camera=np.array(self.T_base_camera,
                         dtype=float, copy=True), timestamp=time.time())


def _same_geometry(depth_profile, color_profile) -> bool:
    d = depth_profile.as_video_stream_profile().get_intrinsics()
    c = color_profile.as_video_stream_profile().get_intrinsics()
    same_pinhole = (d.width, d.height) == (c.width, c.height) and np.allclose(
        [d.fx, d.fy, d.ppx, d.ppy, *d.coeffs], [c.fx, c.fy, c.ppx, c.ppy, *c.coeffs], rtol=0.0, atol=1e-6)
    if not same_pinhole:
        return False
    try:
        extrinsics = depth_profile.get_extrinsics_to(color_profile)
    except Exception:  # noqa: BLE001 - unknown extrinsics: let rs.align decide
        return False
    return bool(np.allclose(extrinsics.rotation, np.eye(3).ravel(), atol=1e-9)
                and np.allclose(extrinsics.translation, 0.0, atol=1e-9))


# ---------------------------------------------------------------------------------------- software device


def rs_intrinsics(intrinsics: CameraIntrinsics):
    rs = _import_rs()
    intr = rs.intrinsics()
    intr.width, intr.height = intrinsics.width, intrinsics.height
    intr.fx, intr.fy, intr.ppx, intr.ppy = intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy
    intr.model = rs.distortion.none
    intr.coeffs = [0.0] * 5
    return intr


class SoftwareRealSense:
    """A librealsense ``software_device`` with a depth and a colour sensor that streams given images.

    ``T_color_depth`` (4x4) maps depth-camera points into the colour camera's frame (the
    extrinsics librealsense aligns with). ``push`` injects one synchronised pair;
    ``start_streaming`` pushes the current images at ``fps`` from a thread, like a camera.
    """

    def __init__(
        self,
        rgb: np.ndarray,
        depth_m: np.ndarray,
        color_intrinsics: CameraIntrinsics,
        depth_intrinsics: CameraIntrinsics | None = None,
        T_color_depth: np.ndarray | None = None,
        depth_units: float = 0.001,
        fps: int = 30,
        serial: str = "software-0",
    ) -> None:
        rs = _import_rs()
        self.color_intrinsics = color_intrinsics
        self.depth_intrinsics = depth_intrinsics or color_intrinsics
        self.depth_units = float(depth_units)
        self.fps = int(fps)
        self.width, self.height = color_intrinsics.width, color_intrinsics.height
        self.device = rs.software_device()
        self.device.register_info(rs.camera_info.serial_number, serial)
        self.device.register_info(rs.camera_info.name, "ogrg software RealSense")
        self._depth_sensor = self.device.add_sensor("Depth")
        self._color_sensor = self.device.add_sensor("Color")
        di, ci = self.depth_intrinsics, self.color_intrinsics
        self._depth_profile = self._add_stream(rs, self._depth_sensor, rs.stream.depth, rs.format.z16, 2, 1, di)
        self._color_profile = self._add_stream(rs, self._color_sensor, rs.stream.color, rs.format.rgb8, 3, 2, ci)
        self._depth_sensor.add_read_only_option(rs.option.depth_units, self.depth_units)
        T = np.eye(4) if T_color_depth is None else np.asarray(T_color_depth, dtype=float)
        extrinsics = rs.extrinsics()
        extrinsics.rotation = T[:3, :3].T.ravel().tolist()  # librealsense stores rotations column-major
        extrinsics.translation = T[:3, 3].tolist()
        self._depth_profile.register_extrinsics_to(self._color_profile, extrinsics)
        self._lock = threading.Lock()
        self._frame_number = 0
        self.set_images(rgb, depth_m)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _add_stream(self, rs, sensor, stream, fmt, bpp: int, uid: int, intrinsics: CameraIntrinsics):
        vs = rs.video_stream()
        vs.type, vs.fmt, vs.index, vs.uid = stream, fmt, 0, uid
        vs.width, vs.height, vs.fps, vs.bpp = intrinsics.width, intrinsics.height, self.fps, bpp
        vs.intrinsics = rs_intrinsics(intrinsics)
        return sensor.add_video_stream(vs).as_video_stream_profile()

    @classmethod
    def from_npz(cls, path: str | Path, fps: int = 30) -> "SoftwareRealSense":
        """Replay a frame written by ``save_frame_npz`` (rgb, depth in metres, intrinsics)."""
        path = Path(path)
        if not path.is_file():
            raise OgrgError(f"[camera] software = \"{path}\": no such file; record one with drivers.realsense.save_frame_npz")
        with np.load(path) as data:
            try:
                rgb, depth = data["rgb"], data["depth"]
                fx, fy, cx, cy = (float(data[k]) for k in ("fx", "fy", "cx", "cy"))
                intrinsics = CameraIntrinsics(fx, fy, cx, cy, int(rgb.shape[1]), int(rgb.shape[0]))
            except KeyError as exc:
                raise OgrgError(f"{path} lacks {exc}; it must hold rgb, depth, fx, fy, cx, cy (save_frame_npz)") from None
        return cls(rgb, depth, intrinsics, fps=fps, serial=f"replay-{path.stem}")

    def set_images(self, rgb: np.ndarray, depth_m: np.ndarray) -> None:
        rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
        depth_m = np.asarray(depth_m, dtype=np.float64)
        di, ci = self.depth_intrinsics, self.color_intrinsics
        if rgb.shape != (ci.height, ci.width, 3):
            raise ValueError(f"rgb must be {(ci.height, ci.width, 3)}, got {rgb.shape}")
        if depth_m.shape != (di.height, di.width):
            raise ValueError(f"depth must be {(di.height, di.width)}, got {depth_m.shape}")
        z16 = np.where(np.isfinite(depth_m), np.round(depth_m / self.depth_units), 0)
        with self._lock:
            self._rgb = rgb
            self._z16 = np.ascontiguousarray(np.clip(z16, 0, 65535).astype(np.uint16))

    def push(self) -> None:
        rs = _import_rs()
        with self._lock:
            self._frame_number += 1
            n, rgb, z16 = self._frame_number, self._rgb, self._z16
        timestamp_ms = n * 1000.0 / self.fps
        for sensor, profile, pixels, bpp in (
            (self._depth_sensor, self._depth_profile, z16, 2),
            (self._color_sensor, self._color_profile, rgb, 3),
        ):
            frame = rs.software_video_frame()
            frame.pixels = pixels
            frame.bpp = bpp
            frame.stride = pixels.shape[1] * bpp
            frame.timestamp = timestamp_ms
            frame.domain = rs.timestamp_domain.hardware_clock
            frame.frame_number = n
            frame.profile = profile
            if bpp == 2:
                frame.depth_units = self.depth_units
            sensor.on_video_frame(frame)

    def start_streaming(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._stream, daemon=True)
        self._thread.start()

    def _stream(self) -> None:
        period = 1.0 / self.fps
        next_time = time.monotonic()
        while not self._stop.is_set():
            self.push()
            next_time += period
            self._stop.wait(max(0.0, next_time - time.monotonic()))

    def stop_streaming(self) -> None:
        """Stop sending frames, as an unplugged camera does."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self._thread = None


def save_frame_npz(frame: RGBDFrame, path: str | Path) -> Path:
    """Record a frame (e.g. from the simulated camera) for ``software = "..."`` replay."""
    path = Path(path)
    k = frame.intrinsics
    np.savez_compressed(path, rgb=frame.rgb, depth=frame.depth.astype(np.float32), fx=k.fx, fy=k.fy, cx=k.cx, cy=k.cy)
    return path
