"""The force-guarded descent in simulation, and the [contact] section of a rig file.

The simulated rig's equivalent of franky's force reaction: the arm stops a guarded move (the planner marks the
descent) where the normal force on the hand and fingers (pybullet's contact points) exceeds the guard. To make
the descent meet the table, the planner is told the table is 3 cm lower than it is: a grasp planned for the
fingertips 6 mm over the table it knows runs them 2.4 cm into the real one.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ogrg_robot.errors import DriverError, OgrgError
from ogrg_robot.motion.execute import execute_plan
from ogrg_robot.motion.pick import Move, plan_pick
from ogrg_robot.rig import Contact, Workspace, load_config, open_rig, sim_config

TABLE_ERROR = 0.03  # m: how much lower than the real table the planner thinks it is


def planned_too_low(rig, kin, limits, guard: float | None):
    """A pick on the empty table whose descent ends below the real table surface."""
    ws = replace(Workspace(), lo=(0.25, -0.35, -0.1), table_z=-TABLE_ERROR)
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # tool z down
    T[:3, 3] = [0.5, 0.0, -TABLE_ERROR + kin.fingertip_beyond_tool + ws.floor_margin + 0.001]
    plan = plan_pick(T, rig.arm.joint_state().q, kin, limits, ws, 1.0, np.asarray(rig.config.home_q),
                     guard_force_n=guard)
    assert plan.ok, plan
    return plan


def tips_z(kin, q) -> float:
    return float(kin.fingertip_points(kin.fk(q))[:, 2].min())


def test_a_guarded_descent_stops_at_the_table_then_closes_and_lifts(kin, limits):
    rig = open_rig(sim_config(), seed=0)
    try:
        plan = planned_too_low(rig, kin, limits, guard=10.0)
        descend = next(s.trajectory for s in plan.steps if isinstance(s, Move) and s.label == "descend")
        assert descend.guard_force_n == 10.0  # the planner marked the descent, and only it
        assert all(s.trajectory.guard_force_n is None for s in plan.steps if isinstance(s, Move) and s.trajectory is not descend)
        assert tips_z(kin, descend.q[-1]) < -0.02  # the plan runs the fingertips into the table
        followed: list[tuple[str, bool, np.ndarray]] = []
        follow = rig.arm.follow

        def logged(trajectory):
            result = follow(trajectory)
            followed.append((trajectory.label, result.contact, result.states[-1].q))
            return result

        rig.arm.follow = logged  # type: ignore[method-assign]
        execute_plan(plan, rig.arm, rig.gripper, stop_at_verify=True)
        (label, contact, q_stop), = [f for f in followed if f[0] == "descend"]
        assert contact and rig.gripper.is_closed  # stopped at contact, then the gripper closed there
        assert -0.01 < tips_z(kin, q_stop) < 0.005  # at the real table, not 2.4 cm into it
        lift = [f for f in followed if f[0] == "lift"]
        assert lift and not lift[0][1]  # the lift ran from where the descent stopped, to its end
        lift_end = next(s.trajectory.q[-1] for s in plan.steps if isinstance(s, Move) and s.label == "lift")
        assert np.abs(lift[0][2] - lift_end).max() < 0.01
    finally:
        rig.close()


def test_without_the_guard_the_same_descent_is_a_blocked_arm_fault(kin, limits):
    rig = open_rig(sim_config(), seed=0)
    try:
        plan = planned_too_low(rig, kin, limits, guard=None)
        with pytest.raises(DriverError, match="blocked"):
            execute_plan(plan, rig.arm, rig.gripper, stop_at_verify=True)
        assert not rig.gripper.is_closed
    finally:
        rig.close()


def test_a_free_descent_is_not_stopped_by_its_guard(kin, limits):
    """Nothing under the hand: the guarded descent reaches its end as an unguarded one would."""
    rig = open_rig(sim_config(), seed=0)
    try:
        ws = Workspace()
        T = np.eye(4)
        T[:3, :3] = np.diag([1.0, -1.0, -1.0])
        T[:3, 3] = [0.5, 0.0, 0.12]
        plan = plan_pick(T, rig.arm.joint_state().q, kin, limits, ws, 1.0, np.asarray(rig.config.home_q),
                         guard_force_n=rig.config.contact.guard)
        assert plan.ok
        approach, descend = (s.trajectory for s in plan.steps[1:3])
        rig.arm.follow(approach)
        result = rig.arm.follow(descend)
        assert descend.guard_force_n is not None and not result.contact
        assert np.abs(result.states[-1].q - descend.q[-1]).max() < 0.01
    finally:
        rig.close()


def test_the_contact_section_reaches_a_franky_arm_and_is_checked(tmp_path):
    rig = tmp_path / "rig.toml"
    base = ('name = "lab"\n[arm]\ndriver = "franky"\nhost = "172.16.0.2"\n[gripper]\ndriver = "franka-hand"\n'
            'host = "172.16.0.2"\n[camera]\ndriver = "realsense"\n')
    rig.write_text(base + "[contact]\nguard_force_n = 6.0\ncollision_torque_nm = [25.0]\n"
                   "collision_force_n = [30, 30, 40, 25, 25, 25]\n")
    config = load_config(rig)
    assert config.contact.guard == 6.0
    assert config.arm.config.collision_torque_nm == (25.0,) * 7  # one value for every joint
    assert config.arm.config.collision_force_n == (30.0, 30.0, 40.0, 25.0, 25.0, 25.0)
    rig.write_text(base)  # no [contact]: the robot's own thresholds, the default guard
    config = load_config(rig)
    assert config.arm.config.collision_torque_nm is None and config.contact.guard == Contact().guard_force_n
    for section, message in [
        ("guard_force_n = 12.0\ncollision_force_n = [10.0]\n", "z collision force 10 N must exceed guard_force_n 12"),
        ("collision_torque_nm = [20, 20]\n", "collision_torque_nm needs 7 positive values or one for all"),
        ("guard_force_n = -1.0\n", "guard_force_n must be >= 0"),
        ("guard = 3.0\n", "unknown key 'guard'"),
    ]:
        rig.write_text(base + "[contact]\n" + section)
        with pytest.raises(OgrgError, match=message):
            load_config(rig)
    assert sim_config().contact.guard == Contact().guard_force_n
    assert Contact(guard_force_n=0.0).guard is None  # 0 turns the guard off
