"""A simulated pneumatic soft gripper (FESTO DHAS fin-ray fingers on a pneumatic jaw).

The Panda's two finger joints stand in for the pneumatic jaws. Like the real gripper it
is binary: ``close`` drives both fingers towards closed with a limited force (the air
pressure), so they stop on an object instead of crushing it; ``open`` drives them back
to 0.04 m each. Each command then waits its settle time, in simulated seconds, by
stepping the world; the arm's motors keep holding its position meanwhile. There is no
width or force feedback: ``width()`` and ``holding()`` return None.
"""

from __future__ import annotations

from ogrg_robot.hardware import Gripper
from ogrg_robot.sim.world import SimWorld

OPEN_POSITION = 0.04  # m per finger (the Panda's 8 cm opening)
CLOSE_FORCE = 15.0  # N per finger: the jaw's force at working pressure
JAW_SPEED = 0.25  # m/s: the flow-limited speed of the pneumatic jaw
CLOSE_SETTLE_S = 0.3
OPEN_SETTLE_S = 0.2


class SoftGripper(Gripper):
    kind = "soft"
    max_width = 2 * OPEN_POSITION

    def __init__(
        self,
        world: SimWorld,
        close_force: float = CLOSE_FORCE,
        close_settle: float = CLOSE_SETTLE_S,
        open_settle: float = OPEN_SETTLE_S,
        jaw_speed: float = JAW_SPEED,
    ) -> None:
        self.world = world
        self.close_force = float(close_force)
        self.close_settle = float(close_settle)
        self.open_settle = float(open_settle)
        self.jaw_speed = float(jaw_speed)
        self._closed = False
        self._couple_fingers()

    def _couple_fingers(self) -> None:
        """Tie the fingers together (one pneumatic piston drives both jaws), so a grasp centres itself."""
        import pybullet as p

        w = self.world
        left, right = w.finger_joints
        gear = p.createConstraint(
            w.robot_id, left, w.robot_id, right, jointType=p.JOINT_GEAR, jointAxis=(1, 0, 0),
            parentFramePosition=(0, 0, 0), childFramePosition=(0, 0, 0), physicsClientId=w.client,
        )
        # Both joint axes point outwards, so equal openings mean a gear ratio of -1.
        p.changeConstraint(gear, gearRatio=-1, erp=0.1, maxForce=50, physicsClientId=w.client)

    @property
    def is_closed(self) -> bool:
        return self._closed

    def _drive(self, target: float, force: float) -> None:
        import pybullet as p

        w = self.world
        for j in w.finger_joints:
            p.setJointMotorControl2(
                w.robot_id, j, p.POSITION_CONTROL, targetPosition=target, force=force,
                maxVelocity=self.jaw_speed, positionGain=0.2, velocityGain=1.0, physicsClientId=w.client,
            )

    def close(self) -> None:
        self._drive(0.0, self.close_force)
        self._closed = True
        self.world.step(int(round(self.close_settle / self.world.time_step)))

    def open(self) -> None:
        # Opening is not force-critical; the full pressure pushes the jaws back.
        self._drive(OPEN_POSITION, 2 * self.close_force)
        self._closed = False
        self.world.step(int(round(self.open_settle / self.world.time_step)))

    def width(self) -> float | None:
        return None

    def holding(self) -> bool | None:
        return None
