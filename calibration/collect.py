"""Sample collection for eye-to-hand calibration: robot poses paired with board detections.

Automatic mode (``collect_automatic``) starts where the board is in the camera's view,
makes a few small rotations about the tool axes to get a rough calibration, then plans
``n_poses`` diverse views from it: the board facing the camera with large tilts about
two axes and spins about the line of sight, reachable within the joint limits (with a
margin), its corners and the fingertips clear of the table, the tool inside the rig's
workspace. It moves through them with jerk-limited joint moves and captures at each.
Every move goes through ``CalibrationMotion`` (calibration/safety.py): the operator is
asked once before the first one, and each path gets the trial's checks.

A sample is taken only when the arm is still: its joints must rest (``Sampler.still_dq``)
before the capture, and not have moved by the end of it.

Manual mode (``collect_manual``) is for real rigs: the operator puts the arm in guiding
mode, places it, and presses Enter to capture; ``input`` is a parameter so it is testable.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

from calibration.board import BoardSpec
from calibration.detect import BoardDetector, BoardObservation, Rejection, project
from calibration.safety import TABLE_CLEARANCE, CalibrationMotion
from calibration.solve import HandEyeSample, inv, make_T, solve_hand_eye
from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import CameraIntrinsics, RGBDFrame

if TYPE_CHECKING:
    from ogrg_robot.motion.kinematics import ArmKinematics
    from ogrg_robot.motion.limits import ArmLimits
    from ogrg_robot.rig import Rig, Workspace

JOINT_MARGIN = 0.15  # rad: planned poses keep this far from every joint limit
IMAGE_MARGIN = 0.06  # fraction of the image size the board's outline keeps from the border
SEED_ROTATIONS_DEG = ((12, 0, 0), (-12, 0, 0), (0, 12, 0), (0, -12, 0), (0, 0, 25), (0, 0, -25))
# Spheres (URDF frame, offset in that frame, radius m) that bound the Panda's wrist and hand:
# a planned view whose board they would hide from the camera is skipped.
PANDA_OCCLUDERS = (
    ("panda_link6", (0.0, 0.0, 0.0), 0.075),
    ("panda_link7", (0.0, 0.0, 0.0), 0.06),
    ("panda_link7", (0.0, 0.0, 0.06), 0.06),
    ("panda_hand", (0.0, 0.0, 0.0), 0.045),
    ("panda_hand", (0.0, 0.07, 0.03), 0.035),
    ("panda_hand", (0.0, -0.07, 0.03), 0.035),
)


@dataclass
class Sample:
    """One capture: where the robot was and what the camera saw of the board."""

    label: str
    q: np.ndarray
    T_base_gripper: np.ndarray
    result: BoardObservation | Rejection

    @property
    def ok(self) -> bool:
        return isinstance(self.result, BoardObservation)

    @property
    def reason(self) -> str | None:
        return self.result.reason if isinstance(self.result, Rejection) else None

    def hand_eye(self) -> HandEyeSample:
        if not isinstance(self.result, BoardObservation):
            raise ValueError(f"sample {self.label} was rejected: {self.reason}")
        return HandEyeSample(self.T_base_gripper, self.result, self.label)

    def outcome(self, reprojection: bool = True) -> str:
        """What the sample saw, for the log: its corners (and reprojection error), or why it was rejected."""
        if isinstance(self.result, Rejection):
            return f"rejected: {self.result.reason}"
        text = f"{self.result.corner_count} corners"
        return text + f", {self.result.reprojection_px:.2f} px" if reprojection else text


@dataclass
class Collection:
    samples: list[Sample] = field(default_factory=list)

    @property
    def accepted(self) -> list[HandEyeSample]:
        return [s.hand_eye() for s in self.samples if s.ok]

    @property
    def rejected(self) -> list[Sample]:
        return [s for s in self.samples if not s.ok]


STILL_DQ = 0.005  # rad/s: every joint slower than this counts as at rest
MOVED_DURING_CAPTURE = 1e-3  # rad: a joint that moved more than this between before and after the frame


class Sampler:
    """Captures one sample when the arm is still: the measured joints, their forward kinematics, a detection.

    The arm must rest (every joint under ``still_dq``) for ``settle_s`` before the frame (a real arm rings after
    a stop; a hand-guided one may still drift), within ``still_timeout_s``; it must not move during the capture.
    A sample that fails either is kept as a rejection saying so. ``capture`` defaults to
    ``rig.camera.capture``; the simulated rig passes one that first puts the board where the hand is, and
    ``clock`` / ``wait`` that read and advance simulated time (its arm moves only while the world steps).
    """

    def __init__(self, rig: Rig, detector: BoardDetector, kinematics: ArmKinematics,
                 capture: Callable[[], RGBDFrame] | None = None, settle_s: float = 0.0,
                 still_dq: float = STILL_DQ, still_timeout_s: float = 5.0, poll_s: float = 0.02,
                 clock: Callable[[], float] = time.monotonic, wait: Callable[[float], None] = time.sleep) -> None:
        self.rig = rig
        self.detector = detector
        self.kinematics = kinematics
        self.capture = capture or rig.camera.capture
        self.settle_s = settle_s
        self.still_dq = still_dq
        self.still_timeout_s = still_timeout_s
        self.poll_s = poll_s
        self.clock = clock
        self.wait = wait

    def _wait_still(self) -> tuple[np.ndarray, float]:
        """(q, fastest joint speed) once the arm has rested ``settle_s``, or at the timeout."""
        deadline = self.clock() + max(self.still_timeout_s, self.settle_s)
        rest_since: float | None = None
        while True:
            state = self.rig.arm.joint_state()
            q, speed = np.asarray(state.q, dtype=float), float(np.abs(np.asarray(state.dq, dtype=float)).max())
            now = self.clock()
            if speed < self.still_dq:
                rest_since = now if rest_since is None else rest_since
                if now - rest_since >= self.settle_s:
                    return q, speed
            else:
                rest_since = None
            if now >= deadline:
                return q, speed
            self.wait(self.poll_s)

    def sample(self, label: str) -> Sample:
        q, speed = self._wait_still()
        if speed >= self.still_dq:
            return Sample(label, q, self.kinematics.fk(q), Rejection(
                f"the arm did not come to rest (a joint still turns at {speed:.3f} rad/s); hold still, or let go of "
                "the arm before capturing"))
        frame = self.capture()
        q_after = np.asarray(self.rig.arm.joint_state().q, dtype=float)
        moved = float(np.abs(q_after - q).max())
        if moved > MOVED_DURING_CAPTURE:
            return Sample(label, q, self.kinematics.fk(q), Rejection(
                f"the arm moved {moved:.4f} rad during the capture; hold still while capturing"))
        result = self.detector.detect(frame.rgb)
        return Sample(label, q, self.kinematics.fk(q), result)


# ----------------------------------------------------------------------------- motion


def move_to(rig: Rig, q_goal: np.ndarray, limits: ArmLimits, motion: CalibrationMotion, label: str = "") -> None:
    """A jerk-limited joint move from the measured state to ``q_goal`` at the rig's speed scale.

    ``motion`` asks the operator before the first motion and checks the whole path (workspace box, table,
    board corners, collisions) before it is followed: a refused path raises OgrgError and nothing moves.
    """
    from ogrg_robot.motion.trajectory import plan_joint_move

    label = label or "calibration move"
    q_now = np.asarray(rig.arm.joint_state().q, dtype=float)
    trajectory = plan_joint_move(q_now, np.asarray(q_goal, dtype=float), limits, speed_scale=rig.config.speed_scale,
                                 label=label)
    motion.check(trajectory, label)
    motion.allow()
    rig.arm.follow(trajectory)


# ----------------------------------------------------------------------------- planning


@dataclass
class ViewPlanner:
    """Plans robot configurations that show the board to the camera from diverse angles.

    ``T_base_camera`` and ``T_gripper_board`` may be rough (a seed calibration): they only
    decide where the board goes, not the result.
    """

    kinematics: ArmKinematics
    limits: ArmLimits
    board: BoardSpec
    intrinsics: CameraIntrinsics
    T_base_camera: np.ndarray
    T_gripper_board: np.ndarray
    workspace: Workspace | None = None
    tilt_deg: tuple[float, float] = (15.0, 35.0)  # board normal away from the line of sight
    spin_deg: float = 45.0  # rotation about the line of sight, either way
    distance_jitter: float = 0.12  # fraction of the start distance
    image_region: float = 0.35  # board centres within this fraction of the image around its centre
    occluders: tuple = PANDA_OCCLUDERS  # (frame, offset, radius) spheres that may hide the board

    def __post_init__(self) -> None:
        self._safe_limits = self.limits.with_margin(JOINT_MARGIN)

    def _board_pose(self, R_start_camera_board: np.ndarray, distance: float, rng: np.random.Generator) -> np.ndarray:
        from scipy.spatial.transform import Rotation

        k = self.intrinsics
        u = k.cx + rng.uniform(-1, 1) * self.image_region * k.width / 2
        v = k.cy + rng.uniform(-1, 1) * self.image_region * k.height / 2
        ray = np.array([(u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0])
        ray /= np.linalg.norm(ray)
        # Align the start orientation's normal (board z, away from the camera) with the ray.
        z0 = R_start_camera_board[:, 2]
        axis = np.cross(z0, ray)
        angle = np.arctan2(np.linalg.norm(axis), z0 @ ray)
        R_align = Rotation.from_rotvec(axis / max(np.linalg.norm(axis), 1e-12) * angle).as_matrix()
        # Tilt about a random axis perpendicular to the ray, then spin about the ray.
        phi = rng.uniform(0, 2 * np.pi)
        e1 = np.cross(ray, [1.0, 0.0, 0.0] if abs(ray[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(ray, e1)
        tilt_axis = np.cos(phi) * e1 + np.sin(phi) * e2
        tilt = np.radians(rng.uniform(*self.tilt_deg))
        spin = np.radians(rng.uniform(-self.spin_deg, self.spin_deg))
        R = (
            Rotation.from_rotvec(ray * spin).as_matrix()
            @ Rotation.from_rotvec(tilt_axis * tilt).as_matrix()
            @ R_align
            @ R_start_camera_board
        )
        d = distance * (1 + rng.uniform(-1, 1) * self.distance_jitter)
        centre_camera = ray * d
        return make_T(R, centre_camera - R @ self.board.centre)

    def check(self, q: np.ndarray, T_camera_board: np.ndarray, table_z: float) -> str | None:
        """Why configuration ``q`` (board at ``T_camera_board``) is unfit, or None when it is fine."""
        if not self._safe_limits.contains(q):
            return "too close to a joint limit"
        T_tool = self.kinematics.fk(q)
        if self.workspace is not None and not self.workspace.contains(T_tool[:3, 3]):
            return "tool outside the rig's workspace"
        T_base_board = self.T_base_camera @ T_camera_board
        corners = self.board.outline() @ T_base_board[:3, :3].T + T_base_board[:3, 3]
        tips = self.kinematics.fingertip_points(T_tool)
        if min(corners[:, 2].min(), tips[:, 2].min()) < table_z + TABLE_CLEARANCE:
            return "too close to the table"
        uv = project(self.board.outline(), T_camera_board, self.intrinsics)
        k = self.intrinsics
        mx, my = IMAGE_MARGIN * k.width, IMAGE_MARGIN * k.height
        if uv[:, 0].min() < mx or uv[:, 0].max() > k.width - mx or uv[:, 1].min() < my or uv[:, 1].max() > k.height - my:
            return "board would leave the image"
        if self._occluded(q, T_camera_board, uv):
            return "the arm would hide the board"
        return None

    def _occluded(self, q: np.ndarray, T_camera_board: np.ndarray, board_uv: np.ndarray) -> bool:
        """Whether a bounding sphere of the wrist or hand lies between the camera and the board."""
        import cv2

        if not self.occluders:
            return False
        T_camera_base = inv(self.T_base_camera)
        normal = T_camera_board[:3, 2]  # board z, pointing away from the camera
        plane_d = normal @ T_camera_board[:3, 3]
        polygon = board_uv.astype(np.float32).reshape(-1, 1, 2)
        k = self.intrinsics
        poses: dict[str, np.ndarray | None] = {}
        for frame, offset, radius in self.occluders:
            if frame not in poses:
                try:
                    poses[frame] = self.kinematics.frame_pose(q, frame)
                except ValueError:  # another arm's URDF: no such frame
                    poses[frame] = None
            T = poses[frame]
            if T is None:
                continue
            p = T_camera_base[:3, :3] @ (T[:3, :3] @ np.asarray(offset) + T[:3, 3]) + T_camera_base[:3, 3]
            if p[2] <= 0 or normal @ p - plane_d > radius:
                continue  # behind the camera, or entirely behind the board's plane
            uv = (k.fx * p[0] / p[2] + k.cx, k.fy * p[1] / p[2] + k.cy)
            if cv2.pointPolygonTest(polygon, uv, True) > -k.fx * radius / p[2]:
                return True
        return False

    def plan(self, q_start: np.ndarray, n: int, rng: np.random.Generator, table_z: float = 0.0,
             pool_factor: int = 4, max_tries: int | None = None) -> list[np.ndarray]:
        """``n`` configurations, diverse in board orientation, ordered for short moves from ``q_start``."""
        T_start = inv(self.T_base_camera) @ self.kinematics.fk(q_start) @ self.T_gripper_board
        distance = float(np.linalg.norm(T_start[:3, :3] @ self.board.centre + T_start[:3, 3]))
        pool: list[tuple[np.ndarray, np.ndarray]] = []
        tries = 0
        max_tries = max_tries or 60 * n
        while len(pool) < pool_factor * n and tries < max_tries:
            tries += 1
            T_cb = self._board_pose(T_start[:3, :3], distance, rng)
            T_tool = self.T_base_camera @ T_cb @ inv(self.T_gripper_board)
            ik = self.kinematics.ik(T_tool, q_start, self._safe_limits, restarts=2, rng=rng)
            if not ik.success or self.check(ik.q, T_cb, table_z) is not None:
                continue
            pool.append((ik.q, T_cb[:3, :3]))
        if len(pool) < n:
            raise OgrgError(
                f"only {len(pool)} of {n} calibration poses are reachable with the board in view; start from a pose "
                "nearer the camera's view centre, or ask for fewer poses"
            )
        chosen = _diverse(pool, n, T_start[:3, :3])
        return _nearest_order(chosen, q_start)


def _diverse(pool, n: int, R_start: np.ndarray) -> list[np.ndarray]:
    """Greedy farthest-point choice over board orientations (angle between rotations)."""
    Rs = np.array([R for _, R in pool])

    def angles_to(R):
        c = (np.einsum("nij,ij->n", Rs, R) - 1) / 2
        return np.arccos(np.clip(c, -1, 1))

    nearest = angles_to(R_start)
    chosen = []
    for _ in range(n):
        i = int(np.argmax(nearest))
        chosen.append(pool[i][0])
        nearest = np.minimum(nearest, angles_to(Rs[i]))
        nearest[i] = -1.0
    return chosen


def _nearest_order(qs: list[np.ndarray], q_start: np.ndarray) -> list[np.ndarray]:
    remaining = list(qs)
    ordered = []
    q = q_start
    while remaining:
        i = int(np.argmin([np.abs(r - q).max() for r in remaining]))
        q = remaining.pop(i)
        ordered.append(q)
    return ordered


def seed_configurations(kinematics: ArmKinematics, limits: ArmLimits, q_start: np.ndarray) -> list[np.ndarray]:
    """Small rotations about the tool's own axes from ``q_start`` (enough for a rough solve)."""
    from scipy.spatial.transform import Rotation

    T0 = kinematics.fk(q_start)
    safe = limits.with_margin(JOINT_MARGIN / 3)
    out = []
    for rx, ry, rz in SEED_ROTATIONS_DEG:
        T = T0.copy()
        T[:3, :3] = T0[:3, :3] @ Rotation.from_euler("xyz", [rx, ry, rz], degrees=True).as_matrix()
        ik = kinematics.ik(T, q_start, safe, restarts=0)
        if ik.success:
            out.append(ik.q)
    return out


# ----------------------------------------------------------------------------- the two modes


def collect_automatic(
    rig: Rig,
    sampler: Sampler,
    limits: ArmLimits,
    motion: CalibrationMotion,
    n_poses: int = 15,
    seed: int = 0,
    log: Callable[[str], None] = print,
) -> tuple[Collection, ViewPlanner]:
    """Move through a rough seed set, then through ``n_poses`` planned views; capture at each.

    The arm must start with the board in the camera's view. Returns the collection (seed
    samples included: they are valid samples too) and the planner (reused by --verify).
    """
    rng = np.random.default_rng(seed)
    kin = sampler.kinematics
    table_z = rig.config.workspace.table_z
    collection = Collection()
    q_start = np.asarray(rig.arm.joint_state().q, dtype=float)
    first = sampler.sample("start")
    collection.samples.append(first)
    if not first.ok:
        raise OgrgError(f"the camera does not see the board at the start pose ({first.reason}): move the arm so the "
                        "board faces the camera in the middle of its view, then run again")
    for i, q in enumerate(seed_configurations(kin, limits, q_start)):
        move_to(rig, q, limits, motion, label=f"seed pose {i + 1}")
        s = sampler.sample(f"seed {i + 1}")
        collection.samples.append(s)
        log(f"seed {i + 1}: " + s.outcome(reprojection=False))
    move_to(rig, q_start, limits, motion, label="back to the start pose")
    rough = solve_hand_eye(collection.accepted, sampler.detector.board, sampler.detector.intrinsics,
                           drop_outliers=False, do_refine=True)
    planner = ViewPlanner(kin, limits, sampler.detector.board, sampler.detector.intrinsics, rough.X, rough.Y,
                          workspace=rig.config.workspace)
    motion.board, motion.T_gripper_board = sampler.detector.board, rough.Y  # its corners are checked from now on
    targets = planner.plan(q_start, n_poses, rng, table_z=table_z)
    for i, q in enumerate(targets):
        move_to(rig, q, limits, motion, label=f"calibration pose {i + 1}")
        s = sampler.sample(f"pose {i + 1}")
        collection.samples.append(s)
        log(f"pose {i + 1}/{len(targets)}: " + s.outcome())
    move_to(rig, q_start, limits, motion, label="back to the start pose")
    return collection, planner


def collect_manual(
    rig: Rig,
    sampler: Sampler,
    n_poses: int = 15,
    input: Callable[[str], str] = input,  # noqa: A002 - the builtin is the default on purpose
    log: Callable[[str], None] = print,
) -> Collection:
    """The operator places the arm (guiding mode) and presses Enter; 'q' ends early, 'u' drops the last sample."""
    collection = Collection()
    log(
        f"Manual calibration: {n_poses} poses. Put the arm in guiding mode, place it so the camera sees the board "
        "(vary the tilt strongly about two axes between poses), release, and press Enter. 'u' undoes, 'q' finishes."
    )
    while sum(s.ok for s in collection.samples) < n_poses:
        answer = input(f"pose {sum(s.ok for s in collection.samples) + 1}/{n_poses}> ").strip().lower()
        if answer == "q":
            break
        if answer == "u":
            if collection.samples:
                dropped = collection.samples.pop()
                log(f"dropped sample {dropped.label}")
            continue
        s = sampler.sample(f"manual {len(collection.samples) + 1}")
        collection.samples.append(s)
        log(f"{s.label}: " + s.outcome())
    return collection
