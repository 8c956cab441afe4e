"""The phrasing set (#19): written as people talk, never by the generator, each target clear under the
reference definitions; `ogrg eval --protocol phrasings` reports grounded and grasped per family. The checks
of every set are here: the development sets (phrasings.json, -dev2, -dev3: the parser and the spoken step were
tuned on them) and the held-out test set (phrasings-test.json; tests/test_phrasings_test_set.py holds what is
particular to it)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ogrg_robot import evaluate, language, reference
from ogrg_robot.errors import OgrgError
from ogrg_robot.language.query import KINDS
from ogrg_robot.sim import catalog, scenes

OGRG = str(Path(sys.executable).parent / "ogrg")
DATA = json.loads(evaluate.PHRASINGS.read_text())
FAMILIES = {"between", "casual", "contraction", "filler", "generic", "ordinal", "polite", "robot", "superlative",
            "synonym", "word_order"}


SETS = {  # each phrasing set: its file, and the least instructions and scenes it must hold
    "development": (evaluate.PHRASINGS, 200, 50),
    "test": (evaluate.PHRASINGS.with_name("phrasings-test.json"), 200, 50),
    "dev2": (evaluate.PHRASINGS.with_name("phrasings-dev2.json"), 150, 35),
    "dev3": (evaluate.PHRASINGS.with_name("phrasings-dev3.json"), 150, 35),
    "test2": (evaluate.PHRASINGS.with_name("phrasings-test2.json"), 200, 50),  # written blind, after both rounds
    "test3": (evaluate.PHRASINGS.with_name("phrasings-test3.json"), 200, 50),  # written blind, after a0fb2d1
    "dev4": (evaluate.PHRASINGS.with_name("phrasings-dev4.json"), 200, 50),  # written blind, for round 3 to tune on
    "test4": (evaluate.PHRASINGS.with_name("phrasings-test4.json"), 200, 50),  # written blind, before round 3
}
REPORTED = ("development", "test", "test2", "test3", "dev4", "test4")  # in the 11 families; dev2, dev3 have more


@pytest.mark.parametrize("name", SETS)
def test_the_set_is_big_enough_and_every_target_is_one_clear_object(name):
    path, least_instructions, least_scenes = SETS[name]
    cases = evaluate.phrasing_cases(path)
    assert len(cases) >= least_instructions and len({c.scene for c in cases}) >= least_scenes
    if name in REPORTED:  # the reported families (the development sets add their own)
        assert {c.family for c in cases} == FAMILIES
        assert all(sum(c.family == f for c in cases) >= 4 for f in FAMILIES)
    for scene in json.loads(path.read_text())["scenes"]:
        placed = [reference.Placed(o["name"], o["x"], o["y"]) for o in scene["objects"]]
        for o in scene["objects"]:
            catalog.get(o["name"])  # a catalog object
        for ins in scene["instructions"]:
            t = ins["target"]
            i = reference.target_index(placed, t["name"], t.get("side"), t.get("rank"), t.get("sector"), t.get("of"))
            assert placed[i].name == t["name"]
    texts = [(c.scene, _norm(c.text)) for c in cases]
    assert len(set(texts)) == len(texts), "an instruction repeats on its scene"


def _norm(text: str) -> str:
    return " ".join(re.findall(r"[a-z']+", text.lower()))


# dev2 and dev3 also hold plain, generator-like sentences
@pytest.mark.parametrize("name", REPORTED)
def test_no_instruction_is_one_the_generator_writes_for_its_scene(name):
    for scene in json.loads(SETS[name][0].read_text())["scenes"]:
        objects = scenes.spec_objects(evaluate.phrasing_spec(scene))
        generated = set()
        for draw in range(30):
            rng = np.random.default_rng([19, draw])
            for o in objects:
                for kind in KINDS:
                    ins = language.describe(objects, o.instance_id, kind, rng)
                    if ins is not None:
                        generated.add(_norm(ins.text))
        assert len(generated) > 50, scene["id"]
        for ins in scene["instructions"]:
            assert _norm(ins["text"]) not in generated, (scene["id"], ins["text"])


def test_a_target_that_is_not_clear_is_refused_in_one_line(tmp_path):
    scene = dict(DATA["scenes"][2])  # three wooden blocks
    scene["instructions"] = [{"text": "the wooden block", "family": "generic", "target": {"name": "wooden_block"}}]
    path = tmp_path / "unclear.json"
    path.write_text(json.dumps({"scenes": [scene]}))
    with pytest.raises(OgrgError, match="target of 'the wooden block' is unclear"):
        evaluate.phrasing_cases(path)


@pytest.mark.slow
def test_the_protocol_reports_grounded_and_grasped_per_family(tmp_path):
    scene = dict(DATA["scenes"][0])
    scene["instructions"] = scene["instructions"][:3]  # three families: robot, synonym, generic
    families = [ins["family"] for ins in scene["instructions"]]
    assert len(set(families)) == 3
    path = tmp_path / "three.json"
    path.write_text(json.dumps({"scenes": [scene]}))
    out = tmp_path / "report.json"
    proc = subprocess.run([OGRG, "eval", "--protocol", "phrasings", "--scenes", str(path), "--grounder", "oracle",
                           "--grasp", "geometric", "--workers", "1", "--json", str(out)], check=False,
                          capture_output=True, text=True, timeout=600,
                          env={**os.environ, "OGRG_DATA_DIR": str(tmp_path)})
    assert proc.returncode == 0, proc.stderr
    assert "per phrasing family:" in proc.stdout
    rows = {line.split()[0]: line.split() for line in proc.stdout.splitlines() if line.split()
            and line.split()[0] in (*families, "all")}
    assert set(rows) == {*families, "all"}
    assert rows["all"][1] == "3"
    report = json.loads(out.read_text())
    assert set(report["settings"]) == set(families)
    assert report["overall_grounding"] == 100.0  # the oracle reads each of these as the intended object
