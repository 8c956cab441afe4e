"""The simulated Panda arm: follows joint trajectories by stepping the physics, no wall-clock waits."""

from __future__ import annotations

import numpy as np

from ogrg_robot.errors import DriverError
from ogrg_robot.hardware import Arm, FollowResult, JointState, JointTrajectory
from ogrg_robot.sim.world import FINGER_LINK_NAMES, SimWorld

RECORD_PERIOD = 0.01  # s of simulated time between recorded joint states
# A joint further than this from where the trajectory wants it means the arm is blocked
# (a collision): the real arm's reflex would stop it too.
MAX_TRACKING_ERROR = 0.03  # rad (free motion at the Panda's top speed lags about 0.011)
FINAL_TOLERANCE = 2e-3  # rad: follow() returns once every joint is this close to the end point
END_BLOCKED_ERROR = 0.01  # rad still missing after the settle time: pressed against something
FINAL_SETTLE_MAX = 0.25  # s of simulated time allowed to reach FINAL_TOLERANCE after the last sample
TOOL_LINK_NAMES = ("panda_hand", *FINGER_LINK_NAMES)  # what a guarded move feels contact on


class SimArm(Arm):
    """A Panda in a ``SimWorld``, position-controlled with velocity feed-forward at the Panda's torque limits."""

    model = "panda"

    def __init__(
        self,
        world: SimWorld,
        max_tracking_error: float = MAX_TRACKING_ERROR,
        record_period: float = RECORD_PERIOD,
        final_tolerance: float = FINAL_TOLERANCE,
    ) -> None:
        self.world = world
        self.max_tracking_error = float(max_tracking_error)
        self.record_period = float(record_period)
        self.final_tolerance = float(final_tolerance)
        self._tool_links = [world.link_index(name) for name in TOOL_LINK_NAMES]

    def tool_contact_force(self) -> float:
        """Sum of the normal forces (N) on the hand and fingers from anything else (the table, an object), as of
        the last physics step: the simulated equivalent of the real arm's external force estimate."""
        p, world = self.world._p, self.world
        total = 0.0
        for link in self._tool_links:
            for contact in p.getContactPoints(bodyA=world.robot_id, linkIndexA=link, physicsClientId=world.client):
                if contact[2] != world.robot_id:  # bodyB: not the arm's own links
                    total += float(contact[9])  # normalForce
        return total

    def joint_state(self) -> JointState:
        return JointState(q=self.world.arm_q(), dq=self.world.arm_dq(), timestamp=self.world.time)

    def stop(self) -> None:
        """Hold the arm where it is now (the sim arm stops instantly)."""
        self.world.hold_arm()

    def _touched(self, trajectory: JointTrajectory) -> bool:
        return trajectory.guard_force_n is not None and self.tool_contact_force() > trajectory.guard_force_n

    def _stopped_at_contact(self, result: FollowResult) -> FollowResult:
        """A guarded move met something: it ends here, at rest (as franky's stop reaction brakes the real arm)."""
        self.stop()
        result.contact = True
        result.states.append(self.joint_state())
        return result

    def follow(self, trajectory: JointTrajectory) -> FollowResult:
        """Step the world through ``trajectory``, resampled to the physics time step.

        Raises DriverError, with the arm holding position, when a joint lags its target by
        more than ``max_tracking_error`` or is still END_BLOCKED_ERROR short of the end
        point after a short settle (the arm is blocked), or when the trajectory does not
        start where the arm is. Any exception (Ctrl-C included) leaves the arm
        holding where it is and propagates. A guarded move (``guard_force_n``) instead stops
        where the tool's contact force exceeds the guard and returns with ``contact`` set.
        """
        world = self.world
        times = np.asarray(trajectory.times, dtype=float)
        q_path = np.asarray(trajectory.q, dtype=float)
        dq_path = np.asarray(trajectory.dq, dtype=float)
        if q_path.ndim != 2 or q_path.shape[1] != 7 or len(times) != len(q_path) or len(times) == 0:
            raise DriverError(f"trajectory must have N x 7 joint samples and N times, got q {q_path.shape}, times {times.shape}")
        result = FollowResult()
        try:
            start_error = np.abs(world.arm_q() - q_path[0])
            if start_error.max() > self.max_tracking_error:
                j = int(start_error.argmax())
                raise DriverError(
                    f"trajectory '{trajectory.label}' starts {start_error[j]:.3f} rad away from joint {j + 1}'s "
                    "current position; plan from the arm's measured state"
                )
            dt = world.time_step
            t0 = world.time
            next_record = t0 + self.record_period
            result.states.append(self.joint_state())
            n_steps = int(np.ceil(times[-1] / dt))
            for k in range(1, n_steps + 1):
                t = min(k * dt, times[-1])
                q_target = _interp(t, times, q_path)
                dq_target = _interp(t, times, dq_path)
                world.command_arm(q_target, dq_target)
                world.step()
                if self._touched(trajectory):
                    return self._stopped_at_contact(result)
                q = world.arm_q()
                error = np.abs(q - q_target)
                if error.max() > self.max_tracking_error:
                    j = int(error.argmax())
                    raise DriverError(
                        f"joint {j + 1} lags its target by {error[j]:.3f} rad at t={t:.2f} s of "
                        f"'{trajectory.label or 'trajectory'}': the arm is blocked (collision); "
                        "move it clear and plan again"
                    )
                if world.time >= next_record - 1e-9:
                    result.states.append(self.joint_state())
                    while next_record <= world.time + 1e-9:
                        next_record += self.record_period
            # Let the arm come to rest on the final point (the motion generator's last cycles).
            q_end = q_path[-1]
            world.command_arm(q_end)
            for _ in range(int(FINAL_SETTLE_MAX / dt)):
                if np.abs(world.arm_q() - q_end).max() <= self.final_tolerance:
                    break
                world.step()
                if self._touched(trajectory):
                    return self._stopped_at_contact(result)
            error = np.abs(world.arm_q() - q_end)
            if error.max() > END_BLOCKED_ERROR:
                j = int(error.argmax())
                raise DriverError(
                    f"the arm did not reach the end of '{trajectory.label or 'trajectory'}' (joint {j + 1} is "
                    f"{error[j]:.3f} rad short): it is blocked (collision); move it clear and plan again"
                )
            if world.time > result.states[-1].timestamp:
                result.states.append(self.joint_state())
        except BaseException:
            self.stop()
            raise
        return result


def _interp(t: float, times: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Linear interpolation of each column of ``values`` at time ``t``."""
    i = int(np.searchsorted(times, t, side="right"))
    if i <= 0:
        return values[0]
    if i >= len(times):
        return values[-1]
    t0, t1 = times[i - 1], times[i]
    a = (t - t0) / (t1 - t0)
    return values[i - 1] * (1 - a) + values[i] * a
