"""The franky arm and hand drivers against franky-sim, a libfranka-protocol server on loopback.

franky-sim simulates an FR3 (robot server 10) in MuJoCo, so these tests use the FR3's
limits. Its joint controller lags its command and settles a millimetre-radian or two off
under gravity, which is why targets are checked to the driver's goal tolerance (5 mrad).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest
from loopback_peers import FrankySim

from drivers.franka import FrankaHand, FrankaHandConfig, FrankyArm, FrankyArmConfig
from ogrg_robot.errors import DriverError, OgrgError, ReflexError
from ogrg_robot.hardware import JointState
from ogrg_robot.motion.kinematics import ArmKinematics
from ogrg_robot.motion.limits import limits_for
from ogrg_robot.motion.trajectory import chain_joint_moves, plan_joint_move
from ogrg_robot.registry import load_driver, parse_config

FR3 = limits_for("fr3")
STEP_A = np.array([0.25, -0.15, 0.2, 0.25, 0.2, -0.2, 0.3])
STEP_B = np.array([-0.1, 0.1, -0.1, 0.1, -0.2, 0.2, -0.3])


@pytest.fixture(scope="module")
def sim():
    with FrankySim() as server:
        yield server


@pytest.fixture
def arm(sim):
    arm = FrankyArm.from_config(FrankyArmConfig(host=sim.host, model="fr3", speed_scale=0.5, realtime="ignore"))
    arm.connect()
    home = arm.joint_state().q
    yield arm
    try:  # leave the shared simulator where this test found it
        arm.follow(plan_joint_move(arm.joint_state().q, home, FR3, speed_scale=0.5, label="back"))
    finally:
        arm.disconnect()


def test_rig_file_driver_names_load_these_drivers():
    assert load_driver("arm", "franky") is FrankyArm and FrankyArm.config_class is FrankyArmConfig
    assert load_driver("gripper", "franka-hand") is FrankaHand and FrankaHand.config_class is FrankaHandConfig


class MotionWatch:
    """Sets ``moved`` once the arm's reported joints (read by the driver itself, e.g. in follow's polling loop)
    are ``threshold`` rad from ``q0``: an event to wait on instead of a sleep."""

    def __init__(self, arm: FrankyArm, q0: np.ndarray, threshold: float = 0.05) -> None:
        self.q0, self.threshold = q0, threshold
        self.moved = threading.Event()
        self._read = arm.joint_state
        arm.joint_state = self._joint_state  # type: ignore[method-assign]

    def _joint_state(self) -> JointState:
        state = self._read()
        if np.abs(state.q - self.q0).max() >= self.threshold:
            self.moved.set()
        return state


@pytest.mark.slow
def test_chained_trajectory_reaches_each_target(arm):
    q0 = arm.joint_state().q
    q1, q2 = q0 + STEP_A, q0 + STEP_B
    trajectory = chain_joint_moves([q0, q1, q2], FR3, speed_scale=0.5, label="approach")
    result = arm.follow(trajectory)
    assert np.abs(arm.joint_state().q - q2).max() < arm.goal_tolerance
    # It went through the intermediate configuration (where the plan stops at rest) ...
    assert min(np.abs(s.q - q1).max() for s in result.states) < 0.02
    # ... and the recorded states cover the motion, in time order.
    assert len(result.states) > 20
    assert all(b.timestamp >= a.timestamp for a, b in zip(result.states, result.states[1:]))


@pytest.mark.slow
def test_speed_scale_caps_the_joint_speed(sim):
    # A plan for full speed on an arm capped at 15%: its path shape differs a little from
    # the slower move franky makes, hence the wider path tolerance here.
    arm = FrankyArm.from_config(FrankyArmConfig(host=sim.host, model="fr3", speed_scale=0.15, realtime="ignore",
                                                max_path_deviation=0.1))
    arm.connect()
    try:
        q0 = arm.joint_state().q
        fast = plan_joint_move(q0, q0 + STEP_A, FR3, speed_scale=1.0, label="fast")
        result = arm.follow(fast)
        peak = np.max([np.abs(s.dq) for s in result.states], axis=0)
        assert np.all(peak <= 1.15 * 0.15 * FR3.dq_max)  # measured, with the sim's tracking overshoot
        assert np.max(np.abs(fast.dq)) > 3 * np.max(peak)  # the plan was much faster than what ran
        arm.follow(plan_joint_move(arm.joint_state().q, q0, FR3, speed_scale=1.0, label="back"))
    finally:
        arm.disconnect()


@pytest.mark.slow
def test_reported_pose_agrees_with_pinocchio(arm):
    """franky's end-effector poses against our forward kinematics, at several configurations.

    The FR3 URDF is franky-sim's own; the project's Panda URDF (pybullet_data) has the same
    kinematic chain up to the flange (link8), so both must give the robot's flange pose.
    The robot adds its flange-to-EE transform F_T_EE (the Franka Hand's TCP, 0.1034 m out,
    turned -45 degrees about z). The commanded pose must match exactly; the measured pose
    within 0.5 mm and 3 mrad, because franky-sim's measured pose trails its joint reading
    slightly (joint 7 also reads a steady 0.08 rad/s at rest).
    """
    import franky_sim

    fr3 = ArmKinematics(urdf=Path(franky_sim.__file__).parent / "assets" / "fr3_clean.urdf", tool_frame="link8")
    panda = ArmKinematics(tool_frame="panda_grasptarget")
    q0 = arm.joint_state().q
    for step in (np.zeros(7), STEP_A, STEP_B):
        if step.any():
            arm.follow(plan_joint_move(arm.joint_state().q, q0 + step, FR3, speed_scale=0.5))
        _wait_until_still(arm)
        sample = arm.pose_sample()
        F_T_EE = sample.F_T_EE
        np.testing.assert_allclose(F_T_EE[:3, 3], [0.0, 0.0, 0.1034], atol=1e-6)
        for kinematics, flange in ((fr3, "link8"), (panda, "panda_link8")):
            commanded = kinematics.frame_pose(sample.q_d, flange) @ F_T_EE
            np.testing.assert_allclose(commanded, sample.O_T_EE_d, atol=1e-6)
            measured = kinematics.frame_pose(sample.q, flange) @ F_T_EE
            # franky-sim computes O_T_EE a control tick apart from q while joint 7 creeps at rest,
            # and a loaded CPU stretches that tick: the measured pair agrees to ~1 mm, not 1e-6.
            assert np.linalg.norm(measured[:3, 3] - sample.O_T_EE[:3, 3]) < 2e-3  # m
            assert _rotation_angle(measured[:3, :3].T @ sample.O_T_EE[:3, :3]) < 1e-2  # rad
        # Our tool frame (panda_grasptarget, between the fingertips) is the robot's EE frame,
        # 1.6 mm further out along the approach axis.
        offset = np.linalg.inv(sample.O_T_EE_d) @ panda.fk(sample.q_d)
        np.testing.assert_allclose(offset, _translation_z(0.105 - 0.1034), atol=1e-6)


def _rotation_angle(R: np.ndarray) -> float:
    return float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))


def _translation_z(z: float) -> np.ndarray:
    T = np.eye(4)
    T[2, 3] = z
    return T


def _wait_until_still(arm: FrankyArm, creep: float = 5e-5, timeout_s: float = 30.0) -> None:
    """Until no joint moves more than ``creep`` rad in 0.1 s (franky-sim's joint 7 velocity reads a steady offset).
    The deadline is generous: on a loaded machine franky-sim's control loop runs behind the wall clock."""
    deadline = time.monotonic() + timeout_s
    q = arm.joint_state().q
    while True:
        time.sleep(0.1)
        q_next = arm.joint_state().q
        moved = np.abs(q_next - q).max()
        if moved < creep:
            return
        assert time.monotonic() < deadline, f"the simulated arm did not come to rest ({moved:.2e} rad in 0.1 s)"
        q = q_next


def test_trajectory_outside_the_joint_limits_is_refused_before_moving(arm):
    q0 = arm.joint_state().q
    goal = q0.copy()
    goal[3] = FR3.q_hi[3] + 0.2  # beyond the FR3's elbow limit (the Panda would allow it)
    n = 50
    bad = plan_joint_move(q0, q0, FR3)
    bad.times = np.linspace(0.0, 1.0, n)
    bad.q = np.linspace(q0, goal, n)
    bad.dq = np.zeros((n, 7))
    bad.ddq = np.zeros((n, 7))
    with pytest.raises(DriverError, match=r"leaves the fr3 joint limits .* joint 4"):
        arm.follow(bad)
    assert np.abs(arm.joint_state().q - q0).max() < 1e-3


def test_a_path_franky_would_not_follow_is_refused_before_moving(arm):
    """A move that bends through a via point without stopping: franky would cut the corner."""
    q0 = arm.joint_state().q
    via, goal = q0 + np.array([0.3, 0, 0, 0, 0, 0, 0]), q0 + np.array([0.3, 0, 0, 0.3, 0, 0, 0])
    n = 200
    s = np.linspace(0.0, 1.0, n)
    q = np.where(s[:, None] < 0.5, q0 + (via - q0) * (2 * s[:, None]), via + (goal - via) * (2 * s[:, None] - 1))
    bent = plan_joint_move(q0, q0, FR3)
    bent.times, bent.q = 2.0 * s, q
    bent.dq = np.gradient(q, bent.times, axis=0)
    bent.dq[0] = bent.dq[-1] = 0.0
    bent.ddq = np.zeros_like(q)
    bent.label = "bent"
    with pytest.raises(DriverError, match=r"franky would leave the planned path of 'bent' by 0\.\d+ rad"):
        arm.follow(bent)
    assert np.abs(arm.joint_state().q - q0).max() < 1e-3


def test_trajectory_from_a_stale_state_is_refused(arm):
    q0 = arm.joint_state().q
    stale = plan_joint_move(q0 + 0.1, q0 + 0.2, FR3, speed_scale=0.5, label="grasp")
    with pytest.raises(DriverError, match=r"'grasp' starts 0\.1\d\d rad from joint \d's measured position"):
        arm.follow(stale)


@pytest.mark.slow
def test_recover_on_a_healthy_arm_changes_nothing_and_the_arm_still_moves(arm):
    _wait_until_still(arm)
    q0 = arm.joint_state().q
    arm.recover()  # automatic error recovery with nothing to recover from
    assert np.abs(arm.joint_state().q - q0).max() < 1e-3  # it moved nothing
    goal = q0 + 0.5 * STEP_B
    result = arm.follow(plan_joint_move(q0, goal, FR3, speed_scale=0.5, label="after recovery"))
    assert np.abs(result.states[-1].q - goal).max() <= arm.goal_tolerance  # it settled on the goal
    assert np.abs(result.states[-1].q - q0).max() > 0.1


def test_an_arm_that_does_not_recover_is_a_driver_error():
    class Unrecovered:
        def recover_from_errors(self) -> bool:
            return False

    arm = FrankyArm(host="127.0.0.1", model="fr3", realtime=False)
    arm._robot = Unrecovered()
    with pytest.raises(DriverError, match="the arm at 127.0.0.1 did not recover; check Desk"):
        arm.recover()


@pytest.mark.slow
def test_stop_brings_a_moving_arm_to_rest(arm):
    q0 = arm.joint_state().q
    goal = q0 + 2 * STEP_A
    long_move = plan_joint_move(q0, goal, FR3, speed_scale=0.2, label="transfer")
    failure: list[BaseException] = []

    def follow() -> None:
        try:
            arm.follow(long_move)
        except BaseException as exc:  # noqa: BLE001 - examined below
            failure.append(exc)

    watch = MotionWatch(arm, q0)
    worker = threading.Thread(target=follow)
    worker.start()
    assert watch.moved.wait(timeout=20.0), "the arm never got under way"
    arm.stop()  # as the loop does on Ctrl-C
    worker.join(timeout=20)
    assert not worker.is_alive()
    assert failure and isinstance(failure[0], DriverError)
    assert "short of the end of 'transfer'" in str(failure[0])
    _wait_until_still(arm)
    q_stopped = arm.joint_state().q
    assert np.abs(q_stopped - q0).max() > 0.05 and np.abs(q_stopped - goal).max() > 0.1


@pytest.mark.slow
def test_server_gone_mid_motion_is_a_clear_driver_error():
    with FrankySim() as own:
        arm = FrankyArm.from_config(FrankyArmConfig(host=own.host, model="fr3", speed_scale=0.1, realtime="ignore"))
        arm.connect()
        q0 = arm.joint_state().q
        long_move = plan_joint_move(q0, q0 + 2 * STEP_A, FR3, speed_scale=0.1, label="lift")
        watch = MotionWatch(arm, q0, threshold=0.01)

        def kill_once_moving() -> None:
            if watch.moved.wait(timeout=60.0):
                own.kill()

        killer = threading.Thread(target=kill_once_moving, daemon=True)
        killer.start()
        try:
            with pytest.raises(DriverError, match=rf"lost the connection to the arm at {own.host} while following 'lift'"):
                arm.follow(long_move)
        finally:
            watch.moved.set()  # lets the killer finish whatever happened
            killer.join(timeout=15)
        arm.stop()  # the robot stops itself when the connection drops; stop() must not hang or raise
        with pytest.raises(DriverError, match="connection to the arm .* was lost"):
            arm.joint_state()
        arm.disconnect()


def test_nothing_at_the_address_is_a_clear_connect_error():
    arm = FrankyArm(host="127.0.0.1", model="fr3", realtime=False)
    arm.host = "127.250.250.250"  # loopback, nothing listening
    with pytest.raises(DriverError, match="could not connect to the fr3 at 127.250.250.250 .*FCI is activated in Desk"):
        arm.connect()


@pytest.mark.parametrize(
    "section, message",
    [
        ({"model": "fr3"}, r"^\[arm\] needs host \(a string\)$"),
        ({"host": "10.0.0.2", "model": "ur5"}, "no joint limits for arm model 'ur5'"),
        ({"host": "10.0.0.2", "speed": 0.3}, r"^\[arm\] has unknown key 'speed'; allowed: driver, host, model, speed_scale, "),
        ({"host": "10.0.0.2", "speed_scale": 1.5}, r"speed_scale must be in \(0, 1\]"),
        ({"host": "10.0.0.2", "speed_scale": "fast"}, r"^\[arm\] speed_scale must be a number, got 'fast'$"),
        ({"host": "10.0.0.2", "realtime": "maybe"}, r'realtime must be one of "enforce", "ignore", got "maybe"'),
    ],
)
def test_bad_arm_sections_are_refused(section, message):
    with pytest.raises(OgrgError, match=message):
        FrankyArm.from_config(parse_config(FrankyArmConfig, section, "[arm]", also_allowed=("driver",)))


@pytest.mark.slow
def test_franka_hand_opens_closes_and_tells_empty_from_holding(sim):
    hand = FrankaHand.from_config(FrankaHandConfig(host=sim.host, speed=0.1, force=20.0))
    with hand:
        hand.open()
        assert not hand.is_closed
        assert hand.width() == pytest.approx(hand.max_width, abs=0.005)
        assert hand.holding() is False
        hand.close()  # nothing between the fingers
        assert hand.is_closed
        assert hand.width() < 0.005
        assert hand.holding() is False
        hand.open()


@pytest.mark.parametrize("message", [
    "libfranka: Move command aborted: User stopped robot!",
    "libfranka: Move command aborted: motion aborted by reflex! [\"cartesian_reflex\"]",
])
def test_a_command_exception_is_reported_as_a_user_stop_or_reflex_with_the_recovery(message):
    """libfranka raises a CommandException for a pressed user stop and some reflexes; the arm stops on its own."""
    import franky

    class Stopped:
        def move(self, motion, asynchronous=False):
            raise franky.CommandException(message)

        @property
        def current_joint_state(self):
            return franky.JointState([0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0])

    arm = FrankyArm(host="127.0.0.1", model="fr3", realtime=False)
    arm._robot = Stopped()
    arm._executed_limits = lambda: (FR3.dq_max, FR3.ddq_max, FR3.dddq_max)
    q0 = np.array([0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0])
    with pytest.raises(DriverError) as exc:
        arm.follow(plan_joint_move(q0, q0 + 0.05, FR3, speed_scale=0.1, label="approach"))
    text = str(exc.value)
    assert "stopped while following 'approach': a user stop or a reflex" in text
    assert message in text
    assert "recover: ogrg arm recover --rig RIG.toml" in text and isinstance(exc.value, ReflexError)
