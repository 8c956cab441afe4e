"""Franka arm (Panda or FR3) and Franka Hand through franky (PyPI ``franky-control``).

How a planned trajectory runs on the arm: our trajectories (``ogrg_robot.motion``) are
chains of rest-to-rest Ruckig moves. franky plans its own jerk-limited motion in its 1 kHz
loop, so each rest-to-rest piece becomes one ``JointWaypoint`` to the piece's end. Dense
waypoints with target velocities would make franky stop and re-plan at each of them (it
time-synchronises every waypoint, which overshoots and crawls; measured on franky-sim), so
they are not used. The arm's own limits are set to the plan's limits for the arm model
(``ogrg_robot.motion.limits``), the robot's relative dynamics factor caps the speed (the
rig's speed scale), and a per-waypoint factor stretches a move to the plan's duration.
Before moving, the driver predicts franky's path with Ruckig (as franky computes it: time
synchronisation) and refuses a move that would leave the planned path by more than
``max_path_deviation``. With a ``path_check`` (the trial loop sets one on a real rig: the plan's
own collision and workspace checks), that predicted path itself, sampled as densely as the
plan, is checked before anything is sent; a path that would hit something is refused and the
arm does not move.

Contact: the rig's reflex thresholds go to the robot on connect (franky's ``set_collision_behavior``); a
guarded move (``JointTrajectory.guard_force_n``, the descent to a grasp) carries a franky reaction that
replaces the motion with a joint stop once the estimated external force along z (either sign: the sign of
the robot's estimate at a table contact is for a real robot to show) exceeds the guard, so the arm stops
at contact instead of pressing on until a reflex. A reflex or a user stop is a ``ReflexError``.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Callable, ClassVar, Literal, NamedTuple

import numpy as np

from ogrg_robot.errors import DriverError, OgrgError, ReflexError
from ogrg_robot.hardware import Arm, FollowResult, Gripper, JointState, JointTrajectory

if TYPE_CHECKING:
    import franky

REST_SPEED = 1e-6  # rad/s: a trajectory sample slower than this on every joint is at rest
# franky's own collision thresholds (its Robot's defaults), kept where a rig sets only the other kind
DEFAULT_COLLISION_TORQUE_NM = 20.0
DEFAULT_COLLISION_FORCE_N = 30.0

# (franky's predicted joint samples (N, 7) of a move, the move) -> None when clear, else what it would hit
PathCheck = Callable[[np.ndarray, JointTrajectory], str | None]


def _import_franky() -> ModuleType:
    try:
        import franky
    except ImportError:
        raise OgrgError("the Franka drivers need franky: pip install 'ogrg-robot[franka]' (see docs/real-rig.md)") from None
    return franky


class PoseSample(NamedTuple):
    """One robot state's kinematics: measured (q, O_T_EE) and commanded (q_d, O_T_EE_d).

    ``F_T_EE`` maps end-effector coordinates to the flange (link8): the robot's EE is its
    flange pose times F_T_EE. Poses are 4x4 in the robot base frame.
    """

    q: np.ndarray
    O_T_EE: np.ndarray
    q_d: np.ndarray
    O_T_EE_d: np.ndarray
    F_T_EE: np.ndarray


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _connect_error(exc: BaseException, host: str, model: str) -> DriverError:
    name = type(exc).__name__
    if name == "IncompatibleVersionException":
        return DriverError(
            f"the robot at {host} speaks another libfranka version ({' '.join(str(exc).split())}); install the franky "
            "wheel built for your robot's server version (docs/real-rig.md, 'Installing franky')"
        )
    if name == "RealtimeException":
        return DriverError(
            f"franky needs a real-time kernel to drive the arm at {host} ({' '.join(str(exc).split())}); install a "
            "PREEMPT_RT kernel, or set realtime = \"ignore\" in [arm] for a simulator only"
        )
    return DriverError(
        f"could not connect to the {model} at {host} ({' '.join(str(exc).split())}); check the cable and the IP "
        "address, that the brakes are open and FCI is activated in Desk"
    )


@dataclass(frozen=True)
class FrankyArmConfig:
    """``[arm]`` with ``driver = "franky"``."""

    host: str  # the robot's FCI address
    model: str = "panda"  # panda or fr3: selects the joint limits
    speed_scale: float = 0.1  # the robot's relative dynamics factor (a rig file's default: its [safety] speed_scale)
    realtime: Literal["enforce", "ignore"] = "enforce"  # "ignore" only for a simulator: franky then runs without RT
    goal_tolerance: float = 0.005  # rad
    start_tolerance: float = 0.02  # rad
    settle_timeout_s: float = 2.0
    max_path_deviation: float = 0.02  # rad between the planned path and franky's
    poll_period_s: float = 0.01
    # Reflex thresholds (a rig file's default: its [contact]); None: the robot's own.
    collision_torque_nm: tuple[float, ...] | None = None  # 7 joints, Nm
    collision_force_n: tuple[float, ...] | None = None  # x, y, z (N), then about x, y, z (Nm)


class FrankyArm(Arm):
    """A Franka Panda or FR3 driven through franky.

    ``speed_scale`` is the robot's relative dynamics factor: no motion exceeds this fraction
    of the arm's velocity, acceleration and jerk limits, whatever the trajectory asks for.
    """

    config_class: ClassVar[type[FrankyArmConfig]] = FrankyArmConfig

    def __init__(
        self,
        host: str,
        model: str = "panda",
        speed_scale: float = 0.1,
        realtime: bool = True,
        goal_tolerance: float = 0.005,
        start_tolerance: float = 0.02,
        settle_timeout_s: float = 2.0,
        max_path_deviation: float = 0.02,
        poll_period_s: float = 0.01,
        collision_torque_nm: tuple[float, ...] | None = None,
        collision_force_n: tuple[float, ...] | None = None,
    ) -> None:
        from ogrg_robot.motion.limits import limits_for

        self.host = str(host)
        self.limits = limits_for(model)  # raises OgrgError naming the known models
        self.model = self.limits.model
        if not 0.0 < float(speed_scale) <= 1.0:
            raise OgrgError(f"[arm] speed_scale must be in (0, 1], got {speed_scale}")
        self.speed_scale = float(speed_scale)
        self.realtime = bool(realtime)
        self.goal_tolerance = float(goal_tolerance)
        self.start_tolerance = float(start_tolerance)
        self.settle_timeout_s = float(settle_timeout_s)
        self.max_path_deviation = float(max_path_deviation)
        self.poll_period_s = float(poll_period_s)
        self.collision_torque_nm = _thresholds(collision_torque_nm, 7, "collision_torque_nm")
        self.collision_force_n = _thresholds(collision_force_n, 6, "collision_force_n")
        self.path_check: PathCheck | None = None  # franky's predicted path of each move, checked before it is sent
        self._robot: franky.Robot | None = None
        self._lost = False  # the connection dropped: the robot stopped itself, nothing to send

    @classmethod
    def from_config(cls, config: FrankyArmConfig) -> FrankyArm:
        """The arm a rig file's [arm] describes; not yet connected."""
        return cls(
            host=config.host, model=config.model, speed_scale=config.speed_scale, realtime=config.realtime == "enforce",
            goal_tolerance=config.goal_tolerance, start_tolerance=config.start_tolerance,
            settle_timeout_s=config.settle_timeout_s, max_path_deviation=config.max_path_deviation,
            poll_period_s=config.poll_period_s, collision_torque_nm=config.collision_torque_nm,
            collision_force_n=config.collision_force_n,
        )

    # ---- session ------------------------------------------------------------------------
    def connect(self) -> None:
        if self._robot is not None:
            return
        franky = _import_franky()
        config = franky.RealtimeConfig.Enforce if self.realtime else franky.RealtimeConfig.Ignore
        try:
            robot = franky.Robot(self.host, relative_dynamics_factor=self.speed_scale, realtime_config=config)
            self._set_joint_limits(robot)
            self._set_collision_behavior(robot)
        except OgrgError:
            raise
        except Exception as exc:  # noqa: BLE001 - franky raises several unrelated types
            raise _connect_error(exc, self.host, self.model) from None
        self._robot, self._lost = robot, False

    def _set_joint_limits(self, robot: franky.Robot) -> None:
        """Plan and execute with the same limits: the model's, where franky allows them."""
        for limit, ours in (
            (robot.joint_velocity_limit, self.limits.dq_max),
            (robot.joint_acceleration_limit, self.limits.ddq_max),
            (robot.joint_jerk_limit, self.limits.dddq_max),
        ):
            limit.set(np.minimum(ours, np.asarray(limit.max, dtype=float)).tolist())

    def _set_collision_behavior(self, robot: franky.Robot) -> None:
        """The rig's reflex thresholds; where only one kind is given, the other keeps franky's default."""
        if self.collision_torque_nm is None and self.collision_force_n is None:
            return
        torque = self.collision_torque_nm or (DEFAULT_COLLISION_TORQUE_NM,) * 7
        force = self.collision_force_n or (DEFAULT_COLLISION_FORCE_N,) * 6
        robot.set_collision_behavior(list(torque), list(force))

    def disconnect(self) -> None:
        # franky closes the connection when the Robot object goes away.
        self._robot = None

    def _require(self) -> franky.Robot:
        if self._robot is None:
            raise DriverError(f"the arm at {self.host} is not connected; call connect() first (the rig does this)")
        if self._lost:
            raise DriverError(f"the connection to the arm at {self.host} was lost; reconnect (restart the trial)")
        return self._robot

    # ---- state --------------------------------------------------------------------------
    def joint_state(self) -> JointState:
        robot = self._require()
        try:
            js = robot.current_joint_state
            return JointState(q=np.array(js.position, dtype=float), dq=np.array(js.velocity, dtype=float),
                              timestamp=time.time())
        except Exception as exc:  # noqa: BLE001
            raise self._driver_error("reading the joint state", exc) from None

    def ee_pose(self) -> np.ndarray:
        """O_T_EE: the end-effector pose in the base frame as the robot reports it (4x4)."""
        return self.pose_sample().O_T_EE

    def pose_sample(self) -> "PoseSample":
        """Joint angles and end-effector poses, measured and commanded, from one robot state."""
        robot = self._require()
        try:
            state = robot.state
            return PoseSample(
                q=np.array(state.q, dtype=float), O_T_EE=np.array(state.O_T_EE.matrix, dtype=float),
                q_d=np.array(state.q_d, dtype=float), O_T_EE_d=np.array(state.O_T_EE_d.matrix, dtype=float),
                F_T_EE=np.array(state.F_T_EE.matrix, dtype=float),
            )
        except Exception as exc:  # noqa: BLE001
            raise self._driver_error("reading the robot state", exc) from None

    # ---- motion -------------------------------------------------------------------------
    def follow(self, trajectory: JointTrajectory) -> FollowResult:
        robot = self._require()
        franky = _import_franky()
        label = trajectory.label or "trajectory"
        times, q_path = self._validated(trajectory)
        ends = _rest_indices(trajectory)
        q_now = self.joint_state().q
        start_error = np.abs(q_now - q_path[0])
        if start_error.max() > self.start_tolerance:
            j = int(start_error.argmax())
            raise DriverError(
                f"'{label}' starts {start_error[j]:.3f} rad from joint {j + 1}'s measured position; "
                "plan from the arm's current state"
            )
        waypoints = []
        predicted = [q_path[:1]]  # franky's path, sampled at the planned samples' fractions of each piece
        start = 0
        for end in ends:
            piece = slice(start, end + 1)
            factor, samples = self._waypoint_factor(q_path[start], q_path[end], times[piece], q_path[piece], label)
            target = franky.JointState(q_path[end].tolist())
            waypoints.append(franky.JointWaypoint(target, relative_dynamics_factor=factor))
            predicted.append(samples[1:])
            start = end
        if self.path_check is not None:
            hit = self.path_check(np.concatenate(predicted), trajectory)
            if hit is not None:
                raise DriverError(
                    f"'{label}' refused before moving: on franky's predicted path {hit}; clear the way (or correct "
                    "the rig file's [[obstacles]], [workspace]) and plan again"
                )
        result = FollowResult(states=[self.joint_state()])
        motion = franky.JointWaypointMotion(waypoints)
        touched = self._guard(motion, trajectory.guard_force_n)
        try:
            robot.move(motion, asynchronous=True)
            while not robot.join_motion(timeout=self.poll_period_s):
                result.states.append(self.joint_state())
            if touched is not None and touched.is_set():
                result.contact = True  # stopped at contact: where it stands is the move's end
                result.states.append(self.joint_state())
            else:
                self._settle(q_path[-1], result, label)
        except DriverError:
            self._stop_quietly()
            raise
        except Exception as exc:  # noqa: BLE001 - franky's exceptions share no base class
            error = self._driver_error(f"following '{label}'", exc)  # first: it notes a lost connection
            self._stop_quietly()
            raise error from None
        except BaseException:  # Ctrl-C: stop, then let it propagate
            self._stop_quietly()
            raise
        return result

    @staticmethod
    def _guard(motion: franky.JointWaypointMotion, force_n: float | None) -> threading.Event | None:
        """A reaction that stops ``motion`` once |F_z| of the external wrench exceeds ``force_n``; the event is set
        when it fired (from franky's control thread)."""
        if force_n is None:
            return None
        franky = _import_franky()
        touched = threading.Event()
        fz = franky.Measure.FORCE_Z
        reaction = franky.Reaction((fz > force_n) | (fz < -force_n), franky.JointStopMotion())
        reaction.register_callback(lambda state, rel_time, abs_time: touched.set())
        motion.add_reaction(reaction)
        return touched

    def _validated(self, trajectory: JointTrajectory) -> tuple[np.ndarray, np.ndarray]:
        times = np.asarray(trajectory.times, dtype=float)
        q_path = np.asarray(trajectory.q, dtype=float)
        label = trajectory.label or "trajectory"
        if q_path.ndim != 2 or q_path.shape[1] != 7 or len(times) != len(q_path) or len(times) < 2:
            raise DriverError(f"'{label}' must have N >= 2 samples of 7 joints, got q {q_path.shape}, times {times.shape}")
        if not np.all(np.isfinite(q_path)) or np.any(np.diff(times) <= 0):
            raise DriverError(f"'{label}' has non-finite joint values or times that do not increase")
        lo, hi = self.limits.q_lo, self.limits.q_hi
        if np.any(q_path < lo) or np.any(q_path > hi):
            i, j = np.argwhere((q_path < lo) | (q_path > hi))[0]
            raise DriverError(
                f"'{label}' leaves the {self.model} joint limits at t={times[i]:.2f} s, joint {j + 1} "
                f"({q_path[i, j]:.3f} rad, allowed [{lo[j]:.3f}, {hi[j]:.3f}]); replan within the limits"
            )
        return times, q_path

    def _executed_limits(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        robot = self._require()
        return (np.asarray(robot.joint_velocity_limit.get(), dtype=float),
                np.asarray(robot.joint_acceleration_limit.get(), dtype=float),
                np.asarray(robot.joint_jerk_limit.get(), dtype=float))

    def _waypoint_factor(self, q_a, q_b, seg_times, seg_q, label: str) -> tuple[float, np.ndarray]:
        """The waypoint's dynamics factor that makes franky's move last as long as the planned one, and franky's
        path at the planned samples' fractions of the move (as many samples as ``seg_q``).

        franky's effective factor is this times the robot's ``speed_scale``; the result is
        at most 1, so the speed cap always holds (a plan faster than the cap runs slower).
        """
        v, a, j = self._executed_limits()
        planned = float(seg_times[-1] - seg_times[0])
        if np.allclose(q_a, q_b, atol=1e-9):
            return 1.0, np.asarray(seg_q, dtype=float)

        def duration(f: float) -> float:
            return _ruckig_move(q_a, q_b, v * f, a * f, j * f).duration

        cap = self.speed_scale
        f_hi = cap
        if duration(f_hi) < planned * (1 - 1e-3):  # the plan is slower than the cap: slow down to match
            f_lo = 1e-4
            for _ in range(40):  # duration falls monotonically as the factor grows
                f_mid = 0.5 * (f_lo + f_hi)
                if duration(f_mid) > planned:
                    f_lo = f_mid
                else:
                    f_hi = f_mid
                if f_hi - f_lo < 1e-6 * cap:
                    break
        predicted = _ruckig_move(q_a, q_b, v * f_hi, a * f_hi, j * f_hi)
        deviation = _path_deviation(seg_times - seg_times[0], seg_q, predicted)
        if deviation > self.max_path_deviation:
            raise DriverError(
                f"franky would leave the planned path of '{label}' by {deviation:.3f} rad (limit "
                f"{self.max_path_deviation:.3f}); plan with the {self.model}'s limits at speed scale <= {cap:g}, "
                "or raise [arm] max_path_deviation"
            )
        fractions = (np.asarray(seg_times, dtype=float) - seg_times[0]) / planned
        samples = np.array([predicted.at_time(s * predicted.duration)[0] for s in fractions], dtype=float)
        samples[0], samples[-1] = q_a, q_b  # Ruckig's ends are these up to rounding
        return min(1.0, f_hi / cap), samples

    def _settle(self, q_goal: np.ndarray, result: FollowResult, label: str) -> None:
        """Wait until the measured joints are at the goal; the controller lags its command a little."""
        deadline = time.monotonic() + self.settle_timeout_s
        while True:
            state = self.joint_state()
            result.states.append(state)
            error = np.abs(state.q - q_goal)
            if error.max() <= self.goal_tolerance:
                return
            if time.monotonic() > deadline:
                j = int(error.argmax())
                raise DriverError(
                    f"the arm stopped {error[j]:.3f} rad short of the end of '{label}' at joint {j + 1} "
                    f"(tolerance {self.goal_tolerance:.3f}); check for contact or a blocked joint"
                )
            time.sleep(self.poll_period_s)

    def stop(self) -> None:
        """Brake to rest within the arm's limits (a joint stop motion), or stop hard if that fails."""
        if self._robot is None or self._lost:
            return  # no session, or the robot already stopped itself when the connection dropped
        franky = _import_franky()
        try:
            self._robot.move(franky.JointStopMotion(), asynchronous=False)
            return
        except Exception:  # noqa: BLE001 - fall back to the hard stop below
            pass
        try:
            self._robot.stop()
        except Exception as exc:  # noqa: BLE001
            raise self._driver_error("stopping the arm", exc) from None

    def _stop_quietly(self) -> None:
        try:
            self.stop()
        except Exception:  # noqa: BLE001 - the original error is the one to report
            pass

    def recover(self) -> None:
        robot = self._require()
        try:
            ok = robot.recover_from_errors()
        except Exception as exc:  # noqa: BLE001
            raise self._driver_error("recovering from errors", exc) from None
        if ok is False:
            raise DriverError(f"the arm at {self.host} did not recover; check Desk for the error and release the brakes")

    def _driver_error(self, doing: str, exc: BaseException) -> DriverError:
        name = type(exc).__name__
        text = " ".join(str(exc).split())
        if name == "NetworkException" or text == "Net Exception":
            self._lost = True
            return DriverError(
                f"lost the connection to the arm at {self.host} while {doing} ({text}); the arm stops by itself — "
                "check the network and the robot, then restart"
            )
        if name in ("ControlException", "CommandException"):
            # libfranka reports a pressed user stop and some reflexes (a joint or Cartesian limit, a collision
            # during a command) as a CommandException, the rest of the reflexes as a ControlException.
            return ReflexError(
                f"the arm at {self.host} stopped while {doing}: a user stop or a reflex ({text}); release the user "
                "stop or clear the cause (move the arm free by hand in guiding mode if it touched something), then "
                "recover: ogrg arm recover --rig RIG.toml (or in Desk)"
            )
        return DriverError(f"the arm at {self.host} failed while {doing}: {_one_line(exc)}")


def _thresholds(values: tuple[float, ...] | None, n: int, name: str) -> tuple[float, ...] | None:
    if values is None:
        return None
    if len(values) != n or any(not float(v) > 0 for v in values):
        raise OgrgError(f"[arm] {name} needs {n} positive values, got {list(values)}")
    return tuple(float(v) for v in values)


def _rest_indices(trajectory: JointTrajectory) -> list[int]:
    """Indices where the trajectory is at rest after moving: the ends of its rest-to-rest pieces."""
    dq = np.asarray(trajectory.dq, dtype=float)
    at_rest = np.all(np.abs(dq) <= REST_SPEED, axis=1)
    ends = [i for i in range(1, len(dq) - 1) if at_rest[i] and not at_rest[i - 1]]
    return ends + [len(dq) - 1]


def _ruckig_move(q_a, q_b, v_max, a_max, j_max):
    """franky's rest-to-rest joint move: Ruckig with time synchronisation (its default for a finite factor)."""
    from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory

    inp = InputParameter(7)
    inp.current_position = np.asarray(q_a, dtype=float).tolist()
    inp.current_velocity = [0.0] * 7
    inp.current_acceleration = [0.0] * 7
    inp.target_position = np.asarray(q_b, dtype=float).tolist()
    inp.target_velocity = [0.0] * 7
    inp.target_acceleration = [0.0] * 7
    inp.max_velocity = np.asarray(v_max, dtype=float).tolist()
    inp.max_acceleration = np.asarray(a_max, dtype=float).tolist()
    inp.max_jerk = np.asarray(j_max, dtype=float).tolist()
    inp.synchronization = Synchronization.Time
    trajectory = Trajectory(7)
    result = Ruckig(7).calculate(inp, trajectory)
    if result not in (Result.Working, Result.Finished):
        raise DriverError(f"could not predict the arm's move with Ruckig ({result})")
    return trajectory


def _path_deviation(seg_t: np.ndarray, seg_q: np.ndarray, predicted) -> float:
    """Largest joint difference between the planned and the predicted path at equal fractions of their durations."""
    T_plan, T_pred = float(seg_t[-1]), float(predicted.duration)
    worst = 0.0
    for s in np.linspace(0.0, 1.0, 101):
        q_plan = np.array([np.interp(s * T_plan, seg_t, seg_q[:, j]) for j in range(7)])
        q_pred = np.asarray(predicted.at_time(s * T_pred)[0], dtype=float)
        worst = max(worst, float(np.abs(q_plan - q_pred).max()))
    return worst


@dataclass(frozen=True)
class FrankaHandConfig:
    """``[gripper]`` with ``driver = "franka-hand"``."""

    host: str  # the robot's FCI address
    speed: float = 0.05  # m/s
    force: float = 20.0  # N
    empty_width: float = 0.003  # m: a closed hand wider than this holds something


class FrankaHand(Gripper):
    """Franka's own parallel gripper through franky: open moves to full width, close grasps with a force.

    ``holding`` is true when the fingers stopped more than ``empty_width`` apart after a
    close, i.e. something is between them.
    """

    kind = "parallel"
    config_class: ClassVar[type[FrankaHandConfig]] = FrankaHandConfig

    def __init__(self, host: str, speed: float = 0.05, force: float = 20.0, empty_width: float = 0.003) -> None:
        self.host = str(host)
        self.speed = float(speed)
        self.force = float(force)
        self.empty_width = float(empty_width)
        self.max_width = 0.08
        self._gripper: franky.Gripper | None = None
        self._closed = False

    @classmethod
    def from_config(cls, config: FrankaHandConfig) -> FrankaHand:
        """The hand a rig file's [gripper] describes; not yet connected."""
        return cls(host=config.host, speed=config.speed, force=config.force, empty_width=config.empty_width)

    def connect(self) -> None:
        if self._gripper is not None:
            return
        franky = _import_franky()
        try:
            gripper = franky.Gripper(self.host)
            self.max_width = float(gripper.max_width) or self.max_width
            self._closed = float(gripper.width) < 0.5 * self.max_width
        except Exception as exc:  # noqa: BLE001
            raise DriverError(f"could not connect to the Franka Hand at {self.host}: {_one_line(exc)}") from None
        self._gripper = gripper

    def disconnect(self) -> None:
        self._gripper = None

    def _require(self) -> franky.Gripper:
        if self._gripper is None:
            raise DriverError(f"the Franka Hand at {self.host} is not connected; call connect() first")
        return self._gripper

    def open(self) -> None:
        gripper = self._require()
        try:
            ok = gripper.move(self.max_width, self.speed)
        except Exception as exc:  # noqa: BLE001
            raise DriverError(f"the Franka Hand at {self.host} failed to open: {_one_line(exc)}") from None
        if not ok:
            raise DriverError(f"the Franka Hand at {self.host} did not open fully; check for an obstruction, then home it")
        self._closed = False

    def close(self) -> None:
        gripper = self._require()
        try:
            # Grasp towards zero width, accepting any final width: an empty close is not a fault.
            gripper.grasp(0.0, self.speed, self.force, epsilon_inner=0.0, epsilon_outer=self.max_width)
        except Exception as exc:  # noqa: BLE001
            raise DriverError(f"the Franka Hand at {self.host} failed to close: {_one_line(exc)}") from None
        self._closed = True

    @property
    def is_closed(self) -> bool:
        return self._closed

    def width(self) -> float:
        gripper = self._require()
        try:
            return float(gripper.width)
        except Exception as exc:  # noqa: BLE001
            raise DriverError(f"could not read the Franka Hand's width at {self.host}: {_one_line(exc)}") from None

    def holding(self) -> bool | None:
        if not self._closed:
            return False
        return self.width() > self.empty_width
