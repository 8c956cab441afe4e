"""Record the shipped inference's masks and grasps on 100 frames of the simulated rig (tests/data/inference_reference.npz).

``tests/test_inference_equivalence.py`` runs the inference of the code at hand on the same frames and compares with
this file, so a speed change that alters what the models answer is caught. The frames are drawn as
``bench_model.py`` draws them (the demo scene, then seeded random scenes with generated instructions) and are not
stored: each frame's digest is, so that a frame rendered differently is told apart from an inference that differs.
Re-run it only from code whose outputs are the reference. It was made from commit 0d35308, before the speed work,
from a copy of that commit's tree (``git archive 0d35308 | tar -x -C /tmp/orig``, this script copied into it):

    PYTHONPATH=/tmp/orig python /tmp/orig/benchmarks/make_inference_reference.py --commit 0d35308 \
        --out tests/data/inference_reference.npz [--frames 100] [--seed 0] [--threads 1]

and again at b804d72, whose grasp step answers differently on purpose (the finger depth, the checked pick's
turns), at f8ce289 (the checked pick's least-blocked fallback), at 4bfe335 (a positioned instruction the network
lights nothing for picked among the noun's regions: one frame of the 100 moved) and at 92f04e8 (the checked pick's
candidates centred on the object's top), each from a clean checkout of it:
``python benchmarks/make_inference_reference.py``.
"""

from __future__ import annotations

import argparse
import hashlib
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
DEFAULT_OUT = REPO / "tests" / "data" / "inference_reference.npz"
GRASP_FIELDS = ("u", "v", "angle", "width", "depth", "quality")
# One torch thread: the last digits of the MGN's affordances depend on the thread count (the masks do not), and
# two threads spin-waiting for each other on a shared machine run the 100 frames ten times slower.
THREADS = 1


def frame_digest(frame: Any) -> str:
    """The sha256 of what the models are given (the canonical frame's colour and depth)."""
    h = hashlib.sha256()
    for a in (frame.rgb, frame.depth):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def shipped_outputs(count: int, seed: int, backend: str = "torch") -> Iterator[tuple[str, str, np.ndarray, Any]]:
    """Per frame: (instruction, frame digest, mask (H, W) bool, PixelGrasp or None) of the shipped inference."""
    from bench_model import capture_frames

    from ogrg_robot import services as svc

    samples, rig = capture_frames(count, seed)
    try:
        built = svc.build_services(rig, svc.resolve_choice("model", "mgn", "rga", simulated=True))
        grounder, predictor = built.grounder, built.predictor
        if backend != "torch":  # the same models and inference on another backend
            from ogrg_robot import language
            from ogrg_robot.model.inference import load_grounder
            from ogrg_robot.model.mgn_grasp import load_predictor
            from ogrg_robot.model.views import with_views

            grounder = with_views(load_grounder(svc.SHIPPED_GROUNDER, check_instruction=language.parse,
                                                backend=backend))
            predictor = load_predictor(svc.SHIPPED_MGN, table_z=rig.config.workspace.table_z, backend=backend)
        apply: Callable[[Any], Any] = built.view.apply if built.view is not None else (lambda f: f)
        for sample in samples:
            frame = apply(sample.frame)
            grounding = grounder.ground(frame, sample.instruction)
            grasp = None if grounding.empty else predictor.predict(frame, grounding)
            yield sample.instruction, frame_digest(frame), np.asarray(grounding.mask, bool), grasp
    finally:
        rig.close()


def git_head() -> str:
    out = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "ogrg_robot"], capture_output=True,
                           text=True).stdout.strip()
    return out.stdout.strip() + ("+changes" if dirty else "")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--threads", type=int, default=THREADS)
    parser.add_argument("--commit", default=None, help="the code's commit, for the record (default: git's HEAD)")
    args = parser.parse_args()
    import torch

    torch.set_num_threads(args.threads)
    commit = args.commit or git_head()
    instructions, digests, masks, grasps = [], [], [], []
    for instruction, digest, mask, grasp in shipped_outputs(args.frames, args.seed):
        instructions.append(instruction)
        digests.append(digest)
        masks.append(mask)
        grasps.append([np.nan] * len(GRASP_FIELDS) if grasp is None else [getattr(grasp, f) for f in GRASP_FIELDS])
    shape = masks[0].shape
    np.savez_compressed(
        args.out, seed=args.seed, commit=commit, threads=args.threads, instructions=np.array(instructions), digests=np.array(digests),
        mask_shape=np.array(shape), masks=np.packbits(np.stack(masks).reshape(len(masks), -1), axis=1),
        grasp_fields=np.array(GRASP_FIELDS), grasps=np.array(grasps, dtype=np.float64))
    found = sum(not np.isnan(g[0]) for g in grasps)
    print(f"{len(masks)} frames, {sum(m.any() for m in masks)} masks, {found} grasps -> {args.out} "
          f"({args.out.stat().st_size / 1e3:.0f} kB, code {commit}, {args.threads} thread(s))")


if __name__ == "__main__":
    main()
