"""Time of the canonical view: re-drawing one camera frame as the look-down training camera sees it.

Run: python benchmarks/bench_canonical.py [--repeats 20] [--rig rigs/sim-tilted.toml]
Captures the demo scene once from the rig file's simulated camera (default: 15 degrees tilted, a D435's
640x480 image with stereo noise) and prints the median and 90th percentile of `CanonicalView.apply` on it.
Nothing is asserted; compare figures from one run (this machine's speed varies).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--rig", default="rigs/sim-tilted.toml")
    args = parser.parse_args()

    from ogrg_robot.canonical import CanonicalView
    from ogrg_robot.rig import load_config, open_rig
    from ogrg_robot.sim import scenes

    rig = open_rig(load_config(args.rig), scene=scenes.demo_scene())
    try:
        frame = rig.camera.capture()
    finally:
        rig.close()
    view = CanonicalView.look_down()
    view.apply(frame)  # imports and first-call costs outside the timing
    times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        view.apply(frame)
        times.append(time.perf_counter() - start)
    k = frame.intrinsics
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; rig {args.rig}, "
          f"{k.width}x{k.height} -> {view.intrinsics.width}x{view.intrinsics.height}")
    print(f"canonical view: median {1000 * np.median(times):.1f} ms, p90 {1000 * np.percentile(times, 90):.1f} ms "
          f"over {args.repeats}")


if __name__ == "__main__":
    main()
