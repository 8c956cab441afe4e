"""Per-phase time of simulated trials: perceive, ground, grasp, plan, execute, and perception -> planned motion.

Run: python benchmarks/bench_trial.py [--trials 10] [--grounder oracle|model] [--grasp geometric|mgn]
                                     [--views flips|mirror|none] [--region-rule mean|mass]
                                     [--relations geometric|network] [--mgn-pick checked|argmax]
                                     [--backend torch|torch-bf16|onnx]
Uses the cases of `ogrg eval --protocol mixed` (seed 1000) and stops each trial after the lift
check, as the evaluation does. "execute" is simulated time stepped as fast as the CPU allows,
not robot time. Prints medians and 90th percentiles; nothing is asserted. This machine's speed
varies from run to run (it is shared): the fp32 matrix-multiply rate measured before and after
(bench_model.py's) and "execute" (simulation only) tell a slow run from a slow change.
"""

from __future__ import annotations

import argparse
import os
import platform

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--grounder", default="auto", help="auto (shipped model if present), model or oracle")
    parser.add_argument("--grasp", default="auto", help="auto, mgn or geometric")
    parser.add_argument("--views", default=None, help="the grounder's test-time views: flips (default), mirror or none")
    parser.add_argument("--region-rule", default="mean", help="the mask region kept: mean (default) or mass")
    parser.add_argument("--relations", default=None, help="Rel instructions: geometric (default) or network")
    parser.add_argument("--mgn-pick", default="checked", help="checked (default) or argmax")
    parser.add_argument("--backend", default="torch", help="what runs the networks: torch (default), torch-bf16 or onnx")
    args = parser.parse_args()

    import torch
    from bench_model import matmul_gflops  # this folder is on the path when the script runs

    from ogrg_robot import language
    from ogrg_robot import services as svc
    from ogrg_robot.evaluate import mixed_cases, open_eval_rig
    from ogrg_robot.loop import TrialAborted, method_name, run_trial
    from ogrg_robot.model.inference_config import InferenceConfig
    from ogrg_robot.rig import PANDA_HOME_Q

    inference = InferenceConfig(views=args.views, relations=args.relations, region_rule=args.region_rule,
                                mgn_pick=args.mgn_pick, backend=args.backend)
    ceiling_before = matmul_gflops()
    rig = open_eval_rig()
    world = rig.world
    services = svc.build_services(rig, svc.resolve_choice(args.grounder, args.grasp, "rga"), inference=inference)
    phases: dict[str, list[float]] = {}
    to_plan: list[float] = []
    successes = 0
    for case in mixed_cases(args.trials + 1, seed=1000):
        rig.gripper.open()
        world.start_case(case.spec, np.asarray(PANDA_HOME_Q))
        instruction = language.generate(rig.truth.objects(), np.random.default_rng([1000, case.index, 1]),
                                        kind=case.kind)
        if instruction is None:
            continue  # no unique description of this kind in the scene: the evaluation skips it too
        try:
            outcome = run_trial(rig, services, instruction.text, until_verify=True)
        except TrialAborted as exc:  # a simulated collision: the attempt failed, its phases still count
            outcome = exc.outcome
        if case.index == 0:
            continue  # warm-up: first model call, caches
        successes += bool(outcome.grasp_success)
        for name, seconds in outcome.phases.items():
            phases.setdefault(name, []).append(seconds)
        to_plan.append(sum(outcome.phases.get(p, 0.0) for p in ("perceive", "ground", "grasp", "plan")))
    rig.close()

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"torch threads {torch.get_num_threads()}; matmul 2048^3: {ceiling_before:.0f} GFLOP/s before, "
          f"{matmul_gflops():.0f} after")
    print(f"method: {method_name(services)}; {args.trials} trials ({successes} grasped)")
    for name, values in phases.items():
        v = np.asarray(values) * 1e3
        print(f"  {name:<9} median {np.median(v):8.1f} ms   p90 {np.percentile(v, 90):8.1f} ms")
    v = np.asarray(to_plan) * 1e3
    print(f"  perception -> planned motion: median {np.median(v):.1f} ms, p90 {np.percentile(v, 90):.1f} ms")


if __name__ == "__main__":
    main()
