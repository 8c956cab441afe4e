"""One rerun recording (.rrd) per trial: what the robot saw, decided, planned and did.

The recording id is the trial id, so a recording and its ledger row name each other.
Every trial gets its own ``rerun.RecordingStream`` (never the global one), so several
trials in one process do not mix. Time is the ``trial_time`` timeline, from one clock: by
default ``time.monotonic``; ``attach`` gives it the rig's (simulated seconds in simulation, the
robot driver's clock on a real rig: ``record_sources.rig_clock``), the clock that also stamps the
measured joint states, so every event lands where it happened.

Entity paths (the constants below; replay and the tests read them back):

==========================================  ==================================================
``trial/summary``                           TextDocument, markdown (static, re-logged as the
                                            trial goes): the outcome first, then how it got there
``trial/phase``                             StateChange: the loop's phase (perceive, ground,
                                            ...), then the trial's status at its end
``trial/step``                              StateChange: the motion or gripper step running
``trial/metadata``                          TextDocument, JSON: trial id, rig, method,
                                            checkpoint, operator, ... and the versions it was
                                            written with (``recording_schema``,
                                            ``rerun_version``) (static; for replay)
``trial/instruction``                       TextDocument: the instruction and its kind
``trial/phases``                            TextLog: one line per finished phase
``trial/phase_durations/<phase>``           Scalars: each phase's wall-clock duration, seconds
``trial/verdict``                           TextDocument, JSON (static, the last one wins)
``trial/events``                            TextLog: aborts and other notable events
``trial/grasp``                             TextDocument, JSON: the chosen PixelGrasp and
                                            T_base_tool, for replay
``world``                                   the robot base frame (z up)
``world/camera``                            Transform3D: T_base_camera
``world/camera/image``                      Pinhole: intrinsics, OpenCV axes (RDF), a frustum
``world/camera/image/rgb``                  Image
``world/camera/image/depth``                DepthImage, metres (NaN = no reading)
``world/camera/image/target_mask``          SegmentationImage: 1 = grounded target, coloured
``world/camera/image/grasp``                LineStrips2D + Points2D: grasp rectangle
``world/points``                            Points3D: the depth back-projected, image colours
                                            (in simulation without the objects' points)
``world/points/target``                     Points3D: the grounded mask's points, highlighted
``world/objects/<name>_<id>``               Transform3D over time (simulation): T_base_object;
                                            ``.../points`` its points, ``.../target`` the
                                            mask's points on it, both in the object's frame
``world/grasp``                             Transform3D: T_base_tool of the chosen grasp,
                                            with axes; ``world/grasp/gripper``: Boxes3D, the
                                            open hand (palm and fingers)
``world/robot``                             the URDF (meshes, static joints at
                                            ``world/robot/tf_static``)
``world/robot/joints/<joint>``              Transform3D per moving joint, over time
``world/tool``                              Transform3D: measured tool pose (needs ``fk``)
``world/plan/tool_path/<i>_<label>``        LineStrips3D: planned tool path per segment
``world/executed/tool_path/<i>_<label>``    LineStrips3D: measured tool path per segment
``plan/q/joint<k>``                         Scalars: planned joint k (1..7), radians
``measured/q/joint<k>``                     Scalars: measured joint k (1..7), radians
``gripper/command``                         TextLog: "open" / "close"
``gripper/closed``                          Scalars: 1 closed, 0 open (when the command ended)
``maps/<name>``                             Image (RGB): a score, affordance (max over
                                            rotations) or RGS map in a colour map, with a
                                            colour bar and its range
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
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from ogrg_robot import record_layout as layout
from ogrg_robot.errors import DriverError
from ogrg_robot.grasp.rectangles import JAW_SIZE_M
from ogrg_robot.hardware import JointState, JointTrajectory, RGBDFrame
from ogrg_robot.perception import Grounding, PixelGrasp
from ogrg_robot.record_maps import map_picture
from ogrg_robot.record_objects import object_tracks
from ogrg_robot.record_summary import PhaseTime, TrialStory

if TYPE_CHECKING:
    from ogrg_robot.record_sources import SceneObjects

APPLICATION_ID = "ogrg"
TIMELINE = "trial_time"
# The layout of entity paths above: bump it when a path or what it holds changes, so that replay can tell.
RECORDING_SCHEMA = 1
SPAWNED_VIEWER_URL = "rerun+http://127.0.0.1:9876/proxy"  # where ``rr.spawn`` listens (rerun's default)

SUMMARY = layout.SUMMARY
PHASE_STATE = layout.PHASE_STATE
STEP_STATE = layout.STEP_STATE
METADATA = "trial/metadata"
INSTRUCTION = "trial/instruction"
PHASES = "trial/phases"
PHASE_DURATIONS = "trial/phase_durations"
VERDICT = "trial/verdict"
EVENTS = "trial/events"
GRASP_PARAMS = "trial/grasp"

WORLD = layout.WORLD
CAMERA = "world/camera"
IMAGE = layout.IMAGE
RGB = layout.RGB
DEPTH = layout.DEPTH
TARGET_MASK = layout.TARGET_MASK
GRASP_2D = layout.GRASP_2D
POINTS = "world/points"
TARGET_POINTS = "world/points/target"
OBJECTS = "world/objects"
GRASP_POSE = "world/grasp"
GRASP_GRIPPER = "world/grasp/gripper"
ROBOT = "world/robot"
ROBOT_STATIC_TF = "world/robot/tf_static"
ROBOT_JOINTS = "world/robot/joints"
TOOL = "world/tool"
PLANNED_TOOL_PATH = "world/plan/tool_path"
EXECUTED_TOOL_PATH = "world/executed/tool_path"

PLANNED_JOINTS = layout.PLANNED_JOINTS
MEASURED_JOINTS = layout.MEASURED_JOINTS
GRIPPER_COMMAND = "gripper/command"
GRIPPER_CLOSED = layout.GRIPPER_CLOSED

MAPS = layout.MAPS
SCORE_MAP = "maps/score"

N_ARM_JOINTS = 7
POINT_STRIDE = 4  # back-project every 4th pixel: enough to see the scene, small files
MIN_JOINT_LOG_PERIOD_S = 0.005  # measured states are thinned to at most 200 Hz
TARGET_COLOUR = (255, 0, 200)  # the grounded target, in the image and in 3-D
STAMP_SLACK_S = 1e-3  # a joint-state stamp this far past "now" is still a reading of the recorder's clock

Fk = Callable[[np.ndarray], np.ndarray]  # q (7,) -> T_base_tool (4, 4)
Clock = Callable[[], float]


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
    ``clock`` is the time source of the trial timeline (see ``attach``). ``serve_url`` also streams to a
    live view's gRPC server (``record_serve.LiveServer``), for viewers on other machines.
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
        clock: Clock | None = None,
        serve_url: str | None = None,
    ):
        import rerun as rr

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.trial_id = trial_id
        self.fk = fk
        self._closed = False
        self._clock: Clock = clock or time.monotonic
        self._offset = self._clock()  # trial time = clock() - offset
        self._latest = 0.0  # the latest time logged: "now" never goes back before it
        self._motion_cursor = 0.0  # end of the last logged motion or gripper command
        self._phase_start = 0.0  # when the latest phase of the loop began
        self._plan_cursor = 0.0
        self._n_plans = 0
        self._n_executed = 0
        self._fingers_open: float | None = None
        self._gripper_closed: bool | None = None  # the last command's state
        self._fx: float | None = None  # focal length of the last frame, sizes the grasp drawing
        self._frame: RGBDFrame | None = None
        self._objects: SceneObjects | None = None
        self._object_poses: dict[int, np.ndarray] = {}
        self._logged = layout.Logged()
        self.story = TrialStory(trial_id, dict(metadata))

        self.rec = rr.RecordingStream(APPLICATION_ID, recording_id=trial_id)
        blueprint = layout.layout(layout.Logged(frame=True, joints=True, gripper=True))  # until the trial's own
        viewers = [serve_url] if serve_url else []  # the live view's server (record_serve), then a local viewer
        if spawn_viewer:
            try:
                rr.spawn(connect=False)
                viewers.append(SPAWNED_VIEWER_URL)
            except Exception as exc:  # no display or no viewer binary: the file still matters most
                warnings.warn(f"rerun viewer not started ({exc}); recording to {self.path} only", stacklevel=2)
        self.rec.set_sinks(rr.FileSink(str(self.path)), *[rr.GrpcSink(url) for url in dict.fromkeys(viewers)],
                           default_blueprint=blueprint)
        self.rec.send_recording_name(trial_id)
        self.rec.log(WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        versions = {"recording_schema": RECORDING_SCHEMA, "rerun_version": rr.__version__}
        self.rec.log(METADATA, rr.TextDocument(to_json({"trial_id": trial_id, **metadata, **versions}),
                                               media_type="text/plain"), static=True)
        self._log_series_styles()
        self._log_story()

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

    def attach(self, clock: Clock | None = None, objects: SceneObjects | None = None) -> None:
        """Take the rig's clock (the timeline goes on from where it is) and, in simulation, its objects."""
        if clock is not None:
            now = self._latest  # the timeline goes on from the latest time logged (0 before anything)
            try:
                self._offset = clock() - now
                self._clock = clock
            except DriverError as exc:  # keep the computer's clock; the summary says so
                self.log_event(f"the rig's clock could not be read ({exc}): trial time is the computer's", "WARN")
        self._objects = objects

    # -- time -----------------------------------------------------------------------------

    def now(self) -> float:
        """Seconds on the trial timeline; never earlier than anything logged before."""
        try:
            t = self._clock() - self._offset
        except DriverError:  # the arm is gone: the abort and the verdict still need a time
            now = self._latest
            self._clock, self._offset = time.monotonic, time.monotonic() - now
            t = now
        self._latest = max(self._latest, t)
        return self._latest

    def _at(self, t: float | None = None) -> float:
        t = self.now() if t is None else float(t)
        self._latest = max(self._latest, t)
        self.rec.set_time(TIMELINE, duration=t)
        return t

    def _trial_times(self, stamps: np.ndarray) -> np.ndarray:
        """Joint-state stamps on the timeline: readings of the recorder's clock are taken as they are.

        Stamps from another clock (a driver without one, a test) keep their spacing and are placed so
        that the motion ends now, or right after the previous motion if that is later.
        """
        now = self.now()
        times = stamps - self._offset
        if times[0] >= self._motion_cursor - STAMP_SLACK_S and times[-1] <= now + STAMP_SLACK_S:
            return np.maximum(times, self._motion_cursor)
        span = float(stamps[-1] - stamps[0])
        return max(self._motion_cursor, now - span) + (stamps - stamps[0])

    # -- the summary ----------------------------------------------------------------------

    def _log_story(self) -> None:
        import rerun as rr

        self.rec.log(SUMMARY, rr.TextDocument(self.story.markdown(), media_type=rr.MediaType.MARKDOWN), static=True)

    def _log_series_styles(self) -> None:
        import rerun as rr

        for k in range(N_ARM_JOINTS):
            self.rec.log(joint_entity(MEASURED_JOINTS, k), rr.SeriesLines(names=f"joint {k + 1} measured", widths=2.0), static=True)
            self.rec.log(joint_entity(PLANNED_JOINTS, k), rr.SeriesLines(names=f"joint {k + 1} planned", widths=0.75), static=True)
        self.rec.log(GRIPPER_CLOSED, rr.SeriesLines(names="gripper closed", widths=2.0), static=True)

    # -- perception -----------------------------------------------------------------------

    def log_frame(self, frame: RGBDFrame) -> None:
        """RGB, depth, the camera as a frustum and the point cloud in the image's colours."""
        import rerun as rr

        self._at()
        self._frame = frame
        self._logged.frame = True
        K = frame.intrinsics
        self._fx = K.fx
        T = np.asarray(frame.T_base_camera, dtype=float)
        self.rec.log(CAMERA, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        self.rec.log(
            IMAGE,
            rr.Pinhole(image_from_camera=K.K, resolution=[K.width, K.height], camera_xyz=rr.ViewCoordinates.RDF,
                       image_plane_distance=0.12, color=(255, 200, 0), line_width=0.003),
        )
        self.rec.log(RGB, rr.Image(np.ascontiguousarray(frame.rgb, dtype=np.uint8)))
        depth = np.ascontiguousarray(frame.depth, dtype=np.float32)
        finite = depth[np.isfinite(depth)]
        span = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
        self.rec.log(DEPTH, rr.DepthImage(depth, meter=1.0, colormap="Turbo", depth_range=span))
        points, colors, pixels = _back_project(frame, POINT_STRIDE)
        ids = self._segment_ids(frame, pixels)
        self.rec.log(POINTS, rr.Points3D(points[ids < 0], colors=colors[ids < 0], radii=0.003))
        if self._objects is not None:
            self._object_poses = self._objects.poses()
            for i, T_obj in self._object_poses.items():
                mine = ids == i
                if not mine.any():
                    continue
                entity = self._object_entity(i)
                self._send_poses(entity, np.array([self._latest]), [T_obj])
                local = _transform(np.linalg.inv(T_obj), points[mine])
                self.rec.log(f"{entity}/points", rr.Points3D(local, colors=colors[mine], radii=0.003), static=True)

    def _segment_ids(self, frame: RGBDFrame, pixels: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        """The scene object each back-projected point belongs to (-1: none, or no ground truth)."""
        vs, us = pixels
        if self._objects is None or frame.segmentation is None:
            return np.full(len(us), -1, dtype=np.int64)
        ids = np.asarray(frame.segmentation)[vs, us].astype(np.int64)
        return np.where(np.isin(ids, list(self._objects.names)), ids, -1)

    def _object_entity(self, instance_id: int) -> str:
        name = self._objects.names.get(instance_id, "object") if self._objects is not None else "object"
        return f"{OBJECTS}/{_slug(name)}_{instance_id}"

    def log_instruction(self, text: str, kind: str | None = None) -> None:
        import rerun as rr

        self._at()
        body = text if not kind else f"{text}\n\nkind: {kind}"
        self.rec.log(INSTRUCTION, rr.TextDocument(body, media_type="text/plain"))
        self.rec.log(EVENTS, rr.TextLog(f"instruction: {text}" + (f" ({kind})" if kind else ""), level="INFO"))
        self.story.instruction, self.story.instruction_kind = text, kind or None
        self._log_story()

    def log_grounding(self, grounding: Grounding) -> None:
        """The target mask over the image and in 3-D, the score map and any grasp maps."""
        import rerun as rr

        self._at()
        mask = np.asarray(grounding.mask).astype(bool)
        self.rec.log(
            TARGET_MASK,
            rr.AnnotationContext([rr.AnnotationInfo(id=0, label="background", color=(0, 0, 0, 0)),
                                  rr.AnnotationInfo(id=1, label="target", color=(*TARGET_COLOUR, 255))]),
            static=True,
        )
        self.rec.log(TARGET_MASK, rr.SegmentationImage(mask.astype(np.uint8), opacity=0.55, draw_order=10.0))
        if grounding.score is not None:
            self._log_map("score", np.asarray(grounding.score, dtype=np.float32))
        for name, image in _map_images(grounding.maps).items():
            self._log_map(name, image)
        self.story.mask_pixels = int(mask.sum())
        if grounding.score is not None and mask.any():
            self.story.confidence = float(np.asarray(grounding.score, dtype=float)[mask].mean())
        self._log_target_points(mask)
        self._log_story()

    def _log_target_points(self, mask: np.ndarray) -> None:
        """The mask's points highlighted; in simulation those on the grounded object move with it."""
        import rerun as rr

        frame = self._frame
        if frame is None or mask.shape != frame.depth.shape:
            return
        points, _, pixels = _back_project(frame, POINT_STRIDE)
        inside = mask[pixels]
        points, ids = points[inside], self._segment_ids(frame, pixels)[inside]
        target = None
        if (ids >= 0).any():
            values, counts = np.unique(ids[ids >= 0], return_counts=True)
            target = int(values[np.argmax(counts)])
        on_target = ids == target if target is not None else np.zeros(len(ids), bool)
        if self._objects is not None and target is not None and target in self._object_poses:
            self.story.grounded = f"{self._objects.names.get(target, 'object')} (instance {target})"
            local = _transform(np.linalg.inv(self._object_poses[target]), points[on_target])
            self.rec.log(f"{self._object_entity(target)}/target",
                         rr.Points3D(local, colors=[TARGET_COLOUR], radii=0.004), static=True)
        self.rec.log(TARGET_POINTS, rr.Points3D(points[~on_target], colors=[TARGET_COLOUR], radii=0.004))

    def log_grasp(self, grasp: PixelGrasp, T_base_tool: np.ndarray, fx: float | None = None) -> None:
        """The grasp drawn in the image and as the open hand at its pose in the base frame.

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
        self.rec.log(GRASP_POSE, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), rr.TransformAxes3D(0.05))
        centers, half_sizes = open_hand_boxes(grasp.width)
        self.rec.log(
            GRASP_GRIPPER,
            rr.Boxes3D(centers=centers, half_sizes=half_sizes, colors=[(0, 160, 255, 160)] * len(centers),
                       labels=[f"grasp, {100 * grasp.width:.1f} cm open"] + [""] * (len(centers) - 1),
                       fill_mode="solid"),
        )
        params = {
            "u": grasp.u, "v": grasp.v, "angle": grasp.angle, "width": grasp.width,
            "depth": grasp.depth, "quality": grasp.quality, "T_base_tool": T,
        }
        self.rec.log(GRASP_PARAMS, rr.TextDocument(to_json(params), media_type="text/plain"))
        for name, image in _map_images(grasp.maps).items():
            self._log_map(name, image)
        self.story.grasp = params
        self._log_story()

    def _log_map(self, name: str, image: np.ndarray) -> None:
        import rerun as rr

        picture = map_picture(name, image)
        self._logged.maps[name] = picture.range_text
        self.rec.log(f"{MAPS}/{name}", rr.Image(picture.rgb))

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
                self.rec.set_time(TIMELINE, duration=float(times[0]))
                self.rec.log(f"{PLANNED_TOOL_PATH}/{self._n_plans}_{label}", rr.LineStrips3D([path], colors=[(80, 160, 255)], radii=0.003))
            self._n_plans += 1
            start = float(times[-1]) if len(times) else start
        self._plan_cursor = start
        self._logged.joints = self._logged.joints or bool(trajectories)

    def log_joint_states(self, states: list[JointState], label: str = "", fk: Fk | None = None) -> None:
        """Measured joint states of one motion: curves, the animated robot, the tool path, moved objects.

        States stamped by the recorder's clock land at their stamps (see ``_trial_times``).
        """
        import rerun as rr

        if not states:
            return
        fk = fk or self.fk
        stamps = np.array([s.timestamp for s in states], dtype=float)
        q = np.array([np.asarray(s.q, dtype=float)[:N_ARM_JOINTS] for s in states])
        keep = _thin(stamps, MIN_JOINT_LOG_PERIOD_S)
        stamps, q = stamps[keep], q[keep]
        times = self._trial_times(stamps)
        self._at(float(times[0]))
        self.rec.log(STEP_STATE, rr.StateChange(state=label or "motion"))
        self._motion_cursor = float(times[-1])
        self._logged.joints = True
        self._send_joint_curves(MEASURED_JOINTS, times, q)
        if self._urdf is not None:
            index = [rr.TimeColumn(TIMELINE, duration=times)]
            for k, joint in enumerate(self._urdf.arm_joints[: q.shape[1]]):
                columns = joint.compute_transform_columns(q[:, k].tolist(), clamp=False)
                self.rec.send_columns(f"{ROBOT_JOINTS}/{joint.name}", indexes=index, columns=columns)
        poses: list[np.ndarray] | None = None
        if fk is not None:
            poses = [np.asarray(fk(qi), dtype=float) for qi in q]
            path = np.array([T[:3, 3] for T in poses])
            self._send_poses(TOOL, times, poses)
            self._at(float(times[-1]))
            self.rec.log(TOOL, rr.TransformAxes3D(0.05), static=True)
            name = f"{self._n_executed}_{_slug(label or 'motion')}"
            self.rec.log(f"{EXECUTED_TOOL_PATH}/{name}", rr.LineStrips3D([path], colors=[(255, 120, 0)], radii=0.003))
        self._n_executed += 1
        self._track_objects(times, poses)
        self._at(float(times[-1]))
        span = float(stamps[-1] - stamps[0])
        self.rec.log(EVENTS, rr.TextLog(f"motion {label or ''} done: {span:.2f} s, {len(states)} states", level="DEBUG"))

    def _track_objects(self, times: np.ndarray, tool: list[np.ndarray] | None) -> None:
        """The objects' poses over ``times`` (simulation only), from where they are now."""
        if self._objects is None or not self._object_poses:
            return
        after = self._objects.poses()
        for i, (track_times, track) in object_tracks(self._object_poses, after, times, tool).items():
            self._send_poses(self._object_entity(i), track_times, track)
        self._object_poses = after

    def _send_poses(self, entity: str, times: np.ndarray, poses: list[np.ndarray]) -> None:
        """Transforms over time, sent at once: rows logged one by one wait in the batcher and would land
        after columns sent later, so an entity gets only one of the two ways."""
        import rerun as rr

        self.rec.send_columns(
            entity,
            indexes=[rr.TimeColumn(TIMELINE, duration=times)],
            columns=rr.Transform3D.columns(translation=[T[:3, 3] for T in poses], mat3x3=[T[:3, :3] for T in poses]),
        )

    def _send_joint_curves(self, root: str, times: np.ndarray, q: np.ndarray) -> None:
        import rerun as rr

        index = [rr.TimeColumn(TIMELINE, duration=times)]
        for k in range(min(q.shape[1], N_ARM_JOINTS)):
            self.rec.send_columns(joint_entity(root, k), indexes=index, columns=rr.Scalars.columns(scalars=q[:, k]))

    def log_gripper(self, action: str, t: float | None = None) -> None:
        """A gripper command ("open" or "close") that has just ended, or ended at ``t`` (a reading of the clock).

        The step is shown from the end of the previous motion, when the command was given.
        """
        import rerun as rr

        start = max(self._motion_cursor, self._phase_start)  # the command followed the last motion or phase start
        t = self._at(None if t is None else float(t) - self._offset)
        closed = action.lower().startswith("clos")
        self.rec.set_time(TIMELINE, duration=min(start, t))
        self.rec.log(STEP_STATE, rr.StateChange(state=action))
        if self._gripper_closed is not None:  # the plot ramps over the command, not from the previous one
            self.rec.log(GRIPPER_CLOSED, rr.Scalars([1.0 if self._gripper_closed else 0.0]))
        self._gripper_closed = closed
        self._at(t)
        self.rec.log(GRIPPER_COMMAND, rr.TextLog(action, level="INFO"))
        self.rec.log(GRIPPER_CLOSED, rr.Scalars([1.0 if closed else 0.0]))
        if self._urdf is not None and self._fingers_open is not None:
            value = 0.0 if closed else self._fingers_open
            for joint in self._urdf.finger_joints:
                self.rec.log(f"{ROBOT_JOINTS}/{joint.name}", joint.compute_transform(value, clamp=False))
        self._track_objects(np.array([min(start, t), t]), None)
        self._motion_cursor = max(self._motion_cursor, t)
        self._logged.gripper = True

    # -- bookkeeping ----------------------------------------------------------------------

    def log_phase_start(self, name: str) -> None:
        """A phase of the loop begins: a marker on the timeline."""
        import rerun as rr

        t = self._at()
        self._phase_start = t
        self.rec.log(PHASE_STATE, rr.StateChange(state=name))
        if name not in self.story.phases:
            self.story.phases[name] = PhaseTime(started_s=t)
        self._log_story()

    def log_phase(self, name: str, duration_s: float) -> None:
        """A phase ended after ``duration_s`` wall-clock seconds (repeats add up)."""
        import rerun as rr

        t = self._at()
        self.rec.log(PHASES, rr.TextLog(f"{name}: {duration_s:.3f} s", level="INFO"))
        self.rec.log(f"{PHASE_DURATIONS}/{_slug(name)}", rr.Scalars([float(duration_s)]))
        phase = self.story.phases.setdefault(name, PhaseTime(started_s=t))
        phase.took_s = (phase.took_s or 0.0) + float(duration_s)
        self._log_story()
        self.rec.flush()  # on disk now: after a SIGKILL the file reads back up to this phase

    def log_event(self, text: str, level: str = "INFO") -> None:
        import rerun as rr

        self._at()
        self.rec.log(EVENTS, rr.TextLog(text, level=level))
        if level.upper() in ("WARN", "WARNING", "ERROR", "CRITICAL"):
            self.story.events.append(f"{level.upper()}: {text}")
            self._log_story()

    def log_verdict(self, verdict: dict) -> None:
        import rerun as rr

        self._at()
        self.rec.log(VERDICT, rr.TextDocument(to_json(verdict), media_type="text/plain"), static=True)
        self.rec.log(EVENTS, rr.TextLog(f"verdict: {to_json(verdict)}", level="INFO"))
        self.rec.log(PHASE_STATE, rr.StateChange(state=str(verdict.get("status", "finished"))))
        self.story.verdict = dict(verdict)
        self._log_story()

    def close(self) -> None:
        """Flush and finish the file (footer included) with the layout of what was logged; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            # Active too: a viewer that took the first layout as active would otherwise keep it.
            self.rec.send_blueprint(layout.layout(self._logged), make_active=True, make_default=True)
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


def open_hand_boxes(opening_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Centres and half sizes of the palm and two fingers of the open hand, in the tool frame.

    The tool frame's z is the approach (pointing down, the fingertips at z = 0) and the fingers
    close along y, ``opening_m`` apart.
    """
    finger, palm_y = 0.012, opening_m / 2 + 0.012
    centers = np.array([[0.0, 0.0, -0.065], [0.0, -(opening_m + finger) / 2, -0.025], [0.0, (opening_m + finger) / 2, -0.025]])
    half = np.array([[0.012, palm_y, 0.01], [0.01, finger / 2, 0.03], [0.01, finger / 2, 0.03]])
    return centers, half


def _transform(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    return (points @ T[:3, :3].T + T[:3, 3]).astype(np.float32)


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


def _back_project(frame: RGBDFrame, stride: int) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """Base-frame points, colours and pixels (rows, columns) of every ``stride``-th pixel with a valid depth."""
    K = frame.intrinsics
    z = np.asarray(frame.depth, dtype=float)[::stride, ::stride]
    vs, us = np.mgrid[0 : frame.depth.shape[0] : stride, 0 : frame.depth.shape[1] : stride]
    valid = np.isfinite(z) & (z > 0)
    z, us, vs = z[valid], us[valid], vs[valid]
    p_camera = np.stack([(us - K.cx) * z / K.fx, (vs - K.cy) * z / K.fy, z], axis=1)
    T = np.asarray(frame.T_base_camera, dtype=float)
    p_base = p_camera @ T[:3, :3].T + T[:3, 3]
    colors = np.asarray(frame.rgb)[::stride, ::stride][valid]
    return p_base.astype(np.float32), colors, (vs, us)
