"""Collection speed: scenes per second of `ogrg collect`, clean and with domain randomization.

Run: python benchmarks/bench_collect.py [--scenes 20] [--grasps-per-scene 3] [--workers 1]
Collects the same scene indices twice into temporary folders (clean, then --domain training),
one process per --workers, and prints scenes/s for each, their ratio, and the hours 10,000
randomized scenes would take at that rate. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=20)
    parser.add_argument("--grasps-per-scene", type=int, default=3)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()

    from ogrg_robot.sim.collect import CollectConfig, collect

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
          f"{args.scenes} scenes, {args.grasps_per_scene} grasp attempts each, {args.workers} worker(s)")
    rates = {}
    for domain in ("clean", "training"):
        with tempfile.TemporaryDirectory() as out:
            config = CollectConfig(out_dir=Path(out), scenes=args.scenes, seed=123, grasps_per_scene=args.grasps_per_scene,
                                   workers=args.workers, protocol_share=0.5, domain=domain)
            start = time.perf_counter()
            collect(config, progress=False)
            rates[domain] = args.scenes / (time.perf_counter() - start)
        print(f"{domain:>9}: {rates[domain]:.2f} scenes/s")
    print(f"randomized/clean: {rates['training'] / rates['clean']:.2f}; "
          f"10,000 randomized scenes: {10_000 / rates['training'] / 3600:.1f} h at this rate")


if __name__ == "__main__":
    main()
