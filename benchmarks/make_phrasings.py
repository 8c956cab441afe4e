"""The held-out phrasing set (ogrg_robot/data/phrasings.json): make its scenes, and show them to the person who writes
the instructions.

    .venv/bin/python benchmarks/make_phrasings.py --new 55        # draw 55 seeded scenes (keeps no instructions)
    .venv/bin/python benchmarks/make_phrasings.py                 # print every scene and check every target
    .venv/bin/python benchmarks/make_phrasings.py --test --new 56 # the held-out test set's scenes (other seeds)
    .venv/bin/python benchmarks/make_phrasings.py --test          # print the test set

The development set (phrasings.json) was looked at while the spoken-language step was tuned; the test set
(phrasings-test.json) was written afterwards on scenes from another seed, and is for reporting only.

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
TEST_PATH = PATH.with_name("phrasings-test.json")
TEST_SEED = 740_521  # far from SEED: no scene of the test set is one of the development set's


def new_scenes(count: int, seed: int, prefix: str = "p") -> list[dict]:
    out = []
    for index in range(count):
        rng = np.random.default_rng([seed, index])
        n_objects = int(rng.integers(4, 7))
        spec = scenes.random_scene(rng, n_objects, duplicates=True)
        out.append({
            "id": f"{prefix}{index:02d}",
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
    show_sizes(objects)
    show_between(objects)
    for ins in scene["instructions"]:
        t = ins["target"]
        try:
            i = reference.target_index(objects, t["name"], t.get("side"), t.get("rank"), t.get("sector"), t.get("of"))
            said = f"[{i}]"
        except reference.Unclear as exc:
            said = f"UNCLEAR ({exc})"
        print(f"    {ins['family']:<12} {said:<6} {ins['text']}")


def show_sizes(objects: list[reference.Placed]) -> None:
    """The objects by height and by volume, so that a superlative is only written where it is plain to see."""
    def volume(name: str) -> float:
        c = catalog.get(name)
        if c.geometry == "box":
            return c.size[0] * c.size[1] * c.size[2]
        if c.geometry == "cylinder":
            return math.pi * c.size[0] ** 2 * c.size[1]
        if c.geometry == "sphere":
            return 4 / 3 * math.pi * c.size[0] ** 3
        return math.pi * c.size[0] ** 2 * c.size[1] + 4 / 3 * math.pi * c.size[0] ** 3

    names = sorted({o.name for o in objects})
    by_h = sorted(names, key=lambda n: -catalog.get(n).height)
    by_v = sorted(names, key=lambda n: -volume(n))
    print("  tallest first: " + ", ".join(f"{n} {catalog.get(n).height * 100:.1f}" for n in by_h))
    print("  biggest first: " + ", ".join(f"{n} {volume(n) * 1e6:.0f}" for n in by_v))


def between(objects: list[reference.Placed], a: int, b: int, i: int) -> float | None:
    """How far (m) object ``i`` lies from the segment between objects ``a`` and ``b``, where it projects onto the
    segment's middle 60%; None elsewhere (a person would not call it "between")."""
    pa, pb, p = (np.array([objects[k].x, objects[k].y]) for k in (a, b, i))
    ab = pb - pa
    t = float(np.dot(p - pa, ab) / np.dot(ab, ab))
    if not 0.2 <= t <= 0.8:
        return None
    return float(np.linalg.norm(pa + t * ab - p))


def show_between(objects: list[reference.Placed]) -> None:
    """For each pair of objects named alone, the objects that lie between them (within a third of their gap)."""
    alone = [i for i, o in enumerate(objects) if sum(p.name == o.name for p in objects) == 1]
    for ai, a in enumerate(alone):
        for b in alone[ai + 1:]:
            gap = math.dist((objects[a].x, objects[a].y), (objects[b].x, objects[b].y))
            inside = []
            for i in range(len(objects)):
                d = between(objects, a, b, i) if i not in (a, b) else None
                if d is not None and d < gap / 3:
                    inside.append(f"[{i}] off {d:.3f}")
            if inside:
                print(f"  between [{a}] and [{b}] (gap {gap:.3f}): {'; '.join(inside)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--new", type=int, default=0, help="draw this many scenes and write them (no instructions)")
    ap.add_argument("--test", action="store_true",
                    help=f"the held-out test set: {TEST_PATH.name}, seed {TEST_SEED}, scene ids t00, t01, ...")
    ap.add_argument("--seed", type=int, default=None, help=f"default {SEED} ({TEST_SEED} with --test)")
    ap.add_argument("--path", type=Path, default=None, help=f"default {PATH} ({TEST_PATH} with --test)")
    args = ap.parse_args()
    path = args.path or (TEST_PATH if args.test else PATH)
    seed = args.seed if args.seed is not None else (TEST_SEED if args.test else SEED)
    if args.new:
        path.parent.mkdir(parents=True, exist_ok=True)
        data = {"about": "held-out instructions written as people talk (#19); benchmarks/make_phrasings.py",
                "scenes": new_scenes(args.new, seed, "t" if args.test else "p")}
        path.write_text(json.dumps(data, indent=1) + "\n")
    for scene in json.loads(path.read_text())["scenes"]:
        show(scene)


if __name__ == "__main__":
    main()
