"""Write generated_readings.json: generated instructions over seeded scenes, each with how the parser reads it.

Made at commit a1db1c8 (before the parser read spoken language) with
``PYTHONPATH=<a1db1c8 checkout> python tests/data/make_generated_readings.py``; test_language reads it back to
check that the parser still reads every generated instruction as it did then (the training language and the
test sets' answers depend on it).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ogrg_robot import language
from ogrg_robot.sim import catalog, scenes


def main() -> None:
    names = [o.name for o in catalog.CATALOG]
    specs = []
    for index in range(90):
        rng = np.random.default_rng([19, index])
        if index % 3 == 2:  # the paper's grasp protocol: three of a kind among distractors
            specs.append((rng, scenes.grasp_eval_scene(rng, names[index % len(names)], (4, 7)[index % 2])))
        else:
            n = int(rng.integers(2, 8))
            specs.append((rng, scenes.random_scene(rng, n, [False, True][index % 2])))
    out = []
    for rng, spec in specs:
        objects = scenes.spec_objects(spec)
        readings = []
        for o in objects:
            for kind in language.KINDS:
                ins = language.describe(objects, o.instance_id, kind, rng)
                if ins is not None:
                    readings.append([ins.text, language.parse(ins.text).text(), language.resolve(ins.text, objects)])
        out.append({"objects": [[o.instance_id, o.name, *o.position] for o in objects], "readings": readings})
    path = Path(__file__).with_name("generated_readings.json")
    path.write_text(json.dumps(out, separators=(",", ":")) + "\n")
    print(f"{sum(len(s['readings']) for s in out)} instructions over {len(out)} scenes -> {path}")


if __name__ == "__main__":
    main()
