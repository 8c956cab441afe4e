"""One rerun recording (.rrd) per trial: what the robot saw, decided, planned and did.

The recording id is the trial id, so a recording and its ledger row name each other.
Every trial gets its own ``rerun.RecordingStream`` (never the global one), so several
trials in one process do not mix. Time is the ``trial_time`` timeline: seconds since the
recorder was opened.

Entity paths (the constants below; replay and the tests read them back):

==========================================  ==================================================
``trial/metadata``                          TextDocument, JSON: trial id, rig, method,
                                            checkpoint, operator, ... (static)
``trial/instruction``                       TextDocument: the instruction and its kind
``trial/phases``                            TextLog: one line per finished phase
``trial/phase_durations/<phase>``           Scalars: each phase's duration, seconds
``trial/verdict``                           TextDocument, JSON (static, the last one wins)
``trial/events``                            TextLog: aborts and other notable events
``trial/grasp``                             TextDocument, JSON: the chosen PixelGrasp and
                                            T_base_tool, for replay
``world``                                   the robot base frame (z up)
``world/camera``                            Transform3D: T_base_camera
``world/camera/image``                      Pinhole: intrinsics, OpenCV axes (RDF)
``world/camera/image/rgb``                  Image
``world/camera/image/depth``                DepthImage, metres (NaN = no reading)
``world/camera/image/target_mask``          SegmentationImage: 1 = grounded target
``world/camera/image/grasp``                LineStrips2D + Points2D: grasp rectangle
``world/points``                            Points3D: the depth back-projected, coloured
``world/grasp``                             Transform3D: T_base_tool of the chosen grasp,
                                            with axes; ``world/grasp/gripper``: Arrows3D
``world/robot``                             the URDF (meshes, static joints at
                                            ``world/robot/tf_static``)
``world/robot/joints/<joint>``              Transform3D per moving joint, over time
``world/tool``                              Transform3D: measured tool pose (needs ``fk``)
``world/plan/tool_path/<i>_<label>``        LineStrips3D: planned tool path per segment
``world/executed/tool_path/<i>_<label>``    LineStrips3D: measured tool path per segment
``plan/q/joint<k>``                         Scalars: planned joint k (1..7), radians
``measured/q/joint<k>``                     Scalars: measured joint k (1..7), radians
``gripper/command``                         TextLog: "open" / "close"
``gripper/closed``                          Scalars: 1 closed, 0 open
``maps/score``                              Image (float): the grounder's score map
``maps/<name>``                             Image (float): other maps (affordance max over
                                            rotations, quality, angle, width, ...)
==========================================  ==================================================
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ogrg_robot.grasp.rectangles import JAW_SIZE_M
from ogrg_robot.hardware import JointState, JointTrajectory, RGBDFrame
from ogrg_robot.perception import Grounding, PixelGrasp

APPLICATION_ID = "ogrg"
TIMELINE = "trial_time"

METADATA = "trial/metadata"
INSTRUCTION = "trial/instruction"
PHASES = "trial/phases"
PHASE_DURATIONS = "trial/phase_durations"
VERDICT = "trial/verdict"
EVENTS = "trial/events"
GRASP_PARAMS = "trial/grasp"

WORLD = "world"
CAMERA = "world/camera"
IMAGE = "world/camera/image"
RGB = "world/camera/image/rgb"
DEPTH = "world/camera/image/depth"
TARGET_MASK = "world/camera/image/target_mask"
GRASP_2D = "world/camera/image/grasp"
POINTS = "world/points"
GRASP_POSE = "world/grasp"
GRASP_GRIPPER = "world/grasp/gripper"
ROBOT = "world/robot"
ROBOT_STATIC_TF = "world/robot/tf_static"
ROBOT_JOINTS = "world/robot/joints"
TOOL = "world/tool"
PLANNED_TOOL_PATH = "world/plan/tool_path"
EXECUTED_TOOL_PATH = "world/executed/tool_path"

PLANNED_JOINTS = "plan/q"
MEASURED_JOINTS = "measured/q"
GRIPPER_COMMAND = "gripper/command"
GRIPPER_CLOSED = "gripper/closed"

MAPS = "maps"
SCORE_MAP = "maps/score"

N_ARM_JOINTS = 7
POINT_STRIDE = 4  # back-project every 4th pixel: enough to see the scene, small files
MIN_JOINT_LOG_PERIOD_S = 0.005  # measured states are thinned to at most 200 Hz

Fk = Callable[[np.ndarray], np.ndarray]  # q (7,) -> T_base_tool (4, 4)


def joint_entity(root: str, k: int) -> str:
    """The scalar entity of joint ``k`` (0-based) under ``PLANNED_JOINTS`` or ``MEASURED_JOINTS``."""
    return f"{root}/joint{k + 1}"


def _slug(text: str) -> str:
    """An entity-path-safe name: letters, digits, '_' and '-'."""
    return re.sub(r"[^A-Za-z0-9_\-]+", "_", text).strip("_") or "unnamed"


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return str(value)


def to_json(value: Any) -> str:
    return json.dumps(value, default=_json_default, sort_keys=True)


def grasp_rectangle_px(grasp: PixelGrasp, fx: float, jaw_size_m: float = JAW_SIZE_M) -> np.ndarray:
    """(4, 2) corners (u, v) of the grasp in the image: opening along the closing direction.

    ``grasp.width`` is metres at ``grasp.depth``; it is projected with the focal length.
    """
    depth = grasp.depth if np.isfinite(grasp.depth) and grasp.depth > 0 else 1.0
    w_px = grasp.width * fx / depth
    h_px = jaw_size_m * fx / depth
    d = np.array([np.cos(grasp.angle), -np.sin(grasp.angle)])  # closing direction (du, dv)
    n = np.array([-d[1], d[0]])
    c = np.array([grasp.u, grasp.v])
    p1 = c - d * w_px / 2 - n * h_px / 2
    return np.stack([p1, p1 + n * h_px, p1 + n * h_px + d * w_px, p1 + d * w_px])


def _map_images(maps: dict[str, np.ndarray], prefix: str = "") -> dict[str, np.ndarray]:
    """2-D float images to log for each map: (N, H, W) stacks become their max over N."""
    images = {}
    for name, value in maps.items():
        array = np.asarray(value)
        if array.ndim == 2:
            images[_slug(prefix + name)] = array.astype(np.float32)
        elif array.ndim == 3:
            images[_slug(f"{prefix}{name}_max")] = array.max(axis=0).astype(np.float32)
    return images


DEFAULT_MAP_TABS = ("score", "affordance_max", "quality", "angle", "width_px")


def default_blueprint(map_names: tuple[str, ...] = DEFAULT_MAP_TABS):
    """Scene image | maps (tabs) | robot in 3-D, with joint curves and the log underneath."""
    import rerun.blueprint as rrb

    scene = rrb.Spatial2DView(name="scene", origin=IMAGE, contents=["+ $origin/**", f"- /{DEPTH}"])
    depth = rrb.Spatial2DView(name="depth", origin=IMAGE, contents=[f"+ /{DEPTH}", f"+ /{TARGET_MASK}", f"+ /{GRASP_2D}"])
    maps = [rrb.Spatial2DView(name=name, origin=f"{MAPS}/{name}") for name in map_names]
    world = rrb.Spatial3DView(name="robot", origin=WORLD)
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.Tabs(scene, depth),
                rrb.Tabs(*maps),
                world,
                column_shares=[1, 1, 1.4],
            ),
            rrb.Horizontal(
                rrb.TimeSeriesView(name="joints", origin="/", contents=[f"+ /{PLANNED_JOINTS}/**", f"+ /{MEASURED_JOINTS}/**"]),
                rrb.TimeSeriesView(name="gripper", origin=GRIPPER_CLOSED),
                rrb.TextLogView(name="log", origin="/", contents=["+ /trial/**", f"+ /{GRIPPER_COMMAND}"]),
                rrb.TextDocumentView(name="trial", origin="/trial", contents=[f"+ /{INSTRUCTION}", f"+ /{VERDICT}", f"+ /{METADATA}"]),
            ),
            row_shares=[3, 1],
        ),
        collapse_panels=False,
    )


@contextlib.contextmanager
def _package_path(folder: Path):
    """``folder`` on ROS_PACKAGE_PATH for a while.

    Meshes named package://<pkg>/... resolve against ROS_PACKAGE_PATH; a URDF shipped beside
    its meshes (pybullet_data's Panda: package://meshes/...) needs its own folder there.
    """
    previous = os.environ.get("ROS_PACKAGE_PATH")
    os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join(p for p in (str(folder), previous) if p)
    try:
        yield
    finally:
        if previous is None:
            os.environ.pop("ROS_PACKAGE_PATH", None)
        else:
            os.environ["ROS_PACKAGE_PATH"] = previous


class _UrdfAnimator:
    """The robot URDF in the recording, under ``ROBOT``, posed by joint values over time."""

    def __init__(self, urdf_path: Path, meshes: Literal["collision", "visual"]):
        import rerun as rr

        urdf_path = Path(urdf_path)
        if not urdf_path.is_file():
            raise FileNotFoundError(f"URDF not found: {urdf_path}")
        self.urdf_path = urdf_path
        self.tree = rr.urdf.UrdfTree.from_file_path(urdf_path, static_transform_entity_path=ROBOT_STATIC_TF)
        self.meshes = meshes
        moving = [j for j in self.tree.joints() if j.joint_type in ("revolute", "continuous")]
        self.arm_joints = moving[:N_ARM_JOINTS]
        self.finger_joints = [j for j in self.tree.joints() if j.joint_type == "prismatic"]

    def chunks(self):
        """The URDF's chunks, moved under ``ROBOT``; only one mesh set is kept (files stay small).

        Collision meshes of the Panda are ~0.3 MB against ~4.5 MB for the visual ones.
        """
        name = self.tree.name
        keep = f"/{name}/{self.meshes}_geometries/"
        with _package_path(self.urdf_path.parent):
            chunks = list(self.tree.stream())  # meshes are read here
        for chunk in chunks:
            path = chunk.entity_path
            if path.startswith(f"/{name}/"):
                if not path.startswith(keep):
                    continue
                rest = path[len(keep):]
                if rest.startswith("mesh/"):
                    rest = rest[len("mesh/"):]
                yield chunk.with_entity_path(f"/{ROBOT}/{rest}")
            elif path == f"/{name}":
                yield chunk.with_entity_path(f"/{ROBOT}")
            else:
                yield chunk

    @property
    def root_frame(self) -> str:
        return self.tree.root_link().name


class TrialRecorder:
    """Writes one .rrd per trial; ``close`` (or leaving the ``with`` block) leaves a valid file.

    ``metadata`` (rig, method, checkpoint hash, operator, ...) is stored as JSON. With a
    ``urdf_path`` the robot is drawn and animated from measured joint states; ``fk`` maps a
    joint vector to T_base_tool and adds tool paths and the tool pose.
    ``spawn_viewer`` also streams to a live rerun viewer (the file is written regardless).
    """

    def __init__(
        self,
        path: Path,
        trial_id: str,
        metadata: dict,
        urdf_path: Path | None = None,
        spawn_viewer: bool = False,
        fk: Fk | None = None,
        robot_meshes: Literal["collision", "visual"] = "collision",
    ):
        import rerun as rr

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.trial_id = trial_id
        self.fk = fk
        self._closed = False
        self._t0 = time.monotonic()
        self._t0_wall = time.time()
        self._motion_cursor = 0.0  # end of the last logged motion on the timeline
        self._plan_cursor = 0.0
        self._n_plans = 0
        self._n_executed = 0
        self._fingers_open: float | None = None
        self._fx: float | None = None  # focal length of the last frame, sizes the grasp drawing
        self._map_names: list[str] = []  # maps logged so far, in order, for the viewer's tabs

        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=trial_id)
        blueprint = default_blueprint()
        if spawn_viewer:
            try:
                rr.spawn(connect=False)
                self.rec.set_sinks(rr.GrpcSink(), rr.FileSink(str(self.path)), default_blueprint=blueprint)
            except Exception as exc:  # no display or no viewer binary: the file still matters most
                warnings.warn(f"rerun viewer not started ({exc}); recording to {self.path} only", stacklevel=2)
                self.rec.save(self.path, default_blueprint=blueprint)
        else:
            self.rec.save(self.path, default_blueprint=blueprint)
        self.rec.send_recording_name(trial_id)
        self.rec.log(WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.rec.log(METADATA, rr.TextDocument(to_json({"trial_id": trial_id, **metadata}), media_type="text/plain"), static=True)

        self._urdf: _UrdfAnimator | None = None
        if urdf_path is not None:
            self._urdf = _UrdfAnimator(Path(urdf_path), robot_meshes)
            self.rec.send_chunks(self._urdf.chunks())
            # The base frame is the world frame: connect the URDF's root link to it.
            self.rec.log(
                f"{ROBOT}/base",
                rr.Transform3D(parent_frame=f"tf#/{WORLD}", child_frame=self._urdf.root_frame),
                static=True,
            )
            if self._urdf.finger_joints:
                self._fingers_open = max(j.limit_upper for j in self._urdf.finger_joints)

    # -- time -----------------------------------------------------------------------------

    def now(self) -> float:
        """Seconds since the recorder was opened."""
        return time.monotonic() - self._t0

    def to_trial_time(self, t: float) -> float:
        """A time stamp from ``time.monotonic()``, ``time.time()`` or already on the trial timeline.

        Clock readings taken while the recorder was open are recognised by their range.
        """
        t = float(t)
        now_mono, now_wall = time.monotonic(), time.time()
        if self._t0 - 1.0 <= t <= now_mono + 1.0 and t > self.now() + 1.0:
            return t - self._t0
        if self._t0_wall - 1.0 <= t <= now_wall + 1.0:
            return t - self._t0_wall
        return t

    def _at(self, t: float | None = None) -> float:
        t = self.now() if t is None else float(t)
        self.rec.set_time(TIMELINE, duration=t)
        return t

    # -- perception -----------------------------------------------------------------------

    def log_frame(self, frame: RGBDFrame) -> None:
        """RGB, depth, intrinsics, camera pose and a coloured point cloud."""
        import rerun as rr

        self._at()
        K = frame.intrinsics
        self._fx = K.fx
        T = np.asarray(frame.T_base_camera, dtype=float)
        self.rec.log(CAMERA, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        self.rec.log(
            IMAGE,
            rr.Pinhole(image_from_camera=K.K, resolution=[K.width, K.height], camera_xyz=rr.ViewCoordinates.RDF),
        )
        self.rec.log(RGB, rr.Image(np.ascontiguousarray(frame.rgb, dtype=np.uint8)))
        self.rec.log(DEPTH, rr.DepthImage(np.ascontiguousarray(frame.depth, dtype=np.float32), meter=1.0))
        points, colors = _back_project(frame, POINT_STRIDE)
        self.rec.log(POINTS, rr.Points3D(points, colors=colors, radii=0.002))

    def log_instruction(self, text: str, kind: str | None = None) -> None:
        import rerun as rr

        self._at()
        body = text if not kind else f"{text}\n\nkind: {kind}"
        self.rec.log(INSTRUCTION, rr.TextDocument(body, media_type="text/plain"))
        self.rec.log(EVENTS, rr.TextLog(f"instruction ({kind or 'unknown'}): {text}", level="INFO"))

    def log_grounding(self, grounding: Grounding) -> None:
        """The target mask over the image, the score map and any grasp maps."""
        import rerun as rr

        self._at()
        self.rec.log(
            TARGET_MASK,
            rr.AnnotationContext([rr.AnnotationInfo(id=0, label="background", color=(0, 0, 0, 0)),
                                  rr.AnnotationInfo(id=1, label="target", color=(0, 255, 80, 120))]),
            static=True,
        )
        self.rec.log(TARGET_MASK, rr.SegmentationImage(np.asarray(grounding.mask).astype(np.uint8)))
        if grounding.score is not None:
            self._log_map("score", np.asarray(grounding.score, dtype=np.float32))
        for name, image in _map_images(grounding.maps).items():
            self._log_map(name, image)

    def log_grasp(self, grasp: PixelGrasp, T_base_tool: np.ndarray, fx: float | None = None) -> None:
        """The grasp drawn in the image and as a gripper pose in the base frame.

        ``fx`` (pixels) sizes the rectangle; it defaults to the last frame's focal length.
        """
        import rerun as rr

        self._at()
        fx = fx if fx is not None else (self._fx or 600.0)
        corners = grasp_rectangle_px(grasp, fx)
        jaws = [corners[[0, 1]], corners[[2, 3]]]
        self.rec.log(
            GRASP_2D,
            rr.LineStrips2D([np.vstack([corners, corners[:1]]), *jaws], colors=[(255, 200, 0), (255, 0, 0), (255, 0, 0)], radii=1.0),
            rr.Points2D([[grasp.u, grasp.v]], colors=[(255, 0, 0)], radii=3.0),
        )
        T = np.asarray(T_base_tool, dtype=float)
        self.rec.log(GRASP_POSE, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), rr.TransformAxes3D(0.08))
        half = grasp.width / 2
        # In the tool frame: z is the approach (pointing down), fingers close along y.
        self.rec.log(
            GRASP_GRIPPER,
            rr.Arrows3D(
                origins=[[0, 0, -0.12], [0, -half - 0.02, 0], [0, half + 0.02, 0]],
                vectors=[[0, 0, 0.1], [0, 0.02, 0], [0, -0.02, 0]],
                colors=[(0, 160, 255), (255, 0, 0), (255, 0, 0)],
                labels=["approach", "finger", "finger"],
            ),
        )
        params = {
            "u": grasp.u, "v": grasp.v, "angle": grasp.angle, "width": grasp.width,
            "depth": grasp.depth, "quality": grasp.quality, "T_base_tool": T,
        }
        self.rec.log(GRASP_PARAMS, rr.TextDocument(to_json(params), media_type="text/plain"))
        for name, image in _map_images(grasp.maps).items():
            self._log_map(name, image)

    def _log_map(self, name: str, image: np.ndarray) -> None:
        import rerun as rr

        if name not in self._map_names:
            self._map_names.append(name)
        self.rec.log(f"{MAPS}/{name}", rr.Image(image))

    # -- motion ---------------------------------------------------------------------------

    def log_plan(self, trajectories: list[JointTrajectory], fk: Fk | None = None) -> None:
        """Planned joint curves (placed on the timeline from now, segment after segment)."""
        import rerun as rr

        fk = fk or self.fk
        start = max(self.now(), self._plan_cursor)
        for trajectory in trajectories:
            times = start + np.asarray(trajectory.times, dtype=float)
            q = np.asarray(trajectory.q, dtype=float)
            self._send_joint_curves(PLANNED_JOINTS, times, q)
            if fk is not None and len(q):
                path = np.array([fk(qi)[:3, 3] for qi in q])
                label = _slug(trajectory.label or "segment")
                self._at(float(times[0]))
                self.rec.log(f"{PLANNED_TOOL_PATH}/{self._n_plans}_{label}", rr.LineStrips3D([path], colors=[(80, 160, 255)], radii=0.003))
            self._n_plans += 1
            start = float(times[-1]) if len(times) else start
        self._plan_cursor = start

    def log_joint_states(self, states: list[JointState], label: str = "", fk: Fk | None = None) -> None:
        """Measured joint states of one motion: curves, the animated robot and the tool path.

        Their timestamps keep their spacing; the motion is placed so that it ends now (or
        right after the previous motion, if that is later): a simulator may run faster than
        the wall clock.
        """
        import rerun as rr

        if not states:
            return
        fk = fk or self.fk
        stamps = np.array([s.timestamp for s in states], dtype=float)
        q = np.array([np.asarray(s.q, dtype=float)[:N_ARM_JOINTS] for s in states])
        keep = _thin(stamps, MIN_JOINT_LOG_PERIOD_S)
        stamps, q = stamps[keep], q[keep]
        span = float(stamps[-1] - stamps[0])
        start = max(self._motion_cursor, self.now() - span)
        times = start + (stamps - stamps[0])
        self._motion_cursor = float(times[-1])
        self._send_joint_curves(MEASURED_JOINTS, times, q)
        if self._urdf is not None:
            index = [rr.TimeColumn(TIMELINE, duration=times)]
            for k, joint in enumerate(self._urdf.arm_joints[: q.shape[1]]):
                columns = joint.compute_transform_columns(q[:, k].tolist(), clamp=False)
                self.rec.send_columns(f"{ROBOT_JOINTS}/{joint.name}", indexes=index, columns=columns)
        if fk is not None:
            poses = [np.asarray(fk(qi), dtype=float) for qi in q]
            path = np.array([T[:3, 3] for T in poses])
            self.rec.send_columns(
                TOOL,
                indexes=[rr.TimeColumn(TIMELINE, duration=times)],
                columns=rr.Transform3D.columns(translation=path, mat3x3=[T[:3, :3] for T in poses]),
            )
            self._at(float(times[-1]))
            self.rec.log(TOOL, rr.TransformAxes3D(0.05), static=True)
            name = f"{self._n_executed}_{_slug(label or 'motion')}"
            self.rec.log(f"{EXECUTED_TOOL_PATH}/{name}", rr.LineStrips3D([path], colors=[(255, 120, 0)], radii=0.003))
        self._n_executed += 1
        self._at(float(times[-1]))
        self.rec.log(EVENTS, rr.TextLog(f"motion {label or ''} done: {span:.2f} s, {len(states)} states", level="DEBUG"))

    def _send_joint_curves(self, root: str, times: np.ndarray, q: np.ndarray) -> None:
        import rerun as rr

        index = [rr.TimeColumn(TIMELINE, duration=times)]
        for k in range(min(q.shape[1], N_ARM_JOINTS)):
            self.rec.send_columns(joint_entity(root, k), indexes=index, columns=rr.Scalars.columns(scalars=q[:, k]))

    def log_gripper(self, action: str, t: float | None = None) -> None:
        """A gripper command ("open" or "close") at ``t`` (default now).

        ``t`` may be a ``time.monotonic()`` or ``time.time()`` reading, or seconds on the trial
        timeline (``recorder.now()``).
        """
        import rerun as rr

        t = self._at(None if t is None else self.to_trial_time(t))
        closed = action.lower().startswith("clos")
        self.rec.log(GRIPPER_COMMAND, rr.TextLog(action, level="INFO"))
        self.rec.log(GRIPPER_CLOSED, rr.Scalars([1.0 if closed else 0.0]))
        if self._urdf is not None and self._fingers_open is not None:
            value = 0.0 if closed else self._fingers_open
            for joint in self._urdf.finger_joints:
                self.rec.log(f"{ROBOT_JOINTS}/{joint.name}", joint.compute_transform(value, clamp=False))
        self._motion_cursor = max(self._motion_cursor, t)

    # -- bookkeeping ----------------------------------------------------------------------

    def log_phase(self, name: str, duration_s: float) -> None:
        import rerun as rr

        self._at()
        self.rec.log(PHASES, rr.TextLog(f"{name}: {duration_s:.3f} s", level="INFO"))
        self.rec.log(f"{PHASE_DURATIONS}/{_slug(name)}", rr.Scalars([float(duration_s)]))

    def log_event(self, text: str, level: str = "INFO") -> None:
        import rerun as rr

        self._at()
        self.rec.log(EVENTS, rr.TextLog(text, level=level))

    def log_verdict(self, verdict: dict) -> None:
        import rerun as rr

        self._at()
        self.rec.log(VERDICT, rr.TextDocument(to_json(verdict), media_type="text/plain"), static=True)
        self.rec.log(EVENTS, rr.TextLog(f"verdict: {to_json(verdict)}", level="INFO"))

    def close(self) -> None:
        """Flush and finish the file (footer included); safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            extra = [n for n in self._map_names if n not in DEFAULT_MAP_TABS]
            if extra:  # maps the default layout has no tab for: a layout that shows them too
                tabs = tuple(n for n in DEFAULT_MAP_TABS if n in self._map_names) + tuple(extra)
                self.rec.send_blueprint(default_blueprint(tabs), make_active=False, make_default=True)
            self.rec.flush()
        finally:
            self.rec.disconnect()

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> "TrialRecorder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is not None and not self._closed:
                what = "interrupted" if issubclass(exc_type, KeyboardInterrupt) else f"aborted: {exc_type.__name__}: {exc}"
                self.log_event(what, level="ERROR")
        finally:
            self.close()


def _thin(stamps: np.ndarray, period: float) -> np.ndarray:
    """Indices of samples at least ``period`` apart (first and last always kept)."""
    if len(stamps) <= 2:
        return np.arange(len(stamps))
    keep = [0]
    for i in range(1, len(stamps) - 1):
        if stamps[i] - stamps[keep[-1]] >= period:
            keep.append(i)
    keep.append(len(stamps) - 1)
    return np.array(keep)


def _back_project(frame: RGBDFrame, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """Base-frame points and colours of every ``stride``-th pixel with a valid depth."""
    K = frame.intrinsics
    z = np.asarray(frame.depth, dtype=float)[::stride, ::stride]
    vs, us = np.mgrid[0 : frame.depth.shape[0] : stride, 0 : frame.depth.shape[1] : stride]
    valid = np.isfinite(z) & (z > 0)
    z, us, vs = z[valid], us[valid], vs[valid]
    p_camera = np.stack([(us - K.cx) * z / K.fx, (vs - K.cy) * z / K.fy, z], axis=1)
    T = np.asarray(frame.T_base_camera, dtype=float)
    p_base = p_camera @ T[:3, :3].T + T[:3, 3]
    colors = np.asarray(frame.rgb)[::stride, ::stride][valid]
    return p_base.astype(np.float32), colors
