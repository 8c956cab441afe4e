"""Benchmark: `ogrg calibrate` on the simulated rig, 15 poses at 1280x960 (the issue's target).

Prints, for the default top-down camera and for a tilted, displaced one, the error of the
recovered camera pose against the simulated truth, the verification figures and the time.
Target: within 2 mm and 0.2 degrees, in under 2 minutes.

    python benchmarks/bench_calibration.py [--poses 15] [--size 1280x960] [--seeds 1]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation


def tilted_camera() -> np.ndarray:
    from ogrg_robot.sim.camera import look_down_pose

    T = look_down_pose((0.58, 0.04, 0.78))
    T[:3, :3] = Rotation.from_euler("xyz", [6.0, -4.0, 3.0], degrees=True).as_matrix() @ T[:3, :3]
    return T


def main() -> None:
    from calibration.cli import run_calibration

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=15)
    parser.add_argument("--size", default="1280x960")
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--verify", type=int, default=3)
    args = parser.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, T_camera in (("top-down", None), ("tilted", tilted_camera())):
            for seed in range(args.seeds):
                t0 = time.perf_counter()
                run = run_calibration("sim", poses=args.poses, out=Path(tmp) / f"{name}-{seed}.toml", verify=args.verify,
                                      seed=seed, camera_size=size, sim_T_base_camera=T_camera, log=lambda m: None)
                wall = time.perf_counter() - t0
                mm, deg = run.truth_error
                v = run.verify or {}
                rows.append((name, seed, mm, deg, run.result.method, run.result.sample_count, len(run.collection.rejected),
                             len(run.result.dropped), run.result.reprojection_px, v.get("mean_mm", float("nan")),
                             v.get("mean_deg", float("nan")), wall))
                print(f"{name:9s} seed {seed}: camera off the truth by {mm:.3f} mm, {deg:.4f} deg "
                      f"({run.result.method}, {run.result.sample_count} samples used, {len(run.collection.rejected)} "
                      f"rejected, {len(run.result.dropped)} dropped; reprojection {run.result.reprojection_px:.3f} px; "
                      f"verify {v.get('mean_mm', float('nan')):.3f} mm / {v.get('mean_deg', float('nan')):.4f} deg) "
                      f"in {wall:.1f} s", flush=True)
    worst_mm = max(r[2] for r in rows)
    worst_deg = max(r[3] for r in rows)
    slowest = max(r[-1] for r in rows)
    ok = worst_mm < 2.0 and worst_deg < 0.2 and slowest < 120.0
    print(f"worst: {worst_mm:.3f} mm, {worst_deg:.4f} deg, slowest {slowest:.1f} s "
          f"-> target (2 mm, 0.2 deg, 120 s) {'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()
