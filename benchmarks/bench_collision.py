"""Whole-arm collision checking: the cost of checking every move of a full pick plan.

Run: python benchmarks/bench_collision.py [--picks 50] [--speed-scale 0.1]
Plans top-down picks over the scene area (without collision checking), then times checking all
their moves as the planner does (the held object attached from the grasp to the release) against
the table and a camera stand beside the workspace. Prints the median and 90th percentile on this
machine; the target is a median under 20 ms. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--picks", type=int, default=50, help="pick plans to check")
    parser.add_argument("--speed-scale", type=float, default=0.1, help="the plans' speed (a real rig's default: 0.1)")
    args = parser.parse_args()

    from ogrg_robot.grasp.pose import top_down_pose
    from ogrg_robot.motion.collision import HeldBox
    from ogrg_robot.motion.geometry import Obstacle
    from ogrg_robot.motion.kinematics import ArmKinematics
    from ogrg_robot.motion.limits import limits_for
    from ogrg_robot.motion.pick import PickPlan, plan_pick
    from ogrg_robot.rig import PANDA_HOME_Q, Workspace
    from ogrg_robot.sim.spec import WORKSPACE_X, WORKSPACE_Y

    kin = ArmKinematics()
    limits = limits_for("panda")
    home = np.array(PANDA_HOME_Q)
    workspace = Workspace()
    stand = Obstacle("camera_stand", "cylinder", (0.3, 0.55, 0.6), radius=0.03, length=1.2)
    t0 = time.perf_counter()
    checker = kin.collision_checker(workspace.table_z, (stand,), workspace.clearance)
    print(f"building the collision model: {(time.perf_counter() - t0) * 1e3:.1f} ms (once per rig)")
    rng = np.random.default_rng(0)
    plans: list[PickPlan] = []
    while len(plans) < args.picks:
        p = [rng.uniform(*WORKSPACE_X), rng.uniform(*WORKSPACE_Y), rng.uniform(0.015, 0.15)]
        a = rng.uniform(-np.pi, np.pi)
        result = plan_pick(top_down_pose(np.array(p), np.array([np.cos(a), np.sin(a), 0.0])), home, kin, limits,
                           workspace, args.speed_scale, home)
        if isinstance(result, PickPlan):
            plans.append(result)

    times, samples, refused = [], [], 0
    carrying = {"lift", "handover"}
    for plan in plans:
        held = HeldBox.from_grasp(plan.T_base_grasp_used, workspace.table_z, 2 * kin.finger_travel,
                                  workspace.floor_margin)
        t0 = time.perf_counter()
        contacts = [checker.first_contact(t, held if t.label in carrying else None) for t in plan.trajectories()]
        times.append(time.perf_counter() - t0)
        samples.append(sum(len(t.q) for t in plan.trajectories()))
        refused += any(c is not None for c in contacts)
    ms = np.asarray(times) * 1e3
    print(f"checking a full pick plan at speed scale {args.speed_scale:g} ({np.median(samples):.0f} samples median): "
          f"median {np.median(ms):.1f} ms, p90 {np.percentile(ms, 90):.1f} ms over {len(plans)} plans "
          f"({refused} with a contact); target: median under 20 ms")


if __name__ == "__main__":
    main()
