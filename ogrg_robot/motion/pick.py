"""The pick plan: open, approach above the grasp, descend, close, lift, verify, hand over, release, home.

``plan_pick`` turns one grasp pose into a list of steps the loop executes in order. It never
raises for a grasp the arm cannot do safely: it returns ``PlanFailure`` with a one-line
reason (unreachable, leaves the workspace, fingertips below the table ...).

Safety checks, on both yaw candidates of the grasp (the gripper is symmetric):
- every planned tool pose, and the tool point of every sample of every trajectory, lies in
  the rig's workspace box, with both fingertips ``floor_margin`` above the table;
- IK goals lie within the joint limits shrunk by ``joint_margin``;
- descend and lift stay within ``line_tolerance`` of the vertical line through the grasp;
- with a ``collision`` checker, the whole path of every move (every sample and the line between
  them) keeps the arm, the tool and, from the grasp to the release, the held object clear of
  each other, the table and the rig's obstacles.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Literal, Union

import numpy as np

from ogrg_robot.errors import OgrgError
from ogrg_robot.hardware import JointTrajectory
from ogrg_robot.motion.kinematics import IK_POSITION_TOL, IK_ROTATION_TOL, ArmKinematics
from ogrg_robot.motion.limits import ArmLimits
from ogrg_robot.motion.trajectory import concatenate, plan_joint_move
from ogrg_robot.rig import Workspace

if TYPE_CHECKING:
    from ogrg_robot.motion.collision import CollisionChecker, HeldBox

# Where the object is handed over when the rig names no hand-over configuration: in front
# of the robot, well above the table, the tool pointing down as it did at the grasp.
DEFAULT_HANDOVER_POSITION = (0.45, 0.0, 0.40)


@dataclass
class Move:
    trajectory: JointTrajectory
    label: str


@dataclass
class GripperCommand:
    action: Literal["open", "close"]
    label: str


@dataclass
class Verify:
    """Where the loop checks that the object came up with the gripper."""

    label: str = "verify"
    lift_height: float = 0.0  # how far the plan lifted the grasp point, m


PlanStep = Union[Move, GripperCommand, Verify]


@dataclass
class PickPlan:
    steps: list[PlanStep]
    T_base_grasp_used: np.ndarray  # the grasp pose planned for (the given one or turned by pi)
    q_grasp: np.ndarray  # (7,) joint angles at the grasp
    notes: list[str] = field(default_factory=list)  # e.g. which yaw was kept and why
    # After a guarded move stopped at contact: the next move (the lift) planned again from where the arm stands,
    # ``rejoin(next_trajectory, q_now)``; it raises OgrgError when no safe lift starts there.
    rejoin: Callable[[JointTrajectory, np.ndarray], JointTrajectory] | None = None
    held: HeldBox | None = None  # the held object as the lift and the hand-over were checked with it (None: unchecked)
    ok = True

    def trajectories(self) -> list[JointTrajectory]:
        return [step.trajectory for step in self.steps if isinstance(step, Move)]

    @property
    def labels(self) -> list[str]:
        return [step.label for step in self.steps]

    @property
    def duration(self) -> float:
        """Time spent moving (gripper settle times not included), s."""
        return float(sum(t.duration for t in self.trajectories()))


@dataclass
class PlanFailure:
    reason: str
    ok = False


class _Infeasible(Exception):
    """Internal: a candidate plan failed; the message is the user-facing reason."""


def plan_pick(
    T_base_grasp: np.ndarray,
    q_start: np.ndarray,
    kinematics: ArmKinematics,
    limits: ArmLimits,
    workspace: Workspace,
    speed_scale: float,
    home_q: np.ndarray,
    handover_q: np.ndarray | None = None,
    pregrasp_height: float = 0.10,
    lift_height: float = 0.15,
    *,
    handover_position: tuple[float, float, float] = DEFAULT_HANDOVER_POSITION,
    joint_margin: float = 0.02,
    line_tolerance: float = 0.005,
    restarts: int = 8,
    dt: float = 0.004,
    collision: CollisionChecker | None = None,
    guard_force_n: float | None = None,
) -> PickPlan | PlanFailure:
    """Plan the whole pick for a tool pose ``T_base_grasp`` (4x4, base frame, see kinematics' axes).

    ``line_tolerance`` bounds how far the tool may stray from the vertical line during descend
    and lift (5 mm by default: one joint-space move sways up to about 1 cm over 10 cm, so
    most descends get split once, adding one stop at rest halfway).

    The gripper is symmetric, so the grasp and the grasp turned by pi about tool z are both
    tried; of those that plan, the one needing the smaller turn of the wrist (joint 7) from
    ``q_start`` is kept, ties going to the one nearer joint 7's mid-range.

    ``collision``: whole-arm collision checking of every move (None: only the tool point and the
    fingertips are checked, as in data generation).

    ``guard_force_n`` marks the descent as a guarded move (``JointTrajectory.guard_force_n``): the arm stops
    at that contact force and the gripper closes there; None: contact during the descent is a fault. A rig's
    value is ``rig.config.contact.guard`` (its ``[contact]`` section).
    """
    T_base_grasp = np.asarray(T_base_grasp, dtype=float)
    q_start = np.asarray(q_start, dtype=float)
    home_q = np.asarray(home_q, dtype=float)
    if T_base_grasp.shape != (4, 4) or q_start.shape != (7,) or home_q.shape != (7,):
        raise ValueError("plan_pick needs a 4x4 grasp pose and 7-vectors for q_start and home_q")
    if not (0.0 < speed_scale <= 1.0):
        raise ValueError(f"speed_scale must be in (0, 1], got {speed_scale}")
    safe = limits.with_margin(joint_margin)
    if not limits.contains(q_start):
        return PlanFailure("the arm starts outside its joint limits; move it back within them by hand")
    if not safe.contains(home_q):
        return PlanFailure(
            f"home_q is outside the {limits.model} joint limits less a {joint_margin} rad margin; fix the rig's home_q"
        )
    if handover_q is not None:
        handover_q = np.asarray(handover_q, dtype=float)
        if handover_q.shape != (7,) or not safe.contains(handover_q):
            return PlanFailure("handover_q is not 7 joint angles within the joint limits less the margin; fix it")

    planner = _PickPlanner(
        kinematics, limits, safe, workspace, speed_scale, dt, restarts, line_tolerance, handover_position, collision
    )
    # The grasp itself first: a grasp outside the workspace fails the same way for both yaws.
    try:
        planner.check_pose(T_base_grasp, "grasp pose")
    except _Infeasible as exc:
        return PlanFailure(str(exc))

    flip = np.diag([-1.0, -1.0, 1.0, 1.0])  # a turn by pi about tool z
    candidates = []
    for T in (T_base_grasp, T_base_grasp @ flip):
        ik = kinematics.ik(T, planner.wrist_seed(T, home_q), safe, restarts=restarts)
        candidates.append((T, ik))
    mid7 = safe.q_mid[6]

    def preference(candidate):
        _, ik = candidate
        if not ik.success:
            return (1, 0.0, 0.0)
        return (0, abs(ik.q[6] - q_start[6]), abs(ik.q[6] - mid7))

    failures = []
    for T, ik in sorted(candidates, key=preference):
        try:
            plan = planner.plan(T, ik, q_start, home_q, handover_q, pregrasp_height, lift_height, guard_force_n)
        except _Infeasible as exc:
            failures.append(str(exc))
            continue
        turned = T is not T_base_grasp
        plan.notes.append(
            "grasp turned by 180 degrees about the tool axis" if turned else "grasp used as given"
        )
        if failures:
            plan.notes.append(f"the other yaw failed: {failures[0]}")
        return plan
    if failures[0] == failures[1]:
        return PlanFailure(failures[0])
    return PlanFailure(f"{failures[0]} (turned by 180 degrees: {failures[1]})")


class _PickPlanner:
    def __init__(self, kin, limits, safe, workspace, speed_scale, dt, restarts, line_tolerance, handover_position,
                 collision: CollisionChecker | None = None):
        self.kin = kin
        self.limits = limits
        self.safe = safe
        self.ws = workspace
        self.speed_scale = speed_scale
        self.dt = dt
        self.restarts = restarts
        self.line_tolerance = line_tolerance
        self.handover_position = np.asarray(handover_position, dtype=float)
        self.collision = collision

    # ---- checks -------------------------------------------------------------------------
    def check_pose(self, T: np.ndarray, what: str) -> None:
        self._check_points(T[:3, 3][None], self.kin.fingertip_points(T)[None], what, "is outside")

    def _check_points(self, p_tool: np.ndarray, p_tips: np.ndarray, what: str, verb: str = "leaves") -> None:
        """p_tool (N, 3) tool points; p_tips (N, 2, 3) fingertips. Raises _Infeasible at the first bad one."""
        where = self.ws.first_outside(p_tool)
        if where is not None:
            raise _Infeasible(f"{what} {verb} the workspace box at {where}")
        floor = self.ws.table_z + self.ws.floor_margin
        tip_z = p_tips[..., 2].min(axis=-1)
        if np.any(tip_z < floor):
            i = int(np.argmax(tip_z < floor))
            raise _Infeasible(
                f"{what} brings the fingertips to z={tip_z[i]:.4f}, below the table plus margin "
                f"(z={floor:.4f}); grasp higher"
            )

    def check_trajectory(self, traj: JointTrajectory, what: str) -> np.ndarray:
        poses = self.kin.tool_poses(traj.q)
        tips = self.kin.fingertip_points_many(poses)
        self._check_points(poses[:, :3, 3], tips, what)
        return poses

    def check_collisions(self, traj: JointTrajectory, what: str, held: HeldBox | None) -> None:
        if self.collision is not None:
            contact = self.collision.first_contact(traj, held)
            if contact is not None:
                raise _Infeasible(f"{what}: {contact.describe()} {traj.times[contact.sample]:.2f} s into the move; "
                                  f"{contact.hint}")

    def held_box(self, T_grasp: np.ndarray) -> HeldBox | None:
        """The object between the fingers from the grasp to the release, for the collision check."""
        if self.collision is None:
            return None
        from ogrg_robot.motion.collision import HeldBox

        return HeldBox.from_grasp(T_grasp, self.ws.table_z, 2 * self.kin.finger_travel, self.ws.floor_margin)

    # ---- IK -----------------------------------------------------------------------------
    def wrist_seed(self, T: np.ndarray, home_q: np.ndarray) -> np.ndarray:
        """home_q with joint 7 turned so that the tool's yaw matches T's: IK then stays near home's posture."""
        T_home = self.kin.fk(home_q)
        yaw_home = np.arctan2(T_home[1, 0], T_home[0, 0])
        yaw = np.arctan2(T[1, 0], T[0, 0])
        # Joint 7 turns the tool about its own z; with tool z pointing down, that is about -base z.
        sign = -1.0 if T_home[2, 2] < 0 else 1.0
        turn = np.angle(np.exp(1j * (yaw - yaw_home)))
        seed = home_q.copy()
        seed[6] += sign * turn
        return self.safe.clip(seed)

    def solve(self, T: np.ndarray, seed: np.ndarray, what: str) -> np.ndarray:
        result = self.kin.ik(T, seed, self.safe, restarts=self.restarts)
        if not result.success:
            self.solve_failed(result, what)
        return result.q

    # ---- moves --------------------------------------------------------------------------
    def move(self, q_a: np.ndarray, q_b: np.ndarray, label: str, held: HeldBox | None = None) -> JointTrajectory:
        try:
            traj = plan_joint_move(q_a, q_b, self.limits, self.speed_scale, self.dt, label)
        except OgrgError as exc:
            raise _Infeasible(str(exc)) from None
        self.check_trajectory(traj, label)
        self.check_collisions(traj, label, held)
        return traj

    def vertical_move(self, q_a, q_b, T_a, T_b, label: str, held: HeldBox | None = None) -> JointTrajectory:
        """A move between two poses on one vertical line that keeps the tool near that line.

        One joint-space move first; if its tool path strays more than ``line_tolerance`` from
        the line, the line is split into more IK'd poses (each seeded from the one before)
        and the short moves between them are chained.
        """
        p_a, p_b = T_a[:3, 3], T_b[:3, 3]
        deviation = np.inf
        for pieces in (1, 2, 4, 8):
            qs = [q_a]
            for k in range(1, pieces):
                T_k = T_a.copy()
                T_k[:3, 3] = p_a + (p_b - p_a) * k / pieces
                qs.append(self.solve(T_k, qs[-1], f"{label} pose {k}/{pieces}"))
            qs.append(q_b)
            try:
                segments = [
                    plan_joint_move(a, b, self.limits, self.speed_scale, self.dt, label) for a, b in zip(qs, qs[1:])
                ]
            except OgrgError as exc:
                raise _Infeasible(str(exc)) from None
            traj = concatenate(segments, label=label)
            poses = self.check_trajectory(traj, label)
            deviation = _distance_to_segment(poses[:, :3, 3], p_a, p_b).max()
            if deviation <= self.line_tolerance:
                self.check_collisions(traj, label, held)  # only the path kept: the others are not executed
                return traj
        raise _Infeasible(
            f"{label} strays {deviation * 100:.1f} cm from the vertical line even in 8 pieces "
            f"(allowed {self.line_tolerance * 100:.1f} cm); the grasp is too close to a singularity"
        )

    # ---- the plan -----------------------------------------------------------------------
    def plan(self, T_grasp, ik_grasp, q_start, home_q, handover_q, pregrasp_height, lift_height,
             guard_force_n: float | None = None) -> PickPlan:
        if not ik_grasp.success:
            self.solve_failed(ik_grasp, "grasp pose")
        q_grasp = ik_grasp.q
        T_pre = _raised(T_grasp, pregrasp_height)
        T_lift = _raised(T_grasp, lift_height)
        self.check_pose(T_pre, "pre-grasp pose")
        self.check_pose(T_lift, "lift pose")
        q_pre = self.solve(T_pre, q_grasp, "pre-grasp pose")
        q_lift = self.solve(T_lift, q_grasp, "lift pose")
        if handover_q is None:
            T_hand = T_grasp.copy()
            T_hand[:3, 3] = self.handover_position
            self.check_pose(T_hand, "hand-over pose")
            handover_q = self.solve(T_hand, q_lift, "hand-over pose")
        else:
            self.check_pose(self.kin.fk(handover_q), "hand-over pose")
        self.check_pose(self.kin.fk(home_q), "home pose")
        held = self.held_box(T_grasp)
        approach = self.move(q_start, q_pre, "approach")  # checked first: a failure names the first move that fails
        descend = replace(self.vertical_move(q_pre, q_grasp, T_pre, T_grasp, "descend"), guard_force_n=guard_force_n)

        def rejoin(trajectory: JointTrajectory, q_now: np.ndarray) -> JointTrajectory:
            """The lift again, on the vertical line from where the descent stopped (above the planned grasp).

            That line is part of the checked lift's, so its collision check stands; the fingertips may rest on the
            table (what stopped the descent), so the floor margin is what they have now."""
            q_end = np.asarray(trajectory.q[-1], dtype=float)
            T_now = self.kin.fk(q_now)
            tips_z = float(self.kin.fingertip_points(T_now)[:, 2].min())
            lifting = copy.copy(self)
            lifting.collision = None
            lifting.ws = replace(self.ws, floor_margin=min(self.ws.floor_margin, tips_z - self.ws.table_z - 1e-4))
            try:
                return lifting.vertical_move(q_now, q_end, T_now, self.kin.fk(q_end), trajectory.label)
            except _Infeasible as exc:
                raise OgrgError(f"no safe {trajectory.label} from where the arm stopped at contact: {exc}") from None

        steps: list[PlanStep] = [
            GripperCommand("open", "open"),
            Move(approach, "approach"),
            Move(descend, "descend"),
            GripperCommand("close", "grasp"),
            Move(self.vertical_move(q_grasp, q_lift, T_grasp, T_lift, "lift", held), "lift"),
            Verify("verify", lift_height=lift_height),
            Move(self.move(q_lift, handover_q, "handover", held), "handover"),
            GripperCommand("open", "release"),
            Move(self.move(handover_q, home_q, "home"), "home"),
        ]
        return PickPlan(steps=steps, T_base_grasp_used=T_grasp.copy(), q_grasp=q_grasp.copy(), rejoin=rejoin,
                        held=held)

    def solve_failed(self, result, what: str) -> None:
        raise _Infeasible(
            f"{what} unreachable: IK failed within {IK_POSITION_TOL * 1e3:.0f} mm and "
            f"{np.rad2deg(IK_ROTATION_TOL):.1f} deg after {self.restarts} restarts "
            f"(best {result.position_error_m * 1e3:.1f} mm, {np.rad2deg(result.rotation_error_rad):.2f} deg)"
        )


def _raised(T: np.ndarray, height: float) -> np.ndarray:
    out = T.copy()
    out[2, 3] += height
    return out


def _distance_to_segment(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip((points - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)
