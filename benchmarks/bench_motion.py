"""Motion-layer timings: IK solve, Ruckig move (compute alone and with sampling), whole pick plan.

Run: python benchmarks/bench_motion.py [--targets 200] [--picks 50]
Prints medians (and 90th percentiles) on this machine; nothing is asserted.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _ms(samples: list[float]) -> str:
    a = np.asarray(samples) * 1e3
    return f"median {np.median(a):.3f} ms, p90 {np.percentile(a, 90):.3f} ms"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", type=int, default=200, help="IK targets and Ruckig moves")
    parser.add_argument("--picks", type=int, default=50, help="pick plans")
    args = parser.parse_args()

    from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory

    from ogrg_robot.grasp.pose import top_down_pose
    from ogrg_robot.motion.kinematics import ArmKinematics
    from ogrg_robot.motion.limits import limits_for
    from ogrg_robot.motion.pick import plan_pick
    from ogrg_robot.motion.trajectory import plan_joint_move
    from ogrg_robot.rig import PANDA_HOME_Q, Workspace
    from ogrg_robot.sim.spec import WORKSPACE_X, WORKSPACE_Y

    kin = ArmKinematics()
    limits = limits_for("panda")
    home = np.array(PANDA_HOME_Q)
    rng = np.random.default_rng(0)

    def random_grasp() -> np.ndarray:
        p = [rng.uniform(*WORKSPACE_X), rng.uniform(*WORKSPACE_Y), rng.uniform(0.015, 0.15)]
        a = rng.uniform(-np.pi, np.pi)
        return top_down_pose(np.array(p), np.array([np.cos(a), np.sin(a), 0.0]))

    # IK: top-down grasps over the scene area (the loop's case), and random reachable poses.
    for name, make in (
        ("top-down grasps over the scene area", random_grasp),
        ("random reachable poses (fk of random q)", lambda: kin.fk(rng.uniform(limits.q_lo, limits.q_hi))),
    ):
        targets = [make() for _ in range(args.targets)]
        times, iterations, ok = [], [], 0
        for T in targets:
            t0 = time.perf_counter()
            result = kin.ik(T, home, limits)
            times.append(time.perf_counter() - t0)
            iterations.append(result.iterations)
            ok += result.success
        print(
            f"IK, {name}: {_ms(times)}; median {np.median(iterations):.0f} iterations; "
            f"solved {ok}/{len(targets)}"
        )

    # Ruckig: a 7-DoF rest-to-rest move; the calculation alone, then with 4 ms sampling.
    pairs = [(rng.uniform(limits.q_lo, limits.q_hi), rng.uniform(limits.q_lo, limits.q_hi))
             for _ in range(args.targets)]
    otg, inp, traj = Ruckig(7), InputParameter(7), Trajectory(7)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = limits.dq_max, limits.ddq_max, limits.dddq_max
    inp.synchronization = Synchronization.Phase
    calc_times = []
    for a, b in pairs:
        inp.current_position, inp.target_position = a, b
        t0 = time.perf_counter()
        result = otg.calculate(inp, traj)
        calc_times.append(time.perf_counter() - t0)
        if result != Result.Working:
            raise SystemExit(f"Ruckig failed on a benchmark move: {result}")
    print(f"Ruckig calculate, 7-DoF move: {_ms(calc_times)}")
    plan_times, durations = [], []
    for a, b in pairs:
        t0 = time.perf_counter()
        move = plan_joint_move(a, b, limits, speed_scale=1.0)
        plan_times.append(time.perf_counter() - t0)
        durations.append(move.duration)
    print(f"plan_joint_move (calculate + 4 ms samples), full speed: {_ms(plan_times)}; "
          f"median move {np.median(durations):.2f} s")

    # Whole pick plans, at the simulator's speed (1.0) and a real rig's default (0.1).
    workspace = Workspace()
    for speed_scale in (1.0, 0.1):
        times, failures = [], 0
        for _ in range(args.picks):
            T = random_grasp()
            t0 = time.perf_counter()
            result = plan_pick(T, home, kin, limits, workspace, speed_scale, home)
            times.append(time.perf_counter() - t0)
            failures += not result.ok
        print(f"plan_pick, speed_scale {speed_scale}: {_ms(times)}; {failures}/{args.picks} failed")


if __name__ == "__main__":
    main()
