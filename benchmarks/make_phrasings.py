"""The held-out phrasing set (ogrg_robot/data/phrasings.json): make its scenes, and show them to the person who writes
the instructions.

    .venv/bin/python benchmarks/make_phrasings.py --new 55        # draw 55 seeded scenes (keeps no instructions)
    .venv/bin/python benchmarks/make_phrasings.py                 # print every scene and check every target

The scenes come from ``sim.scenes.random_scene`` with the seed and arguments stored beside them; the placed objects
are stored too, so that the set stays the same if the sampler changes. Printing a scene lists each object with its
centre, its cell and its rank from each side among the objects of its name, the sector it lies in from every
object named alone (with the margins the reference definitions ask for), and the instructions written so far with
the object each one's target resolves to under ``ogrg_robot.reference`` (never ``language.spatial``).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from ogrg_robot import reference
from ogrg_robot.sim import catalog, scenes

PATH = Path(__file__).resolve().parents[1] / "ogrg_robot" / "data" / "phrasings.json"
SEED = 1919


def new_scenes(count: int, seed: int) -> list[dict]:
    out = []
    for index in range(count):
        rng = np.random.default_rng([seed, index])
        n_objects = int(rng.integers(4, 7))
        spec = scenes.random_scene(rng, n_objects, duplicates=True)
        out.append({
            "id": f"p{index:02d}",
            "made_by": {"function": "random_scene", "seed": [seed, index], "n_objects": n_objects, "duplicates": True},
            "objects": [{"name": p.name, "x": round(p.x, 4), "y": round(p.y, 4), "yaw": round(p.yaw, 4)}
                        for p in spec.objects],
            "instructions": [],
        })
    return out


def placed(scene: dict) -> list[reference.Placed]:
    return [reference.Placed(o["name"], o["x"], o["y"]) for o in scene["objects"]]


def show(scene: dict) -> None:
    objects = placed(scene)
    print(f"== scene {scene['id']}")
    for i, o in enumerate(objects):
        row, col, m = reference.cell((o.x, o.y))
        same = [j for j, p in enumerate(objects) if p.name == o.name]
        ranks = []
        if len(same) > 1:
            points = [(objects[j].x, objects[j].y) for j in same]
            for side in reference.SIDES:
                for rank in range(1, len(same) + 1):
                    k, gap = reference.ranked(points, side, rank)
                    if same[k] == i:
                        ranks.append(f"{rank} from {side}{'' if gap >= reference.RANK_GAP else '?'}")
        c = catalog.get(o.name)
        print(f"  [{i}] {o.name:<15} {c.colour:<7} x={o.x:.3f} y={o.y:+.3f}  {row}-{col}{'' if m >= 0.015 else '?'}  "
              f"dist {math.hypot(o.x, o.y):.3f}  h={c.height:.3f}  {', '.join(ranks)}")
    alone = [i for i, o in enumerate(objects) if sum(p.name == o.name for p in objects) == 1]
    for r in alone:
        ref = objects[r]
        words = []
        for i, o in enumerate(objects):
            if i != r:
                sector, m = reference.direction((ref.x, ref.y), (o.x, o.y))
                words.append(f"[{i}] {sector}{'' if m >= reference.ANGLE_MARGIN else '?'}")
        print(f"  from [{r}] {ref.name}: {'; '.join(words)}")
    for ins in scene["instructions"]:
        t = ins["target"]
        try:
            i = reference.target_index(objects, t["name"], t.get("side"), t.get("rank"), t.get("sector"), t.get("of"))
            said = f"[{i}]"
        except reference.Unclear as exc:
            said = f"UNCLEAR ({exc})"
        print(f"    {ins['family']:<12} {said:<6} {ins['text']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--new", type=int, default=0, help="draw this many scenes and write them (no instructions)")
    ap.add_argument("--seed", type=int, default=SEED)
    ap.add_argument("--path", type=Path, default=PATH)
    args = ap.parse_args()
    if args.new:
        args.path.parent.mkdir(parents=True, exist_ok=True)
        data = {"about": "held-out instructions written as people talk (#19); benchmarks/make_phrasings.py",
                "scenes": new_scenes(args.new, args.seed)}
        args.path.write_text(json.dumps(data, indent=1) + "\n")
    for scene in json.loads(args.path.read_text())["scenes"]:
        show(scene)


if __name__ == "__main__":
    main()
