"""Batch-1 grounding + grasp inference speed of the OGRG-RGA + MGN pipeline on this CPU.

For each preset: frames per second of OGRGGrounder.ground + MGNGraspPredictor.predict on a
640x480 RGB-D frame (pre- and post-processing included), the model-only time, the achieved
GFLOP/s (2 x the MACs `ogrg model info` counts, over the model-only time), and, as the ceiling,
the same machine's measured fp32 matrix-multiply GFLOP/s (2048^3) with the same thread count.
Weights are random (speed does not depend on them; the grasp step gets the block's mask). The goal
for `tiny` is 17.6 FPS, the rate the paper reports for its model on an RTX 2080 Ti.

    python benchmarks/bench_model.py [--presets tiny paper] [--threads 2] [--repeats 20] [--views flips|mirror|none]

The machine may be shared: the load average is printed before and after; compare figures from one run.
On a busy machine two threads spin-wait for each other (OpenMP's default): measured here, tiny took
550 ms/frame with 2 threads, 120 ms with OMP_WAIT_POLICY=PASSIVE and 2 threads, 70-85 ms with 1 thread.
So set OMP_WAIT_POLICY=PASSIVE (before Python starts) or use --threads 1 when others share the cores.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
import torch


def matmul_gflops(n: int = 2048, repeats: int = 5) -> float:
    a, b = torch.randn(n, n), torch.randn(n, n)
    for _ in range(2):
        a @ b
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        a @ b
        times.append(time.perf_counter() - t)
    return 2 * n**3 / min(times) / 1e9


def synthetic_frame():
    from ogrg_robot.hardware import CameraIntrinsics, RGBDFrame
    from ogrg_robot.sim.camera import look_down_pose

    h, w = 480, 640
    rng = np.random.default_rng(0)
    rgb = rng.integers(60, 200, (h, w, 3), dtype=np.uint8)
    depth = np.full((h, w), 0.8, np.float32)
    rgb[200:300, 250:380] = (220, 40, 40)
    depth[200:300, 250:380] = 0.72
    depth[::37, ::41] = np.nan
    # Looking straight down from 0.8 m, as the simulated camera does: the plate is the table (no obstacle
    # for the grasp check) and the block stands 8 cm on it.
    return RGBDFrame(rgb=rgb, depth=depth, intrinsics=CameraIntrinsics(600, 600, w / 2, h / 2, w, h),
                     T_base_camera=look_down_pose((0.55, 0.0, 0.8)), timestamp=0.0)


def timed(fn, repeats: int, warmup: int) -> tuple[float, float]:
    """Median wall time and median process CPU time (all threads) of one call, seconds."""
    for _ in range(warmup):
        fn()
    wall, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return statistics.median(wall), statistics.median(cpu)


def bench_preset(name: str, repeats: int, warmup: int, views: str) -> dict:
    from ogrg_robot.model.backbones import load_tokenizer
    from ogrg_robot.model.config import preset_config
    from ogrg_robot.model.inference import OGRGGrounder
    from ogrg_robot.model.inference_config import InferenceConfig
    from ogrg_robot.model.info import example_inputs, measure
    from ogrg_robot.model.mgn import build_mgn
    from ogrg_robot.model.mgn_grasp import MGNGraspPredictor
    from ogrg_robot.model.ogrg import build_ogrg
    from ogrg_robot.model.views import with_views
    from ogrg_robot.perception import Grounding

    config = preset_config(name, "rga")
    info = measure(config)
    model = build_ogrg(config, load_pretrained=config.text.source is not None).eval()
    mgn = build_mgn(config.mgn).eval()
    grounder = with_views(OGRGGrounder(model, load_tokenizer(config.text), config,
                                       inference=InferenceConfig(views=views)))
    predictor = MGNGraspPredictor(mgn, config)
    frame = synthetic_frame()
    block = np.zeros(frame.depth.shape, bool)
    block[200:300, 250:380] = True

    def pipeline():
        grounder.ground(frame, "pick up the red block on the left")
        # Random weights ground anything from nothing to the whole image, and the grasp step's checks
        # grow with the mask: it gets the block's, as a trained model would give.
        return predictor.predict(frame, Grounding(mask=block))

    ogrg_in, mgn_in = example_inputs(config)

    def models_only():
        with torch.inference_mode():
            model(*ogrg_in)
            mgn.affordance(*mgn_in)

    end_to_end, cpu = timed(pipeline, repeats, warmup)
    model_time, _ = timed(models_only, repeats, warmup)
    macs = sum(info.macs.values())
    return {"name": name, "res": config.image_size, "mgn_res": config.mgn.image_size, "params": info.total_params,
            "gmacs": macs / 1e9, "fps": 1 / end_to_end, "ms": end_to_end * 1e3, "cpu_ms": cpu * 1e3,
            "model_ms": model_time * 1e3, "gflops": 2 * macs / model_time / 1e9}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--presets", nargs="+", default=["tiny", "paper"])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=20, help="timed frames for tiny (paper uses a quarter)")
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--views", default="flips",
                        help="the grounder's test-time views: flips (shipped), mirror or none")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    load_before = os.getloadavg()[0]
    ceiling = matmul_gflops()
    rows = []
    for name in args.presets:
        reps = args.repeats if name.startswith("tiny") else max(3, args.repeats // 4)
        rows.append(bench_preset(name, reps, min(args.warmup, reps), args.views))
    ceiling_after = matmul_gflops()
    print(f"torch {torch.__version__}, {args.threads} threads (OMP_WAIT_POLICY="
          f"{os.environ.get('OMP_WAIT_POLICY', 'unset')}), {os.cpu_count()} CPUs visible; "
          f"load average {load_before:.2f} before, {os.getloadavg()[0]:.2f} after; grounder views: {args.views}")
    print(f"matmul 2048^3 ceiling: {ceiling:.0f} GFLOP/s before, {ceiling_after:.0f} GFLOP/s after")
    print(f"{'preset':<8}{'input':>7}{'MGN in':>8}{'params':>9}{'GMACs':>8}{'ms/frame':>10}{'FPS':>7}"
          f"{'CPU ms':>8}{'model ms':>10}{'GFLOP/s':>9}{'of ceil':>9}")
    for r in rows:
        print(f"{r['name']:<8}{r['res']:>7}{r['mgn_res']:>8}{r['params'] / 1e6:>8.1f}M{r['gmacs']:>8.2f}"
              f"{r['ms']:>10.1f}{r['fps']:>7.2f}{r['cpu_ms']:>8.1f}{r['model_ms']:>10.1f}{r['gflops']:>9.1f}"
              f"{r['gflops'] / max(ceiling, ceiling_after):>8.0%}")
    print("ms/frame, FPS: wall clock, grounding + grasp incl. pre/post-processing; CPU ms: process CPU time per")
    print("frame summed over threads (what the frame costs when the machine is shared); model ms: the two")
    print("forwards alone, which GFLOP/s is computed from. goal: tiny >= 17.6 FPS (batch 1)")


if __name__ == "__main__":
    main()
