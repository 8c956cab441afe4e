"""Forward and inverse kinematics of the arm's tool frame with Pinocchio.

Tool frame convention (checked against the URDF in tests/test_motion_ik.py): for the Panda
hand's ``panda_grasptarget`` frame, the point between the fingertips,

* tool **z** points out of the hand towards the fingertips (the approach direction), and
* the fingers close along tool **y** (the left finger sits at +y, the right at -y).

``ogrg_robot.grasp.pose.top_down_pose`` builds grasp poses with exactly this convention
(z down, y the closing direction), so a grasp pose can go to ``ik`` as it is.

A rig's ``[tool]`` (``ogrg_robot.motion.geometry.Tool``) replaces that frame by its own tool point,
added to the model on the flange (``panda_link8``): a longer gripper plans with its real fingertips.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ogrg_robot.motion.geometry import Obstacle, Tool
from ogrg_robot.motion.limits import ArmLimits

if TYPE_CHECKING:
    from ogrg_robot.motion.collision import CollisionChecker

# Success tolerances of ``ArmKinematics.ik``.
IK_POSITION_TOL = 1e-3  # m
IK_ROTATION_TOL = np.deg2rad(0.5)  # rad

# How far the fingertips reach beyond the tool point along tool z: the pybullet Panda finger
# collision mesh ends 0.0538 m past the finger joint, which sits 0.0584 m down the hand,
# while panda_grasptarget is 0.105 m down the hand (0.0584 + 0.0538 - 0.105 = 0.0072).
FINGERTIP_BEYOND_TOOL = 0.0072  # m


@dataclass
class IKResult:
    """The outcome of one IK solve. ``q`` is the best configuration found, even on failure."""

    q: np.ndarray  # (7,) rad
    success: bool
    position_error_m: float
    rotation_error_rad: float
    iterations: int  # over all tries

    def __bool__(self) -> bool:
        return self.success


def _default_urdf() -> Path:
    from ogrg_robot.assets import panda_urdf_path

    return panda_urdf_path()


class ArmKinematics:
    """Kinematics of a 7-DoF arm's tool frame; the hand's finger joints are held fixed.

    ``finger_opening`` is each finger's travel (0 closed, 0.04 fully open on the Panda hand);
    it does not move the tool frame, only the finger frames. ``tool``: a rig's own gripper, whose
    tool point becomes the tool frame (named ``tool_tcp``) and whose fingertips the safety checks
    use; None keeps the URDF's Franka Hand (``tool_frame``).
    """

    FLANGE_FRAME = "panda_link8"
    TOOL_TCP_FRAME = "tool_tcp"

    def __init__(
        self,
        urdf: str | Path | None = None,
        tool_frame: str = "panda_grasptarget",
        finger_opening: float = 0.04,
        fingertip_beyond_tool: float = FINGERTIP_BEYOND_TOOL,
        tool: Tool | None = None,
    ) -> None:
        import pinocchio as pin

        self._pin = pin
        self.urdf = Path(urdf) if urdf is not None else _default_urdf()
        if not self.urdf.is_file():
            raise FileNotFoundError(f"URDF {self.urdf} does not exist")
        self.model = pin.buildModelFromUrdf(str(self.urdf))
        self.data = self.model.createData()
        if self.model.nq < 7:
            raise ValueError(f"{self.urdf} has {self.model.nq} joints; an arm needs 7")
        self.tool = tool
        self._checkers: dict[tuple, CollisionChecker] = {}
        self.finger_travel = 0.04  # each fingertip's distance from the tool axis, open (the Franka Hand's)
        if tool is not None:
            tool_frame = self._add_tool_frame(tool)
            fingertip_beyond_tool = tool.fingertip_beyond_tcp
            self.finger_travel = tool.finger_travel
            self.data = self.model.createData()
        if not self.model.existFrame(tool_frame):
            raise ValueError(f"{self.urdf} has no frame named '{tool_frame}'")
        self.tool_frame = tool_frame
        self.tool_frame_id = self.model.getFrameId(tool_frame)
        self.fingertip_beyond_tool = float(fingertip_beyond_tool)
        # The configuration beyond the arm's 7 joints (the fingers), held at a fixed value.
        self._q_rest = np.clip(
            np.full(self.model.nq - 7, float(finger_opening)),
            self.model.lowerPositionLimit[7:],
            self.model.upperPositionLimit[7:],
        )

    def _add_tool_frame(self, tool: Tool) -> str:
        pin = self._pin
        if not self.model.existFrame(self.FLANGE_FRAME):
            raise ValueError(f"{self.urdf} has no flange frame '{self.FLANGE_FRAME}' to mount the rig's [tool] on")
        flange_id = self.model.getFrameId(self.FLANGE_FRAME)
        flange = self.model.frames[flange_id]
        T = tool.T_flange_tcp
        placement = flange.placement * pin.SE3(T[:3, :3], T[:3, 3])
        self.model.addFrame(pin.Frame(self.TOOL_TCP_FRAME, flange.parentJoint, flange_id, placement, pin.OP_FRAME))
        return self.TOOL_TCP_FRAME

    @classmethod
    def for_rig(cls, tool: Tool | None, is_real: bool) -> "ArmKinematics":
        """The kinematics a rig plans with: a real rig's ``[tool]``; a simulated arm always has the Franka Hand."""
        return cls(tool=tool if is_real else None)

    def collision_checker(self, table_z: float, obstacles: tuple[Obstacle, ...] = (),
                          clearance: float = 0.01) -> CollisionChecker:
        """This arm's and tool's collision model in a world; built once per world (it takes tens of ms)."""
        from ogrg_robot.motion.collision import CollisionChecker

        key = (float(table_z), tuple(obstacles), float(clearance))
        if key not in self._checkers:
            self._checkers[key] = CollisionChecker(self, table_z, tuple(obstacles), clearance)
        return self._checkers[key]

    # ---- forward kinematics -------------------------------------------------------------
    def full_q(self, q7: np.ndarray) -> np.ndarray:
        q7 = np.asarray(q7, dtype=float)
        if q7.shape != (7,):
            raise ValueError(f"expected 7 joint angles, got shape {q7.shape}")
        return np.concatenate([q7, self._q_rest])

    def _placement(self, q9: np.ndarray, frame_id: int):
        self._pin.forwardKinematics(self.model, self.data, q9)
        return self._pin.updateFramePlacement(self.model, self.data, frame_id)

    def fk(self, q7: np.ndarray) -> np.ndarray:
        """T_base_tool (4x4) at joint angles ``q7``."""
        return self._placement(self.full_q(q7), self.tool_frame_id).homogeneous.copy()

    def frame_pose(self, q7: np.ndarray, frame: str) -> np.ndarray:
        """T_base_frame (4x4) of any URDF frame, e.g. ``panda_leftfinger``."""
        if not self.model.existFrame(frame):
            raise ValueError(f"{self.urdf} has no frame named '{frame}'")
        return self._placement(self.full_q(q7), self.model.getFrameId(frame)).homogeneous.copy()

    def tool_positions(self, q_path: np.ndarray) -> np.ndarray:
        """Tool positions (N, 3) along a joint path (N, 7)."""
        q_path = np.asarray(q_path, dtype=float)
        out = np.empty((len(q_path), 3))
        q9 = np.concatenate([np.zeros(7), self._q_rest])
        for i, q7 in enumerate(q_path):
            q9[:7] = q7
            out[i] = self._placement(q9, self.tool_frame_id).translation
        return out

    def tool_poses(self, q_path: np.ndarray) -> np.ndarray:
        """Tool poses (N, 4, 4) along a joint path (N, 7)."""
        q_path = np.asarray(q_path, dtype=float)
        out = np.empty((len(q_path), 4, 4))
        q9 = np.concatenate([np.zeros(7), self._q_rest])
        for i, q7 in enumerate(q_path):
            q9[:7] = q7
            out[i] = self._placement(q9, self.tool_frame_id).homogeneous
        return out

    def fingertip_points(self, T_base_tool: np.ndarray, opening: float | None = None) -> np.ndarray:
        """The two fingertips (2, 3) in the base frame for a tool pose, each ``opening`` from the tool axis.

        Used to keep the fingertips above the table: they reach ``fingertip_beyond_tool``
        past the tool point along tool z, and sit at +-``opening`` along tool y (None: the
        tool's open fingers, ``finger_travel``).
        """
        opening = self.finger_travel if opening is None else opening
        T = np.asarray(T_base_tool, dtype=float)
        tip_centre = T[:3, 3] + self.fingertip_beyond_tool * T[:3, 2]
        return np.stack([tip_centre + opening * T[:3, 1], tip_centre - opening * T[:3, 1]])

    def fingertip_points_many(self, T_base_tool: np.ndarray, opening: float | None = None) -> np.ndarray:
        """``fingertip_points`` for a stack of tool poses (N, 4, 4) -> (N, 2, 3)."""
        opening = self.finger_travel if opening is None else opening
        T = np.asarray(T_base_tool, dtype=float)
        tip_centre = T[:, :3, 3] + self.fingertip_beyond_tool * T[:, :3, 2]
        side = opening * T[:, :3, 1]
        return np.stack([tip_centre + side, tip_centre - side], axis=1)

    # ---- inverse kinematics -------------------------------------------------------------
    def ik(
        self,
        T_target: np.ndarray,
        q_seed: np.ndarray,
        limits: ArmLimits,
        restarts: int = 8,
        rng: np.random.Generator | int | None = None,
        max_iterations: int = 150,
    ) -> IKResult:
        """Joint angles that put the tool at ``T_target`` (4x4, base frame), within ``limits``.

        Damped least squares on the SE(3) log error, each step clamped to the joint limits.
        The first try starts from ``q_seed`` (clipped into the limits), so a solution near
        the seed is preferred; if it fails, up to ``restarts`` tries start from random seeds
        drawn uniformly inside the limits (``rng``: a Generator or a seed; None means seed 0,
        so results are reproducible). Success means within IK_POSITION_TOL (1 mm) and
        IK_ROTATION_TOL (0.5 degree); on failure ``q`` is the closest configuration found.
        """
        pin = self._pin
        T_target = np.asarray(T_target, dtype=float)
        if T_target.shape != (4, 4) or not np.all(np.isfinite(T_target)):
            raise ValueError("T_target must be a finite 4x4 transform")
        R = T_target[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise ValueError("T_target's rotation is not a proper rotation matrix")
        target = pin.SE3(R, T_target[:3, 3])
        if not isinstance(rng, np.random.Generator):
            rng = np.random.default_rng(0 if rng is None else rng)

        seeds = [limits.clip(np.asarray(q_seed, dtype=float))]
        best: IKResult | None = None
        total_iterations = 0
        for attempt in range(restarts + 1):
            seed = seeds[0] if attempt == 0 else rng.uniform(limits.q_lo, limits.q_hi)
            q, pos_err, rot_err, iterations = self._solve(target, seed, limits, max_iterations)
            total_iterations += iterations
            success = pos_err <= IK_POSITION_TOL and rot_err <= IK_ROTATION_TOL
            result = IKResult(q, success, pos_err, rot_err, total_iterations)
            if best is None or _ik_score(result) < _ik_score(best):
                best = result
            if success:
                best = result
                break
        assert best is not None  # restarts + 1 >= 1 tries
        best.iterations = total_iterations
        return best

    def _solve(self, target, seed: np.ndarray, limits: ArmLimits, max_iterations: int):
        pin = self._pin
        model, data, fid = self.model, self.data, self.tool_frame_id
        q9 = np.concatenate([seed, self._q_rest])
        lo, hi = limits.q_lo, limits.q_hi
        # Converge well past the success tolerance so that a success is not marginal.
        pos_goal, rot_goal = 1e-3 * IK_POSITION_TOL, 1e-3 * IK_ROTATION_TOL
        eye6 = np.eye(6)
        pos_err = rot_err = np.inf
        iterations = 0
        for iterations in range(1, max_iterations + 1):
            pin.forwardKinematics(model, data, q9)
            T_cur = pin.updateFramePlacement(model, data, fid)
            J = pin.computeFrameJacobian(model, data, q9, fid, pin.LOCAL)[:, :7]
            cur_M_target = T_cur.actInv(target)
            err = pin.log6(cur_M_target).vector  # (v, w) in the tool frame
            pos_err, rot_err = float(np.linalg.norm(cur_M_target.translation)), float(np.linalg.norm(err[3:]))
            if pos_err < pos_goal and rot_err < rot_goal:
                break
            # Error dynamics: d(err)/dq = Jlog6(target^-1 cur) J; damping grows with the error
            # (Levenberg-Marquardt style) so big errors take cautious steps near singularities.
            Je = pin.Jlog6(cur_M_target.inverse()) @ J
            damping = 1e-6 + 1e-2 * float(err @ err)
            dq = Je.T @ np.linalg.solve(Je @ Je.T + damping * eye6, err)
            # A joint at its limit that the step pushes further out is locked for this step,
            # and the others re-solve the error: plain clamping alone stalls there.
            q7 = q9[:7]
            blocked = ((q7 <= lo + 1e-9) & (dq < 0)) | ((q7 >= hi - 1e-9) & (dq > 0))
            if blocked.any():
                Jf = Je * ~blocked
                dq = Jf.T @ np.linalg.solve(Jf @ Jf.T + damping * eye6, err)
            step = float(np.max(np.abs(dq)))
            if step > 0.5:  # rad: keep each step inside the linearisation's validity
                dq *= 0.5 / step
            q9[:7] = np.clip(q9[:7] + dq, lo, hi)
        else:
            # The loop ran out: measure the final configuration's error.
            T_cur = self._placement(q9, fid)
            cur_M_target = T_cur.actInv(target)
            pos_err = float(np.linalg.norm(cur_M_target.translation))
            rot_err = float(np.linalg.norm(pin.log3(cur_M_target.rotation)))
        return q9[:7].copy(), pos_err, rot_err, iterations


def _ik_score(result: IKResult) -> float:
    # Compare failed tries by the error relative to the tolerances.
    return max(result.position_error_m / IK_POSITION_TOL, result.rotation_error_rad / IK_ROTATION_TOL)


def pose_error(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """(position error m, rotation angle rad) between two 4x4 poses."""
    T_a, T_b = np.asarray(T_a, dtype=float), np.asarray(T_b, dtype=float)
    dp = float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]))
    cos = (np.trace(T_a[:3, :3].T @ T_b[:3, :3]) - 1.0) / 2.0
    return dp, float(np.arccos(np.clip(cos, -1.0, 1.0)))
