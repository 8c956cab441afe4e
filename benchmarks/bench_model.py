"""Speed of the shipped inference (grounding + grasp) on real frames of the simulated rig, and where the time goes.

By default it measures what ``ogrg trial --rig sim`` runs: the shipped grounder and MGN (``ogrg_robot/weights``, at
the resolutions their checkpoints were trained at) built by ``services.build_services`` with the default choice
and inference (canonical view, four flipped views, geometric relations, the checked pick). The frames come from
the simulated rig (``open_sim_rig``, its look-down camera): the demo scene with its instruction, then seeded
random scenes as ``ogrg trial --scene random`` draws them, each with a generated instruction. They are captured
first; then every frame runs once through the whole inference, timed, while perf_counter wrappers on the
grounder network's ``forward`` and the MGN's ``affordance`` time the network forwards within the same calls.
A breakdown of the same pass (explicit timers around the steps) and a cProfile pass over the same frames
(top cumulative ogrg_robot entries) show where the rest goes.

    python benchmarks/bench_model.py [--frames 30] [--presets tiny [paper]] [--threads 2] [--inference shipped|paper]
                                     [--views flips|mirror|none] [--mgn-pick checked|argmax] [--seed 0]
                                     [--profile-top 25] [--backend torch|torch-bf16|onnx]

``tiny`` is the shipped model. ``paper`` has no shipped weights: it runs random weights at its own 416 px (speed
does not depend on them), and its grasp step gets the named object's true mask, as a trained model would give.
The last line is ``fps=<n> pipeline/forward=<r>`` of the first preset: frames per second of the whole inference
and its time over the network forwards' time, the same frames, one run.

``--backend onnx`` runs both networks on ONNX Runtime (``ogrg_robot.model.onnx_backend``, the ``[onnx]`` extra; the
first run exports them, about a minute); ``--backend torch-bf16`` runs them in bfloat16 (``ogrg_robot.model.bf16``).
``--inference paper`` is the paper's inference (one grounder forward a frame), ``shipped`` ours. The machine may be
shared: the load average and a 2048^3 matrix-multiply rate are printed before and after; compare figures from one
run. On a busy machine two threads spin-wait for each other (OpenMP's default), so
OMP_WAIT_POLICY=PASSIVE (set before Python starts) or --threads 1 helps when others share the cores: with the load
average at 4-20 on the two cores, eager PyTorch on two spinning threads fell to 0.2-0.4 FPS, where ONNX Runtime
(which does not spin) kept 4-7 FPS.
"""

from __future__ import annotations

import argparse
import cProfile
import functools
import io
import os
import pstats
import statistics
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]


def matmul_gflops(n: int = 2048, repeats: int = 5) -> float:
    """The machine's fp32 matrix-multiply rate with torch's current thread count (bench_trial.py uses it too)."""
    a, b = torch.randn(n, n), torch.randn(n, n)
    for _ in range(2):
        a @ b
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        a @ b
        times.append(time.perf_counter() - t)
    return 2 * n**3 / min(times) / 1e9


@dataclass
class Sample:
    """One captured frame of the simulated rig, its instruction and the instance it names."""

    frame: Any  # RGBDFrame
    instruction: str
    target: int | None


def capture_frames(count: int, seed: int) -> tuple[list[Sample], Any]:
    """``count`` frames: the demo scene first, then seeded random scenes (as ``ogrg trial --scene random``).

    Returns the samples and the (open) rig, whose table height the services need."""
    from ogrg_robot import language
    from ogrg_robot.rig import sim_config
    from ogrg_robot.sim import scenes
    from ogrg_robot.sim.rig import open_sim_rig

    rig = open_sim_rig(sim_config(), seed=seed, scene=scenes.demo_scene())
    samples = [Sample(rig.camera.capture(), scenes.DEMO_INSTRUCTION,
                      language.resolve(scenes.DEMO_INSTRUCTION, rig.world.objects()))]
    index = 0
    while len(samples) < count:
        index += 1
        spec = scenes.random_scene(np.random.default_rng([seed, index]), n_objects=5, duplicates=True)
        rig.world.start_case(spec, np.asarray(rig.config.home_q))
        instruction = language.generate(rig.world.objects(), np.random.default_rng([seed, index, 1]))
        if instruction is None:
            continue  # no unique description in this scene: draw the next one
        samples.append(Sample(rig.camera.capture(), instruction.text, instruction.target))
    return samples, rig


class Timers:
    """perf_counter accumulators (seconds per name) around attributes of objects or modules."""

    def __init__(self) -> None:
        self.total: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self.on = False  # only the timed pass counts

    def wrap(self, owner: Any, attr: str, name: str) -> None:
        fn: Callable[..., Any] = getattr(owner, attr)

        @functools.wraps(fn)
        def timed(*args: Any, **kwargs: Any) -> Any:
            t = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                if self.on:
                    self.total[name] += time.perf_counter() - t
                    self.calls[name] += 1

        setattr(owner, attr, timed)

    def add(self, name: str, seconds: float) -> None:
        if self.on:
            self.total[name] += seconds
            self.calls[name] += 1


# The breakdown's rows, in the order of the inference, indented under the step that includes them.
NETWORK = ("grounder network", "grounder text prefix", "MGN network")
ROWS = (
    ("canonical view", 0), ("grounding", 0), ("scores (views, network, unletterbox, average)", 1),
    ("preprocess (letterbox, per view)", 2), ("network call (tokenize, batch, forward)", 2), ("grounder text prefix", 3),
    ("grounder network", 3),
    ("candidates (regions, objects in them)", 1), ("position / relation fit", 1), ("likeliest region", 1), ("grasp", 0), ("MGN affordances (preprocess, forward, unletterbox)", 1),
    ("MGN network", 2), ("mask interior", 1), ("ranked grasps", 1), ("checked pick (hand collisions)", 1),
    ("neighbour cloud", 2), ("hand collision test", 2),
)


@dataclass
class Bench:
    """What one preset's inference runs: the services' grounder, predictor and view, and its timers."""

    name: str
    grounder: Any
    predictor: Any
    view: Any
    timers: Timers
    true_mask: bool  # the grasp step gets the named object's true mask (random weights)
    note: str


def shipped_services(rig: Any, inference: Any, checkpoint: Path | None, mgn_checkpoint: Path | None) -> Bench:
    """The shipped models as ``ogrg trial`` builds them (``inference.backend`` runs their networks)."""
    from ogrg_robot import services as svc

    choice = svc.resolve_choice("model", "mgn", "rga", simulated=True)
    built = svc.build_services(rig, choice, checkpoint=checkpoint, mgn_checkpoint=mgn_checkpoint, inference=inference)
    grounder_file = checkpoint or svc.shipped_grounder("rga")
    note = (f"{Path(grounder_file).name} + {Path(mgn_checkpoint or svc.SHIPPED_MGN).name}, "
            f"{inference.backend} backend")
    return Bench("tiny", built.grounder, built.predictor, built.view, Timers(), False, note)


def random_services(name: str, rig: Any, inference: Any) -> Bench:
    """A preset with random weights, configured as the shipped inference is (its views, pick and view)."""
    from ogrg_robot import language
    from ogrg_robot.canonical import CanonicalView
    from ogrg_robot.model.backbones import load_tokenizer
    from ogrg_robot.model.config import preset_config
    from ogrg_robot.model.inference import OGRGGrounder
    from ogrg_robot.model.mgn import build_mgn
    from ogrg_robot.model.mgn_grasp import MGNGraspPredictor
    from ogrg_robot.model.views import with_views

    config = preset_config(name, "rga")
    torch.manual_seed(0)  # the same random weights each run: ONNX Runtime's export cache (by weights) is reused
    model = build_ogrg_random(config)
    table_z = rig.config.workspace.table_z
    grounder = with_views(OGRGGrounder(model, load_tokenizer(config.text), config, check_instruction=language.parse,
                                       inference=inference, backend=inference.backend))
    predictor = MGNGraspPredictor(build_mgn(config.mgn), config, inference=inference, table_z=table_z,
                                  backend=inference.backend)
    view = CanonicalView.look_down(table_z) if inference.input_view == "canonical" else None
    return Bench(name, grounder, predictor, view, Timers(), True,
                    "random weights (no shipped checkpoint); the grasp step gets the named object's true mask")


def build_ogrg_random(config: Any) -> torch.nn.Module:
    from ogrg_robot.model.ogrg import build_ogrg

    return build_ogrg(config, load_pretrained=False).eval()


def instrument(s: Bench) -> None:
    """Timers around the steps of ``s``'s inference (instance attributes, and the module functions they look up)."""
    from ogrg_robot.grasp import geometric
    from ogrg_robot.model import inference, mgn_grasp

    t = s.timers
    inner = getattr(s.grounder, "grounder", s.grounder)  # FlipViewsGrounder wraps the OGRGGrounder
    t.wrap(s.grounder, "scores", "scores (views, network, unletterbox, average)")
    t.wrap(inner, "prepare", "preprocess (letterbox, per view)")
    t.wrap(inner, "forward", "network call (tokenize, batch, forward)")
    # The network's calls (the model, or its ONNX Runtime stand-in): the text prefix runs apart from the
    # forward when the grounder computes it (not when it kept it for texts asked before).
    t.wrap(inner.network, "forward", "grounder network")
    t.wrap(inner.network, "text_prefix", "grounder text prefix")
    t.wrap(inner, "_candidates", "candidates (regions, objects in them)")
    t.wrap(inference, "fit_scores", "position / relation fit")
    t.wrap(inference, "likeliest_region", "likeliest region")
    t.wrap(s.predictor, "affordances", "MGN affordances (preprocess, forward, unletterbox)")
    t.wrap(s.predictor.network, "affordance", "MGN network")
    t.wrap(mgn_grasp, "mask_interior", "mask interior")
    t.wrap(mgn_grasp, "ranked_grasps", "ranked grasps")
    t.wrap(mgn_grasp, "first_free", "checked pick (hand collisions)")
    t.wrap(geometric, "neighbour_cloud", "neighbour cloud")
    t.wrap(geometric, "hand_collision_counts", "hand collision test")


@dataclass
class Result:
    name: str
    res: int
    mgn_res: int
    params: float
    frames: int
    ms: list[float]  # the whole inference, per frame
    forward_ms: list[float]  # the network forwards within it, per frame
    grounded: int
    grasped: int
    timers: Timers
    profile: str


def infer(s: Bench, sample: Sample) -> tuple[bool, bool]:
    """The whole inference on one frame, as the trial loop runs it; (grounded the named object, a grasp found)."""
    from ogrg_robot.loop import predicted_instance
    from ogrg_robot.perception import Grounding

    frame = sample.frame
    t = time.perf_counter()
    if s.view is not None:
        frame = s.view.apply(frame)
    s.timers.add("canonical view", time.perf_counter() - t)
    t = time.perf_counter()
    grounding = s.grounder.ground(frame, sample.instruction)
    s.timers.add("grounding", time.perf_counter() - t)
    grounded = predicted_instance(grounding, frame.segmentation) == sample.target
    if s.true_mask and frame.segmentation is not None and sample.target is not None:
        grounding = Grounding(mask=frame.segmentation == sample.target)
    if grounding.empty:
        return grounded, False
    t = time.perf_counter()
    grasp = s.predictor.predict(frame, grounding)
    s.timers.add("grasp", time.perf_counter() - t)
    return grounded, grasp is not None


def bench(s: Bench, samples: list[Sample], warmup: int, profile_top: int) -> Result:
    instrument(s)
    for sample in samples[:warmup]:  # first calls: allocator, caches
        infer(s, sample)
    network = s.timers
    network.on = True
    ms, forward_ms, grounded, grasped = [], [], 0, 0
    for sample in samples:
        before = sum(network.total[n] for n in NETWORK)
        t = time.perf_counter()
        g, p = infer(s, sample)
        ms.append((time.perf_counter() - t) * 1e3)
        forward_ms.append((sum(network.total[n] for n in NETWORK) - before) * 1e3)
        grounded += g
        grasped += p
    network.on = False
    profile = ""
    if profile_top > 0:  # a second pass over the same frames: cProfile slows what it watches
        profiler = cProfile.Profile()
        profiler.enable()
        for sample in samples:
            infer(s, sample)
        profiler.disable()
        out = io.StringIO()
        pstats.Stats(profiler, stream=out).sort_stats("cumulative").print_stats(r"ogrg_robot", profile_top)
        profile = out.getvalue().replace(str(REPO) + "/", "")
    inner = getattr(s.grounder, "grounder", s.grounder)
    params = sum(p.numel() for p in inner.model.parameters()) + sum(p.numel() for p in s.predictor.model.parameters())
    return Result(s.name, inner.config.image_size, s.predictor.config.mgn.image_size, params / 1e6, len(samples), ms,
                  forward_ms, grounded, grasped, s.timers, profile)


def report(r: Result, s: Bench) -> None:
    frames = r.frames
    total_ms = sum(r.ms)
    print(f"\n== {r.name}: {s.note}")
    print(f"grounder {r.res} px, MGN {r.mgn_res} px, {r.params:.1f}M parameters; {frames} frames; named object "
          f"grounded in {r.grounded}, a grasp in {r.grasped}")
    print(f"whole inference: mean {total_ms / frames:.1f} ms, median {statistics.median(r.ms):.1f}, "
          f"p90 {float(np.percentile(r.ms, 90)):.1f}; network forwards within it: mean {sum(r.forward_ms) / frames:.1f}"
          f" ms ({r.timers.calls['grounder network'] / frames:.1f} grounder + "
          f"{r.timers.calls['MGN network'] / frames:.1f} MGN calls a frame)")
    print(f"{'step (ms a frame, mean; indented: within the step above)':<62}{'ms':>8}{'share':>8}{'calls':>7}")
    for name, depth in ROWS:
        seconds = r.timers.total.get(name, 0.0)
        calls = r.timers.calls.get(name, 0)
        label = "  " * depth + name
        print(f"{label:<62}{seconds * 1e3 / frames:>8.1f}{seconds * 1e3 / total_ms:>8.0%}"
              f"{calls / frames if calls else float('nan'):>7.1f}")
    rest = total_ms - sum(r.forward_ms)
    print(f"{'outside the network forwards':<62}{rest / frames:>8.1f}{rest / total_ms:>8.0%}")
    if r.profile:
        print(f"cProfile of a second pass over the same frames (slower under the profiler), ogrg_robot entries by "
              f"cumulative time:\n{r.profile.strip()}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--presets", nargs="+", default=["tiny"],
                        help="tiny: the shipped weights; paper: random weights at 416 px (no shipped checkpoint)")
    parser.add_argument("--frames", type=int, default=30, help="timed frames for tiny (paper uses a quarter, >= 3)")
    parser.add_argument("--warmup", type=int, default=2, help="frames run untimed first")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0, help="seeds the random scenes and their instructions")
    parser.add_argument("--inference", default="shipped", help="a named inference setting: shipped, or paper (one "
                        "view, the network grounds the whole Rel instruction, every mask region, the MGN's argmax)")
    parser.add_argument("--views", default=None, help="overrides the setting's test-time views: flips, mirror, none")
    parser.add_argument("--mgn-pick", default=None, help="overrides the setting's pick: checked or argmax")
    parser.add_argument("--checkpoint", type=Path, default=None, help="a grounder checkpoint in place of the shipped")
    parser.add_argument("--mgn-checkpoint", type=Path, default=None, help="an MGN checkpoint in place of the shipped")
    parser.add_argument("--backend", default="torch", help="runs the networks: torch (eager PyTorch, shipped), "
                        "torch-bf16 (PyTorch under bfloat16 autocast) or onnx (ONNX Runtime, the [onnx] extra)")
    parser.add_argument("--profile-top", type=int, default=25, help="cProfile entries to print (0: no profile pass)")
    args = parser.parse_args()
    from ogrg_robot.cli.options import inference_config
    from ogrg_robot.errors import OgrgError
    from ogrg_robot.model.config import PRESETS

    try:  # the named setting with the options given, as the commands build it (an unknown value refused by name)
        inference = inference_config(inference=args.inference, views=args.views, mgn_pick=args.mgn_pick,
                                     backend=args.backend)
    except OgrgError as exc:
        parser.exit(2, f"error: {exc}\n")
    for name in args.presets:
        if name not in PRESETS:
            parser.exit(2, f"error: unknown preset '{name}'; choose from {', '.join(PRESETS)}\n")
    if args.frames < 1:
        parser.exit(2, "error: --frames must be at least 1\n")
    torch.set_num_threads(args.threads)
    load_before = os.getloadavg()[0]
    ceiling = matmul_gflops()
    samples, rig = capture_frames(args.frames, args.seed)
    first: Result | None = None
    try:
        for name in args.presets:
            count = args.frames if name == "tiny" else max(3, args.frames // 4)
            s = (shipped_services(rig, inference, args.checkpoint, args.mgn_checkpoint) if name == "tiny"
                 else random_services(name, rig, inference))
            r = bench(s, samples[:count], min(args.warmup, count), args.profile_top)
            report(r, s)
            first = first or r
    finally:
        rig.close()
    frame = samples[0].frame
    print(f"\ntorch {torch.__version__}, {args.threads} threads (OMP_WAIT_POLICY="
          f"{os.environ.get('OMP_WAIT_POLICY', 'unset')}), {os.cpu_count()} CPUs visible; load average "
          f"{load_before:.2f} before, {os.getloadavg()[0]:.2f} after; matmul 2048^3 {ceiling:.0f} GFLOP/s before, "
          f"{matmul_gflops():.0f} after; frames {frame.rgb.shape[1]}x{frame.rgb.shape[0]} from the simulated rig, "
          f"seed {args.seed}; {args.inference} inference: views {inference.views or 'flips (the task default)'}, "
          f"relations {inference.relations or 'geometric (the task default)'}, pick {inference.mgn_pick}, "
          f"input view {inference.input_view}, {args.backend} backend")
    assert first is not None
    print(f"fps={first.frames / (sum(first.ms) / 1e3):.2f} pipeline/forward={sum(first.ms) / sum(first.forward_ms):.2f}")


if __name__ == "__main__":
    main()
