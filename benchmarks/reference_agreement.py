"""The geometric relation step's rule against the reference definitions (ogrg_robot/reference.py), on object centres.

For every (noun's candidates, reference object, relation) of seeded random scenes, the relation step picks the
candidate with the highest ``language.where_scores`` (as ``model/inference.py``'s ``_ground_relation`` does with
mask centres); the reference says which candidate the relation names, or that it is unclear (within its margin).
Prints how often they agree where the reference is clear, and how many cases are unclear.

    .venv/bin/python benchmarks/reference_agreement.py --scenes 300
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np

from ogrg_robot import language, reference
from ogrg_robot.language.query import Noun, Relation
from ogrg_robot.sim import catalog, scenes


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=300)
    ap.add_argument("--seed", type=int, default=19)
    args = ap.parse_args()
    counts: Counter[str] = Counter()
    for index in range(args.scenes):
        rng = np.random.default_rng([args.seed, index])
        objects = scenes.spec_objects(scenes.random_scene(rng, int(rng.integers(4, 8)), duplicates=True))
        for ref in objects:
            if sum(o.name == ref.name for o in objects) > 1:
                continue  # a reference must be named alone
            p_ref = ref.position[:2]
            for name in {o.name for o in objects if o is not ref}:
                noun = Noun(category=catalog.get(name).category, colour=catalog.get(name).colour)
                cands = [o for o in objects if noun.matches(o.name) and o is not ref]
                points = [o.position[:2] for o in cands]
                for direction in (*reference.DIRECTIONS, "nearest"):
                    if direction == "nearest" and len(cands) < 2:
                        continue
                    fits = language.where_scores(Relation(direction, noun), points, p_ref)
                    step = int(np.argmax(fits)) if max(fits) > 0 else None  # None: it finds none
                    try:
                        truth = (reference.clear_nearest(p_ref, points) if direction == "nearest"
                                 else reference.in_direction(p_ref, points, direction))
                    except reference.Unclear:
                        counts["unclear"] += 1
                        continue
                    counts["clear"] += 1
                    counts["agree" if step == truth else "disagree"] += 1
    total = counts["clear"] + counts["unclear"]
    print(f"relation cases: {total}; clear under the reference: {counts['clear']} "
          f"({100 * counts['clear'] / max(total, 1):.1f}%)")
    print(f"relation step agrees with the reference on {counts['agree']} of {counts['clear']} clear cases "
          f"({100 * counts['agree'] / max(counts['clear'], 1):.2f}%); disagrees on {counts['disagree']}")


if __name__ == "__main__":
    main()
